"""The plant's imperfections inside the step loop: what the controller reads, what the motors
apply, and how the plant moves in between.

At every control step, for the simulations still running (vectorised over them):

1. **Measurement.** The controller reads q_m = q + n_q (white noise of ``joint_noise_rad``
   per joint, seeded per episode) and q̇_m, MuJoCo's q̇ through a first-order low-pass,
   v_f ← v_f + α (q̇ − v_f), α = 1 − e^(−2π f_c dt), when ``velocity_filter_hz`` is set. Its
   model is evaluated there: when the plant's masses differ from the model's, or q_m or q̇_m
   differ from the plant's state, the kinematics and dynamics it uses come from
   :class:`~harness.robot.rigid_body.RigidBodyModel` (the nominal model, with the armature when
   ``armature_known``) at (q_m, q̇_m); otherwise from the plant's own fields, an unknown
   armature taken off M's diagonal.
2. **Actuation.** The torque applied is the one computed ``control_delay_steps`` steps earlier
   (a delay line, filled at the start with the first torque), plus ``torque_bias_nm`` and white
   noise of ``torque_noise_nm``, held over the control step.
3. **Physics.** The plant steps ``physics_substeps`` times at dt / n. Before each substep the
   friction torques are computed from the plant's state (:mod:`harness.simulation.friction`):
   the sigmoid from the velocity, the dry friction from the exact box problem of MuJoCo's next
   Euler step. The external force's joint torques are held over the control step.

Noise comes from one :class:`numpy.random.Generator` per episode, seeded from the scenario's
seed and the episode's id: an episode's noise does not depend on the batch it runs in. Each
generator draws a block of :data:`NOISE_BLOCK` steps at a time, all episodes at once.
"""

from __future__ import annotations

from collections.abc import Sequence

import mujoco
import mujoco.batch
import numpy as np

from harness.robot.kinematics import NEEDS, BatchKinematics
from harness.robot.model import TCP_SITE
from harness.robot.rigid_body import RigidBodyModel
from harness.scenario.plant import Plant
from harness.simulation.friction import GAZ2019_PHI, coulomb_kernel, sigmoid_kernel

NOISE_BLOCK = 250  # control steps of noise drawn at once per episode


class EpisodeNoise:
    """White noise of each episode, from its own generator, a block of steps at a time.

    Args:
        seeds: one seed sequence per episode.
        joint_std: standard deviation of the joint-position noise [rad], (nv,), or None.
        torque_std: standard deviation of the torque noise [N·m], (nv,), or None.
        block: steps drawn at once.
    """

    def __init__(
        self,
        seeds: Sequence[np.random.SeedSequence],
        joint_std: np.ndarray | None,
        torque_std: np.ndarray | None,
        block: int = NOISE_BLOCK,
    ) -> None:
        self._generators = [np.random.default_rng(seed) for seed in seeds]
        self._stds = [s for s in (joint_std, torque_std) if s is not None]
        self._scale = np.concatenate(self._stds) if self._stds else np.zeros(0)
        self._nv = len(self._stds[0]) if self._stds else 0
        self._has_joint = joint_std is not None
        self._block = block
        self._values = np.zeros((len(seeds), block, len(self._scale)))
        self._first = -1

    def at(self, step: int) -> tuple[np.ndarray | None, np.ndarray | None]:
        """(joint noise, torque noise) of every episode at a control step, (n, nv) each or None."""
        first = step - step % self._block
        if first != self._first:
            for e, generator in enumerate(self._generators):
                self._values[e] = generator.standard_normal((self._block, len(self._scale)))
            self._values *= self._scale
            self._first = first
        row = self._values[:, step - first]
        joint = row[:, : self._nv] if self._has_joint else None
        torque = row[:, self._nv :] if self._has_joint else row
        return joint, (torque if torque.shape[1] else None)


class PlantLoop:
    """Everything between the controller and the plant for one batch of episodes.

    Args:
        plant: the plant's differences from the model.
        nominal: the nominal MuJoCo model (the controller's).
        plant_model: the plant's MuJoCo model (:func:`harness.simulation.plant.plant_model`).
        batch: the batch stepping ``plant_model``.
        n: its simulations.
        dt: the control step [s].
        seeds: one seed sequence per episode, for the noise; None when the plant has none.
        needs: the fields the controller reads at every step
            (:data:`harness.robot.kinematics.NEEDS`), those its own model computes.
    """

    def __init__(
        self,
        plant: Plant,
        nominal: mujoco.MjModel,
        plant_model: mujoco.MjModel,
        batch: mujoco.batch.Batch,
        n: int,
        dt: float,
        seeds: Sequence[np.random.SeedSequence] | None,
        needs: frozenset[str] = NEEDS,
    ) -> None:
        nv = nominal.nv
        self._needs = needs
        self.plant = plant
        self.nv = nv
        self.substeps = plant.physics_substeps
        self.h = plant_model.opt.timestep
        self._qvel = batch.bind("qvel")
        self._qfrc = batch.bind("qfrc_applied")
        # What the controller computes from.
        self.model: RigidBodyModel | None = None
        self.view: BatchKinematics | None = None
        if plant.controller_view_differs(nv):
            self.model = RigidBodyModel.from_mujoco(nominal, TCP_SITE, armature=plant.predictor_armature(nv))
            self.view = BatchKinematics.zeros(n, nv)
        self._armature_off = (
            plant.joint("armature", nv) if self.model is None and not plant.armature_known else None
        )
        if self._armature_off is not None and not self._armature_off.any():
            self._armature_off = None
        self._all = np.arange(n)
        self._q_meas = np.zeros((n, nv))
        self._v_meas = np.zeros((n, nv))
        self._alpha = (
            None
            if plant.velocity_filter_hz is None
            else 1.0 - np.exp(-2.0 * np.pi * plant.velocity_filter_hz * dt)
        )
        joint_std = plant.joint("joint_noise_rad", nv)
        torque_std = plant.joint("torque_noise_nm", nv)
        self._joint_noise = bool(joint_std.any())
        self._torque_noise = bool(torque_std.any())
        self.noise: EpisodeNoise | None = None
        if self._joint_noise or self._torque_noise:
            if seeds is None:
                raise ValueError("a noisy plant needs one seed per episode")
            self.noise = EpisodeNoise(
                seeds, joint_std if self._joint_noise else None, torque_std if self._torque_noise else None
            )
        # Actuation.
        self._bias = plant.joint("torque_bias_nm", nv)
        self._has_bias = bool(self._bias.any())
        self._delay = plant.control_delay_steps
        self._line = np.zeros((self._delay + 1, n, nv))
        self._applied = np.zeros((n, nv))
        # Friction.
        self._coulomb = plant.coulomb_torque(nv)
        self._damping = plant.viscous(nv)
        self._has_coulomb = bool(self._coulomb.any())
        self._sigmoid = plant.sigmoid_friction
        self._scale = plant.friction_scale
        self._phi = GAZ2019_PHI[:nv].copy()
        self._base = np.zeros((n, nv))
        self._friction = np.zeros((n, nv))
        self.friction_sweeps = np.zeros(n, dtype=np.int64)
        if self._has_coulomb:
            self._qM = batch.bind("M")
            self._bias_field = batch.bind("qfrc_bias")
            self._M_rows = np.repeat(np.arange(nv), plant_model.M_rownnz)
            self._M_cols = plant_model.M_colind.copy()

    @property
    def reads_plant_dynamics(self) -> bool:
        """Whether the controller computes from the plant's own fields (else from its model,
        and the plant's reader needs only the tool pose and Jacobian)."""
        return self.model is None

    def measure(
        self, step: int, kin: BatchKinematics, q: np.ndarray, v: np.ndarray, ids: np.ndarray | None
    ) -> tuple[BatchKinematics, np.ndarray, np.ndarray]:
        """What the controller reads at a control step: its kinematics, q_m and q̇_m.

        Args:
            step: the control step (the noise's index).
            kin: the plant's kinematics at its true state, read from MuJoCo.
            q, v: the plant's true joint positions [rad] and velocities [rad/s], (n, nv), C-ordered.
            ids: the simulations still running; all when None.
        """
        rows = slice(None) if ids is None else ids
        if self._alpha is None:
            v_meas = v
        else:
            if step == 0:
                self._v_meas[:] = v
            else:
                self._v_meas[rows] += self._alpha * (v[rows] - self._v_meas[rows])
            v_meas = self._v_meas
        if self._joint_noise:
            assert self.noise is not None
            joint, _ = self.noise.at(step)
            assert joint is not None
            self._q_meas[rows] = q[rows] + joint[rows]
            q_meas = self._q_meas
        else:
            q_meas = q
        if self.model is not None:
            assert self.view is not None
            self.model.evaluate(q_meas, v_meas, self.view, self._all if ids is None else ids, self._needs)
            return self.view, q_meas, v_meas
        if self._armature_off is not None:
            kin.M[rows] -= np.diag(self._armature_off)
        return kin, q_meas, v_meas

    def actuate(self, step: int, tau: np.ndarray, ids: np.ndarray | None) -> np.ndarray:
        """The torque the motors apply at a control step, from the controller's ``tau``
        (n, nv) [N·m]: delayed, biased, noisy. Returns a buffer overwritten next step."""
        rows = slice(None) if ids is None else ids
        if self._delay:
            if step == 0:
                self._line[:] = tau
            self._line[step % (self._delay + 1), rows] = tau[rows]
            self._applied[rows] = self._line[(step - self._delay) % (self._delay + 1), rows]
        else:
            self._applied[rows] = tau[rows]
        if self._has_bias:
            self._applied[rows] += self._bias
        if self._torque_noise:
            assert self.noise is not None
            _, torque = self.noise.at(step)
            assert torque is not None
            self._applied[rows] += torque[rows]
        return self._applied

    def advance(self, batch: mujoco.batch.Batch, applied: np.ndarray, ids: np.ndarray | None) -> np.ndarray:
        """Step the plant over one control step with the applied torques (n, nv) [N·m]
        (control and external), friction added at every substep.

        Returns:
            The simulations that diverged (int64 ids), which are not stepped further.
        """
        stage = mujoco.mjtStage.mjSTAGE_VEL
        failed: list[np.ndarray] = []
        running = ids
        for _ in range(self.substeps):
            kernel_ids = self._all if running is None else running
            rows: slice | np.ndarray = slice(None) if running is None else running
            if self._has_coulomb or self._sigmoid:
                self._friction[rows] = 0.0
                if self._sigmoid:
                    sigmoid_kernel(self.nv)(kernel_ids, self._qvel, self._phi, self._scale, self._friction)
                if self._has_coulomb:
                    self._base[rows] = applied[rows] + self._friction[rows]
                    coulomb_kernel(self.nv)(
                        kernel_ids,
                        self._qM,
                        self._M_rows,
                        self._M_cols,
                        self._bias_field,
                        self._qvel,
                        self._base,
                        self._coulomb,
                        self._damping,
                        self.h,
                        self._friction,
                        self.friction_sweeps,
                    )
                    self._qfrc[rows] = self._base[rows] + self._friction[rows]
                else:
                    self._qfrc[rows] = applied[rows] + self._friction[rows]
            elif running is None:
                self._qfrc[:] = applied
            else:
                self._qfrc[running] = applied[running]
            try:
                batch.step(ids=running, stage=stage)
            except mujoco.batch.SimulationError as error:
                bad = np.asarray(error.ids, dtype=np.int64)
                failed.append(bad)
                running = np.setdiff1d(kernel_ids, bad)
                if len(running) == 0:
                    break
        return np.concatenate(failed) if failed else np.zeros(0, dtype=np.int64)
