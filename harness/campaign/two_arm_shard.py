"""One shard of a two-arm campaign: every gain variant of a range of configurations, simulated
in lockstep and predicted with Pinocchio, its two tables returned for the campaign to write.

It is the two-arm counterpart of :mod:`harness.campaign.shard`, whose :class:`ShardOutput` it
returns, so that the executors, the store, resuming and the manifest are the same; like a
single-arm shard it is a pure function of the scenario and of its configuration range.

The episodes of a configuration are the scenario's variants (:meth:`TwoArmScenario.variants`):
each gain pair, then each compensation. With the Cartesian computed torque every episode's
gains are a per-simulation 6 × 6 K_Px, so that the whole shard is one batch; another controller
runs one batch per gain pair.
"""

from __future__ import annotations

import functools
import time
from dataclasses import dataclass, fields

import numpy as np
import pyarrow as pa

from controllers import CONTROLLERS, CartesianComputedTorque, Controller
from controllers.base import TASK_DIM, critical_damping_full
from harness.campaign import store
from harness.campaign.shard import ShardOutput, timeline_of
from harness.campaign.shard_columns import trace_samples
from harness.prediction.multi_arm import closed_loop_poles, compensation_adjoint, compensation_paper
from harness.prediction.two_arm import (
    ChainPredictor,
    ChainState,
    PoseCompliance,
    gravity_torques,
    tool_wrench_from_torques,
)
from harness.robot.two_arms import TwoArmScene, load_scene
from harness.scenario.two_arms import TwoArmScenario
from harness.simulation.lockstep import EpisodeResults, Status, Timeline
from harness.simulation.two_arms import TwoArmResults, simulate_two_arm_episodes


@dataclass(frozen=True)
class TwoArmShardTask:
    """Everything a worker needs to run a shard of a two-arm campaign.

    Attributes:
        scenario: the campaign (its configurations solved).
        first_config: first configuration id.
        stop_config: one past the last.
    """

    scenario: TwoArmScenario
    first_config: int
    stop_config: int

    @property
    def name(self) -> str:
        """File name stem of the shard's tables."""
        return f"two-arms-{self.first_config:06d}-{self.stop_config:06d}"

    @property
    def expected_rows(self) -> tuple[int, int]:
        """Rows of the shard's (episodes, traces) tables: every episode is traced."""
        episodes = (self.stop_config - self.first_config) * len(self.scenario.variants())
        return episodes, episodes * len(timeline_of(self.scenario).sample_steps)

    @property
    def episode_ids(self) -> range:
        """The ids of the shard's episodes, configuration-major then variant: consecutive."""
        n_variants = len(self.scenario.variants())
        return range(self.first_config * n_variants, self.stop_config * n_variants)

    def run(self, nthread: int = 1) -> ShardOutput:
        """Simulate and predict the shard's episodes."""
        return run_two_arm_shard(self, nthread)


@functools.cache
def _predictor(scene: TwoArmScene) -> ChainPredictor:
    return ChainPredictor(scene)


class ArmLaws:
    """One arm's control laws over the episodes of a shard.

    Args:
        name: the controller.
        nv: the arm's joints.
        common: the gains both arms share, (name, values) pairs.
        kp: each episode's scalar gain, (n,) [the controller's kp unit].
        K: each episode's full K_Px (Cartesian computed torque), (n, 6, 6) [1/s²], or None.
    """

    def __init__(
        self,
        name: str,
        nv: int,
        common: dict[str, tuple[float, ...]],
        kp: np.ndarray,
        K: np.ndarray | None,
    ) -> None:
        self.name, self.nv, self.common, self.kp, self.K = name, nv, common, kp, K

    def controller(self, rows: np.ndarray) -> Controller:
        """The law of ``rows``: per-simulation K_Px, or one scalar gain they all share."""
        if self.K is not None:
            return CartesianComputedTorque(self.nv, kp=self.K[rows], **self.common)
        values = np.unique(self.kp[rows])
        if len(values) != 1:
            raise ValueError("one controller per gain: these rows have several")
        return CONTROLLERS[self.name](self.nv, kp=float(values[0]), **self.common)

    def _by_gain(self, rows: np.ndarray, M: np.ndarray, J: np.ndarray, method: str, shape: tuple[int, int]):
        out = np.zeros((len(rows), *shape))
        if self.K is not None:
            return getattr(self.controller(rows), method)(M, J)
        for value in np.unique(self.kp[rows]):
            chosen = self.kp[rows] == value
            out[chosen] = getattr(self.controller(rows[chosen]), method)(M[chosen], J[chosen])
        return out

    def pose_compliance(self, rows: np.ndarray, M: np.ndarray, J: np.ndarray) -> np.ndarray:
        """The 6-D compliance of the episodes ``rows`` at M, J (one row each), (k, 6, 6)."""
        return self._by_gain(rows, M, J, "pose_compliance", (6, 6))

    def compliance(self, rows: np.ndarray, M: np.ndarray, J: np.ndarray) -> np.ndarray:
        """The 3 × 3 position compliance likewise, (k, 3, 3)."""
        return self._by_gain(rows, M, J, "compliance", (3, 3))


def episode_gains(
    scenario: TwoArmScenario, variant_index: np.ndarray
) -> tuple[np.ndarray, np.ndarray | None]:
    """Each episode's gains before any compensation: the scalar (arm 1, arm 2) gains, (2, n),
    and with the Cartesian computed torque K_Px = kp I, (2, n, 6, 6) [1/s²] (None otherwise)."""
    variants = scenario.variants()
    kp = np.array([[variants[v].kp_1, variants[v].kp_2] for v in variant_index]).T.reshape(2, -1)
    if scenario.controller != CartesianComputedTorque.name:
        return kp, None
    return kp, kp[:, :, None, None] * np.eye(TASK_DIM)


def compensate(
    scenario: TwoArmScenario, K: np.ndarray, rows: np.ndarray, kinds: np.ndarray, state: ChainState
) -> None:
    """Set arm 2's K_Px of the compensated episodes ``rows`` by eq. 23, in place.

    Args:
        scenario: the campaign (its ``compensation``).
        K: every episode's K_Px, (2, n, 6, 6); arm 1's of ``rows`` is already the dropped gain.
        rows: the compensated episodes, (k,).
        kinds: their variant, ``paper`` or ``adjoint``, (k,).
        state: the chain where the compensation is evaluated, one row per episode of ``rows``.
    """
    assert scenario.compensation is not None
    c = scenario.compensation
    drop = c.arm_1_to - c.reference[0]
    paper = kinds == "paper"
    if paper.any():
        L_pp = state.position_apparent_mass()[:, paper]
        K[1, rows[paper], :3, :3] += compensation_paper((L_pp[0], L_pp[1]), drop * np.eye(3))
    adjoint = kinds == "adjoint"
    if adjoint.any():
        L = state.apparent_mass()[:, adjoint]
        r = state.r_hook_tcp[:, adjoint]
        K[1, rows[adjoint]] += compensation_adjoint((L[0], L[1]), (r[0], r[1]), drop * np.eye(TASK_DIM))


def run_two_arm_shard(task: TwoArmShardTask, nthread: int = 1) -> ShardOutput:
    """Simulate a shard's episodes and predict them; return its two tables."""
    start = time.perf_counter()
    scenario = task.scenario
    scene = load_scene(scenario.scene)
    predictor = _predictor(scene)
    variants = scenario.variants()
    configurations = scenario.configurations[task.first_config : task.stop_config]
    n_configs, n_variants = len(configurations), len(variants)
    n = n_configs * n_variants
    local = np.repeat(np.arange(n_configs), n_variants)
    variant_index = np.tile(np.arange(n_variants), n_configs)
    config_ids = task.first_config + local
    rows = np.arange(n)
    q_star = np.stack([np.concatenate((c.q_1, c.q_2)) for c in configurations])[local]
    star = predictor.state(q_star)
    kp, K = episode_gains(scenario, variant_index)
    common = dict(scenario.controller_gains)
    wrench = np.broadcast_to(np.asarray(scenario.wrench, dtype=float), (n, 6)).copy()
    timeline = timeline_of(scenario)
    T_world_I = [configurations[i].T_world_I for i in local]
    qpos = scene.qpos(q_star[:, : scene.nv_arm], q_star[:, scene.nv_arm :], T_world_I)
    kinds = np.array([variants[v].compensation for v in variant_index])
    at = np.array([variants[v].at for v in variant_index], dtype=object)
    # Compensations at q*, then the episodes that do not wait for another's outcome.
    a_priori = np.flatnonzero(at == "q_star")
    if K is not None and len(a_priori):
        compensate(scenario, K, a_priori, kinds[a_priori], _rows(star, a_priori))
    loaded = np.flatnonzero(at == "loaded")
    first = np.setdiff1d(rows, loaded)

    def laws_now() -> tuple[ArmLaws, ArmLaws]:
        return tuple(  # type: ignore[return-value]
            ArmLaws(scenario.controller, scene.nv_arm, common, kp[arm], None if K is None else K[arm])
            for arm in range(2)
        )

    parts = [(first, _simulate(scenario, scene, laws_now(), kp, qpos, wrench, timeline, nthread, first))]
    if len(loaded) and K is not None:
        # The reference pair's settled state under the load, from its own episode; a priori
        # (q*) where that episode failed.
        assert scenario.compensation is not None
        reference = next(
            i
            for i, v in enumerate(variants)
            if (v.kp_1, v.kp_2) == scenario.compensation.reference and v.at == ""
        )
        ref_rows = local[loaded] * n_variants + reference
        ref_local = np.searchsorted(first, ref_rows)
        q_loaded = parts[0][1].episodes.q_final[ref_local]
        failed = ~np.isfinite(q_loaded).all(axis=1)
        q_loaded[failed] = q_star[loaded][failed]
        at[loaded[failed]] = "q_star"
        compensate(scenario, K, loaded, kinds[loaded], predictor.state(q_loaded))
        parts.append(
            (loaded, _simulate(scenario, scene, laws_now(), kp, qpos, wrench, timeline, nthread, loaded))
        )
    results = parts[0][1] if len(parts) == 1 and len(first) == n else _merge(parts, n)
    laws = laws_now()
    e = results.episodes
    status = e.status.astype(np.int8)
    settled = np.isfinite(e.q_final).all(axis=1)

    def compliance6(arm: int, r: np.ndarray, M: np.ndarray, J: np.ndarray) -> np.ndarray:
        return laws[arm].pose_compliance(r, M, J)

    def compliance3(arm: int, r: np.ndarray, M: np.ndarray, J: np.ndarray) -> np.ndarray:
        return laws[arm].compliance(r, M, J)

    apriori_6d, shares_apriori = predictor.apriori(compliance6, rows, star, wrench)
    eq22_apriori = predictor.eq22(compliance3, rows, star, wrench[:, :3])
    nan3 = np.full((n, 3), np.nan)
    online_6d, first_order_6d, eq22_online = nan3.copy(), nan3.copy(), nan3.copy()
    share_pred, share_sim = np.full((2, n, 3), np.nan), np.full((2, n, 3), np.nan)
    tcp_mean_6d = nan3.copy()
    if settled.any():
        s = np.flatnonzero(settled)
        before, final, star_s = predictor.state(e.q_before[s]), predictor.state(e.q_final[s]), _rows(star, s)
        online = predictor.online(compliance6, s, star_s, before, final, wrench[s])
        online_6d[s] = online.hook[:, :3]
        # The tool points' mean displacement the 6-D model predicts: what eq. 22 predicts.
        tcp_mean_6d[s] = online.tools.mean(axis=0)
        first_order = predictor.online(compliance6, s, star_s, before, final, wrench[s], secant=False)
        first_order_6d[s] = first_order.hook[:, :3]
        eq22_online[s] = predictor.eq22_online(compliance3, s, before, final, wrench[s])
        share_pred[:, s] = online.tool_wrench[:, :, :3]
        for arm in range(2):
            d = predictor.dynamics[arm]
            cols = slice(arm * scene.nv_arm, (arm + 1) * scene.nv_arm)
            w_final = tool_wrench_from_torques(
                final.J[arm], results.tau_final[s, arm], gravity_torques(d, e.q_final[s, cols])
            )
            w_before = tool_wrench_from_torques(
                before.J[arm], results.tau_before[s, arm], gravity_torques(d, e.q_before[s, cols])
            )
            share_sim[arm, s] = (w_final - w_before)[:, :3]
    poles_max = _stability(predictor, star, K)
    dev_sim = e.dev_sim
    tcp_dev = results.p_tcp_final - results.p_tcp_before
    tcp_mean = tcp_dev.mean(axis=1)
    for array in (tcp_dev, tcp_mean):
        array[~settled] = np.nan

    def norm(x: np.ndarray) -> np.ndarray:
        return np.linalg.norm(x, axis=-1)

    def err(pred: np.ndarray, sim: np.ndarray) -> pa.Array:
        return pa.array(norm(pred) - norm(sim), pa.float64())

    status_names = np.array([s.name for s in Status], dtype=object)[status]
    nv = scene.nv_arm
    ids = (config_ids * n_variants + variant_index).astype(np.int64)
    weld_lever = np.linalg.norm(star.r_hook_tcp, axis=2).max(axis=0)
    episodes = pa.table(
        {
            "episode_id": pa.array(ids, pa.int64()),
            "config_id": pa.array(config_ids, pa.int32()),
            "config_name": pa.array([configurations[i].name for i in local], pa.string()),
            "controller": pa.array([scenario.controller] * n, pa.string()),
            "variant": pa.array([variants[v].label for v in variant_index], pa.string()),
            "kp_1": pa.array(kp[0], pa.float64()),
            "kp_2": pa.array(kp[1], pa.float64()),
            "compensation": pa.array(kinds, pa.string()),
            "compensation_at": pa.array(at.astype(str), pa.string()),
            "status": pa.array(status_names, pa.string()),
            "wrench": store.vectors(wrench),
            "kp_matrix_1": store.vectors(_matrix_column(K, 0, n)),
            "kp_matrix_2": store.vectors(_matrix_column(K, 1, n)),
            "q_star_1": store.vectors(q_star[:, :nv]),
            "q_star_2": store.vectors(q_star[:, nv:]),
            "q_final_1": store.vectors(e.q_final[:, :nv]),
            "q_final_2": store.vectors(e.q_final[:, nv:]),
            "q_before_1": store.vectors(e.q_before[:, :nv]),
            "q_before_2": store.vectors(e.q_before[:, nv:]),
            "dev_sim": store.vectors(dev_sim),
            "dev_sim_tcp_mean": store.vectors(tcp_mean),
            "dev_sim_tcp_1": store.vectors(tcp_dev[:, 0]),
            "dev_sim_tcp_2": store.vectors(tcp_dev[:, 1]),
            "dev_pred_eq22": store.vectors(eq22_online),
            "err_eq22": err(eq22_online, tcp_mean),
            "err_eq22_vector": pa.array(norm(eq22_online - tcp_mean), pa.float64()),
            "dev_pred_eq22_apriori": store.vectors(eq22_apriori),
            "err_eq22_apriori": err(eq22_apriori, tcp_mean),
            "dev_pred_6d": store.vectors(online_6d),
            "err_6d": err(online_6d, dev_sim),
            "err_6d_vector": pa.array(norm(online_6d - dev_sim), pa.float64()),
            "dev_pred_6d_first_order": store.vectors(first_order_6d),
            "err_6d_first_order": err(first_order_6d, dev_sim),
            "dev_pred_6d_apriori": store.vectors(apriori_6d[:, :3]),
            "err_6d_apriori": err(apriori_6d[:, :3], dev_sim),
            "dev_pred_6d_tcp_mean": store.vectors(tcp_mean_6d),
            "load_share_sim_1": store.vectors(share_sim[0]),
            "load_share_pred_1": store.vectors(share_pred[0]),
            "load_share_sim_2": store.vectors(share_sim[1]),
            "load_share_pred_2": store.vectors(share_pred[1]),
            "load_share_pred_1_apriori": store.vectors(shares_apriori[0, :, :3]),
            "weld_residual_m": pa.array(results.weld_final.max(axis=1), pa.float64()),
            "weld_residual_rad": pa.array(results.weld_rotation_final.max(axis=1), pa.float64()),
            "weld_residual_hold_m": pa.array(results.weld_before.max(axis=1), pa.float64()),
            # A bound on what the welds' give moves the hook: the residual's change, and its
            # rotation times the lever from the hook to the farther weld.
            "weld_hook_shift_m": pa.array(
                np.abs(results.weld_final - results.weld_before).max(axis=1)
                + results.weld_rotation_final.max(axis=1) * weld_lever,
                pa.float64(),
            ),
            "max_pole_real": pa.array(poles_max, pa.float64()),
            "settle_spread": pa.array(e.settle_spread, pa.float64()),
            "hold_spread": pa.array(e.hold_spread, pa.float64()),
            "force_s": pa.array(e.force_s, pa.float64()),
        }
    )
    traces = _trace_table(predictor, ids, star, wrench, timeline, e, compliance6)
    counts = {s.name: int((status == s).sum()) for s in Status}
    return ShardOutput(
        name=task.name,
        episodes=episodes,
        traces=traces,
        status_counts=counts,
        wall_s=time.perf_counter() - start,
    )


def _rows(state: ChainState, rows: np.ndarray) -> ChainState:
    """A state's rows."""
    return ChainState(
        M=state.M[:, rows],
        J=state.J[:, rows],
        p_tcp=state.p_tcp[:, rows],
        R_tcp=state.R_tcp[:, rows],
        p_hook=state.p_hook[rows],
        p_com=state.p_com[rows],
        R_I=state.R_I[rows],
    )


def _matrix_column(K: np.ndarray | None, arm: int, n: int) -> np.ndarray:
    """Each episode's K_Px of ``arm``, 36 values row-major; NaN without full gains."""
    if K is not None:
        return K[arm].reshape(n, 36)
    return np.full((n, 36), np.nan)


def _simulate(
    scenario: TwoArmScenario,
    scene: TwoArmScene,
    laws: tuple[ArmLaws, ArmLaws],
    kp: np.ndarray,
    qpos: np.ndarray,
    wrench: np.ndarray,
    timeline: Timeline,
    nthread: int,
    rows: np.ndarray,
) -> TwoArmResults:
    """The episodes ``rows``, in as few batches as the laws allow (one with per-simulation
    gains); results in the order of ``rows``."""
    if laws[0].K is not None:
        groups = [np.arange(len(rows))]
    else:
        pairs = sorted({(a, b) for a, b in zip(kp[0, rows], kp[1, rows], strict=True)})
        groups = [np.flatnonzero((kp[0, rows] == a) & (kp[1, rows] == b)) for a, b in pairs]
    parts = []
    for group in groups:
        chosen = rows[group]
        controllers = (laws[0].controller(chosen), laws[1].controller(chosen))
        parts.append(
            (
                group,
                simulate_two_arm_episodes(
                    scene,
                    controllers,
                    qpos[chosen],
                    wrench[chosen],
                    timeline,
                    settle_tol=scenario.criteria.settle_tol,
                    max_joint_speed=scenario.criteria.max_joint_speed,
                    nthread=nthread,
                ),
            )
        )
    return parts[0][1] if len(parts) == 1 else _merge(parts, len(rows))


def _merge(parts: list[tuple[np.ndarray, TwoArmResults]], n: int) -> TwoArmResults:
    """The results of several batches, back in the episodes' order."""

    def gather(get) -> np.ndarray:
        first = get(parts[0][1])
        out = np.empty((n, *first.shape[1:]), dtype=first.dtype)
        for rows, part in parts:
            out[rows] = get(part)
        return out

    episodes = EpisodeResults(
        **{f.name: gather(lambda r, name=f.name: getattr(r.episodes, name)) for f in fields(EpisodeResults)}
    )
    return TwoArmResults(
        episodes=episodes,
        **{
            f.name: gather(lambda r, name=f.name: getattr(r, name))
            for f in fields(TwoArmResults)
            if f.name != "episodes"
        },
    )


def _stability(predictor: ChainPredictor, star: ChainState, K: np.ndarray | None) -> np.ndarray:
    """The largest real part of the closed chain's poles at q* [1/s], (n,); NaN but for the
    Cartesian computed torque (whose task dynamics the model is)."""
    n = star.p_hook.shape[0]
    if K is None:
        return np.full(n, np.nan)
    D = critical_damping_full(K.reshape(-1, 6, 6)).reshape(K.shape)
    L = star.apparent_mass()
    poles = closed_loop_poles(
        (L[0], L[1]),
        ((K[0], D[0]), (K[1], D[1])),
        (star.r_hook_tcp[0], star.r_hook_tcp[1]),
        predictor.inertia_at_hook(star),
    )
    return poles.real.max(axis=1)


def _trace_table(
    predictor: ChainPredictor,
    ids: np.ndarray,
    star: ChainState,
    wrench: np.ndarray,
    timeline: Timeline,
    results: EpisodeResults,
    compliance6: PoseCompliance,
    chunk: int = 2048,
) -> pa.Table:
    """Long table of the recorded samples, as a single-arm campaign's: the hook's simulated
    deviation and its online 6-D prediction while the load acts (zero before and after), and
    ``err`` = ‖ε̂(t)‖ − ‖ε_s(t)‖ [m]."""
    trace_dev = results.trace_dev
    n, n_samples = trace_dev.shape[:2]
    on = timeline.sample_force_on
    pred = np.zeros((n, n_samples, 3))
    valid = np.isfinite(results.q_before).all(axis=1)
    episodes_on = np.flatnonzero(valid)
    if len(episodes_on):
        before_all = predictor.state(results.q_before[episodes_on])
        samples = np.flatnonzero(on)
        pairs = np.stack(
            (np.repeat(episodes_on, len(samples)), np.tile(samples, len(episodes_on))), axis=1
        ).astype(np.int64)
        position = np.full(n, -1, dtype=np.int64)
        position[episodes_on] = np.arange(len(episodes_on))
        for start in range(0, len(pairs), chunk):
            part = pairs[start : start + chunk]
            q = results.trace_q[part[:, 0], part[:, 1]]
            finite = np.isfinite(q).all(axis=1)
            part, q = part[finite], q[finite]
            if not len(part):
                continue
            rows = part[:, 0]
            index = position[rows]
            online = predictor.online(
                compliance6,
                rows,
                _rows(star, rows),
                _rows(before_all, index),
                predictor.state(q),
                wrench[rows],
            )
            pred[part[:, 0], part[:, 1]] = online.hook[:, :3]
    return trace_samples(ids, timeline, trace_dev, pred)
