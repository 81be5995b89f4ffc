"""The lockstep loop of force-step episodes: one ``mujoco.batch.Batch``, every episode on its clock.

Every episode runs at the control rate 1/dt: it holds its commanded configuration q* for
``hold`` seconds, then a constant external force is applied, then released for ``release``
seconds.

The force phase lasts at least ``force`` seconds. From then on the episode is released as
soon as its watched point is still, a physical statement: over the last ``settle_window``
seconds the point moved by at most ``settle_tol`` (the norm of its per-axis range), and, with
``settle_tol_rad``, no joint moved by more than that, checked every 10 ms. An episode that is
still moving at ``force_max`` is released then and counts as ``not_settled``. With
``force_max = force`` this is the paper's fixed force step. Its static state (configuration,
deviation) is the one at the moment it was found still.

Episodes settle at their own pace, so each follows its own clock from its release on; an
episode that has finished is no longer stepped, and the batch ends with its last episode. The
recorded trace keeps the fixed timeline of ``force``: its samples up to ``force`` seconds
after the onset are the episode's own, the sample at ``force`` is its state when released, and
the release samples follow from there; the time an episode spent settling beyond ``force`` is
left out of its trace, and given in ``force_s``.

An episode that diverges, whose joints leave their range (unless the plant's stops hold them),
or whose controller fails (a QP without solution), is marked and no longer stepped; the others
run on. No Python loop runs over episodes. Divergence is read from MuJoCo's warning counters
(a NaN or huge acceleration, velocity or position, after which MuJoCo resets the simulation to
its default state), from a non-finite state, or from a joint faster than ``max_joint_speed``;
it is checked before the joint ranges, so a reset simulation counts as ``unstable``, not as
``joint_limit``.

The loop (:func:`run_lockstep`) is the same for every scene: it runs a *driver*
(:class:`LockstepDriver`), which says which point is watched, which configuration is recorded,
and how the controls and the external force enter the simulation: one arm with the force at
its tool point (:mod:`harness.simulation.episodes`), two arms holding one object with the load
on the object (:mod:`harness.simulation.two_arms`).

**Under noise** the point is never still to the nanometre, so settling is judged on the trend,
not the spread: over the settle window the point's least-squares drift (slope times window, per
axis) must be at most ``settle_tol`` plus :data:`NOISE_SIGMAS` standard errors of that drift, so
that ``not_settled`` still means "moving", not "noisy"; the static configuration and position
are then the window's means, and the rest pose before the step is the mean over the window that
ends at the force onset. Without noise (friction included: a stuck joint is exactly still) the
criterion is the spread's, as above.
"""

from __future__ import annotations

import enum
import functools
from dataclasses import dataclass
from typing import Protocol

import mujoco
import mujoco.batch
import numpy as np

from harness.simulation import lockstep_kernels as kernels
from harness.simulation.settling import window_drift, window_spread
from harness.stopwatch import Stopwatch

# MuJoCo's warnings of a diverged simulation: a non-finite or huge position, velocity or
# acceleration. MuJoCo then resets the simulation to the model's default state, whose finite
# values would pass every other check (and leave the episode as a joint_limit at qpos0).
DIVERGENCE_WARNINGS = np.array(
    [mujoco.mjtWarning.mjWARN_BADQPOS, mujoco.mjtWarning.mjWARN_BADQVEL, mujoco.mjtWarning.mjWARN_BADQACC],
    dtype=np.int64,
)
SETTLE_CHECK_PERIOD = 0.01  # [s] between two checks of whether a released episode is still
NOISE_SIGMAS = 3.0  # under noise, a drift within this many standard errors of settle_tol is still


class Status(enum.IntEnum):
    """Outcome of an episode; every value but ``ok`` excludes it from the statistics."""

    ok = 0
    self_collision = 1  # q* collides with itself: whatever its simulation gave is discarded
    joint_limit = 2  # a joint left its range during the episode
    unstable = 3  # the simulation diverged
    not_settled = 4  # the tool had not come to rest by the end of the force phase
    qp_failed = 5  # the controller's QP had no solution (or hit its iteration limit)


@dataclass(frozen=True)
class Timeline:
    """Step indices of the episode timeline, from the start of the episode.

    Attributes:
        dt: control and simulation step [s].
        force_on: first step with the force applied.
        force_off: first step after the shortest force phase (the paper's fixed one).
        force_off_max: first step after the longest force phase.
        release_steps: steps of the release phase.
        record_every: steps between two recorded samples.
        settle_steps: steps of the window over which the tool must be still.
        check_every: steps between two checks of whether the tool is still.
        move_steps: steps of the move from the start configuration before the hold (0: none).
    """

    dt: float
    force_on: int
    force_off: int
    force_off_max: int
    release_steps: int
    record_every: int
    settle_steps: int
    check_every: int
    move_steps: int = 0

    @classmethod
    def from_seconds(
        cls,
        dt: float,
        hold: float,
        force: float,
        release: float,
        record_rate_hz: float,
        settle_window: float,
        force_max: float | None = None,
        move: float = 0.0,
    ) -> Timeline:
        """Timeline from durations [s] and a record rate [Hz]; ``force_max`` defaults to
        ``force`` (a fixed force phase); ``move`` precedes the hold."""
        move_steps = round(move / dt)
        force_on = move_steps + round(hold / dt)
        force_off = force_on + round(force / dt)
        if round(settle_window / dt) >= force_off - force_on:
            raise ValueError(f"the settle window ({settle_window} s) must be shorter than the force phase")
        return cls(
            dt=dt,
            force_on=force_on,
            force_off=force_off,
            force_off_max=max(force_off, force_on + round((force if force_max is None else force_max) / dt)),
            release_steps=round(release / dt),
            record_every=max(1, round(1.0 / (record_rate_hz * dt))),
            settle_steps=max(1, round(settle_window / dt)),
            check_every=max(1, round(SETTLE_CHECK_PERIOD / dt)),
            move_steps=move_steps,
        )

    @property
    def end(self) -> int:
        """Steps of an episode released after the shortest force phase."""
        return self.force_off + self.release_steps

    @property
    def static_step(self) -> int:
        """The last step of the shortest force phase: the first whose state may be static."""
        return self.force_off - 1

    @property
    def sample_steps(self) -> np.ndarray:
        """Steps of the recorded samples on the fixed timeline, (n_samples,)."""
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
        force_s: how long the force acted [s], (n,); NaN where the episode failed before.
        trace_dev: tool-point displacement from that same pose at each sample of the fixed
            timeline [m], (n, n_samples, 3); NaN after an episode failed.
        trace_q: configuration at each sample [rad], (n, n_samples, nv); NaN after failure.
        settle_spread: largest tool displacement between two instants of the settle window
            ending at the static state (norm of the per-axis range) [m], (n,).
        q_before: configuration at the force onset, the state the deviation is measured from
            [rad], (n, nv); NaN where the episode failed before.
        hold_spread: the same spread over the settle window ending at the force onset (or
            since the start, for a hold shorter than the window) [m], (n,): whether the state
            the deviation is measured from was still.
        settle_spread_rad: largest range of a recorded joint over the settle window ending at
            the static state [rad or m], (n,); NaN where the joints were not checked.
        rot_sim: tool rotation at the end of the force phase from the orientation just before
            the force step, log(R_final R_beforeᵀ), a rotation vector in the world frame [rad],
            (n, 3); NaN where the scene has no tool (:func:`run_lockstep` alone).
        settle_drift: the tool's least-squares drift over the settle window ending at the
            static state (slope times the window's duration, norm over the axes) [m], (n,).
        q_fixed: configuration at the end of the shortest force phase (the paper's fixed force
            step, whether or not the tool was still then) [rad], (n, nv).
        dev_fixed: tool displacement then, from the same pose as ``dev_sim`` [m], (n, 3).
    """

    status: np.ndarray
    q_final: np.ndarray
    dev_sim: np.ndarray
    force_s: np.ndarray
    trace_dev: np.ndarray
    trace_q: np.ndarray
    settle_spread: np.ndarray
    q_before: np.ndarray
    hold_spread: np.ndarray
    settle_spread_rad: np.ndarray
    rot_sim: np.ndarray
    settle_drift: np.ndarray
    q_fixed: np.ndarray
    dev_fixed: np.ndarray


@functools.lru_cache(maxsize=2)
def shared_batch(model: mujoco.MjModel, n: int, nthread: int) -> mujoco.batch.Batch:
    """One batch per model, size and thread count, reused (after a reset) by every call.

    Reuse is not only faster: in mujoco 4.0.1 a Batch whose fields were bound is never freed,
    so a new batch per shard would grow a worker's memory by tens of MB per shard.
    """
    return mujoco.batch.Batch(model, n, nthread, persistent=True)


# The parts of the lockstep loop that its stopwatch times: the driver's
# MuJoCo step (with a plant's physics), its control law (with the external force and a plant's
# actuation), its kinematics (with a plant's measurement); the loop's own bookkeeping, its
# settle checks and its trace recording.
LOOP_PARTS = ("mujoco_step_s", "control_s", "kinematics_s", "bookkeeping_s", "settle_s", "traces_s")

# Phases of an episode.
_HOLD, _FORCE, _RELEASE, _DONE = kernels.HOLD, kernels.FORCE, kernels.RELEASE, kernels.DONE


class LockstepDriver(Protocol):
    """What :func:`run_lockstep` drives: a batch set at its initial state, with its controllers.

    Attributes:
        point: the watched point's world position [m], (n, 3), a live array refreshed by
            :meth:`update`: its displacement is the deviation, its stillness ends the force.
        q_record: the configuration recorded in the traces and as the static state [rad],
            (n, k), a live view of the batch's ``qpos``.
    """

    point: np.ndarray
    q_record: np.ndarray

    @property
    def failed(self) -> np.ndarray:
        """Whether a controller could not compute its law for each episode (a QP without
        solution), since the start, (n,)."""

    def apply(self, ids: np.ndarray | None, active: np.ndarray, force_active: np.ndarray) -> None:
        """Write this step's controls and external force into the batch.

        Args:
            ids: the simulations stepped now, None for all.
            active: their indices (all of them when ``ids`` is None).
            force_active: the external force acting now, (n, d), zero outside the force phase.
        """

    def advance(self, ids: np.ndarray | None) -> np.ndarray:
        """Step the simulations ``ids`` (all when None) over one control step; return whether
        each simulation diverged in it, (n,)."""

    def update(self, ids: np.ndarray | None) -> None:
        """Refresh the kinematics (and ``point``) of ``ids`` (all when None) after a step."""

    def on_onset(self, rows: np.ndarray) -> None:
        """Record what the plant needs of the state just before the force step of ``rows``."""

    def on_static(self, rows: np.ndarray) -> None:
        """Record what the plant needs of the static state of ``rows``, being released now."""


def step_batch(batch: mujoco.batch.Batch, ids: np.ndarray | None) -> np.ndarray:
    """One MuJoCo step of the simulations ``ids`` (all when None); whether each of the batch's
    simulations diverged in it, (n,)."""
    failed = np.zeros(batch.nsim, dtype=bool)
    try:
        batch.step(ids=ids, stage=mujoco.mjtStage.mjSTAGE_VEL)
    except mujoco.batch.SimulationError as error:
        failed[np.asarray(error.ids)] = True
    return failed


def qpos_bounds(model: mujoco.MjModel) -> tuple[np.ndarray, np.ndarray]:
    """The range of every ``qpos`` coordinate [rad or m], (nq,) each: a limited hinge's or
    slide's range, ±inf for the others (continuous joints, free and ball joints' poses)."""
    lower, upper = np.full(model.nq, -np.inf), np.full(model.nq, np.inf)
    one_dof = (model.jnt_type == mujoco.mjtJoint.mjJNT_HINGE) | (
        model.jnt_type == mujoco.mjtJoint.mjJNT_SLIDE
    )
    limited = model.jnt_limited.astype(bool) & one_dof
    address = model.jnt_qposadr[limited]
    lower[address], upper[address] = model.jnt_range[limited, 0], model.jnt_range[limited, 1]
    return lower, upper


def run_lockstep(
    model: mujoco.MjModel,
    batch: mujoco.batch.Batch,
    driver: LockstepDriver,
    force_world: np.ndarray,
    timeline: Timeline,
    *,
    settle_tol: float,
    max_joint_speed: float,
    settle_tol_rad: float | None = None,
    stops: bool = False,
    noisy: bool = False,
    skip: np.ndarray | None = None,
    stopwatch: Stopwatch | None = None,
    force_profile: np.ndarray | None = None,
) -> EpisodeResults:
    """The lockstep loop of force-step episodes (see the module's docstring), for any scene.

    Args:
        model: the simulated model (its joint ranges are checked).
        batch: its batch, set at the episodes' initial states by ``driver``.
        driver: the scene's controls, watched point and recorded configuration.
        force_world: the external force of each episode during its force phase, (n, d), in
            the plant's convention (a tool force [N], a wrench [N; N·m]...).
        timeline: the episode timeline.
        settle_tol: largest spread of the watched point over the settle window that still
            counts as at rest [m].
        max_joint_speed: speed of any dof above which an episode counts as diverged [rad/s].
        settle_tol_rad: largest spread of any recorded joint over the settle window that still
            counts as at rest [rad or m]; None: only the watched point is checked.
        stops: joint stops hold the joints: leaving the range is not a failure.
        noisy: the measurements are noisy: settling is judged on the drift, and the static
            states are the settle window's means.
        skip: the episodes not to run at all, (n,) bool: their status stays ``ok`` and every
            result NaN, the caller's to mark (a configuration that collides with itself);
            None: run them all.
        stopwatch: given the loop's time by part (:data:`LOOP_PARTS`), from its previous lap
            on (the caller's set-up counts as bookkeeping); None: not timed.
        force_profile: the external force of each episode at each step of its force phase,
            (n, k, d), the last one held beyond k steps; None: ``force_world`` throughout.
    """
    tl = timeline
    watch = Stopwatch() if stopwatch is None else stopwatch
    point, q_record = driver.point, driver.q_record
    n, nv = q_record.shape
    qpos, qvel = batch.bind("qpos"), batch.bind("qvel")
    warnings = batch.warning  # (n, warning kinds, 2): the last info and the count of each
    # A joint without limits (continuous) never leaves its range.
    q_lower, q_upper = qpos_bounds(model)

    status = np.zeros(n, dtype=np.int8)
    phase = np.full(n, _HOLD, dtype=np.int8)
    n_samples = len(tl.sample_steps)
    trace_p = np.full((n, n_samples, 3), np.nan)
    trace_q = np.full((n, n_samples, nv), np.nan)
    p_before = point.copy()
    q_before = np.full((n, nv), np.nan)
    q_final = np.full((n, nv), np.nan)
    p_final = np.full((n, 3), np.nan)
    q_fixed = np.full((n, nv), np.nan)
    p_fixed = np.full((n, 3), np.nan)
    spread = np.full(n, np.nan)
    drift = np.full(n, np.nan)
    hold_spread = np.full(n, np.nan)
    # Step at which each episode's force was released; its clock then runs late by
    # delay = released - force_off on the fixed timeline of the trace.
    released = np.full(n, -1, dtype=np.int64)
    delay = np.zeros(n, dtype=np.int64)
    window = tl.settle_steps + 1  # positions over the settle window, a ring buffer
    recent_p = np.repeat(point[:, None, :], window, axis=1)
    check_joints = settle_tol_rad is not None
    keep_q = check_joints or noisy
    recent_q = np.repeat(q_record[:, None, :], window if keep_q else 0, axis=1)
    # Age (steps since written) of each ring slot, at a check: the least-squares weights.
    window_steps = np.arange(window)
    spread_rad = np.full(n, np.nan)
    force_active = np.zeros_like(force_world, dtype=float)
    # The episodes still running, in the first n_active entries; ids: the same for the driver
    # (None: all of them), rebuilt only when one ends.
    active = np.arange(n) if skip is None else np.flatnonzero(~skip)
    if skip is not None:
        phase[skip] = _DONE
    n_active = len(active)
    ids = None if n_active == n else active.copy()
    watch.lap("bookkeeping_s")

    for step in range(tl.force_off_max + tl.release_steps + 1):
        # Record the samples of the fixed timeline that fall on this step, and the settle window.
        kernels.record(
            step, active, n_active, phase, delay, tl.record_every, tl.force_off, point, q_record,
            trace_p, trace_q, recent_p, recent_q,
        )  # fmt: skip
        watch.lap("traces_s")
        if step == tl.force_on:
            starting = phase == _HOLD
            p_before[starting] = recent_p[starting].mean(axis=1) if noisy else point[starting]
            q_before[starting] = recent_q[starting].mean(axis=1) if noisy else q_record[starting]
            hold_spread[starting] = window_spread(recent_p[starting])
            force_active[starting] = force_world[starting]
            phase[starting] = _FORCE
            if starting.any():
                driver.on_onset(np.flatnonzero(starting))
        if step == tl.static_step:
            on = phase == _FORCE
            q_fixed[on] = recent_q[on].mean(axis=1) if noisy else q_record[on]
            p_fixed[on] = recent_p[on].mean(axis=1) if noisy else point[on]
        watch.lap("bookkeeping_s")
        # Release the episodes found still (or out of time) at this step.
        last = step == tl.force_off_max - 1
        if step >= tl.static_step and ((step - tl.static_step) % tl.check_every == 0 or last):
            checking = phase == _FORCE
            if checking.any():
                rows = np.flatnonzero(checking)
                window_p = recent_p[rows]
                age = (step - window_steps) % window
                spread_now = window_spread(window_p)
                if noisy:
                    drift_now, drift_se = window_drift(window_p, age)
                    still = drift_now <= settle_tol + NOISE_SIGMAS * drift_se
                else:
                    still = spread_now <= settle_tol
                if check_joints:
                    window_q = recent_q[rows]
                    joints_now = (window_q.max(axis=1) - window_q.min(axis=1)).max(axis=1)
                    still &= joints_now <= settle_tol_rad
                    spread_rad[rows[still | last]] = joints_now[still | last]
                going = rows[still | last]
                spread[going] = spread_now[still | last]
                if noisy:
                    drift[going] = drift_now[still | last]
                else:  # only for the rows that go (row by row, the same as among all)
                    drift[going] = window_drift(window_p[still | last], age)[0]
                q_final[going] = recent_q[going].mean(axis=1) if noisy else q_record[going]
                p_final[going] = recent_p[going].mean(axis=1) if noisy else point[going]
                status[rows[~still & last]] = Status.not_settled
                released[going] = step + 1
                delay[going] = step + 1 - tl.force_off
                phase[going] = _RELEASE
                if len(going):
                    driver.on_static(going)
            watch.lap("settle_s")
        if force_profile is not None and step >= tl.force_on:
            acting = np.flatnonzero(phase == _FORCE)
            force_active[acting] = force_profile[acting, min(step - tl.force_on, force_profile.shape[1] - 1)]
        # This step's force acts on the episodes in their force phase, the last step of it
        # included for those released now; those whose release is over are done.
        n_running = kernels.end_phases(
            step, active, n_active, phase, released, tl.release_steps, force_active
        )
        if n_running == 0:
            break
        if n_running != n_active:
            n_active, ids = n_running, active[:n_running].copy()
        watch.lap("bookkeeping_s")
        driver.apply(ids, active[:n_active], force_active)
        watch.lap("control_s")
        failed = driver.advance(ids)
        watch.lap("mujoco_step_s")
        n_running = kernels.end_failed(
            step, active, n_active, failed, warnings, DIVERGENCE_WARNINGS, qpos, qvel, q_lower, q_upper,
            max_joint_speed, stops, driver.failed, status, phase, delay, tl.record_every, trace_p, trace_q,
        )  # fmt: skip
        if n_running != n_active:
            n_active, ids = n_running, active[:n_running].copy()
        watch.lap("bookkeeping_s")
        driver.update(ids)
        watch.lap("kinematics_s")

    watch.lap("bookkeeping_s")
    dev_sim = p_final - p_before
    dev_fixed = p_fixed - p_before
    trace_dev = trace_p - p_before[:, None, :]
    force_s = np.where(released >= 0, (released - tl.force_on) * tl.dt, np.nan)
    # Episodes that failed have no static state to report.
    lost = (status == Status.joint_limit) | (status == Status.unstable) | (status == Status.qp_failed)
    for array in (q_final, dev_sim, spread, drift, spread_rad, force_s, q_fixed, dev_fixed):
        array[lost] = np.nan
    return EpisodeResults(
        status=status,
        q_final=q_final,
        dev_sim=dev_sim,
        force_s=force_s,
        trace_dev=trace_dev,
        trace_q=trace_q,
        settle_spread=spread,
        q_before=q_before,
        hold_spread=hold_spread,
        settle_spread_rad=spread_rad,
        rot_sim=np.full((n, 3), np.nan),
        settle_drift=drift,
        q_fixed=q_fixed,
        dev_fixed=dev_fixed,
    )
