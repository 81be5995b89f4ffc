"""The simulation twin of a recording: every step simulated from its measured rest, with its
measured force, under a chosen plant.

Each step's simulation starts at rest at the step's measured rest configuration, its controller
targeting the commanded configuration (the measured rest when none is known) from the first
step, as it did while the robot rested: under dry friction the robot stays stuck where it
rested, the friction holding the controller's push, or slides to where the plant's friction
can hold it. (A move of the reference from the rest to the target would not do: its
feed-forward accelerations unstick the joints.) After a hold, the force
acts: the measured bias-free force of its rise, as recorded (until it first reaches the
plateau's level), then the plateau's mean (the sensor's noise is not a force: replayed, it would
dither the friction), until the longest step's plateau ends; the deviation is read there, from
the rest pose at the onset. All steps run in one lockstep batch
(:func:`harness.simulation.episodes.simulate_episodes`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from controllers import Controller
from harness.robot.model import Robot
from harness.scenario.plant import PLANT_NOISE_STREAM, Plant
from harness.simulation.episodes import simulate_episodes
from harness.simulation.lockstep import Status, Timeline

HOLD_S = 0.1  # [s] at rest before the force
SETTLE_WINDOW_S = 0.1  # [s] the window over which the twin's tool must be still
MAX_FORCE_S = 10.0  # [s] the twin's force phase at most


@dataclass(frozen=True)
class TwinSteps:
    """What the twin replays of each step, (n, ...) each.

    Attributes:
        q_rest: the measured rest configurations, where each simulation starts [rad].
        q_target: the controller's commanded configurations [rad].
        profiles: the force of each step's rise, world frame [N], one (m, 3) array per step at
            ``profile_dt``; then ``force``.
        profile_dt: the profiles' sample period [s].
        force: the plateau's mean force, world frame [N], (n, 3).
        duration_s: from the onset to the plateau's end [s], (n,).
    """

    q_rest: np.ndarray
    q_target: np.ndarray
    profiles: tuple[np.ndarray, ...]
    profile_dt: float
    force: np.ndarray
    duration_s: np.ndarray


@dataclass(frozen=True)
class TwinResults:
    """The twin's steps: ``dev`` [m] (n, 3), from the rest at the onset to the end of the
    force; ``status`` (:class:`~harness.simulation.episodes.Status` names); ``q_final`` [rad]."""

    dev: np.ndarray
    status: np.ndarray
    q_final: np.ndarray


def force_profiles(steps: TwinSteps, dt: float, n_steps: int) -> np.ndarray:
    """Each step's force at every control step of the force phase [N], (n, n_steps, 3)."""
    out = np.repeat(steps.force[:, None, :], n_steps, axis=1)
    for k, profile in enumerate(steps.profiles):
        if not len(profile):
            continue
        times = np.arange(n_steps) * dt
        recorded = np.arange(len(profile)) * steps.profile_dt
        rising = times < recorded[-1] + steps.profile_dt
        for axis in range(3):
            out[k, rising, axis] = np.interp(times[rising], recorded, profile[:, axis])
    return out


def simulate_twin(
    robot: Robot,
    controller: Controller,
    steps: TwinSteps,
    plant: Plant,
    *,
    dt: float,
    settle_tol: float,
    nthread: int = 1,
) -> TwinResults:
    """Simulate every step under ``plant`` in one lockstep batch (see the module's docstring)."""
    n = len(steps.force)
    force_s = float(np.clip(np.nanmax(steps.duration_s), SETTLE_WINDOW_S + 2 * dt, MAX_FORCE_S))
    timeline = Timeline.from_seconds(dt, HOLD_S, force_s, dt, 10.0, SETTLE_WINDOW_S, None)
    n_force = timeline.force_off - timeline.force_on
    seeds = None
    if plant.noisy:
        seeds = [np.random.SeedSequence(0, spawn_key=(PLANT_NOISE_STREAM, i)) for i in range(n)]
    results = simulate_episodes(
        robot.mujoco_model(dt, stops=plant.stops),
        controller,
        steps.q_target,
        steps.force,
        timeline,
        settle_tol=settle_tol,
        max_joint_speed=20.0,
        stops=plant.stops,
        nthread=nthread,
        plant=plant,
        noise_seeds=seeds,
        start=steps.q_rest,
        force_profile=force_profiles(steps, dt, n_force),
    )
    names = np.array([s.name for s in Status], dtype=object)
    return TwinResults(dev=results.dev_sim, status=names[results.status], q_final=results.q_final)
