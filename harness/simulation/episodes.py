"""Force-step episodes of one arm: the force at its tool point, the controller compiled.

The episodes run in the lockstep loop of :mod:`harness.simulation.lockstep` (timeline,
settling, failures); :func:`simulate_episodes` drives it with :class:`ToolForceDriver`. The force
enters the dynamics as the joint torque Jᵀ f of the tool-point Jacobian, so it acts at the tool
point and not at a body's centre of mass.

**An imperfect plant** (a scenario's ``[plant]``, :mod:`harness.simulation.plant`) runs its
effects between the controller and MuJoCo (:class:`~harness.simulation.plant_loop.PlantLoop`);
the ideal plant runs exactly the loop above. Under noise settling is judged on the tool's drift
(see :mod:`harness.simulation.lockstep`).

**A move** before the hold (``start`` and ``timeline.move_steps``): the episode starts at rest
at ``start`` and the controller tracks a minimum-jerk reference to q*
(:mod:`harness.simulation.trajectory`) before holding it; the hold, force and release phases
follow.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import mujoco
import mujoco.batch
import numpy as np

from controllers import Controller
from harness.numerics.small_linalg import jit
from harness.robot.kinematics import KinematicsReader, rotation_log
from harness.robot.model import TCP_SITE
from harness.robot.rigid_body import RigidBodyModel
from harness.scenario.plant import Plant
from harness.simulation.lockstep import EpisodeResults, Timeline, run_lockstep, shared_batch, step_batch
from harness.simulation.plant import plant_model
from harness.simulation.plant_loop import PlantLoop
from harness.simulation.trajectory import JointMove
from harness.stopwatch import Stopwatch


def simulate_episodes(
    model: mujoco.MjModel,
    controller: Controller,
    q_star: np.ndarray,
    force_world: np.ndarray,
    timeline: Timeline,
    *,
    settle_tol: float,
    max_joint_speed: float,
    settle_tol_rad: float | None = None,
    stops: bool = False,
    nthread: int = 1,
    plant: Plant | None = None,
    noise_seeds: Sequence[np.random.SeedSequence] | None = None,
    start: np.ndarray | None = None,
    skip: np.ndarray | None = None,
    stopwatch: Stopwatch | None = None,
    force_profile: np.ndarray | None = None,
) -> EpisodeResults:
    """Run force-step episodes in lockstep.

    Args:
        model: the arm, whose time step is ``timeline.dt``.
        controller: the control law, for every episode.
        q_star: commanded configurations [rad], (n, nv).
        force_world: force applied at the tool point during the force phase, world frame [N],
            (n, 3).
        timeline: the episode timeline.
        settle_tol: largest spread of the tool position over the settle window that still
            counts as at rest [m].
        max_joint_speed: joint speed above which an episode counts as diverged [rad/s].
        settle_tol_rad: largest spread of a joint over the settle window that still counts
            as at rest [rad or m]; None: only the tool is checked.
        stops: the model's joint stops hold the joints (``Robot.mujoco_model(dt,
            stops=True)``): reaching a limit is then part of the episode, not a failure.
        nthread: MuJoCo threads stepping the batch.
        plant: how the simulated robot differs from ``model`` (the controller's); None or an
            ideal plant: not at all.
        noise_seeds: one seed sequence per episode, for a noisy plant.
        start: configurations the episodes start from at rest [rad], (n, nv), moving to
            ``q_star`` over ``timeline.move_steps``, or, without a move, with the controller
            targeting ``q_star`` from the first step (a recorded rest replayed); None: they
            start at ``q_star``.
        skip: episodes not to simulate, (n,) bool (see :func:`~harness.simulation.lockstep.run_lockstep`).
        stopwatch: given the time of the lockstep loop's parts
            (:data:`~harness.simulation.lockstep.LOOP_PARTS`), the set-up as bookkeeping.
        force_profile: the force of each episode at each step of its force phase, world
            frame [N], (n, k, 3), the last one held beyond k steps (a recorded step replayed,
            :mod:`harness.recording.twin`); None: ``force_world`` throughout.
    """
    n, nv = q_star.shape
    if plant is not None and plant.is_ideal(nv):
        plant = None
    if start is None and timeline.move_steps > 0:
        raise ValueError("a move of the timeline needs a start configuration")
    sim_model = model if plant is None else plant_model(model, plant)
    batch = shared_batch(sim_model, n, nthread)
    batch.reset(stage=mujoco.mjtStage.mjSTAGE_NONE)
    driver = ToolForceDriver(model, sim_model, batch, controller, q_star, timeline, plant, noise_seeds, start)
    results = run_lockstep(
        sim_model,
        batch,
        driver,
        force_world,
        timeline,
        settle_tol=settle_tol,
        max_joint_speed=max_joint_speed,
        settle_tol_rad=settle_tol_rad,
        stops=stops,
        noisy=plant is not None and plant.noisy,
        skip=skip,
        stopwatch=stopwatch,
        force_profile=force_profile,
    )
    rot_sim = rotation_log(np.matmul(driver.R_final, driver.R_before.transpose(0, 2, 1)))
    rot_sim[np.isnan(results.q_final).any(axis=1)] = np.nan
    return dataclasses.replace(results, rot_sim=rot_sim)


class ToolForceDriver:
    """One arm, one controller, the force at the tool point as the joint torques Jᵀ f, and the
    plant's imperfections between them (:class:`~harness.simulation.plant_loop.PlantLoop`).

    Args:
        model: the arm as the controller knows it.
        sim_model: the simulated arm (``model`` itself for the ideal plant).
        batch: the batch of ``sim_model``, reset.
        controller: the control law of every episode.
        q_star: commanded configurations [rad], (n, nv).
        timeline: the episode timeline (for a move).
        plant: the plant's imperfections; None for the ideal plant.
        noise_seeds: one seed sequence per episode, for a noisy plant.
        start: where the episodes start at rest [rad], (n, nv), moving to q*; None: at q*.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        sim_model: mujoco.MjModel,
        batch: mujoco.batch.Batch,
        controller: Controller,
        q_star: np.ndarray,
        timeline: Timeline,
        plant: Plant | None,
        noise_seeds: Sequence[np.random.SeedSequence] | None,
        start: np.ndarray | None,
    ) -> None:
        n, nv = q_star.shape
        self._controller = controller
        self._batch = batch
        self._dt, self._move_steps = timeline.dt, timeline.move_steps
        self._qpos, self._qvel = batch.bind("qpos"), batch.bind("qvel")
        self._qfrc_applied = batch.bind("qfrc_applied")
        self._all = np.arange(n)
        step_needs = controller.step_needs if controller.step_needs is not None else controller.needs
        self._loop = (
            None
            if plant is None
            else PlantLoop(plant, model, sim_model, batch, n, timeline.dt, noise_seeds, step_needs)
        )
        # A controller that computes from its own model needs only the plant's tool pose and
        # Jacobian (for the force and the measurements), not its dynamics.
        needs = controller.needs if self._loop is None or self._loop.reads_plant_dynamics else frozenset()
        self._reader = KinematicsReader(sim_model, batch, TCP_SITE, needs)
        self._qpos[:] = q_star if start is None else start
        self._qvel[:] = 0.0
        batch.forward(stage=mujoco.mjtStage.mjSTAGE_VEL)
        self._kin = self._reader.update()
        # The state the controller reads, C-ordered as the predictors' arrays are (the batch's
        # own are strided views): Numba then compiles each law for one layout only.
        self._q_now, self._v_now = np.ascontiguousarray(self._qpos), np.ascontiguousarray(self._qvel)
        self._move = None
        if plant is None and start is None:
            controller.reset(q_star, self._kin)
        else:
            # The controller's targets come from its own model at q*, whatever it measures.
            armature = plant.predictor_armature(nv) if plant is not None else model.dof_armature
            own_model = RigidBodyModel.from_mujoco(model, TCP_SITE, armature=armature)
            at_target = type(self._kin).zeros(n, nv)
            own_model.evaluate(q_star, np.zeros_like(q_star), at_target, np.arange(n))
            controller.reset(q_star, at_target)
            if start is not None and timeline.move_steps > 0:
                self._move = JointMove.between(start, q_star, timeline.move_steps * timeline.dt, own_model)
                controller.track(self._move.reference)
        self._step = 0
        self._measure()
        self._applied = np.zeros((n, nv))
        self.point = self._kin.p_world_tcp
        self.q_record = self._qpos
        self.R_before = self._kin.R_world_tcp.copy()
        self.R_final = np.full((n, 3, 3), np.nan)

    @property
    def failed(self) -> np.ndarray:
        return self._controller.failed

    def _measure(self, ids: np.ndarray | None = None) -> None:
        """What the controller reads at this step: the plant's state (copied by the kinematics
        read, :meth:`update`), or the loop's view of it (noisy, filtered, delayed, or its own
        model's dynamics)."""
        if self._loop is None:
            self._view, self._q_ctrl, self._v_ctrl = self._kin, self._q_now, self._v_now
        else:
            self._view, self._q_ctrl, self._v_ctrl = self._loop.measure(
                self._step, self._kin, self._q_now, self._v_now, ids
            )

    def apply(self, ids: np.ndarray | None, active: np.ndarray, force_active: np.ndarray) -> None:
        if self._move is not None and self._step <= self._move_steps:
            self._move.update(self._step * self._dt, active)
        tau = self._controller.torque(self._view, self._q_ctrl, self._v_ctrl, ids)
        rows = self._all if ids is None else ids
        if self._loop is None:
            _add_tool_force(rows, force_active, self._kin.J_world_tcp, tau, self._qfrc_applied)
        else:
            self._applied = self._loop.actuate(self._step, tau, ids)
            _add_tool_force(rows, force_active, self._kin.J_world_tcp, self._applied, self._applied)

    def advance(self, ids: np.ndarray | None) -> np.ndarray:
        if self._loop is None:
            return step_batch(self._batch, ids)
        failed = np.zeros(len(self._qpos), dtype=bool)
        failed[self._loop.advance(self._batch, self._applied, ids)] = True
        return failed

    def update(self, ids: np.ndarray | None) -> None:
        # The state's copy for the controller in the same pass as the kinematics.
        self._kin = self._reader.update(ids, (self._q_now, self._v_now))
        self._step += 1
        self._measure(ids)

    def on_onset(self, rows: np.ndarray) -> None:
        self.R_before[rows] = self._kin.R_world_tcp[rows]

    def on_static(self, rows: np.ndarray) -> None:
        self.R_final[rows] = self._kin.R_world_tcp[rows]


@jit
def _add_tool_force(rows, force, J, tau, out):
    """out ← tau + Jᵀ f for the rows: the joint torques [N·m] of the control, ``tau`` (n, nv),
    and of the tool force f [N] (n, 3) through the position rows of the tool Jacobian J (n, 6,
    nv). ``out`` may be ``tau``. The sum runs over x, y, z in order, as NumPy's product did."""
    for s in rows:
        for j in range(out.shape[1]):
            acc = force[s, 0] * J[s, 0, j]
            acc += force[s, 1] * J[s, 1, j]
            acc += force[s, 2] * J[s, 2, j]
            out[s, j] = tau[s, j] + acc
