"""One shard of an N-arm campaign: every gain variant of a range of configurations, on each of
the scenario's plants, simulated in lockstep by the N-arm driver and predicted with Pinocchio,
its two tables returned for the campaign to write.

It returns :class:`~harness.campaign.shard.ShardOutput`, as the other kinds' shards do, so
that the executors, the store, resuming and the manifest are the same; it is a pure function
of the scenario and of its configuration range.

The episodes of a configuration are, on each plant (:attr:`ArmsScenario.plants`), the
scenario's variants (:meth:`ArmsScenario.variants`): each gain tuple, then each compensation.
Per plant: the episodes that wait for nothing in one batch (every arm's K_Px a per-simulation
6 × 6 matrix with the Cartesian computed torque; one batch per gain tuple otherwise), then the
compensations evaluated where the reference tuple settled under the load. The columns are the
two-arm ones with ``_<i>`` per arm (``results/README.md``).
"""

from __future__ import annotations

import functools
import time
from dataclasses import dataclass

import numpy as np
import pyarrow as pa

from controllers import CartesianComputedTorque
from controllers.base import TASK_DIM
from harness.campaign import schemas, store
from harness.campaign.shard import ShardOutput, timeline_of
from harness.campaign.shard_columns import trace_samples
from harness.campaign.two_arm_shard import ArmLaws
from harness.prediction.chain import ChainPredictor, ChainState, PoseCompliance
from harness.prediction.chain_episodes import (
    ChainPredictions,
    chain_max_pole_real,
    compensate,
    predict_chain_episodes,
)
from harness.robot.chain_configurations import holding_qpos
from harness.robot.scene import Scene, SceneDescription, load_scene
from harness.scenario.arms import IDEAL, ArmsScenario
from harness.scenario.plant import Plant
from harness.simulation.chain_driver import simulate_chain_episodes
from harness.simulation.chain_results import ChainResults, merge_results
from harness.simulation.lockstep import Status, Timeline

# The noise of a noisy plant is drawn from this stream of the scenario's seed, then the episode id.
PLANT_NOISE_STREAM = 3


@dataclass(frozen=True)
class ArmsShardTask:
    """Everything a worker needs to run a shard of an N-arm campaign.

    Attributes:
        scenario: the campaign (its configurations solved).
        first_config: first configuration id.
        stop_config: one past the last.
    """

    scenario: ArmsScenario
    first_config: int
    stop_config: int

    @property
    def name(self) -> str:
        """File name stem of the shard's tables."""
        return f"arms-{self.first_config:06d}-{self.stop_config:06d}"

    @property
    def episodes_per_config(self) -> int:
        """Every variant on every plant."""
        return len(self.scenario.variants()) * len(self.scenario.plants)

    @property
    def expected_rows(self) -> tuple[int, int]:
        """Rows of the shard's (episodes, traces) tables: every episode is traced."""
        episodes = (self.stop_config - self.first_config) * self.episodes_per_config
        return episodes, episodes * len(timeline_of(self.scenario).sample_steps)

    @property
    def episode_ids(self) -> range:
        """The ids of the shard's episodes, configuration-major, then plant, then variant."""
        k = self.episodes_per_config
        return range(self.first_config * k, self.stop_config * k)

    @property
    def declared_schemas(self) -> tuple[pa.Schema, pa.Schema]:
        """The schemas of the shard's (episodes, traces) tables."""
        nvs = [len(q) for q in self.scenario.configurations[0].q]
        return schemas.arms_episodes_schema(nvs), schemas.traces_schema()

    def run(self, nthread: int = 1) -> ShardOutput:
        """Simulate and predict the shard's episodes."""
        return run_arms_shard(self, nthread)


@functools.cache
def _scene(description: SceneDescription) -> Scene:
    return load_scene(description)


@functools.cache
def _predictor(scene: Scene) -> ChainPredictor:
    return ChainPredictor(scene)


def run_arms_shard(task: ArmsShardTask, nthread: int = 1) -> ShardOutput:
    """Simulate a shard's episodes on each plant and predict them; return its two tables."""
    start = time.perf_counter()
    scenario = task.scenario
    parts = [_run_plant(task, p, plant, nthread) for p, plant in enumerate(scenario.plants)]
    episodes = pa.concat_tables([e for e, _ in parts])
    order = np.argsort(episodes["episode_id"].to_numpy(), kind="stable")
    episodes = episodes.take(pa.array(order))
    traces = pa.concat_tables([t for _, t in parts])
    status = episodes["status"].to_numpy(zero_copy_only=False)
    counts = {s.name: int((status == s.name).sum()) for s in Status}
    return ShardOutput(
        name=task.name,
        episodes=episodes,
        traces=traces,
        status_counts=counts,
        wall_s=time.perf_counter() - start,
    )


def _plants(scenario: ArmsScenario, plant: str) -> tuple[Plant, ...] | None:
    if plant == IDEAL or not scenario.plant.resolved():
        return None
    return (scenario.plant,) * scenario.n_arms


def _run_plant(task: ArmsShardTask, plant_index: int, plant: str, nthread: int) -> tuple[pa.Table, pa.Table]:
    """The shard's episodes on one plant: its episodes and traces tables."""
    scenario = task.scenario
    scene = _scene(scenario.scene)
    predictor = _predictor(scene)
    r = scene.n_arms
    variants = scenario.variants()
    configurations = scenario.configurations[task.first_config : task.stop_config]
    n_configs, n_variants, n_plants = len(configurations), len(variants), len(scenario.plants)
    n = n_configs * n_variants
    local = np.repeat(np.arange(n_configs), n_variants)
    variant_index = np.tile(np.arange(n_variants), n_configs)
    config_ids = task.first_config + local
    ids = ((config_ids * n_plants + plant_index) * n_variants + variant_index).astype(np.int64)
    qpos = holding_qpos(scene, configurations)[local]
    q_star = qpos[:, : scene.nv_arms]
    star = predictor.state(q_star)
    kp = np.array([variants[v].kp for v in variant_index]).T.reshape(r, n)
    full = [a.controller == CartesianComputedTorque.name for a in scenario.arms]
    K = kp[:, :, None, None] * np.eye(TASK_DIM) if all(full) else None
    kinds = np.array([variants[v].compensation for v in variant_index])
    splits = np.array([variants[v].split for v in variant_index])
    at = np.array([variants[v].at for v in variant_index], dtype=object)
    wrench = np.broadcast_to(np.asarray(scenario.wrench, dtype=float), (n, 6)).copy()
    timeline = timeline_of(scenario)
    c = scenario.compensation
    losing = c.arm - 1 if c is not None else 0
    delta = c.delta if c is not None else 0.0
    # Compensations at q*, then every episode that does not wait for another's outcome.
    if K is not None:
        for rows in _groups(np.flatnonzero(at == "q_star"), kinds, splits):
            compensate(K, rows, star.rows(rows), losing, delta, kinds[rows[0]], splits[rows[0]])
    loaded = np.flatnonzero(at == "loaded")
    first = np.setdiff1d(np.arange(n), loaded)
    plants = _plants(scenario, plant)
    seeds = (
        [np.random.SeedSequence(scenario.seed, spawn_key=(PLANT_NOISE_STREAM, int(i))) for i in ids]
        if plants is not None and scenario.plant.noisy
        else None
    )

    def laws() -> list[ArmLaws]:
        return [
            ArmLaws(
                a.controller, scene.arms[i].nv, dict(a.controller_gains), kp[i], None if K is None else K[i]
            )
            for i, a in enumerate(scenario.arms)
        ]

    def simulate(rows: np.ndarray) -> ChainResults:
        return _simulate(scenario, scene, laws(), kp, qpos, wrench, timeline, nthread, rows, plants, seeds)

    parts = [(first, simulate(first))]
    if len(loaded) and K is not None:
        # 'loaded': where the reference tuple settles under the load, from its own episode on
        # this plant (at q* where that one failed).
        assert c is not None
        reference = next(i for i, v in enumerate(variants) if v.kp == c.reference and v.at == "")
        ref_rows = local[loaded] * n_variants + reference
        q_loaded = parts[0][1].episodes.q_final[np.searchsorted(first, ref_rows)]
        failed = ~np.isfinite(q_loaded).all(axis=1)
        q_loaded[failed] = q_star[loaded][failed]
        at[loaded[failed]] = "q_star"
        for rows in _groups(loaded, kinds, splits):
            where = np.searchsorted(loaded, rows)
            compensate(
                K, rows, predictor.state(q_loaded[where]), losing, delta, kinds[rows[0]], splits[rows[0]]
            )
        parts.append((loaded, simulate(loaded)))
    results = merge_results(parts, n)
    final_laws = laws()

    def compliance6(arm: int, rows: np.ndarray, M: np.ndarray, J: np.ndarray) -> np.ndarray:
        return final_laws[arm].pose_compliance(rows, M, J)

    def compliance3(arm: int, rows: np.ndarray, M: np.ndarray, J: np.ndarray) -> np.ndarray:
        return final_laws[arm].compliance(rows, M, J)

    predictions = predict_chain_episodes(predictor, results, q_star, wrench, compliance6, compliance3)
    poles = chain_max_pole_real(predictor, star, K) if K is not None else np.full(n, np.nan)
    columns = _columns(
        scenario, plant, ids, config_ids, [configurations[i].name for i in local], variant_index, kp, K
    )
    columns |= _result_columns(scene, q_star, wrench, results, predictions, poles)
    columns["compensation"] = pa.array(kinds, pa.string())
    columns["compensation_split"] = pa.array(splits, pa.string())
    columns["compensation_at"] = pa.array(at.astype(str), pa.string())
    traces = _trace_table(predictor, ids, star, wrench, timeline, results, compliance6)
    return schemas.table(columns, schemas.arms_episodes_schema([len(d) for d in scene.dofs])), traces


def _groups(rows: np.ndarray, kinds: np.ndarray, splits: np.ndarray) -> list[np.ndarray]:
    """``rows`` grouped by (form, split), each group compensated alike."""
    keys = sorted({(kinds[i], splits[i]) for i in rows})
    return [rows[(kinds[rows] == k) & (splits[rows] == s)] for k, s in keys]


def _simulate(
    scenario: ArmsScenario,
    scene: Scene,
    laws: list[ArmLaws],
    kp: np.ndarray,
    qpos: np.ndarray,
    wrench: np.ndarray,
    timeline: Timeline,
    nthread: int,
    rows: np.ndarray,
    plants: tuple[Plant, ...] | None,
    seeds: list[np.random.SeedSequence] | None,
) -> ChainResults:
    """The episodes ``rows`` in as few batches as the laws allow (one with per-simulation
    gains), results in the order of ``rows``."""
    if all(law.K is not None for law in laws):
        groups = [np.arange(len(rows))]
    else:
        tuples = sorted({tuple(kp[:, i]) for i in rows})
        groups = [np.flatnonzero((np.array(t) == kp[:, rows].T).all(axis=1)) for t in tuples]
    parts = []
    for group in groups:
        chosen = rows[group]
        parts.append(
            (
                group,
                simulate_chain_episodes(
                    scene,
                    [law.controller(chosen) for law in laws],
                    qpos[chosen],
                    wrench[chosen],
                    timeline,
                    settle_tol=scenario.criteria.settle_tol,
                    max_joint_speed=scenario.criteria.max_joint_speed,
                    nthread=nthread,
                    plants=plants,
                    noise_seeds=None if seeds is None else [seeds[i] for i in chosen],
                ),
            )
        )
    return merge_results(parts, len(rows))


def _columns(
    scenario: ArmsScenario,
    plant: str,
    ids: np.ndarray,
    config_ids: np.ndarray,
    config_names: list[str],
    variant_index: np.ndarray,
    kp: np.ndarray,
    K: np.ndarray | None,
) -> dict[str, pa.Array]:
    """The episodes' identity and settings."""
    n = len(ids)
    variants = scenario.variants()
    names = [a.controller for a in scenario.arms]
    out: dict[str, pa.Array] = {
        "episode_id": pa.array(ids, pa.int64()),
        "config_id": pa.array(config_ids, pa.int32()),
        "config_name": pa.array(config_names, pa.string()),
        "plant": pa.array([plant] * n, pa.string()),
        "controller": pa.array(["/".join(dict.fromkeys(names))] * n, pa.string()),
        "variant": pa.array([variants[v].label for v in variant_index], pa.string()),
    }
    for i in range(scenario.n_arms):
        out[f"kp_{i + 1}"] = pa.array(kp[i], pa.float64())
    for i in range(scenario.n_arms):
        matrix = K[i].reshape(n, 36) if K is not None else np.full((n, 36), np.nan)
        out[f"kp_matrix_{i + 1}"] = store.vectors(matrix)
    return out


def _result_columns(
    scene: Scene,
    q_star: np.ndarray,
    wrench: np.ndarray,
    results: ChainResults,
    p: ChainPredictions,
    poles: np.ndarray,
) -> dict[str, pa.Array]:
    """What the episodes measured and what was predicted of them."""
    e = results.episodes
    status = e.status.astype(np.int8)
    status_names = np.array([s.name for s in Status], dtype=object)[status]

    def norm(x: np.ndarray) -> np.ndarray:
        return np.linalg.norm(x, axis=-1)

    def err(pred: np.ndarray, sim: np.ndarray) -> pa.Array:
        return pa.array(norm(pred) - norm(sim), pa.float64())

    out: dict[str, pa.Array] = {
        "status": pa.array(status_names, pa.string()),
        "wrench": store.vectors(wrench),
    }
    for i, d in enumerate(scene.dofs):
        out[f"q_star_{i + 1}"] = store.vectors(q_star[:, d.start : d.stop])
    for name, q in (("q_final", e.q_final), ("q_before", e.q_before)):
        for i, d in enumerate(scene.dofs):
            out[f"{name}_{i + 1}"] = store.vectors(q[:, d.start : d.stop])
    out |= {
        "dev_sim": store.vectors(e.dev_sim),
        "rot_sim": store.vectors(e.rot_sim),
        "dev_sim_tcp_mean": store.vectors(p.dev_sim_tcp_mean),
    }
    for i in range(scene.n_arms):
        out[f"dev_sim_tcp_{i + 1}"] = store.vectors(p.dev_sim_tcp[i])
    out |= {
        "dev_pred_eq22": store.vectors(p.dev_pred_eq22),
        "err_eq22": err(p.dev_pred_eq22, p.dev_sim_tcp_mean),
        "err_eq22_vector": pa.array(norm(p.dev_pred_eq22 - p.dev_sim_tcp_mean), pa.float64()),
        "dev_pred_eq22_apriori": store.vectors(p.dev_pred_eq22_apriori),
        "err_eq22_apriori": err(p.dev_pred_eq22_apriori, p.dev_sim_tcp_mean),
        "dev_pred_6d": store.vectors(p.dev_pred_6d),
        "rot_pred_6d": store.vectors(p.rot_pred_6d),
        "err_6d": err(p.dev_pred_6d, e.dev_sim),
        "err_6d_vector": pa.array(norm(p.dev_pred_6d - e.dev_sim), pa.float64()),
        "dev_pred_6d_first_order": store.vectors(p.dev_pred_6d_first_order),
        "err_6d_first_order": err(p.dev_pred_6d_first_order, e.dev_sim),
        "dev_pred_6d_apriori": store.vectors(p.dev_pred_6d_apriori),
        "err_6d_apriori": err(p.dev_pred_6d_apriori, e.dev_sim),
        "dev_pred_6d_tcp_mean": store.vectors(p.dev_pred_6d_tcp_mean),
    }
    for i in range(scene.n_arms):
        out[f"load_share_sim_{i + 1}"] = store.vectors(p.load_share_sim[i])
        out[f"load_share_pred_{i + 1}"] = store.vectors(p.load_share_pred[i])
        out[f"load_share_weld_{i + 1}"] = store.vectors(p.load_share_weld[i])
        out[f"load_share_pred_{i + 1}_apriori"] = store.vectors(p.load_share_pred_apriori[i])
    out |= {
        "weld_residual_m": pa.array(results.weld_final.max(axis=1), pa.float64()),
        "weld_residual_rad": pa.array(results.weld_rotation_final.max(axis=1), pa.float64()),
        "weld_residual_hold_m": pa.array(results.weld_before.max(axis=1), pa.float64()),
        "weld_hook_shift_m": pa.array(p.weld_hook_shift, pa.float64()),
        "max_pole_real": pa.array(poles, pa.float64()),
        "settle_spread": pa.array(e.settle_spread, pa.float64()),
        "hold_spread": pa.array(e.hold_spread, pa.float64()),
        "force_s": pa.array(e.force_s, pa.float64()),
    }
    return out


def _trace_table(
    predictor: ChainPredictor,
    ids: np.ndarray,
    star: ChainState,
    wrench: np.ndarray,
    timeline: Timeline,
    results: ChainResults,
    compliance6: PoseCompliance,
    chunk: int = 2048,
) -> pa.Table:
    """Long table of the recorded samples, as the other kinds': the hook's simulated deviation
    and its online 6-D prediction while the load acts (zero before and after), and ``err`` =
    ‖ε̂(t)‖ − ‖ε_s(t)‖ [m]."""
    e = results.episodes
    trace_dev = e.trace_dev
    n, n_samples = trace_dev.shape[:2]
    pred = np.zeros((n, n_samples, 3))
    episodes_on = np.flatnonzero(np.isfinite(e.q_before).all(axis=1))
    if len(episodes_on):
        before_all = predictor.state(e.q_before[episodes_on])
        samples = np.flatnonzero(timeline.sample_force_on)
        pairs = np.stack(
            (np.repeat(episodes_on, len(samples)), np.tile(samples, len(episodes_on))), axis=1
        ).astype(np.int64)
        position = np.full(n, -1, dtype=np.int64)
        position[episodes_on] = np.arange(len(episodes_on))
        for begin in range(0, len(pairs), chunk):
            part = pairs[begin : begin + chunk]
            q = e.trace_q[part[:, 0], part[:, 1]]
            finite = np.isfinite(q).all(axis=1)
            part, q = part[finite], q[finite]
            if not len(part):
                continue
            rows = part[:, 0]
            online = predictor.online(
                compliance6,
                rows,
                star.rows(rows),
                before_all.rows(position[rows]),
                predictor.state(q),
                wrench[rows],
            )
            pred[part[:, 0], part[:, 1]] = online.hook[:, :3]
    return trace_samples(ids, timeline, trace_dev, pred)
