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
from harness.paper import PAPER_FORCES_N, PAPER_OVERALL, PAPER_TABLE1_MM

TABLE1 = store.TABLE1
TABLE1_COLUMNS = ("config", "axis", "force_n", "dev_norm_mean", "dev_norm_std", "pred_norm", "err")


def paper_table1() -> pd.DataFrame:
    """The paper's Table I in the columns of ``table1.parquet`` [m]."""
    rows = []
    for line in PAPER_TABLE1_MM.strip().splitlines():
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
