"""Each arm's plant in a scene whose arms hold one object: friction, torque errors, delay, substeps.

One arm alone is :class:`~harness.simulation.plant_loop.PlantLoop`'s. In a closed chain the arms
share one MuJoCo model and one step, so the effects are split: what acts on an arm's torques
(the delay line, bias and noise) and on its joints (friction) is computed arm by arm on its own
dofs, each arm from its own :class:`~harness.scenario.plant.Plant`; the physics substeps are
the scene's (every arm's plant must give the same number).

**Dry friction in a closed chain.** The exact box problem of :mod:`harness.simulation.friction`
finds the friction torques from the next Euler step of the arm, M̃ v⁺ = r + h τ_f with
r = M̃ v + h (τ − h(q, v) − D v). In a chain τ holds, besides the commanded torque, the force
the object exerts through the weld, Jᵀλ, which MuJoCo computes inside its step. The box problem
takes the weld's force of the last physics step (``qfrc_constraint``, on the arm's dofs): at
rest, where λ is constant, the friction then balances exactly what acts on the joints, so a
stuck arm stays still and the static state is a true equilibrium of the arms, the object and
the welds; while the chain moves, friction lags the weld by one step (1 ms, against transients
of tens of milliseconds). A test checks the physical consequence: from rest, friction makes the
hook's static deviation under a load step smaller than the ideal plant's, never larger.

What a closed chain's plant does not have yet (each refused by
:func:`harness.scenario.plant.check_chain_plant` in one line): effects on what the controller
measures (joint noise, a velocity filter) or on its model (armature, payload, mass errors),
which the single arm's loop evaluates on its own rigid-body model of the arm.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence

import mujoco
import mujoco.batch
import numpy as np

from harness.robot.scene import Scene
from harness.scenario.plant import Plant, check_chain_plant
from harness.simulation.friction import GAZ2019_PHI, coulomb_kernel, sigmoid_kernel
from harness.simulation.plant_loop import EpisodeNoise


def chain_plant_model(model: mujoco.MjModel, scene: Scene, plants: tuple[Plant, ...]) -> mujoco.MjModel:
    """The MuJoCo model of a chain's plant: a copy of the scene's model with each arm's viscous
    friction (joint damping, integrated implicitly by MuJoCo's Euler) on its own dofs, and the
    time step dt / ``physics_substeps``."""
    return _chain_plant_model(model, scene, plants)


@functools.cache
def _chain_plant_model(model: mujoco.MjModel, scene: Scene, plants: tuple[Plant, ...]) -> mujoco.MjModel:
    out = model.__copy__()
    out.opt.timestep = model.opt.timestep / plants[0].physics_substeps
    for plant, dofs, arm in zip(plants, scene.dofs, scene.arms, strict=True):
        out.dof_damping[dofs.start : dofs.stop] = plant.viscous(arm.nv)
    mujoco.mj_setConst(out, mujoco.MjData(out))
    return out


class _ArmPlant:
    """One arm's share of :class:`ChainPlant`: its dofs, its actuation and its friction."""

    def __init__(
        self,
        plant: Plant,
        dofs: range,
        model: mujoco.MjModel,
        n: int,
        seeds: Sequence[np.random.SeedSequence] | None,
    ) -> None:
        nv = len(dofs)
        self.dofs = dofs
        self.nv = nv
        self.bias = plant.joint("torque_bias_nm", nv)
        self.has_bias = bool(self.bias.any())
        torque_std = plant.joint("torque_noise_nm", nv)
        self.noise: EpisodeNoise | None = None
        if torque_std.any():
            if seeds is None:
                raise ValueError("a noisy plant needs one seed per episode")
            self.noise = EpisodeNoise(seeds, None, torque_std)
        self.delay = plant.control_delay_steps
        self.line = np.zeros((self.delay + 1, n, nv))
        self.applied = np.zeros((n, nv))
        self.coulomb = plant.coulomb_torque(nv)
        self.damping = plant.viscous(nv)
        self.has_coulomb = bool(self.coulomb.any())
        self.sigmoid = plant.sigmoid_friction
        self.scale = plant.friction_scale
        self.phi = GAZ2019_PHI[:nv].copy()
        self.friction = np.zeros((n, nv))
        self.base = np.zeros((n, nv))
        self.drive = np.zeros((n, nv))
        self.qvel = np.zeros((n, nv))
        self.qfrc_bias = np.zeros((n, nv))
        self.sweeps = np.zeros(n, dtype=np.int64)
        # The arm's block of MuJoCo's sparse M: its rows are consecutive, and hold its own
        # columns only (the arms' trees are separate).
        rows = np.repeat(np.arange(model.nv), model.M_rownnz)
        index = np.flatnonzero((rows >= dofs.start) & (rows < dofs.stop))
        self.M_slice = slice(int(index[0]), int(index[-1]) + 1)
        self.M_rows = rows[index] - dofs.start
        self.M_cols = model.M_colind[index] - dofs.start
        self.qM = np.zeros((n, len(index)))

    def actuate(self, step: int, tau: np.ndarray, ids: np.ndarray | None) -> np.ndarray:
        """The torque the arm's motors apply at a control step, from the controller's (n, nv)
        [N·m]: delayed, biased, noisy (:meth:`PlantLoop.actuate`'s arithmetic)."""
        rows = slice(None) if ids is None else ids
        if self.delay:
            if step == 0:
                self.line[:] = tau
            self.line[step % (self.delay + 1), rows] = tau[rows]
            self.applied[rows] = self.line[(step - self.delay) % (self.delay + 1), rows]
        else:
            self.applied[rows] = tau[rows]
        if self.has_bias:
            self.applied[rows] += self.bias
        if self.noise is not None:
            _, torque = self.noise.at(step)
            assert torque is not None
            self.applied[rows] += torque[rows]
        return self.applied


class ChainPlant:
    """Everything between the arms' controllers and the chain's physics, for one batch.

    Args:
        plants: each arm's plant.
        scene: the arms and the object.
        sim_model: the plant's MuJoCo model (:func:`chain_plant_model`).
        batch: the batch stepping it.
        n: its simulations.
        seeds: one seed sequence per episode, for the noise; arm i draws from its own stream
            (the episode's seed with ``i`` appended to its spawn key).

    Raises:
        ChainPlantError: a plant :func:`check_chain_plant` refuses.
    """

    def __init__(
        self,
        plants: tuple[Plant, ...],
        scene: Scene,
        sim_model: mujoco.MjModel,
        batch: mujoco.batch.Batch,
        n: int,
        seeds: Sequence[np.random.SeedSequence] | None,
    ) -> None:
        check_chain_plant(plants)
        self.substeps = plants[0].physics_substeps
        self.h = sim_model.opt.timestep
        self.noisy = any(plant.noisy for plant in plants)
        self._all = np.arange(n)
        self.arms = tuple(
            _ArmPlant(
                plant,
                dofs,
                sim_model,
                n,
                None
                if seeds is None
                else [np.random.SeedSequence(s.entropy, spawn_key=(*s.spawn_key, i)) for s in seeds],
            )
            for i, (plant, dofs) in enumerate(zip(plants, scene.dofs, strict=True))
        )
        self._qvel = batch.bind("qvel")
        self._qfrc = batch.bind("qfrc_applied")
        self._coulomb = any(arm.has_coulomb for arm in self.arms)
        if self._coulomb:
            self._qM = batch.bind("M")
            self._bias = batch.bind("qfrc_bias")
            self._constraint = batch.bind("qfrc_constraint")

    @property
    def friction_sweeps(self) -> np.ndarray:
        """The coordinate-descent sweeps of each arm's last dry-friction solve, (r, n)."""
        return np.stack([arm.sweeps for arm in self.arms])

    def actuate(self, arm: int, step: int, tau: np.ndarray, ids: np.ndarray | None) -> np.ndarray:
        """The torque arm ``arm``'s motors apply at a control step (see :meth:`_ArmPlant.actuate`);
        a buffer overwritten next step."""
        return self.arms[arm].actuate(step, tau, ids)

    def advance(self, batch: mujoco.batch.Batch, ids: np.ndarray | None) -> np.ndarray:
        """Step the chain over one control step with each arm's applied torques (the last
        :meth:`actuate`), each arm's friction added at every substep.

        Returns:
            The simulations that diverged (int64 ids), which are not stepped further.
        """
        stage = mujoco.mjtStage.mjSTAGE_VEL
        failed: list[np.ndarray] = []
        running = ids
        for _ in range(self.substeps):
            kernel_ids = self._all if running is None else running
            rows: slice | np.ndarray = slice(None) if running is None else running
            for arm in self.arms:
                d = arm.dofs
                if arm.sigmoid or arm.has_coulomb:
                    arm.friction[rows] = 0.0
                    arm.qvel[:] = self._qvel[:, d.start : d.stop]
                    if arm.sigmoid:
                        sigmoid_kernel(arm.nv)(kernel_ids, arm.qvel, arm.phi, arm.scale, arm.friction)
                    # The motors and the sigmoid friction.
                    arm.drive[rows] = arm.applied[rows] + arm.friction[rows]
                    if arm.has_coulomb:
                        # What acts on the joints besides dry friction: the motors, the sigmoid
                        # friction and the weld's force of the last physics step.
                        arm.base[rows] = arm.drive[rows] + self._constraint[rows, d.start : d.stop]
                        arm.qM[:] = self._qM[:, arm.M_slice]
                        arm.qfrc_bias[:] = self._bias[:, d.start : d.stop]
                        coulomb_kernel(arm.nv)(
                            kernel_ids,
                            arm.qM,
                            arm.M_rows,
                            arm.M_cols,
                            arm.qfrc_bias,
                            arm.qvel,
                            arm.base,
                            arm.coulomb,
                            arm.damping,
                            self.h,
                            arm.friction,
                            arm.sweeps,
                        )
                        # The weld's force is MuJoCo's own: the motors and friction are applied.
                        out = arm.drive[rows] + arm.friction[rows]
                    else:
                        out = arm.drive[rows]
                else:
                    out = arm.applied[rows]
                self._qfrc[rows, d.start : d.stop] = out
            try:
                batch.step(ids=running, stage=stage)
            except mujoco.batch.SimulationError as error:
                bad = np.asarray(error.ids, dtype=np.int64)
                failed.append(bad)
                running = np.setdiff1d(kernel_ids, bad)
                if len(running) == 0:
                    break
        return np.concatenate(failed) if failed else np.zeros(0, dtype=np.int64)
