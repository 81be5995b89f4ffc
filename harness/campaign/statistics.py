"""Error-profile statistics of a campaign, as in the paper's section IV-B and Fig. 2.

The error is the paper's ‖ε̂‖ - ‖ε_s‖: predicted minus simulated deviation norm [m]. The
statistics pool the episodes of the configurations a controller *kept*: those whose every
episode for that controller ended ``ok`` (the paper kept 767 of 1000 configurations).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.compute as pc

from harness.campaign import store

QUANTILES = {"p05": 5, "q25": 25, "median": 50, "q75": 75, "p95": 95}
# The linear prediction is "good enough" while its relative error against the exact one stays
# within LINEARITY_TOLERANCE for LINEARITY_QUANTILE % of the episodes.
LINEARITY_TOLERANCE = 0.01
LINEARITY_QUANTILE = 95
# The simulated statuses the a-priori flags are compared with, in the report's column order.
SIMULATED_STATUSES = ("ok", "joint_limit", "unstable", "not_settled")


def kept_episodes(episodes: pd.DataFrame) -> pd.Series:
    """Whether each episode counts: it is ``ok`` and so are its configuration's others."""
    ok = episodes["status"] == "ok"
    config_ok = ok.groupby([episodes["controller"], episodes["config_id"]]).transform("all")
    return ok & config_ok


def describe(values: np.ndarray) -> dict[str, float | int]:
    """n, quantiles and IQR of a sample [same unit as values]; NaN statistics when empty."""
    values = values[np.isfinite(values)]
    out: dict[str, float | int] = {"n": len(values)}
    q = np.percentile(values, list(QUANTILES.values())) if len(values) else [np.nan] * len(QUANTILES)
    out.update({name: float(v) for name, v in zip(QUANTILES, q, strict=True)})
    out["iqr"] = out["q75"] - out["q25"]
    return out


def summarize(
    episodes: pd.DataFrame, n_configs: int, reductions: Mapping[str, str] | None = None
) -> dict[str, Any]:
    """Static-phase statistics per controller x axis, online and a priori, and the counts.

    Args:
        episodes: the episodes table, or its compact form, with the :func:`measures` in
            place of the vectors but ``q_final``
            (:func:`harness.campaign.store.read_episodes_compact`).
        n_configs: the configurations sampled.
        reductions: controller -> the campaign's controller whose law it is when none of its
            constraints is active (``Controller.reduces_to``: ``cartesian_qp`` -> ``cartesian_ct``);
            each pair is compared in ``reductions`` (:func:`against_reduction`).
    """
    if "deviation_norm" not in episodes:
        episodes = with_measures(episodes)
    kept = kept_episodes(episodes)
    configs = episodes.groupby("config_id")["status"].agg(lambda s: (s == "self_collision").all())
    summary: dict[str, Any] = {
        "unit": "m",
        "configs": {"sampled": n_configs, "self_collision": int(configs.sum())},
        "controllers": {},
    }
    for controller, group in episodes.groupby("controller", sort=False):
        group_kept = kept[group.index]
        per_config = group_kept.groupby(group["config_id"]).all()
        entry: dict[str, Any] = {
            "kept_configs": int(per_config.sum()),
            "episodes_by_status": {k: int(v) for k, v in group["status"].value_counts().sort_index().items()},
            "axes": {},
        }
        for axis, rows in group[group_kept].groupby("axis", sort=False):
            entry["axes"][axis] = {
                "online": describe(rows["err_online"].to_numpy()),
                "apriori": describe(rows["err_apriori"].to_numpy()),
                "deviation_norm": describe(rows["deviation_norm"].to_numpy()),
            }
            if "err_exact" in rows:
                entry["axes"][axis]["exact"] = describe(rows["err_exact"].to_numpy())
        if "q_pred_gap_rad" in group:
            entry["exact_prediction"] = exact_prediction_summary(group)
        if "limit_any" in group:
            entry["limits"] = limits_summary(group[group_kept])
        summary["controllers"][controller] = entry
    if "linear_relative_error" in episodes:
        summary["linearity"] = linearity(episodes)
    pairs = {
        name: reference
        for name, reference in (reductions or {}).items()
        if {name, reference} <= set(summary["controllers"])
    }
    if "limit_any" in episodes and pairs:
        summary["reductions"] = {
            name: {"reference": reference, **against_reduction(episodes[kept], name, reference)}
            for name, reference in pairs.items()
        }
    return summary


# The predictions compared on episodes that end with a joint at its limit: the paper's
# formula (eq. 8, 13 or 18 at q*), and the limit-aware ones (harness.prediction.limits).
LIMIT_PREDICTIONS = {
    "apriori": "err_apriori",
    "limits": "err_limits",
    "limits_online": "err_limits_online",
    "limits_linear": "err_limits_linear",
}


def limits_summary(kept: pd.DataFrame) -> dict[str, Any]:
    """Joints at their limits in one controller's kept episodes.

    Returns:
        ``episodes`` and ``with_active_limit`` (kept episodes, and those that ended with a
        joint at a limit), ``active_fraction``, ``lock_set_predicted`` (the fraction of the
        latter whose locked joints the a-priori prediction named), ``free`` (error statistics
        of eq. 8/13/18 a priori on the episodes with no joint at a limit) and ``limited``
        (those of every prediction of :data:`LIMIT_PREDICTIONS` on the others), in m; None
        where there is no episode to describe.
    """
    active = kept["limit_any"].to_numpy(dtype=bool)
    limited = kept[active]
    same_set = limited["lock_set_predicted"].to_numpy(dtype=bool)
    return {
        "episodes": len(kept),
        "with_active_limit": int(active.sum()),
        "active_fraction": float(active.mean()) if len(kept) else None,
        "lock_set_predicted": float(np.mean(same_set)) if len(same_set) else None,
        "free": {"apriori": _describe_any(kept.loc[~active, "err_apriori"].to_numpy())},
        "limited": {
            name: _describe_any(limited[column].to_numpy()) for name, column in LIMIT_PREDICTIONS.items()
        },
    }


def _describe_any(values: np.ndarray) -> dict[str, float | int] | None:
    """:func:`describe`, or None for a sample without a finite value (JSON has no NaN)."""
    return describe(values) if np.isfinite(values).any() else None


OTHER_REST_RAD = 1e-3  # [rad]: two rests this far apart in a joint are different equilibria


def against_reduction(kept: pd.DataFrame, name: str, reference: str) -> dict[str, Any]:
    """The a-priori error of controller ``name`` minus that of ``reference``, the law it reduces
    to without an active constraint, on the same episodes (configuration, force), where both
    are kept with no joint at a limit [m]: ``cartesian_qp`` without an active constraint is
    ``cartesian_ct``, but for its regularisation's bias.

    Returns:
        ``episodes``, ``median_abs``, ``p99_abs`` and ``max_abs`` of the difference's absolute
        value [m] (None when no episode), and ``other_rest``: the episodes where the two came
        to rest more than :data:`OTHER_REST_RAD` apart (another equilibrium, in the null space).
    """
    # A boolean mask, not a list: an empty list would select no columns of an empty frame.
    free = kept[~kept["limit_any"].to_numpy(dtype=bool)]
    key = ["config_id", "axis", "force_n"]
    pair = free[free["controller"] == name].merge(
        free[free["controller"] == reference], on=key, suffixes=("_a", "_b")
    )
    gap = np.abs((pair["err_apriori_a"] - pair["err_apriori_b"]).to_numpy())
    finite = np.isfinite(gap)
    rests = store.column_matrix(pair, "q_final_a") - store.column_matrix(pair, "q_final_b")
    apart = np.abs(rests).max(axis=1, initial=0.0)
    stats = {
        name: float(np.percentile(gap[finite], q)) if finite.any() else None
        for name, q in (("median_abs", 50), ("p99_abs", 99), ("max_abs", 100))
    }
    return {"episodes": int(finite.sum()), **stats, "other_rest": int((apart > OTHER_REST_RAD).sum())}


def exact_prediction_summary(episodes: pd.DataFrame) -> dict[str, Any]:
    """How the exact prediction of one controller's episodes went.

    Returns:
        ``predicted`` (episodes not self-colliding), ``predict_failed`` (of those, the
        equilibrium was not found), ``iterations`` (median Newton steps), ``q_agreement_rad``
        (median over ``ok`` episodes of max_i |q_pred_i - q_final_i| [rad]), and the
        ``rotation_error_rad`` (median over ``ok`` episodes of |rot_pred_exact - rot_sim| [rad]).
    """
    predicted = episodes["pred_status"].notna()
    failed = episodes["pred_status"] == "predict_failed"
    ok = (episodes["status"] == "ok") & (episodes["pred_status"] == "ok")
    rows = episodes[ok]
    q_gap = rows["q_pred_gap_rad"].to_numpy()
    rot_gap = rows["rot_pred_gap_rad"].to_numpy()
    return {
        "predicted": int(predicted.sum()),
        "predict_failed": int(failed.sum()),
        "iterations": float(np.median(episodes.loc[predicted, "pred_iterations"]))
        if predicted.any()
        else None,
        "q_agreement_rad": float(np.median(q_gap)) if len(rows) else None,
        "rotation_error_rad": float(np.median(rot_gap)) if len(rows) else None,
    }


# The vector columns the statistics read, besides the measures that :func:`measures` derives
# from the others: the reduction's comparison of two controllers' rests.
VECTORS_READ = ("q_final",)
# The columns :func:`measures` reads.
MEASURED = (
    "dev_sim", "limit_active", "pred_limit_active", "q_pred", "q_final", "rot_pred_exact", "rot_sim",
    "dev_pred_exact", "dev_pred_apriori", "pred_status", "pred_joint_limit", "pred_stable",
)  # fmt: skip


def measures(table: pa.Table) -> dict[str, np.ndarray]:
    """The per-episode figures that the statistics take from an episodes table's vector
    columns, one number or flag per episode, so that a campaign's statistics hold a few values
    per episode, not its vectors (:func:`harness.campaign.store.read_episodes_compact`).

    Returns:
        ``deviation_norm`` (‖dev_sim‖ [m]) and, where the table has the columns they come from:
        ``limit_any`` (a joint ended at its limit), ``lock_set_predicted`` (the a-priori
        prediction locks exactly those joints), ``q_pred_gap_rad`` (max_i |q_pred_i − q_final_i|
        [rad]), ``rot_pred_gap_rad`` (‖rot_pred_exact − rot_sim‖ [rad]) and
        ``linear_relative_error``: ‖ε̂_linear − ε̂_exact‖ / ‖ε̂_exact‖, the paper's a-priori
        formula (eq. 8, 13 or 18 at q*) against the exact a-priori prediction, NaN where there
        is no rest to compare with (not predicted, not converged, outside the joint range, or
        not stable).
    """
    names = set(table.column_names)
    out = {"deviation_norm": np.linalg.norm(store.list_rows(table, "dev_sim")[0], axis=1)}
    if "limit_active" in names:
        measured, measured_valid = store.list_rows(table, "limit_active")
        predicted, predicted_valid = store.list_rows(table, "pred_limit_active")
        out["limit_any"] = measured.any(axis=1) & measured_valid
        out["lock_set_predicted"] = predicted_valid & measured_valid & (predicted == measured).all(axis=1)
    if "q_pred" in names:
        gap = np.abs(store.list_rows(table, "q_pred")[0] - store.list_rows(table, "q_final")[0])
        out["q_pred_gap_rad"] = gap.max(axis=1, initial=0.0)
        rotation = store.list_rows(table, "rot_pred_exact")[0] - store.list_rows(table, "rot_sim")[0]
        out["rot_pred_gap_rad"] = np.linalg.norm(rotation, axis=1)
    if "dev_pred_exact" in names:

        def equal(column: str, value: object) -> np.ndarray:
            return pc.fill_null(pc.equal(table[column], value), False).to_numpy(zero_copy_only=False)

        usable = equal("pred_status", "ok") & equal("pred_joint_limit", False) & equal("pred_stable", True)
        exact, linear = (
            store.list_rows(table, "dev_pred_exact")[0][usable],
            store.list_rows(table, "dev_pred_apriori")[0][usable],
        )
        relative = np.full(table.num_rows, np.nan)
        with np.errstate(invalid="ignore", divide="ignore"):
            relative[usable] = np.linalg.norm(linear - exact, axis=1) / np.linalg.norm(exact, axis=1)
        out["linear_relative_error"] = relative
    return out


def with_measures(episodes: pd.DataFrame) -> pd.DataFrame:
    """A pandas episodes table with its :func:`measures` as columns."""
    columns = [c for c in MEASURED if c in episodes]
    table = pa.Table.from_pandas(episodes[columns], preserve_index=False)
    return episodes.assign(**measures(table))


def linearity(episodes: pd.DataFrame) -> dict[str, Any]:
    """Where the paper's linear a-priori prediction stops being good enough, per controller.

    For every force magnitude |f| of the campaign, the median and the 95th percentile of the
    ``linear_relative_error`` of :func:`measures` over the episodes of that magnitude (every
    configuration, axis and sign a sample; self-colliding configurations and rests outside the joint range or
    unstable left out), and the largest force at which the 95th percentile is within 1 %.

    Returns:
        ``tolerance`` (1 %), ``quantile`` (95), and per controller: ``forces_n`` [N], ``n``,
        ``median``, ``p95`` (relative errors, one per force), ``limit_n``: the largest tested
        force up to which every tested force is within tolerance (None when the smallest is
        not), ``limit_interpolated_n``: where the 95th percentile crosses the tolerance,
        interpolated log-log between the tested forces around it (None when it does not cross
        within them).
    """
    relative = episodes["linear_relative_error"]
    out: dict[str, Any] = {
        "tolerance": LINEARITY_TOLERANCE,
        "quantile": LINEARITY_QUANTILE,
        "controllers": {},
    }
    magnitude = episodes["force_n"].abs()
    for controller, group in episodes.groupby("controller", sort=False):
        forces, counts, medians, p95s = [], [], [], []
        for force in sorted(magnitude[group.index].unique()):
            values = relative[group.index][magnitude[group.index] == force].to_numpy()
            values = values[np.isfinite(values)]
            forces.append(float(force))
            counts.append(len(values))
            medians.append(float(np.median(values)) if len(values) else None)
            p95s.append(float(np.percentile(values, LINEARITY_QUANTILE)) if len(values) else None)
        limit, crossing = _linearity_limit(forces, p95s)
        out["controllers"][controller] = {
            "forces_n": forces,
            "n": counts,
            "median": medians,
            "p95": p95s,
            "limit_n": limit,
            "limit_interpolated_n": crossing,
        }
    return out


def _linearity_limit(forces: list[float], p95s: list[float | None]) -> tuple[float | None, float | None]:
    """(the largest tested force up to which every p95 is within tolerance, the log-log
    interpolated force where p95 first exceeds it)."""
    limit = None
    previous: float | None = None
    for force, p95 in zip(forces, p95s, strict=True):
        if p95 is None or p95 > LINEARITY_TOLERANCE:
            if limit is None or p95 is None or previous is None or previous <= 0:
                return limit, None
            fraction = np.log(LINEARITY_TOLERANCE / previous) / np.log(p95 / previous)
            return limit, float(np.exp(np.log(limit) + fraction * np.log(force / limit)))
        limit, previous = force, p95
    return limit, None


def confusion(episodes: pd.DataFrame, flag: str) -> pd.DataFrame:
    """Counts of an a-priori flag against the simulated status, per controller.

    Args:
        episodes: the episodes table (self-colliding episodes are left out).
        flag: ``pred_joint_limit`` or ``pred_stable``.

    Returns:
        One row per controller and predicted value (``True``, ``False``, ``predict_failed``),
        one column per simulated status of :data:`SIMULATED_STATUSES` (and any other that
        occurs), the counts of episodes.
    """
    rows = episodes[episodes["status"] != "self_collision"]
    predicted = (
        rows[flag].map({True: "True", False: "False"}).where(rows["pred_status"] == "ok", "predict_failed")
    )
    table = pd.crosstab([rows["controller"], predicted.rename(flag)], rows["status"])
    statuses = list(SIMULATED_STATUSES)
    statuses += [s for s in table.columns if s not in statuses]
    return table.reindex(columns=statuses, fill_value=0)


def error_profile(episodes: pd.DataFrame, blocks: Iterable[tuple[np.ndarray, np.ndarray]]) -> pd.DataFrame:
    """Quantiles of the error over kept episodes at each sample time.

    Args:
        episodes: the episodes table.
        blocks: (times (k,) [s], err (n_kept, k) [m]) blocks of the kept episodes' traces,
            rows in ``profile_episode_ids(episodes)`` order (see
            :func:`harness.campaign.store.trace_error_blocks`).

    Returns:
        One row per controller x axis x force sign x time: ``n`` and the quantiles of
        ``QUANTILES`` [m].
    """
    meta = episodes.loc[kept_episodes(episodes), ["episode_id", "controller", "axis", "force_n"]]
    meta = meta.sort_values("episode_id").assign(sign=np.sign(meta["force_n"]).astype(int))
    groups = [
        (key, rows.to_numpy())
        for key, rows in meta.reset_index(drop=True)
        .groupby(["controller", "axis", "sign"], sort=False)
        .groups.items()
    ]
    frames = []
    for times, err in blocks:
        for (controller, axis, sign), rows in groups:
            block = err[rows].astype(np.float64)
            with np.errstate(all="ignore"):
                q = np.nanpercentile(block, list(QUANTILES.values()), axis=0)
            frame = pd.DataFrame({"controller": controller, "axis": axis, "sign": sign, "t": times})
            frame["n"] = np.isfinite(block).sum(axis=0)
            for i, name in enumerate(QUANTILES):
                frame[name] = q[i]
            frames.append(frame)
    columns = ["controller", "axis", "sign", "t", "n", *QUANTILES]
    if not frames:
        return pd.DataFrame(columns=columns)
    profile = pd.concat(frames, ignore_index=True)
    return profile.sort_values(["controller", "axis", "sign", "t"], kind="stable", ignore_index=True)[columns]


def profile_episode_ids(episodes: pd.DataFrame) -> np.ndarray:
    """The sorted ids of the episodes the profile pools (the kept ones)."""
    return np.sort(episodes.loc[kept_episodes(episodes), "episode_id"].to_numpy())
