"""The report's section on deviation polytopes, for campaigns whose forces include a box.

From ``polytopes.parquet`` and the ``polytopes`` section of ``summary.json``
(:mod:`harness.campaign.containment`): the containment statistics per controller, a priori
and online; the distribution of the signed distances in mm on a log scale; and one predicted
polytope with the simulated deviations in it.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from harness.analysis import figures
from harness.analysis.html_page import escape, html_table
from harness.analysis.polytope_figures import Panel, polytope_grid_figure, signed_distance_figure
from harness.campaign import store
from harness.numerics.box import Box
from harness.prediction.polytopes import zonotopes


def _percent(value: float | None) -> str:
    return "—" if value is None else f"{100 * value:.1f} %"


def _length(value: float | None) -> str:
    return "—" if value is None else figures.si_length(value)


def _example_config(table: Any, controllers: list[str]) -> int | None:
    """A configuration every controller kept (the first), else one the most kept."""
    kept = table[table["kept"]].groupby("config_id")["controller"].nunique()
    if kept.empty:
        return None
    best = kept[kept == kept.max()]
    return int(best.index[0])


def _predicted_panels(campaign: Any, config_id: int) -> list[Panel]:
    forces = campaign.scenario["forces"]
    box = Box.symmetric(forces["box_n"])
    B = box.vertices()
    panels = []
    for controller in campaign.controllers:
        row = campaign.polytopes[
            (campaign.polytopes["controller"] == controller) & (campaign.polytopes["config_id"] == config_id)
        ]
        if row.empty:
            continue
        V = np.asarray(row["vertices_apriori"].iloc[0], dtype=float).reshape(8, 3)
        H = np.linalg.lstsq(B, V, rcond=None)[0].T  # the vertices are H times the box's
        sim = campaign.box_deviations
        sim = sim[(sim["controller"] == controller) & (sim["config_id"] == config_id)]
        vertex = store.column_matrix(sim[sim["axis"] == "vertex"], "dev_sim").reshape(-1, 3)
        interior = store.column_matrix(sim[sim["axis"] == "interior"], "dev_sim").reshape(-1, 3)
        points = np.vstack([vertex, interior])
        labels = (
            ("simulated, vertex forces", slice(0, len(vertex))),
            ("simulated, interior forces", slice(len(vertex), None)),
        )
        kept = "kept" if bool(row["kept"].iloc[0]) else "not kept"
        panels.append(
            Panel(zonotopes(H, box), 0, f"{controller} ({kept})", points=points, point_labels=labels)
        )
    return panels


def polytope_section(campaign: Any, report_dir: Path) -> str:
    """The HTML section, its two figures written into ``report_dir``."""
    section = campaign.summary["polytopes"]
    tol = float(section["inside_tol"])
    stats = section["controllers"]
    rows = []
    for controller in campaign.controllers:
        entry = stats.get(controller)
        if entry is None:
            continue
        a, o = entry["signed_distance_apriori"], entry["signed_distance_online"]
        rows.append(
            [
                f"<code>{escape(controller)}</code>",
                str(entry["kept_configs"]),
                str(entry["deviations"]),
                _percent(entry["inside_apriori"]),
                _percent(entry["inside_online"]),
                _percent(entry["configs_inside_apriori"]),
                _percent(entry["configs_inside_online"]),
                _length(a["median"]),
                _length(a["p95"]),
                _length(entry["max_signed_distance_apriori"]),
                _length(o["median"]),
                _length(o["p95"]),
                _length(entry["max_signed_distance_online"]),
                _length(entry["max_vertex_error_apriori"]),
                _length(entry["max_vertex_error_online"]),
                f"{entry['margin_apriori_scale']:.3g}" if entry["margin_apriori_scale"] is not None else "—",
            ]
        )
    header = [
        "controller",
        "kept configs",
        "deviations",
        "a priori",
        "online",
        "a priori",
        "online",
        "median",
        "95 %",
        "max",
        "median",
        "95 %",
        "max",
        "a priori",
        "online",
        "margin (scale)",
    ]
    groups = [
        ("", 3),
        ("deviations inside", 2),
        ("configurations wholly inside", 2),
        ("signed distance, a priori", 3),
        ("signed distance, online", 3),
        ("largest vertex error", 2),
        ("", 1),
    ]
    distances = {}
    table = campaign.polytopes
    for controller in campaign.controllers:
        rows_c = table[(table["controller"] == controller) & table["kept"]]
        distances[controller] = {
            kind: np.concatenate(
                [np.asarray(v, dtype=float) for v in rows_c[f"signed_distances_{kind}"]] or [np.zeros(0)]
            )
            for kind in ("apriori", "online")
        }
    dist_name = "polytope-signed-distance.png"
    signed_distance_figure(distances, tol, report_dir / dist_name)
    example = _example_config(table, campaign.controllers)
    figure = ""
    if example is not None:
        name = "polytope-example.png"
        panels = _predicted_panels(campaign, example)
        polytope_grid_figure(
            [panels], report_dir / name, suptitle=f"configuration {example}: a-priori polytopes"
        )
        figure = (
            f'<figure><img src="{name}" alt="a predicted polytope with the simulated deviations">'
            f"<figcaption>Configuration {example}: the a-priori deviation polytope of each controller (H at "
            "q*, blue, its largest deviation in red) with the settled simulated deviations of the box's "
            "vertex forces (orange) and interior forces (green). Axes in metres.</figcaption></figure>"
        )
    box = campaign.scenario["forces"]["box_n"]
    return (
        '<section id="polytopes"><h2>Deviation polytopes (eq. 19) against the simulation</h2>'
        f"<p>Forces within the box ±[{', '.join(f'{v:g}' for v in box)}] N map onto the deviation polytope "
        "P = {H f}. For every kept configuration, each settled simulated deviation is compared with the "
        "polytope predicted <b>a priori</b> (H at the commanded q*, what one knows before the push) and "
        "<b>online</b> (H at the configuration that episode settled in). A deviation is inside when its "
        f"signed distance (negative inside) is at most {figures.si_length(tol)}. The vertex error is the "
        "distance between the deviation under a vertex force and its predicted vertex.</p>"
        + html_table(header, rows, numeric_from=1, groups=groups)
        + "<p>Reading it: online, eq. 13 and eq. 18 are exact statements about the static equilibrium, so "
        "the vertex forces land on the online polytope's vertices (nanometres: settling and round-off) and "
        "nothing lies outside. Eq. 8 (<code>joint_ct</code>) linearises the forward kinematics, so even "
        "online its vertices miss by the second-order term. <b>A priori the polytope misses by the change "
        "of H over the deviation</b>: millimetres at 20 N for the computed-torque controllers, whose "
        "compliance depends on the configuration; <code>jacobian_transpose</code>'s does not, and its "
        "a-priori polytope is exact. What to do about it: inflate the a-priori polytope. The last column, "
        "<code>margin_apriori_scale</code> in <code>summary.json</code>, is the smallest m such that the "
        "a-priori polytope scaled by 1 + m about the origin holds every simulated deviation of the kept "
        "configurations (<code>margin_apriori_m</code> gives it as a distance); "
        "<code>deviation-polytope --margin m</code> fits gains or admissible forces with it. At stiffer "
        "gains the deviation and the change of H both shrink, so a margin measured at these gains is "
        "conservative there.</p>"
        + f'<figure><img src="{dist_name}" alt="signed distances"><figcaption>Signed distances of the '
        "simulated deviations to their polytopes over the kept configurations, in mm on a log axis: filled "
        "bars for deviations outside (positive distance beyond the tolerance), dashed outlines for the depth "
        "of those inside (minus the distance); the dotted line is the inside tolerance.</figcaption></figure>"
        + figure
        + "</section>"
    )
