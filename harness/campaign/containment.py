"""Do the simulated deviations stay in the predicted polytopes? ``polytopes.parquet`` and the
``polytopes`` section of ``summary.json``, for campaigns whose forces include a box.

For each configuration × controller, from the episodes of the box's forces (its 8 vertices and
the interior ones):

- the a-priori polytope, eq. 19 with H at the commanded q*: its volume, largest deviation and
  vertices (in the order of the box's vertex forces);
- the signed distance of every settled simulated deviation ``dev_sim`` to the a-priori polytope
  and to the online one (H at that episode's settled configuration ``q_final``); a deviation is
  inside when its signed distance is at most ``box_inside_tol`` (1 nm unless the scenario
  says), so that one on a vertex counts as inside;
- for the vertex forces, the distance between each simulated deviation and its predicted
  vertex, online (H(q_final) f) and a priori (H(q*) f);
- the gauge of the deviations in the a-priori polytope: the smallest scale s of the polytope
  (about the origin) that holds them all.

A priori the polytope misses by the change of H over the deviation (millimetres at 20 N for the
computed-torque controllers), so the summary records, per controller over the kept
configurations, the margin that would have held every simulated deviation: as a distance
(``margin_apriori_m``) and as a scale (``margin_apriori_scale``: the polytope scaled by
1 + margin, what ``deviation-polytope --margin`` takes).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pandas as pd
import pyarrow as pa

from harness.campaign import statistics, store
from harness.prediction.compliance import compliance
from harness.prediction.dynamics import PinocchioDynamics
from harness.prediction.polytopes import zonotopes
from harness.robot.model import load_robot
from harness.scenario.model import INTERIOR, VERTEX, Scenario

BOX_AXES = (VERTEX, INTERIOR)


def _signed_distance(P: Any, points: np.ndarray) -> np.ndarray:
    """Signed distances of points (k, p, 3) or (k, 3), NaN where a point is NaN."""
    missing = np.isnan(points).any(axis=-1)
    d = P.signed_distance(np.where(missing[..., None], 0.0, points))
    return np.where(missing, np.nan, d)


def _nanmax(values: np.ndarray, axis: int) -> np.ndarray:
    """Largest non-NaN value along ``axis``, NaN where there is none."""
    filled = np.where(np.isnan(values), -np.inf, values).max(axis=axis)
    return np.where(np.isinf(filled), np.nan, filled)


def polytope_table(scenario: Scenario, q_star: np.ndarray, episodes: pd.DataFrame) -> pd.DataFrame:
    """One row per configuration × controller (see ``results/README.md`` for the columns).

    Args:
        scenario: the campaign, whose forces have a box.
        q_star: the commanded configurations [rad], (n_configs, nv).
        episodes: the episodes table.
    """
    forces = scenario.forces
    box = forces.box()
    steps = forces.steps()
    box_steps = np.array([i for i, (axis, _) in enumerate(steps) if axis in BOX_AXES])
    is_vertex = np.array([steps[i][0] == VERTEX for i in box_steps])
    box_forces = forces.vectors()[box_steps]
    n_configs, n_box = scenario.n_configs, len(box_steps)
    dynamics = PinocchioDynamics(load_robot(scenario.robot))
    kept = statistics.kept_episodes(episodes)
    frames = []
    for spec in scenario.controllers:
        controller = spec.build()
        rows = episodes[(episodes["controller"] == spec.name) & episodes["axis"].isin(BOX_AXES)]
        rows = rows.sort_values("episode_id", kind="stable")
        if len(rows) != n_configs * n_box:
            raise ValueError(f"{spec.name}: {len(rows)} box episodes instead of {n_configs * n_box}")
        ok = (rows["status"] == "ok").to_numpy().reshape(n_configs, n_box)
        dev = store.column_matrix(rows, "dev_sim").reshape(n_configs, n_box, 3)
        dev = np.where(ok[..., None], dev, np.nan)
        q_final = store.column_matrix(rows, "q_final").reshape(n_configs * n_box, -1)

        apriori = zonotopes(compliance(controller, dynamics, q_star), box)
        sd_apriori = _signed_distance(apriori, dev)
        gauge = apriori.gauge(np.where(ok[..., None], dev, 0.0))
        gauge = np.where(ok, gauge, np.nan)
        pred_apriori = np.einsum("kij,bj->kbi", apriori.H, box_forces)
        vertex_error_apriori = np.linalg.norm(dev - pred_apriori, axis=2)

        sd_flat = np.full(n_configs * n_box, np.nan)
        vertex_error_flat = np.full(n_configs * n_box, np.nan)
        flat_ok = np.flatnonzero(ok.reshape(-1))
        if len(flat_ok):
            online = zonotopes(compliance(controller, dynamics, q_final[flat_ok]), box)
            flat_dev = dev.reshape(-1, 3)[flat_ok]
            sd_flat[flat_ok] = online.signed_distance(flat_dev)
            predicted = np.einsum("kij,kj->ki", online.H, box_forces[flat_ok % n_box])
            vertex_error_flat[flat_ok] = np.linalg.norm(flat_dev - predicted, axis=1)
        sd_online = sd_flat.reshape(n_configs, n_box)
        vertex_error_online = vertex_error_flat.reshape(n_configs, n_box)
        vertex_error_online[:, ~is_vertex] = np.nan
        vertex_error_apriori[:, ~is_vertex] = np.nan

        tol = forces.box_inside_tol
        n_ok = ok.sum(axis=1)
        with np.errstate(invalid="ignore"):
            inside_apriori = np.where(n_ok > 0, ((sd_apriori <= tol) & ok).sum(axis=1) / n_ok, np.nan)
            inside_online = np.where(n_ok > 0, ((sd_online <= tol) & ok).sum(axis=1) / n_ok, np.nan)
        config_kept = (
            kept[episodes["controller"] == spec.name]
            .groupby(episodes.loc[episodes["controller"] == spec.name, "config_id"])
            .all()
            .reindex(np.arange(n_configs), fill_value=False)
            .to_numpy()
        )
        norm, _, _ = apriori.max_deviation()
        frames.append(
            pd.DataFrame(
                {
                    "config_id": np.arange(n_configs, dtype=np.int32),
                    "controller": spec.name,
                    "kept": config_kept,
                    "n_episodes": n_ok.astype(np.int32),
                    "volume_apriori": apriori.volume,
                    "max_dev_apriori": norm,
                    "vertices_apriori": list(apriori.vertex_points.reshape(n_configs, -1)),
                    "inside_apriori": inside_apriori,
                    "inside_online": inside_online,
                    "max_signed_distance_apriori": _nanmax(sd_apriori, 1),
                    "max_signed_distance_online": _nanmax(sd_online, 1),
                    "max_vertex_error_online": _nanmax(vertex_error_online, 1),
                    "max_vertex_error_apriori": _nanmax(vertex_error_apriori, 1),
                    "scale_apriori": _nanmax(gauge, 1),
                    "signed_distances_apriori": list(sd_apriori),
                    "signed_distances_online": list(sd_online),
                }
            )
        )
    return pd.concat(frames, ignore_index=True)


def to_arrow(table: pd.DataFrame) -> pa.Table:
    """The table with its vector columns as fixed-size lists of floats."""
    columns: dict[str, Any] = {}
    for name in table.columns:
        if name in ("vertices_apriori", "signed_distances_apriori", "signed_distances_online"):
            columns[name] = store.vectors(np.stack(table[name].to_numpy()))
        elif name == "controller":
            columns[name] = pa.array(table[name].to_numpy(dtype=object), pa.string())
        else:
            columns[name] = pa.array(table[name].to_numpy())
    return pa.table(columns)


def summarize(table: pd.DataFrame, inside_tol: float) -> dict[str, Any]:
    """Containment statistics per controller over the kept configurations [m] (JSON-ready)."""
    out: dict[str, Any] = {"unit": "m", "inside_tol": inside_tol, "controllers": {}}
    for controller, rows in table.groupby("controller", sort=False):
        rows = rows[rows["kept"]]
        sd_a = np.concatenate([np.asarray(v) for v in rows["signed_distances_apriori"]] or [np.zeros(0)])
        sd_o = np.concatenate([np.asarray(v) for v in rows["signed_distances_online"]] or [np.zeros(0)])
        sd_a, sd_o = sd_a[np.isfinite(sd_a)], sd_o[np.isfinite(sd_o)]

        def largest(column: str, rows: pd.DataFrame = rows) -> float | None:
            values = rows[column].to_numpy(dtype=float)
            values = values[np.isfinite(values)]
            return float(values.max()) if len(values) else None

        margin_m = largest("max_signed_distance_apriori")
        scale = largest("scale_apriori")
        out["controllers"][controller] = {
            "kept_configs": len(rows),
            "deviations": len(sd_a),
            "inside_apriori": float((sd_a <= inside_tol).mean()) if len(sd_a) else None,
            "inside_online": float((sd_o <= inside_tol).mean()) if len(sd_o) else None,
            "configs_inside_apriori": float((rows["inside_apriori"] == 1.0).mean()) if len(rows) else None,
            "configs_inside_online": float((rows["inside_online"] == 1.0).mean()) if len(rows) else None,
            "signed_distance_apriori": statistics.describe(sd_a),
            "signed_distance_online": statistics.describe(sd_o),
            "max_signed_distance_apriori": margin_m,
            "max_signed_distance_online": largest("max_signed_distance_online"),
            "max_vertex_error_online": largest("max_vertex_error_online"),
            "max_vertex_error_apriori": largest("max_vertex_error_apriori"),
            "margin_apriori_m": None if margin_m is None else max(margin_m, 0.0),
            "margin_apriori_scale": None if scale is None else max(scale - 1.0, 0.0),
            # Per configuration, over the kept ones: the distance and the scale each needed.
            "margin_apriori_m_by_config": statistics.describe(
                np.maximum(rows["max_signed_distance_apriori"].to_numpy(dtype=float), 0.0)
            ),
            "margin_apriori_scale_by_config": statistics.describe(
                np.maximum(rows["scale_apriori"].to_numpy(dtype=float) - 1.0, 0.0)
            ),
        }
    return out
