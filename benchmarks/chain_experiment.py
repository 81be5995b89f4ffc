"""One load-step experiment on a scene of arms holding an object, simulated and predicted with the
N-arm modules: what ``three_arms.py`` and ``two_arm_friction.py`` run (and what an N-arm shard
will, once the pipeline calls these modules).

An :class:`Experiment` is a scene, its configurations, gain tuples (one K_Px per arm, scalar ×
identity, for the Cartesian computed torque), the reference tuple and one arm's drop made up by
the others in the compensation variants, each (form, split, where). :func:`run` simulates every
(configuration, variant) episode in lockstep (the compensations evaluated where the reference
settles under the load in a second batch), predicts them, and summarises the figures.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from controllers import CartesianComputedTorque
from harness.prediction.chain import ChainPredictor
from harness.prediction.chain_episodes import (
    ChainPredictions,
    chain_max_pole_real,
    compensate,
    predict_chain_episodes,
)
from harness.prediction.chain_statics import predict_chain_exact
from harness.robot.chain_configurations import ChainConfiguration, holding_qpos
from harness.robot.scene import Scene
from harness.scenario.plant import Plant
from harness.simulation.chain_driver import simulate_chain_episodes
from harness.simulation.chain_results import ChainResults, merge_results
from harness.simulation.lockstep import Timeline

# The paper's timing (section VI-B): a 1.5 s pause, the load for at least 2 s and until still.
TIMELINE = Timeline.from_seconds(
    0.001, hold=1.5, force=2.0, release=0.05, record_rate_hz=100.0, settle_window=0.1, force_max=10.0
)
SETTLE_TOL = 1e-8  # [m]
MAX_JOINT_SPEED = 20.0  # [rad/s]
POSTURE_KP = 100.0  # [1/s²]


@dataclass(frozen=True)
class Experiment:
    """What to run.

    Attributes:
        scene: the arms and the object.
        configurations: where they hold it.
        load: the load at the hook [N; N·m], (6,).
        gains: the gain tuples, one K_Px per arm [1/s²].
        reference: the index of the tuple the compensations start from.
        losing: the arm whose gain drops in the compensations.
        drop: its change [1/s²] (negative).
        compensations: (form, split, at) of each compensation variant.
        timeline: the episodes' timeline.
        settle_tol: the load point's largest spread over the settle window at rest [m].
    """

    scene: Scene
    configurations: Sequence[ChainConfiguration]
    load: np.ndarray
    gains: Sequence[tuple[float, ...]]
    reference: int
    losing: int
    drop: float
    compensations: Sequence[tuple[str, str, str]]
    timeline: Timeline = TIMELINE
    settle_tol: float = SETTLE_TOL

    @property
    def labels(self) -> list[str]:
        """Each variant's label."""
        return ["/".join(f"{k:g}" for k in g) for g in self.gains] + [
            f"{f}-{s}-{at}" for f, s, at in self.compensations
        ]


@dataclass(frozen=True)
class Outcome:
    """Every episode of an experiment, simulated and predicted.

    Attributes:
        config_of, variant_of: each episode's configuration and variant, (n,).
        K: every arm's K_Px [1/s²], (r, n, 6, 6).
        results: the simulation.
        predictions: the predictions.
        max_pole_real: the closed chain's largest pole real part at q* [1/s], (n,).
    """

    config_of: np.ndarray
    variant_of: np.ndarray
    K: np.ndarray
    results: ChainResults
    predictions: ChainPredictions
    max_pole_real: np.ndarray


def _simulate(
    experiment: Experiment, K: np.ndarray, qpos: np.ndarray, rows: np.ndarray, plants: Sequence[Plant] | None
) -> ChainResults:
    laws = [CartesianComputedTorque(7, kp=K[arm, rows], posture_kp=POSTURE_KP) for arm in range(len(K))]
    return simulate_chain_episodes(
        experiment.scene,
        laws,
        qpos[rows],
        np.tile(experiment.load, (len(rows), 1)),
        experiment.timeline,
        settle_tol=experiment.settle_tol,
        max_joint_speed=MAX_JOINT_SPEED,
        plants=plants,
    )


def run(experiment: Experiment, plants: Sequence[Plant] | None = None) -> Outcome:
    """Simulate and predict every episode (see the module's docstring)."""
    scene = experiment.scene
    predictor = ChainPredictor(scene)
    r = scene.n_arms
    n_var, n_conf = len(experiment.labels), len(experiment.configurations)
    n = n_var * n_conf
    config_of = np.repeat(np.arange(n_conf), n_var)
    variant_of = np.tile(np.arange(n_var), n_conf)
    qpos = holding_qpos(scene, experiment.configurations)[config_of]
    q_star = qpos[:, : scene.nv_arms]
    star = predictor.state(q_star)
    K = np.zeros((r, n, 6, 6))
    n_gains = len(experiment.gains)
    dropped = list(experiment.gains[experiment.reference])
    dropped[experiment.losing] += experiment.drop
    for v in range(n_var):
        gains = experiment.gains[v] if v < n_gains else dropped
        for arm in range(r):
            K[arm, variant_of == v] = gains[arm] * np.eye(6)
    compensated = {
        c: np.flatnonzero(variant_of == n_gains + i) for i, c in enumerate(experiment.compensations)
    }
    for (form, split, at), rows in compensated.items():
        if at == "q_star":
            compensate(K, rows, star.rows(rows), experiment.losing, experiment.drop, form, split)
    loaded = np.sort(
        np.concatenate(
            [rows for (_, _, at), rows in compensated.items() if at == "loaded"] + [np.zeros(0, int)]
        )
    ).astype(np.int64)
    first = np.setdiff1d(np.arange(n), loaded)
    parts = [(first, _simulate(experiment, K, qpos, first, plants))]
    if len(loaded):
        # 'loaded': where the reference tuple settles under the load, from its own episode (at
        # q* where that one failed).
        reference_rows = config_of[loaded] * n_var + experiment.reference
        q_ref = parts[0][1].episodes.q_final[np.searchsorted(first, reference_rows)]
        failed = ~np.isfinite(q_ref).all(axis=1)
        q_ref[failed] = q_star[loaded][failed]
        for (form, split, at), rows in compensated.items():
            if at == "loaded":
                where = np.searchsorted(loaded, rows)
                compensate(
                    K, rows, predictor.state(q_ref[where]), experiment.losing, experiment.drop, form, split
                )
        parts.append((loaded, _simulate(experiment, K, qpos, loaded, plants)))
    results = merge_results(parts, n)

    def compliance6(arm: int, rows: np.ndarray, M: np.ndarray, J: np.ndarray) -> np.ndarray:
        return CartesianComputedTorque(7, kp=K[arm, rows]).pose_compliance(M, J)

    def compliance3(arm: int, rows: np.ndarray, M: np.ndarray, J: np.ndarray) -> np.ndarray:
        return CartesianComputedTorque(7, kp=K[arm, rows]).compliance(M, J)

    load = np.tile(experiment.load, (n, 1))
    predictions = predict_chain_episodes(predictor, results, q_star, load, compliance6, compliance3)
    return Outcome(
        config_of=config_of,
        variant_of=variant_of,
        K=K,
        results=results,
        predictions=predictions,
        max_pole_real=chain_max_pole_real(predictor, star, K),
    )


def stats(values: np.ndarray) -> dict[str, float]:
    """Median, largest, mean and standard deviation of finite values."""
    v = values[np.isfinite(values)]
    if not len(v):
        return {"median": float("nan"), "max": float("nan"), "mean": float("nan"), "std": float("nan")}
    return {
        "median": float(np.median(v)),
        "max": float(v.max()),
        "mean": float(v.mean()),
        "std": float(v.std()),
    }


def summary(experiment: Experiment, outcome: Outcome) -> dict[str, object]:
    """The figures of an experiment over its episodes that settled (``ok``)."""
    e, p = outcome.results.episodes, outcome.predictions
    ok = e.status == 0
    norm = np.linalg.norm
    dev = e.dev_sim
    dev_norm = norm(dev, axis=1)
    n_var = len(experiment.labels)
    ref_dev = dev[outcome.config_of * n_var + experiment.reference]
    restored = norm(dev - ref_dev, axis=1) / norm(ref_dev, axis=1)
    gains_rows = outcome.variant_of < len(experiment.gains)

    def on(values: np.ndarray, rows: np.ndarray | None = None) -> dict[str, float]:
        return stats(values[ok if rows is None else rows & ok])

    variants = {}
    for v, label in enumerate(experiment.labels):
        rows = outcome.variant_of == v
        others = [a for a in range(experiment.scene.n_arms) if a != experiment.losing]
        eig = np.linalg.eigvals(outcome.K[others][:, rows & ok].reshape(-1, 6, 6)).real
        variants[label] = {
            "dev_sim_mm": on(1e3 * dev_norm, rows),
            "restored_rel": on(restored, rows),
            "norm_minus_ref_mm": on(1e3 * (dev_norm - norm(ref_dev, axis=1)), rows),
            "others_kp_eigenvalues": [float(eig.min()), float(eig.max())] if eig.size else [],
        }
    results = outcome.results
    return {
        "configurations": len(experiment.configurations),
        "episodes": len(e.status),
        "ok": int(ok.sum()),
        "status_counts": {str(s): int((e.status == s).sum()) for s in np.unique(e.status)},
        "dev_sim_mm": on(1e3 * dev_norm),
        "err_6d_um": on(1e6 * np.abs(norm(p.dev_pred_6d, axis=1) - dev_norm)),
        "err_6d_vector_um": on(1e6 * norm(p.dev_pred_6d - dev, axis=1)),
        "err_6d_first_order_um": on(1e6 * np.abs(norm(p.dev_pred_6d_first_order, axis=1) - dev_norm)),
        "err_6d_apriori_um": on(1e6 * np.abs(norm(p.dev_pred_6d_apriori, axis=1) - dev_norm)),
        # The paper's measure, over the gain tuples: ‖eq. 22‖ − ‖the tool points' mean‖.
        "err_eq22_mm": on(
            1e3 * (norm(p.dev_pred_eq22, axis=1) - norm(p.dev_sim_tcp_mean, axis=1)), gains_rows
        ),
        "err_6d_tcp_mean_um": on(1e6 * norm(p.dev_pred_6d_tcp_mean - p.dev_sim_tcp_mean, axis=1)),
        "load_share_pred_minus_weld_n": on(np.abs(p.load_share_pred - p.load_share_weld).max(axis=(0, 2))),
        "load_share_torques_minus_weld_n": on(np.abs(p.load_share_sim - p.load_share_weld).max(axis=(0, 2))),
        "arm_1_vertical_share_weld": on(p.load_share_weld[0, :, 2] / experiment.load[2]),
        "weld_residual_nm": on(1e9 * results.weld_final.max(axis=1)),
        "weld_rotation_urad": on(1e6 * results.weld_rotation_final.max(axis=1)),
        "weld_hook_shift_rel": on(p.weld_hook_shift / dev_norm),
        "max_pole_real": on(outcome.max_pole_real),
        "force_s": on(e.force_s),
        "variants": variants,
    }


def exact_check(experiment: Experiment, outcome: Outcome, rows: np.ndarray) -> dict[str, object]:
    """The exact closed-chain equilibrium of episodes ``rows`` against their simulation."""
    scene = experiment.scene
    predictor = ChainPredictor(scene)
    e = outcome.results.episodes
    q_star = holding_qpos(scene, experiment.configurations)[outcome.config_of[rows], : scene.nv_arms]
    star = predictor.state(q_star)
    K = outcome.K

    def law(arm: int, local: np.ndarray) -> CartesianComputedTorque:
        return CartesianComputedTorque(7, kp=K[arm, rows[local[0]]], posture_kp=POSTURE_KP)

    exact = predict_chain_exact(
        scene, law, q_star, star.p_com, star.R_O, np.tile(experiment.load, (len(rows), 1))
    )
    gap = np.linalg.norm(exact.hook[:, :3] - e.dev_sim[rows], axis=1)
    shift = outcome.predictions.weld_hook_shift[rows]
    return {
        "episodes": len(rows),
        "converged": int((exact.before.converged & exact.after.converged).sum()),
        "sim_minus_exact_nm": stats(1e9 * gap),
        "within_weld_shift": bool((gap <= shift).all()),
        "weld_hook_shift_nm": stats(1e9 * shift),
        "share_minus_weld_n": stats(
            np.abs(exact.shares[:, :, :3] - outcome.predictions.load_share_weld[:, rows]).max(axis=(0, 2))
        ),
    }
