"""One shard of a campaign: a lockstep batch of episodes, simulated and predicted, its two
tables returned for the campaign to write.

A shard holds every force step of a contiguous range of configurations for one controller.
It is a pure function of the scenario and of the configurations it is given: the same shard
gives the same tables on any worker.
"""

from __future__ import annotations

import functools
import time
from dataclasses import dataclass

import mujoco
import numpy as np
import pyarrow as pa

from controllers import Controller
from harness.campaign import store
from harness.campaign.scenario import AXES, Scenario
from harness.prediction.dynamics import PinocchioDynamics
from harness.prediction.linear import predict_deviation
from harness.robot.model import RobotDescription, load_robot
from harness.simulation.episodes import Status, Timeline, simulate_episodes
from harness.simulation.plant import PLANT_NOISE_STREAM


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


@dataclass(frozen=True)
class ShardOutput:
    """A finished shard: its tables, its counts by status, and its wall time [s]."""

    name: str
    episodes: pa.Table
    traces: pa.Table
    status_counts: dict[str, int]
    wall_s: float


def timeline_of(scenario: Scenario) -> Timeline:
    """The episode timeline of a scenario."""
    t = scenario.timing
    move = 0.0 if scenario.trajectory is None else scenario.trajectory.duration
    return Timeline.from_seconds(
        t.dt, t.hold, t.force, t.release, t.record_rate_hz, scenario.criteria.settle_window, t.force_max, move
    )


def _mujoco_model(robot: RobotDescription, dt: float) -> mujoco.MjModel:
    return load_robot(robot).mujoco_model(dt)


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


def episode_ids(
    scenario: Scenario, controller_index: int, config_ids: np.ndarray, force_index: np.ndarray
) -> np.ndarray:
    """Campaign-wide episode ids: controller-major, then configuration, then force step."""
    n_forces = len(scenario.forces.steps())
    return (controller_index * scenario.n_configs + config_ids) * n_forces + force_index


def run_shard(task: ShardTask, nthread: int = 1) -> ShardOutput:
    """Simulate a shard's episodes and predict their deviations; return its two tables."""
    start = time.perf_counter()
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

    timeline = timeline_of(scenario)
    ids = episode_ids(scenario, shard.controller_index, config_ids, force_index)
    # Every episode is simulated, the self-colliding ones too (and then discarded): the batch
    # size is then the shard's alone, so a worker steps batches of at most two sizes (full
    # shards and the campaign's last, shorter one), each built once.
    results = simulate_episodes(
        _mujoco_model(scenario.robot, scenario.timing.dt),
        controller,
        q_star,
        force_world,
        timeline,
        settle_tol=scenario.criteria.settle_tol,
        max_joint_speed=scenario.criteria.max_joint_speed,
        nthread=nthread,
        plant=scenario.plant,
        noise_seeds=noise_seeds(scenario, ids),
        start=start_configurations(scenario, len(local)),
    )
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
    status_names = np.array([Status(s).name for s in range(len(Status))], dtype=object)[status]
    episodes = pa.table(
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
            "settle_drift": pa.array(np.where(collision_free, results.settle_drift, np.nan), pa.float64()),
            "dev_fixed": store.vectors(dev_fixed),
            "dev_pred_fixed": store.vectors(pred_fixed),
        }
    )
    traces = _trace_table(
        controller,
        dynamics,
        ids[collision_free],
        force_world[collision_free],
        timeline,
        results.trace_dev[collision_free],
        results.trace_q[collision_free],
    )
    counts = {s.name: int((status == s).sum()) for s in Status}
    return ShardOutput(
        name=task.name,
        episodes=episodes,
        traces=traces,
        status_counts=counts,
        wall_s=time.perf_counter() - start,
    )


TRACE_SCHEMA = pa.schema(
    [("episode_id", pa.int64()), ("t", pa.float32())]
    + [(f"dev_sim_{a}", pa.float32()) for a in AXES]
    + [(f"dev_pred_{a}", pa.float32()) for a in AXES]
    + [("err", pa.float32())]
)


def _trace_table(
    controller: Controller,
    dynamics: PinocchioDynamics,
    ids: np.ndarray,
    force_world: np.ndarray,
    timeline: Timeline,
    trace_dev: np.ndarray,
    trace_q: np.ndarray,
) -> pa.Table:
    """Long table of the recorded samples: simulated and online-predicted deviations.

    The prediction at a sample is H(q(t)) f(t), with f(t) the force acting then (zero before
    the step and after the release); ``err`` is ‖ε̂(t)‖ - ‖ε_s(t)‖ [m].
    """
    n, n_samples = trace_dev.shape[:2]
    on = timeline.sample_force_on
    pred = np.zeros((n, n_samples, 3))
    q_on = trace_q[:, on].reshape(-1, trace_q.shape[2])
    f_on = np.repeat(force_world, on.sum(), axis=0)
    pred[:, on] = predict_deviation(controller, dynamics, q_on, f_on).reshape(n, -1, 3)
    pred[np.isnan(trace_dev[:, :, 0])] = np.nan
    err = np.linalg.norm(pred, axis=2) - np.linalg.norm(trace_dev, axis=2)
    columns = {
        "episode_id": np.repeat(ids, n_samples),
        "t": np.tile(timeline.sample_times, n).astype(np.float32),
    }
    for k, a in enumerate(AXES):
        columns[f"dev_sim_{a}"] = trace_dev[:, :, k].reshape(-1).astype(np.float32)
    for k, a in enumerate(AXES):
        columns[f"dev_pred_{a}"] = pred[:, :, k].reshape(-1).astype(np.float32)
    columns["err"] = err.reshape(-1).astype(np.float32)
    return pa.table(columns, schema=TRACE_SCHEMA)
