"""The paper's Table I (section VI-A): deviations of repeated force steps on the real Panda.

The real-robot protocol (section V-B) runs four configurations at the corners of an ISO 9283
test cube, five force magnitudes (40, 25, 10, −10, −25 N) along x, y and z, ten repetitions of
each. Its Table I gives, per configuration, axis and magnitude, the mean and standard deviation
over the repetitions of the measured deviation norm ‖ε‖ (from the rest pose just before the
step), the predicted norm ‖ε̂‖ (Λ at the actual configuration) and their difference. Its
overall figures (section VI-A) are reproduced here from its cells: the norm error 2.35 ± 1.67 mm
and the expected deviation 12.21 ± 6.97 mm are the mean ± standard deviation (population, ddof
0) of the table's 60 ``err`` and ‖ε̂‖ cells, and "95 % overestimated" is the share of cells
with a positive error (57 of 60); its per-axis error, 0.14 ± 2.12 mm, needs the per-episode
data, and is read here as the components of ε̂ − ε of every episode, the three axes pooled.

:func:`table1_frame` builds the same table from a campaign with explicit configurations and
repetitions (``scenarios/paper-table1.toml``); :func:`overall` its overall figures.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pandas as pd

from harness.analysis import statistics
from harness.campaign import store

TABLE1 = store.TABLE1
TABLE1_COLUMNS = ("config", "axis", "force_n", "dev_norm_mean", "dev_norm_std", "pred_norm", "err")
PAPER_FORCES_N = (40.0, 25.0, 10.0, -10.0, -25.0)

# The paper's Table I [mm], as printed: per configuration and axis, for each force of
# PAPER_FORCES_N in turn, ‖ε‖ mean, ‖ε‖ std, ‖ε̂‖ and err.
_PAPER_TEXT_MM = """
1 x 24.94 0.11 27.6  2.7 15.18 0.13 17.4  2.2 6.06 0.10 7.1  1.0 5.25 0.09 7.1 1.8 15.40 0.16 17.8 2.4
1 y 24.09 0.06 25.5  1.4 14.27 0.07 15.9  1.6 4.86 0.09 6.3  1.5 3.50 0.04 6.3 2.8 11.03 0.11 15.6 4.6
1 z  7.22 0.08  8.3  1.0  4.60 0.07  5.3  0.7 1.56 0.03 2.1  0.6 0.65 0.05 2.2 1.6  3.25 0.06  5.6 2.4
2 x 24.90 0.07 27.7  2.8 14.43 0.07 17.2  2.8 5.47 0.08 6.8  1.4 4.93 0.07 6.8 1.8 13.90 0.13 16.8 2.8
2 y 22.44 0.10 21.7 -0.8 14.25 0.07 13.7 -0.6 5.78 0.08 5.5 -0.3 4.46 0.10 5.6 1.1 12.56 0.11 14.2 1.6
2 z 18.35 0.13 22.6  4.3 10.34 0.11 14.4  4.0 3.72 0.04 5.8  2.1 5.32 0.14 6.0 0.7 14.00 0.15 15.1 1.1
3 x 18.30 0.04 20.8  2.5 11.02 0.02 13.3  2.3 4.38 0.05 5.4  1.0 2.16 0.06 5.5 3.4  8.31 0.08 14.0 5.7
3 y 15.80 0.08 19.6  3.8  9.09 0.05 12.1  3.0 2.87 0.05 4.8  1.9 2.71 0.04 4.7 2.0  8.08 0.05 11.5 3.5
3 z 17.68 0.08 24.6  7.0  9.56 0.07 15.2  5.7 3.35 0.03 6.0  2.7 4.50 0.09 6.0 1.5 13.29 0.04 14.7 1.4
4 x 20.12 0.07 21.0  0.9 12.72 0.05 13.3  0.6 5.10 0.13 5.4  0.3 1.16 0.04 5.5 4.3  7.36 0.13 13.7 6.4
4 y 16.38 0.14 17.5  1.2 10.30 0.19 11.0  0.7 3.79 0.11 4.5  0.7 1.71 0.09 4.5 2.8  6.98 0.19 11.3 4.3
4 z 22.51 0.12 27.9  5.4 12.68 0.03 17.5  4.8 4.51 0.04 7.0  2.5 4.25 0.08 7.0 2.7 14.20 0.06 17.4 3.2
"""
# The paper's overall figures (section VI-A) [m and fraction].
PAPER_OVERALL = {
    "per_axis_error_mean": 0.14e-3,
    "per_axis_error_std": 2.12e-3,
    "norm_error_mean": 2.35e-3,
    "norm_error_std": 1.67e-3,
    "expected_norm_mean": 12.21e-3,
    "expected_norm_std": 6.97e-3,
    "overestimated": 0.95,
}


def paper_table1() -> pd.DataFrame:
    """The paper's Table I in the columns of ``table1.parquet`` [m]."""
    rows = []
    for line in _PAPER_TEXT_MM.strip().splitlines():
        config, axis, *numbers = line.split()
        for k, force in enumerate(PAPER_FORCES_N):
            dev, std, pred, err = (float(v) * 1e-3 for v in numbers[4 * k : 4 * k + 4])
            rows.append(
                {
                    "config": int(config),
                    "axis": axis,
                    "force_n": force,
                    "dev_norm_mean": dev,
                    "dev_norm_std": std,
                    "pred_norm": pred,
                    "err": err,
                }
            )
    return pd.DataFrame(rows, columns=list(TABLE1_COLUMNS))


def table1_frame(episodes: pd.DataFrame, repetitions: int) -> pd.DataFrame:
    """The Table I analogue of a campaign with explicit configurations, each repeated.

    One row per controller, configuration (``config``, 1-based: configuration id //
    ``repetitions`` + 1), axis and force, over the repetitions that ended ``ok``: ``n`` (their
    number), ``dev_norm_mean`` and ``dev_norm_std`` (mean and sample standard deviation, ddof 1,
    of the measured ‖ε‖), ``pred_norm`` (mean ‖ε̂‖, the online prediction, H at each
    repetition's settled configuration), ``pred_norm_std``, and ``err`` = ``pred_norm`` −
    ``dev_norm_mean`` [m]; and the same read at the end of the shortest force phase (the paper's
    fixed 2 s step, settled or not), ``dev_fixed_norm_mean``, ``pred_fixed_norm`` (H at the
    configuration then) and ``err_fixed``. Cells with no ``ok`` repetition have NaN figures.
    """
    frame = episodes[episodes["axis"].isin(("x", "y", "z"))]
    ok = frame["status"] == "ok"
    dev = _norms(frame, "dev_sim")
    pred = _norms(frame, "dev_pred_online")
    fixed = _norms(frame, "dev_fixed")
    pred_fixed = _norms(frame, "dev_pred_fixed")
    data = pd.DataFrame(
        {
            "controller": frame["controller"].to_numpy(),
            "config": frame["config_id"].to_numpy() // repetitions + 1,
            "axis": frame["axis"].to_numpy(),
            "force_n": frame["force_n"].to_numpy(),
            "dev": np.where(ok, dev, np.nan),
            "pred": np.where(ok, pred, np.nan),
            "fixed": np.where(ok, fixed, np.nan),
            "pred_fixed": np.where(ok, pred_fixed, np.nan),
        }
    )
    grouped = data.groupby(["controller", "config", "axis", "force_n"], sort=False)
    rows = grouped.agg(
        n=("dev", "count"),
        dev_norm_mean=("dev", "mean"),
        dev_norm_std=("dev", lambda v: float(np.std(v.dropna(), ddof=1)) if v.count() > 1 else 0.0),
        pred_norm=("pred", "mean"),
        pred_norm_std=("pred", lambda v: float(np.std(v.dropna(), ddof=1)) if v.count() > 1 else 0.0),
        dev_fixed_norm_mean=("fixed", "mean"),
        pred_fixed_norm=("pred_fixed", "mean"),
    ).reset_index()
    rows["err"] = rows["pred_norm"] - rows["dev_norm_mean"]
    rows["err_fixed"] = rows["pred_fixed_norm"] - rows["dev_fixed_norm_mean"]
    rows["n"] = rows["n"].astype(np.int64)
    rows["config"] = rows["config"].astype(np.int64)
    order = {f: i for i, f in enumerate(PAPER_FORCES_N)}
    rows["_order"] = rows["force_n"].map(lambda f: order.get(f, len(order) + abs(f)))
    rows = rows.sort_values(["controller", "config", "axis", "_order"], kind="stable").drop(columns="_order")
    columns = [
        "controller",
        *TABLE1_COLUMNS[:3],
        "n",
        *TABLE1_COLUMNS[3:6],
        "pred_norm_std",
        "err",
        "dev_fixed_norm_mean",
        "pred_fixed_norm",
        "err_fixed",
    ]
    return rows[columns].reset_index(drop=True)


def _norms(frame: pd.DataFrame, column: str) -> np.ndarray:
    """Row norms of a vector column, NaN where the column is missing (older campaigns)."""
    if column not in frame or not len(frame):
        return np.full(len(frame), np.nan)
    return np.linalg.norm(store.column_matrix(frame, column), axis=1)


def overall_figures(cells: pd.DataFrame, per_axis_error: np.ndarray) -> dict[str, float]:
    """The paper's overall figures of a Table I [m and fraction], from its cells and the
    episodes' per-axis errors (components of ε̂ − ε) [m]; standard deviations with ddof 0."""
    err = cells["err"].to_numpy(dtype=float)
    pred = cells["pred_norm"].to_numpy(dtype=float)
    err, pred = err[np.isfinite(err)], pred[np.isfinite(pred)]
    axis_err = per_axis_error[np.isfinite(per_axis_error)]

    def stat(values: np.ndarray, kind: str) -> float:
        if not len(values):
            return float("nan")
        return float(values.mean() if kind == "mean" else values.std())

    return {
        "per_axis_error_mean": stat(axis_err, "mean"),
        "per_axis_error_std": stat(axis_err, "std"),
        "norm_error_mean": stat(err, "mean"),
        "norm_error_std": stat(err, "std"),
        "expected_norm_mean": stat(pred, "mean"),
        "expected_norm_std": stat(pred, "std"),
        "overestimated": float((err > 0).mean()) if len(err) else float("nan"),
        "cells": len(err),
    }


def overall(rows: pd.DataFrame, episodes: pd.DataFrame) -> dict[str, Any]:
    """Per controller, the overall figures of its Table I analogue (:func:`overall_figures`),
    the per-axis errors over its ``ok`` axis episodes; and the paper's."""
    out: dict[str, Any] = {"unit": "m", "paper": dict(PAPER_OVERALL), "controllers": {}}
    for controller, cells in rows.groupby("controller", sort=False):
        mine = episodes[
            (episodes["controller"] == controller)
            & (episodes["status"] == "ok")
            & episodes["axis"].isin(("x", "y", "z"))
        ]
        if len(mine):
            diff = store.column_matrix(mine, "dev_pred_online") - store.column_matrix(mine, "dev_sim")
        else:
            diff = np.zeros((0, 3))
        figures = overall_figures(cells, diff.reshape(-1))
        if "dev_fixed" in mine and len(mine):
            diff_fixed = store.column_matrix(mine, "dev_pred_fixed") - store.column_matrix(mine, "dev_fixed")
            fixed_cells = cells.assign(err=cells["err_fixed"], pred_norm=cells["pred_fixed_norm"])
            fixed = overall_figures(fixed_cells, diff_fixed.reshape(-1))
            figures.update({f"{k}_fixed": v for k, v in fixed.items() if k != "cells"})
        figures["episodes_ok"] = len(mine)
        figures["episodes"] = int((episodes["controller"] == controller).sum())
        figures["kept_configs"] = int(
            statistics.kept_episodes(episodes[episodes["controller"] == controller])
            .groupby(episodes["config_id"])
            .all()
            .sum()
        )
        out["controllers"][controller] = figures
    return out
