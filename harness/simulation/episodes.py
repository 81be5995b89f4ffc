"""Force-step episodes in lockstep: one ``mujoco.batch.Batch``, the controller in NumPy.

Every episode of a batch follows the same timeline at the control rate 1/dt: it holds its
commanded configuration q* for ``hold`` seconds, then a constant force is applied at the tool
point for ``force`` seconds, then released for ``release`` seconds. The force enters the
dynamics as the joint torque Jᵀ f of the tool-point Jacobian, so it acts at the tool point
and not at a body's centre of mass.

An episode that diverges, or whose joints leave their range, is marked and frozen at rest
for the rest of the batch; the others run on. No Python loop runs over episodes.
"""

from __future__ import annotations

import enum
import functools
from dataclasses import dataclass

import mujoco
import mujoco.batch
import numpy as np

from controllers import Controller
from harness.robot.kinematics import KinematicsReader, rotation_log
from harness.robot.model import TCP_SITE


class Status(enum.IntEnum):
    """Outcome of an episode; every value but ``ok`` excludes it from the statistics."""

    ok = 0
    self_collision = 1  # q* collides with itself: whatever its simulation gave is discarded
    joint_limit = 2  # a joint left its range during the episode
    unstable = 3  # the simulation diverged
    not_settled = 4  # the tool had not come to rest by the end of the force phase


@dataclass(frozen=True)
class Timeline:
    """Step indices of the episode timeline.

    Attributes:
        dt: control and simulation step [s].
        force_on: first step with the force applied.
        force_off: first step after the force phase.
        end: number of steps of an episode.
        record_every: steps between two recorded samples.
        settle_steps: steps at the end of the force phase over which the tool must be still.
    """

    dt: float
    force_on: int
    force_off: int
    end: int
    record_every: int
    settle_steps: int

    @classmethod
    def from_seconds(
        cls,
        dt: float,
        hold: float,
        force: float,
        release: float,
        record_rate_hz: float,
        settle_window: float,
    ) -> Timeline:
        """Timeline from durations [s] and a record rate [Hz]."""
        force_on = round(hold / dt)
        force_off = force_on + round(force / dt)
        return cls(
            dt=dt,
            force_on=force_on,
            force_off=force_off,
            end=force_off + round(release / dt),
            record_every=max(1, round(1.0 / (record_rate_hz * dt))),
            settle_steps=max(1, round(settle_window / dt)),
        )

    @property
    def static_step(self) -> int:
        """The last step of the force phase: its state is the static deviation."""
        return self.force_off - 1

    @property
    def sample_steps(self) -> np.ndarray:
        """Steps whose state is recorded, (n_samples,)."""
        return np.arange(0, self.end + 1, self.record_every)

    @property
    def sample_times(self) -> np.ndarray:
        """Times of the recorded samples relative to the force onset [s], (n_samples,)."""
        return (self.sample_steps - self.force_on) * self.dt

    @property
    def sample_force_on(self) -> np.ndarray:
        """Whether the force acts at each recorded sample, (n_samples,)."""
        steps = self.sample_steps
        return (steps >= self.force_on) & (steps < self.force_off)


@dataclass(frozen=True)
class EpisodeResults:
    """What a batch of episodes measured, (n, ...) each.

    Attributes:
        status: :class:`Status` value of each episode, int8.
        q_final: configuration at the end of the force phase [rad], (n, nv).
        dev_sim: tool-point displacement at the end of the force phase, from the pose just
            before the force step, world frame [m], (n, 3).
        trace_dev: tool-point displacement from that same pose at each sample [m],
            (n, n_samples, 3); NaN after an episode failed.
        trace_q: configuration at each sample [rad], (n, n_samples, nv); NaN after failure.
        settle_spread: largest tool displacement between two instants of the settle window
            (norm of the per-axis range) [m], (n,).
        rot_sim: tool rotation at the end of the force phase from the orientation just before
            the force step, log(R_final R_beforeᵀ), a rotation vector in the world frame [rad],
            (n, 3).
    """

    status: np.ndarray
    q_final: np.ndarray
    dev_sim: np.ndarray
    trace_dev: np.ndarray
    trace_q: np.ndarray
    settle_spread: np.ndarray
    rot_sim: np.ndarray


@functools.lru_cache(maxsize=2)
def _batch(model: mujoco.MjModel, n: int, nthread: int) -> mujoco.batch.Batch:
    """One batch per model, size and thread count, reused (after a reset) by every call.

    Reuse is not only faster: in mujoco 4.0.1 a Batch whose fields were bound is never freed,
    so a new batch per shard would grow a worker's memory by tens of MB per shard.
    """
    return mujoco.batch.Batch(model, n, nthread, persistent=True)


def simulate_episodes(
    model: mujoco.MjModel,
    controller: Controller,
    q_star: np.ndarray,
    force_world: np.ndarray,
    timeline: Timeline,
    *,
    settle_tol: float,
    max_joint_speed: float,
    nthread: int = 1,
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
        nthread: MuJoCo threads stepping the batch.
    """
    n, nv = q_star.shape
    batch = _batch(model, n, nthread)
    batch.reset(stage=mujoco.mjtStage.mjSTAGE_NONE)
    qpos, qvel = batch.bind("qpos"), batch.bind("qvel")
    qfrc_applied = batch.bind("qfrc_applied")
    # A joint without limits (continuous) never leaves its range.
    limited = model.jnt_limited.astype(bool)
    q_lower = np.where(limited, model.jnt_range[:, 0], -np.inf)
    q_upper = np.where(limited, model.jnt_range[:, 1], np.inf)
    reader = KinematicsReader(model, batch, TCP_SITE, controller.needs)
    vel_stage = mujoco.mjtStage.mjSTAGE_VEL

    qpos[:] = q_star
    qvel[:] = 0.0
    batch.forward(stage=vel_stage)
    kin = reader.update()
    controller.reset(q_star, kin)

    status = np.zeros(n, dtype=np.int8)
    n_samples = len(timeline.sample_steps)
    trace_p = np.full((n, n_samples, 3), np.nan)
    trace_q = np.full((n, n_samples, nv), np.nan)
    p_before = kin.p_world_tcp.copy()
    R_before = kin.R_world_tcp.copy()
    q_final = np.full((n, nv), np.nan)
    p_final = np.full((n, 3), np.nan)
    R_final = np.full((n, 3, 3), np.nan)
    settle_start = timeline.static_step - timeline.settle_steps
    p_min = np.full((n, 3), np.inf)
    p_max = np.full((n, 3), -np.inf)
    force_active = np.zeros((n, 3))

    for step in range(timeline.end + 1):
        if step % timeline.record_every == 0:
            sample = step // timeline.record_every
            trace_p[:, sample] = kin.p_world_tcp
            trace_q[:, sample] = qpos
        if step == timeline.force_on:
            p_before[:] = kin.p_world_tcp
            R_before[:] = kin.R_world_tcp
            force_active[:] = force_world
        elif step == timeline.force_off:
            force_active[:] = 0.0
        if step >= settle_start and step <= timeline.static_step:
            np.minimum(p_min, kin.p_world_tcp, out=p_min)
            np.maximum(p_max, kin.p_world_tcp, out=p_max)
        if step == timeline.static_step:
            q_final[:] = qpos
            p_final[:] = kin.p_world_tcp
            R_final[:] = kin.R_world_tcp
        if step == timeline.end:
            break

        tau = controller.torque(kin, qpos, qvel)
        # The external force at the tool point, as joint torques: Jᵀ f.
        tau += np.matmul(force_active[:, None, :], kin.J_world_tcp[:, :3, :])[:, 0, :]
        qfrc_applied[:] = tau
        failed = np.zeros(n, dtype=bool)
        try:
            batch.step(stage=vel_stage)
        except mujoco.batch.SimulationError as error:
            failed[np.asarray(error.ids)] = True
        diverged = failed | ~np.isfinite(qvel).all(axis=1) | ~np.isfinite(qpos).all(axis=1)
        diverged |= np.abs(qvel).max(axis=1, initial=0.0, where=np.isfinite(qvel)) > max_joint_speed
        out_of_range = ((qpos < q_lower) | (qpos > q_upper)).any(axis=1)
        newly_failed = (status == Status.ok) & (diverged | out_of_range)
        if newly_failed.any():
            status[newly_failed & out_of_range & ~diverged] = Status.joint_limit
            status[newly_failed & diverged] = Status.unstable
            # Freeze failed episodes at rest at q*: they hold still and cannot diverge again.
            qpos[newly_failed] = q_star[newly_failed]
            qvel[newly_failed] = 0.0
            force_world = force_world.copy()
            force_world[newly_failed] = 0.0
            force_active[newly_failed] = 0.0
            batch.forward(ids=np.flatnonzero(newly_failed), stage=vel_stage)
            trace_p[newly_failed, step // timeline.record_every + 1 :] = np.nan
            trace_q[newly_failed, step // timeline.record_every + 1 :] = np.nan
        kin = reader.update()

    spread = np.linalg.norm(p_max - p_min, axis=1)
    not_settled = (status == Status.ok) & ~(spread <= settle_tol)
    status[not_settled] = Status.not_settled
    dev_sim = p_final - p_before
    rot_sim = rotation_log(np.matmul(R_final, R_before.transpose(0, 2, 1)))
    trace_dev = trace_p - p_before[:, None, :]
    # Frozen episodes have no static state to report.
    lost = (status == Status.joint_limit) | (status == Status.unstable)
    for array in (q_final, dev_sim, spread, rot_sim):
        array[lost] = np.nan
    return EpisodeResults(
        status=status,
        q_final=q_final,
        dev_sim=dev_sim,
        trace_dev=trace_dev,
        trace_q=trace_q,
        settle_spread=spread,
        rot_sim=rot_sim,
    )
