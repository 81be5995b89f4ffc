"""The simulator's floor of a campaign: its simulated steps times MuJoCo's bare step.

The floor is what the campaign would cost if the simulator did nothing but step: the sum over
its episodes of (move + hold + ``force_s`` + release) / dt, read from its own ``episodes``
dataset (episodes without a ``force_s``, self-colliding or failed before their release, count
for nothing), times the bare ``mujoco.batch`` step of its robot (zero torques, one thread, a
batch of a shard's episodes, :func:`shard_nsim`, only ``qpos`` bound), divided by the
workers. Shared by ``campaign_cost.py`` and ``campaign_profile.py``, which measure the bare
step in the same run as the campaign, before and after it.

On a machine shared with other work, wall times say how much of the processors the campaign
got as much as what it costs; the same ratio in processor time (the campaign's processes'
against the bare step's) says what it costs alone.
"""

from __future__ import annotations

import time
from pathlib import Path

import mujoco
import mujoco.batch
import numpy as np
import pandas as pd

from harness.campaign import store
from harness.robot.model import load_robot
from harness.scenario.model import Scenario

BARE_STEPS = 300  # steps per measurement of the bare step


def shard_nsim(scenario: Scenario, shard_configs: int) -> int:
    """The episodes of one of the campaign's shards: the batch size its bare step is measured
    at (a batch step costs more per episode in a larger batch, benchmarks/batch_size.py)."""
    return shard_configs * len(scenario.forces.steps())


def bare_step_times(
    scenario: Scenario, nsim: int, steps: int = BARE_STEPS, repeat: int = 5
) -> list[tuple[float, float]]:
    """MuJoCo's bare step of the scenario's robot, ``repeat`` measurements of (wall time,
    processor time) per simulation and step [s]: a persistent one-thread batch of random
    configurations within the joint limits, zero torques, stepped with ``mjSTAGE_VEL`` as the
    harness steps it."""
    model = load_robot(scenario.robot).mujoco_model(scenario.timing.dt, stops=scenario.plant.stops)
    rng = np.random.default_rng(0)
    lower, upper = model.jnt_range[:, 0], model.jnt_range[:, 1]
    q = rng.uniform(lower + 0.3, upper - 0.3, size=(nsim, model.nv))
    batch = mujoco.batch.Batch(model, nsim, 1, persistent=True)
    times: list[tuple[float, float]] = []
    for _ in range(repeat):
        batch.reset(stage=mujoco.mjtStage.mjSTAGE_NONE)
        batch.bind("qpos")[:] = q
        batch.forward(stage=mujoco.mjtStage.mjSTAGE_VEL)
        start, cpu_start = time.perf_counter(), time.process_time()
        for _ in range(steps):
            batch.step(stage=mujoco.mjtStage.mjSTAGE_VEL)
        wall, cpu = time.perf_counter() - start, time.process_time() - cpu_start
        times.append((wall / (nsim * steps), cpu / (nsim * steps)))
    return times


def simulated_steps(scenario: Scenario, out_dir: Path) -> int:
    """The campaign's simulated steps, from its ``episodes`` dataset: Σ (move + hold +
    ``force_s`` + release) / dt over the episodes that have a ``force_s``."""
    force_s = pd.read_parquet(out_dir / store.EPISODES, columns=["force_s"])["force_s"].to_numpy()
    t = scenario.timing
    move = 0.0 if scenario.trajectory is None else scenario.trajectory.duration
    fixed = round((move + t.hold + t.release) / t.dt)
    force_steps = np.round(force_s[np.isfinite(force_s)] / t.dt).astype(np.int64)
    return int((force_steps + fixed).sum())


def floor_s(steps: int, bare_s: float, workers: int) -> float:
    """The floor [s]: ``steps`` bare steps of ``bare_s`` [s] each, on ``workers`` cores."""
    return steps * bare_s / workers
