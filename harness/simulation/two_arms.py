"""Two arms carrying one load: the closed-chain scene in lockstep, each arm its own controller.

The episodes are those of one arm (:mod:`harness.simulation.lockstep`, whose lockstep loop
runs them): hold, a load step, release, each episode on its own clock. What differs is the
driver (:class:`TwoArmDriver`):

- each arm runs its own controller, which knows only its own arm: its kinematics are read from
  its own block of the model (:class:`~harness.robot.kinematics.KinematicsReader` with its dof
  range), whose mass matrix, bias and gravity are the arm's alone; the constraint forces of the
  welds, the other arm and the interface are in none of them;
- the load is a wrench at the hook, world axes (a weight m·g downward, say), applied to the
  interface body as the force and the torque it makes about the body's centre of mass
  (MuJoCo's ``xfrc_applied``, re-evaluated every step as the interface turns);
- the watched point is the hook: its displacement is the deviation, its stillness ends the load
  step.

The interface has its weight from the start: during the hold it sags onto the arms, which come
to rest under it; the deviation, measured from the state just before the load step, is the
load's alone. An episode whose hook still moved by more than ``settle_tol`` over the settle
window before the step is ``not_settled``.

Beyond the one-arm results, it records at the onset and at the static state each arm's tool
point, joint torques (to estimate each arm's share of the load) and the welds' residuals, the
position and the rotation by which each arm's tool frame is off its end of the interface:
MuJoCo's soft weld gives a little under load, and this is how much.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import mujoco.batch
import numpy as np

from controllers import Controller
from harness.robot.kinematics import KinematicsReader
from harness.robot.two_arms import END_SITES, HOOK_SITE, INTERFACE, TOOL_SITES, TwoArmScene
from harness.simulation.lockstep import (
    EpisodeResults,
    Status,
    Timeline,
    run_lockstep,
    shared_batch,
    step_batch,
)


@dataclass(frozen=True)
class TwoArmResults:
    """What a batch of two-arm episodes measured, (n, ...) each; static values NaN where the
    episode failed.

    Attributes:
        episodes: the hook's deviation and the lockstep outcome; ``q_final``, ``q_before`` and
            ``trace_q`` hold both arms' joints, arm 1's then arm 2's [rad], (n, 2 nv_arm).
        p_tcp_before, p_tcp_final: each arm's tool point at the onset and at the static state
            [m], (n, 2, 3).
        tau_before, tau_final: each arm's commanded joint torques there [N·m], (n, 2, nv_arm).
        weld_before, weld_final: each weld's position residual there, the distance between
            the arm's tool point and its end of the interface [m], (n, 2).
        weld_rotation_final: each weld's rotation residual at the static state [rad], (n, 2).
    """

    episodes: EpisodeResults
    p_tcp_before: np.ndarray
    p_tcp_final: np.ndarray
    tau_before: np.ndarray
    tau_final: np.ndarray
    weld_before: np.ndarray
    weld_final: np.ndarray
    weld_rotation_final: np.ndarray


class TwoArmDriver:
    """The lockstep driver of :func:`simulate_two_arm_episodes` (see the module's docstring).

    Args:
        scene: the two arms and the interface.
        model: the scene's MuJoCo model.
        batch: its batch, reset.
        controllers: each arm's control law.
        qpos: every episode's initial ``qpos``, both arms at q* and the interface where both
            tools hold it, (n, nq).
    """

    def __init__(
        self,
        scene: TwoArmScene,
        model: mujoco.MjModel,
        batch: mujoco.batch.Batch,
        controllers: tuple[Controller, Controller],
        qpos: np.ndarray,
    ) -> None:
        n = len(qpos)
        self._batch = batch
        self._controllers = controllers
        self._dofs = scene.dofs
        self._qpos, self._qvel = batch.bind("qpos"), batch.bind("qvel")
        self._qfrc_applied = batch.bind("qfrc_applied")
        self._xfrc_applied = batch.bind("xfrc_applied")
        self._xipos = batch.bind("xipos")
        self._site_xpos = batch.bind("site_xpos")
        self._site_xmat = batch.bind("site_xmat")
        self._readers = tuple(
            KinematicsReader(model, batch, site, c.needs, dofs=dofs)
            for site, c, dofs in zip(TOOL_SITES, controllers, scene.dofs, strict=True)
        )
        self._q = tuple(self._qpos[:, d.start : d.stop] for d in scene.dofs)
        self._v = tuple(self._qvel[:, d.start : d.stop] for d in scene.dofs)
        self._body = model.body(INTERFACE).id
        self._hook = model.site(HOOK_SITE).id
        self._tools = np.array([model.site(s).id for s in TOOL_SITES])
        self._ends = np.array([model.site(s).id for s in END_SITES])
        self._qpos[:] = qpos
        self._qvel[:] = 0.0
        batch.forward(stage=mujoco.mjtStage.mjSTAGE_VEL)
        self._kin = tuple(reader.update() for reader in self._readers)
        for controller, q, kin in zip(controllers, self._q, self._kin, strict=True):
            controller.reset(np.ascontiguousarray(q), kin)
        self.point = self._site_xpos[:, self._hook].copy()
        self.q_record = self._qpos[:, : scene.dofs[1].stop]
        nv = len(scene.dofs[0])
        self.p_tcp_before = np.full((n, 2, 3), np.nan)
        self.p_tcp_final = np.full((n, 2, 3), np.nan)
        self.tau_before = np.full((n, 2, nv), np.nan)
        self.tau_final = np.full((n, 2, nv), np.nan)
        self.weld_before = np.full((n, 2), np.nan)
        self.weld_final = np.full((n, 2), np.nan)
        self.weld_rotation_final = np.full((n, 2), np.nan)
        self._wrench = np.zeros((n, 6))

    @property
    def failed(self) -> np.ndarray:
        return self._controllers[0].failed | self._controllers[1].failed

    def apply(self, ids: np.ndarray | None, active: np.ndarray, force_active: np.ndarray) -> None:
        rows = slice(None) if ids is None else active
        for controller, kin, q, v, dofs in zip(
            self._controllers, self._kin, self._q, self._v, self._dofs, strict=True
        ):
            tau = controller.torque(kin, q, v, ids)
            self._qfrc_applied[rows, dofs.start : dofs.stop] = tau[rows]
        # The load at the hook, moved to the interface's centre of mass: the same force, and
        # its moment (p_hook − p_com) × f added to the torque.
        wrench = self._wrench
        wrench[:] = force_active
        a = self.point - self._xipos[:, self._body]
        f = force_active
        wrench[:, 3] += a[:, 1] * f[:, 2] - a[:, 2] * f[:, 1]
        wrench[:, 4] += a[:, 2] * f[:, 0] - a[:, 0] * f[:, 2]
        wrench[:, 5] += a[:, 0] * f[:, 1] - a[:, 1] * f[:, 0]
        self._xfrc_applied[rows, self._body] = wrench[rows]

    def advance(self, ids: np.ndarray | None) -> np.ndarray:
        return step_batch(self._batch, ids)

    def update(self, ids: np.ndarray | None) -> None:
        self._kin = tuple(reader.update(ids) for reader in self._readers)
        self.point[:] = self._site_xpos[:, self._hook]

    def on_onset(self, rows: np.ndarray) -> None:
        self.p_tcp_before[rows] = self._site_xpos[rows][:, self._tools]
        self.tau_before[rows] = self._torques(rows)
        self.weld_before[rows] = self._weld_residuals(rows)[0]

    def on_static(self, rows: np.ndarray) -> None:
        self.p_tcp_final[rows] = self._site_xpos[rows][:, self._tools]
        self.tau_final[rows] = self._torques(rows)
        self.weld_final[rows], self.weld_rotation_final[rows] = self._weld_residuals(rows)

    def _torques(self, rows: np.ndarray) -> np.ndarray:
        """Each arm's controller torques at the current state of ``rows``, (k, 2, nv_arm)."""
        return np.stack(
            [
                c.torque(kin, q, v, rows)[rows]
                for c, kin, q, v in zip(self._controllers, self._kin, self._q, self._v, strict=True)
            ],
            axis=1,
        )

    def _weld_residuals(self, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Each weld's position [m] and rotation [rad] residual at the current state, (k, 2)."""
        xpos, xmat = self._site_xpos[rows], self._site_xmat[rows].reshape(len(rows), -1, 3, 3)
        distance = np.linalg.norm(xpos[:, self._tools] - xpos[:, self._ends], axis=2)
        relative = np.matmul(xmat[:, self._tools], xmat[:, self._ends].transpose(0, 1, 3, 2))
        cos_angle = np.clip((np.trace(relative, axis1=2, axis2=3) - 1.0) / 2.0, -1.0, 1.0)
        # arccos loses precision near 0: the angle from the antisymmetric part instead.
        sin_axis = 0.5 * np.stack(
            (
                relative[..., 2, 1] - relative[..., 1, 2],
                relative[..., 0, 2] - relative[..., 2, 0],
                relative[..., 1, 0] - relative[..., 0, 1],
            ),
            axis=-1,
        )
        angle = np.arctan2(np.linalg.norm(sin_axis, axis=-1), cos_angle)
        return distance, angle


def simulate_two_arm_episodes(
    scene: TwoArmScene,
    controllers: tuple[Controller, Controller],
    qpos: np.ndarray,
    wrench_world: np.ndarray,
    timeline: Timeline,
    *,
    settle_tol: float,
    max_joint_speed: float,
    nthread: int = 1,
) -> TwoArmResults:
    """Run load-step episodes of the two-arm scene in lockstep.

    Args:
        scene: the two arms and the interface.
        controllers: arm 1's and arm 2's control laws (each for every episode; per-episode
            gains are different controllers, hence different batches).
        qpos: every episode's initial ``qpos`` (see :meth:`TwoArmScene.qpos`), (n, nq).
        wrench_world: the load at the hook during the load step, (force [N]; torque [N·m])
            in world axes, (n, 6).
        timeline: the episode timeline.
        settle_tol: largest spread of the hook over the settle window that counts as at rest
            [m], before the load step and at its end.
        max_joint_speed: speed of any dof above which an episode counts as diverged [rad/s].
        nthread: MuJoCo threads stepping the batch.
    """
    model = scene.mujoco_model(timeline.dt)
    batch = shared_batch(model, len(qpos), nthread)
    batch.reset(stage=mujoco.mjtStage.mjSTAGE_NONE)
    driver = TwoArmDriver(scene, model, batch, controllers, qpos)
    results = run_lockstep(
        model, batch, driver, wrench_world, timeline, settle_tol=settle_tol, max_joint_speed=max_joint_speed
    )
    moving = (results.status == Status.ok) & ~(results.hold_spread <= settle_tol)
    results.status[moving] = Status.not_settled
    lost = (results.status == Status.joint_limit) | (results.status == Status.unstable)
    for array in (driver.p_tcp_final, driver.tau_final, driver.weld_final, driver.weld_rotation_final):
        array[lost] = np.nan
    return TwoArmResults(
        episodes=results,
        p_tcp_before=driver.p_tcp_before,
        p_tcp_final=driver.p_tcp_final,
        tau_before=driver.tau_before,
        tau_final=driver.tau_final,
        weld_before=driver.weld_before,
        weld_final=driver.weld_final,
        weld_rotation_final=driver.weld_rotation_final,
    )
