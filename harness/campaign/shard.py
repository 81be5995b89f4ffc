"""One shard of a campaign: a lockstep batch of episodes, simulated and predicted, its two
tables returned for the campaign to write.

A shard holds every force step of a contiguous range of configurations for one controller.
It is a pure function of the scenario and of the configurations it is given: the same shard
gives the same tables on any worker.
"""

from __future__ import annotations

import dataclasses
import functools
import os
import time
from collections.abc import Hashable, Iterable
from dataclasses import dataclass, field
from typing import Protocol

import mujoco
import numpy as np
import pyarrow as pa

from controllers import Controller
from harness.campaign import schemas, store
from harness.campaign.shard_columns import episode_limit_columns, exact_columns, trace_table
from harness.prediction.dynamics import PinocchioDynamics
from harness.prediction.exact import ExactPrediction, predict_exact
from harness.prediction.linear import predict_deviation
from harness.prediction.pinocchio_kinematics import PinocchioKinematics
from harness.robot.description import RobotDescription
from harness.robot.model import load_robot
from harness.scenario.model import Criteria, Scenario, Timing
from harness.scenario.plant import PLANT_NOISE_STREAM
from harness.simulation.episodes import simulate_episodes
from harness.simulation.lockstep import LOOP_PARTS, SETTLE_CHECK_PERIOD, Status, Timeline
from harness.stopwatch import Stopwatch


@dataclass(frozen=True)
class Shard:
    """Episodes of one controller over configurations ``[first_config, stop_config)``.

    Attributes:
        controller_index: position of the controller in the scenario.
        first_config: first configuration id.
        stop_config: one past the last configuration id.
    """

    controller_index: int
    first_config: int
    stop_config: int

    def name(self, scenario: Scenario) -> str:
        """File name stem of the shard's tables."""
        controller = scenario.controllers[self.controller_index].name
        return f"{controller}-{self.first_config:06d}-{self.stop_config:06d}"


@dataclass(frozen=True)
class ShardTask:
    """Everything a worker needs to run a shard.

    Attributes:
        scenario: the campaign.
        shard: which episodes.
        q_star: commanded configurations of the shard's configurations [rad], (k, nv).
        self_collision: whether each of them collides with itself, (k,).
    """

    scenario: Scenario
    shard: Shard
    q_star: np.ndarray
    self_collision: np.ndarray

    @property
    def name(self) -> str:
        """File name stem of the shard's tables."""
        return self.shard.name(self.scenario)

    @property
    def expected_rows(self) -> tuple[int, int]:
        """Rows of the shard's (episodes, traces) tables."""
        n_forces = len(self.scenario.forces.steps())
        n_samples = len(timeline_of(self.scenario).sample_steps)
        traced = int((~self.self_collision).sum()) * n_forces
        return len(self.self_collision) * n_forces, traced * n_samples

    @property
    def declared_schemas(self) -> tuple[pa.Schema, pa.Schema]:
        """The schemas of the shard's (episodes, traces) tables."""
        return schemas.episodes_schema(self.q_star.shape[1]), schemas.traces_schema()

    @property
    def episode_ids(self) -> range:
        """The ids of the shard's episodes (see :func:`episode_ids`): consecutive."""
        n_forces = len(self.scenario.forces.steps())
        first = self.shard.controller_index * self.scenario.n_configs + self.shard.first_config
        return range(first * n_forces, (first + self.shard.stop_config - self.shard.first_config) * n_forces)


@dataclass(frozen=True)
class ShardOutput:
    """A finished shard: its tables, its counts by status, its wall time [s], the time [s] of
    its parts (:data:`SHARD_PARTS` and the lockstep loop's
    :data:`~harness.simulation.lockstep.LOOP_PARTS`, which add up to its wall time;
    ``simulate_s``, the whole simulation; ``cpu_s``, the processor time its process had), when
    it started (``time.time()`` [s]) and on which process."""

    name: str
    episodes: pa.Table
    traces: pa.Table
    status_counts: dict[str, int]
    wall_s: float
    timings: dict[str, float] = field(default_factory=dict)
    started: float = 0.0
    worker_pid: int = 0


# The parts of a shard's time in :attr:`ShardOutput.timings`, beyond the lockstep loop's own
# (:data:`harness.simulation.lockstep.LOOP_PARTS`, the simulation's set-up in its
# bookkeeping): its set-up (the controllers, the episode arrays), each predictor (exact; the
# linear ones a priori, online and at the fixed step; the limit-aware ones; the linear one
# along the traces), and the building of its two tables.
SHARD_PARTS = (
    "setup_s",
    "predict_exact_s",
    "predict_linear_s",
    "predict_limits_s",
    "predict_traces_s",
    "tables_s",
)


class _Timed(Protocol):
    """A scenario's timeline settings: a single-arm or a two-arm one."""

    @property
    def timing(self) -> Timing: ...

    @property
    def criteria(self) -> Criteria: ...


def timeline_of(scenario: _Timed) -> Timeline:
    """The episode timeline of a scenario (with its move, for a single-arm one that has one)."""
    t = scenario.timing
    trajectory = scenario.trajectory if isinstance(scenario, Scenario) else None
    move = 0.0 if trajectory is None else trajectory.duration
    return Timeline.from_seconds(
        t.dt, t.hold, t.force, t.release, t.record_rate_hz, scenario.criteria.settle_window, t.force_max, move
    )


def _mujoco_model(robot: RobotDescription, dt: float, stops: bool) -> mujoco.MjModel:
    return load_robot(robot).mujoco_model(dt, stops=stops)


@functools.cache
def _pinocchio_dynamics(robot: RobotDescription, armature: tuple[float, ...] = ()) -> PinocchioDynamics:
    return PinocchioDynamics(load_robot(robot), np.asarray(armature) if armature else None)


def prediction_dynamics(scenario: Scenario) -> PinocchioDynamics:
    """The predictor's model: the URDF's, with the plant's armature when the controller knows it."""
    armature = scenario.plant.predictor_armature(load_robot(scenario.robot).nv)
    return _pinocchio_dynamics(scenario.robot, tuple(armature) if armature.any() else ())


def noise_seeds(scenario: Scenario, ids: np.ndarray) -> list[np.random.SeedSequence] | None:
    """One seed sequence per episode id for a noisy plant (the plant's stream of the scenario's
    seed, then the id), None for a noiseless one."""
    if not scenario.plant.noisy:
        return None
    return [np.random.SeedSequence(scenario.seed, spawn_key=(PLANT_NOISE_STREAM, int(i))) for i in ids]


def start_configurations(scenario: Scenario, n: int) -> np.ndarray | None:
    """Where the episodes start [rad], (n, nv), when the scenario has a move; else None."""
    if scenario.trajectory is None:
        return None
    robot = load_robot(scenario.robot)
    return np.tile(scenario.trajectory.configuration(robot.q_lower, robot.q_upper), (n, 1))


@functools.cache
def _pinocchio_kinematics(robot: RobotDescription, armature: tuple[float, ...] = ()) -> PinocchioKinematics:
    return PinocchioKinematics(load_robot(robot), np.asarray(armature) if armature else None)


def prediction_kinematics(scenario: Scenario) -> PinocchioKinematics:
    """The exact predictor's model: the URDF's, with the plant's armature when the controller
    knows it (as :func:`prediction_dynamics`)."""
    armature = scenario.plant.predictor_armature(load_robot(scenario.robot).nv)
    return _pinocchio_kinematics(scenario.robot, tuple(armature) if armature.any() else ())


def predict_shard_exact(
    scenario: Scenario, controller: Controller, q_star: np.ndarray, force_world: np.ndarray
) -> ExactPrediction:
    """The exact a-priori prediction of episodes (rows of NaN q* are not predicted): from the
    scenario, the commanded configurations and the forces only, never from a simulation."""
    kinematics = prediction_kinematics(scenario)
    return predict_exact(controller, kinematics, q_star, force_world, dt=scenario.timing.dt)


def episode_ids(
    scenario: Scenario, controller_index: int, config_ids: np.ndarray, force_index: np.ndarray
) -> np.ndarray:
    """Campaign-wide episode ids: controller-major, then configuration, then force step."""
    n_forces = len(scenario.forces.steps())
    return (controller_index * scenario.n_configs + config_ids) * n_forces + force_index


class SelfRunningTask(Protocol):
    """A shard task of another kind of campaign (two arms), which runs itself."""

    @property
    def name(self) -> str: ...

    @property
    def expected_rows(self) -> tuple[int, int]: ...

    @property
    def episode_ids(self) -> range: ...

    @property
    def declared_schemas(self) -> tuple[pa.Schema, pa.Schema] | None:
        """The schemas of its (episodes, traces) tables, or None when it declares none."""
        ...

    def run(self, nthread: int = 1) -> ShardOutput: ...


AnyTask = ShardTask | SelfRunningTask

# A warm-up's timeline: a few steps of each phase [s], a settle window of two steps, and two
# settle checks after the shortest force phase.
_WARM_UP_STEPS = {"hold": 3, "force": 6, "release": 3, "settle_window": 2, "move": 4}


def warm_up_tasks(tasks: Iterable[AnyTask]) -> list[ShardTask]:
    """The warm-ups of a campaign's single-arm shards: per controller, a shard of one
    configuration (the first that does not collide with itself) whose timeline lasts a few
    steps, which calls every kernel its shards call, so compiles them (see
    :mod:`harness.campaign.executors`). Its output means nothing and is dropped."""
    warm_ups: dict[Hashable, ShardTask] = {}
    for task in tasks:
        if not isinstance(task, ShardTask) or kernel_key(task) in warm_ups:
            continue
        scenario = task.scenario
        t, steps = scenario.timing, _WARM_UP_STEPS
        timing = dataclasses.replace(
            t,
            hold=steps["hold"] * t.dt,
            force=steps["force"] * t.dt,
            force_max=steps["force"] * t.dt + 2 * SETTLE_CHECK_PERIOD,
            release=steps["release"] * t.dt,
        )
        criteria = dataclasses.replace(scenario.criteria, settle_window=steps["settle_window"] * t.dt)
        trajectory = scenario.trajectory
        if trajectory is not None:
            trajectory = dataclasses.replace(trajectory, duration=steps["move"] * t.dt)
        free = np.flatnonzero(~task.self_collision)
        k = int(free[0]) if len(free) else 0
        config = task.shard.first_config + k
        warm_ups[kernel_key(task)] = ShardTask(
            scenario=dataclasses.replace(scenario, timing=timing, criteria=criteria, trajectory=trajectory),
            shard=Shard(task.shard.controller_index, config, config + 1),
            q_star=task.q_star[k : k + 1],
            self_collision=task.self_collision[k : k + 1],
        )
    return list(warm_ups.values())


def kernel_key(task: AnyTask) -> Hashable:
    """What decides which kernels a task compiles: a single-arm shard's controller (the robot,
    the plant and the timeline are the campaign's); None for another kind of task."""
    return task.shard.controller_index if isinstance(task, ShardTask) else None


def run_shard(task: AnyTask, nthread: int = 1) -> ShardOutput:
    """Simulate a shard's episodes and predict their deviations; return its two tables."""
    if not isinstance(task, ShardTask):
        return task.run(nthread)
    started, start, cpu_start = time.time(), time.perf_counter(), time.process_time()
    watch = Stopwatch()
    scenario, shard = task.scenario, task.shard
    spec = scenario.controllers[shard.controller_index]
    controller = spec.build()
    steps = scenario.forces.steps()
    n_configs = shard.stop_config - shard.first_config
    local = np.repeat(np.arange(n_configs), len(steps))
    config_ids = shard.first_config + local
    force_index = np.tile(np.arange(len(steps)), n_configs)
    axis = np.array([steps[i][0] for i in force_index], dtype=object)
    force_n = np.array([steps[i][1] for i in force_index])
    force_world = scenario.forces.vectors()[force_index]
    q_star = task.q_star[local]
    collision_free = ~task.self_collision[local]

    # The exact prediction needs nothing the simulation computes: it is made before it.
    watch.lap("setup_s")
    exact = predict_shard_exact(
        scenario, spec.build(), np.where(collision_free[:, None], q_star, np.nan), force_world
    )
    watch.lap("predict_exact_s")

    timeline = timeline_of(scenario)
    ids = episode_ids(scenario, shard.controller_index, config_ids, force_index)
    simulate_start = time.perf_counter()
    # The self-colliding episodes keep their place in the batch, but are not stepped: the
    # batch size is then the shard's alone, so a worker steps batches of at most two sizes
    # (full shards and the campaign's last, shorter one), each built once.
    results = simulate_episodes(
        _mujoco_model(scenario.robot, scenario.timing.dt, scenario.plant.stops),
        controller,
        q_star,
        force_world,
        timeline,
        settle_tol=scenario.criteria.settle_tol,
        settle_tol_rad=scenario.criteria.settle_tol_rad,
        max_joint_speed=scenario.criteria.max_joint_speed,
        stops=scenario.plant.stops,
        nthread=nthread,
        plant=scenario.plant,
        noise_seeds=noise_seeds(scenario, ids),
        start=start_configurations(scenario, len(local)),
        skip=~collision_free,
        stopwatch=watch,
    )
    watch.lap("bookkeeping_s")
    simulate_s = time.perf_counter() - simulate_start
    n = len(local)
    status = np.where(collision_free, results.status, np.int8(Status.self_collision)).astype(np.int8)
    q_final = np.where(collision_free[:, None], results.q_final, np.nan)
    dev_sim = np.where(collision_free[:, None], results.dev_sim, np.nan)
    settle_spread = np.where(collision_free, results.settle_spread, np.nan)

    dynamics = prediction_dynamics(scenario)
    pred_apriori = predict_deviation(controller, dynamics, q_star, force_world)
    pred_apriori[~collision_free] = np.nan
    pred_online = predict_deviation(controller, dynamics, q_final, force_world)
    dev_fixed = np.where(collision_free[:, None], results.dev_fixed, np.nan)
    pred_fixed = predict_deviation(
        controller, dynamics, np.where(collision_free[:, None], results.q_fixed, np.nan), force_world
    )
    norm_sim = np.linalg.norm(dev_sim, axis=1)
    watch.lap("predict_linear_s")
    limit_columns = episode_limit_columns(
        prediction_kinematics(scenario),
        spec.build(),
        q_star,
        force_world,
        q_final,
        dev_sim,
        exact,
        pred_apriori,
    )
    watch.lap("predict_limits_s")
    status_names = np.array([Status(s).name for s in range(len(Status))], dtype=object)[status]
    episodes = schemas.table(
        {
            "episode_id": pa.array(ids, pa.int64()),
            "config_id": pa.array(config_ids, pa.int32()),
            "controller": pa.array([spec.name] * n, pa.string()),
            "axis": pa.array(axis, pa.string()),
            "force_n": pa.array(force_n, pa.float64()),
            "force": store.vectors(force_world),
            "status": pa.array(status_names, pa.string()),
            "q_star": store.vectors(q_star),
            "q_final": store.vectors(q_final),
            "dev_sim": store.vectors(dev_sim),
            "dev_pred_online": store.vectors(pred_online),
            "dev_pred_apriori": store.vectors(pred_apriori),
            "err_online": pa.array(np.linalg.norm(pred_online, axis=1) - norm_sim, pa.float64()),
            "err_apriori": pa.array(np.linalg.norm(pred_apriori, axis=1) - norm_sim, pa.float64()),
            "settle_spread": pa.array(settle_spread, pa.float64()),
            "force_s": pa.array(np.where(collision_free, results.force_s, np.nan), pa.float64()),
            "settle_spread_rad": pa.array(
                np.where(collision_free, results.settle_spread_rad, np.nan), pa.float64()
            ),
            "settle_drift": pa.array(np.where(collision_free, results.settle_drift, np.nan), pa.float64()),
            "dev_fixed": store.vectors(dev_fixed),
            "dev_pred_fixed": store.vectors(pred_fixed),
            **exact_columns(exact, dev_sim, np.where(collision_free[:, None], results.rot_sim, np.nan)),
            **limit_columns,
        },
        schemas.episodes_schema(q_star.shape[1]),
    )
    traces = trace_table(
        controller,
        dynamics,
        ids[collision_free],
        force_world[collision_free],
        timeline,
        results.trace_dev[collision_free],
        results.trace_q[collision_free],
        watch,
    )
    counts = {s.name: int((status == s).sum()) for s in Status}
    watch.lap("tables_s")
    return ShardOutput(
        name=task.name,
        episodes=episodes,
        traces=traces,
        status_counts=counts,
        wall_s=time.perf_counter() - start,
        timings={part: watch.seconds.get(part, 0.0) for part in (*SHARD_PARTS, *LOOP_PARTS)}
        | {"simulate_s": simulate_s, "cpu_s": time.process_time() - cpu_start},
        started=started,
        worker_pid=os.getpid(),
    )
