"""The report's Table I section, for campaigns with explicit configurations and repetitions.

From ``table1.parquet`` and the ``table1`` section of ``summary.json``
(:mod:`harness.campaign.table1`): the Table I analogue in the paper's layout, the paper's own
table beside it, their overall figures side by side, and a figure of the norm error of every
cell against its predicted deviation, simulated and real.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from harness.analysis import figures
from harness.campaign.table1 import paper_table1
from harness.paper import PAPER_FORCES_N, PAPER_OVERALL

_OVERALL_ROWS = (
    ("per-axis error ε̂ − ε, mean ± std", "per_axis_error_mean", "per_axis_error_std"),
    ("norm error ‖ε̂‖ − ‖ε‖, mean ± std", "norm_error_mean", "norm_error_std"),
    ("expected deviation ‖ε̂‖, mean ± std", "expected_norm_mean", "expected_norm_std"),
)


def _mm(value: float, digits: int = 2) -> str:
    return "—" if not np.isfinite(value) else f"{value * 1e3:.{digits}f}".replace("-", "−")


def _cells_table(cells: pd.DataFrame, table: Any) -> str:
    """The paper's layout: a row per configuration and axis, per force ‖ε‖ ± std, ‖ε̂‖, err [mm]."""
    forces = [f for f in PAPER_FORCES_N if f in set(cells["force_n"])] or sorted(set(cells["force_n"]))
    header = ["config", "axis"] + [h for _ in forces for h in ("‖ε‖ ± std", "‖ε̂‖", "err")]
    rows = []
    for (config, axis), group in cells.groupby(["config", "axis"], sort=True):
        row = [str(config), f"f{axis}"]
        by_force = group.set_index("force_n")
        for f in forces:
            if f not in by_force.index:
                row += ["", "", ""]
                continue
            c = by_force.loc[f]
            row += [
                f"{_mm(c['dev_norm_mean'])} ± {_mm(c['dev_norm_std'])}",
                _mm(c["pred_norm"], 1),
                _mm(c["err"], 1),
            ]
        rows.append(row)
    groups = [("", 2)] + [(f"{f:+g} N".replace("-", "−"), 3) for f in forces]
    return table(header, rows, numeric_from=2, groups=groups)


def _overall_table(ours: dict[str, Any], table: Any) -> str:
    fixed = "norm_error_mean_fixed" in ours
    rows = []
    for title, mean, std in _OVERALL_ROWS:
        row = [title, f"{_mm(ours[mean])} ± {_mm(ours[std])} mm"]
        if fixed:
            row.append(f"{_mm(ours[mean + '_fixed'])} ± {_mm(ours[std + '_fixed'])} mm")
        rows.append([*row, f"{_mm(PAPER_OVERALL[mean])} ± {_mm(PAPER_OVERALL[std])} mm"])
    row = ["cells overestimated (‖ε̂‖ > ‖ε‖)", f"{100 * ours['overestimated']:.0f} % of {ours['cells']}"]
    if fixed:
        row.append(f"{100 * ours['overestimated_fixed']:.0f} %")
    rows.append([*row, f"{100 * PAPER_OVERALL['overestimated']:.0f} % of 60"])
    header = ["figure", "this campaign, static"]
    if fixed:
        header.append("read at the end of the shortest step")
    return table([*header, "paper (real Panda)"], rows)


def _error_figure(cells: pd.DataFrame, path: Path) -> None:
    paper = paper_table1()
    with figures.styled():
        fig, ax = figures.plt.subplots(figsize=(6.4, 4.2))
        ax.scatter(
            paper["pred_norm"] * 1e3,
            paper["err"] * 1e3,
            s=22,
            color=figures.APRIORI_COLOR,
            label="paper, real Panda",
        )
        ax.scatter(
            cells["pred_norm"] * 1e3,
            cells["err"] * 1e3,
            s=22,
            color=figures.ONLINE_COLOR,
            label="this campaign",
        )
        ax.axhline(0.0, color="0.5", linewidth=0.8)
        ax.set_xlabel("predicted deviation ‖ε̂‖ (mm)")
        ax.set_ylabel("norm error ‖ε̂‖ − ‖ε‖ (mm)")
        ax.set_title("Table I cells: error against predicted deviation")
        ax.legend(frameon=False)
        figures.save_figure(fig, path)


def table1_section(campaign: Any, report_dir: Path, table: Any) -> str:
    """The HTML section; ``table`` is the report's table builder."""
    cells_all: pd.DataFrame = campaign.table1
    parts = ['<section id="table1"><h2>The paper\'s Table I</h2>']
    parts.append(
        '<p class="note">Each configuration repeated '
        f"{campaign.scenario['sampling'].get('repetitions', 1)} times; ‖ε‖ is the simulated deviation norm "
        "from the rest pose just before the step (the servoing error excluded, as in the paper), mean ± "
        "sample standard deviation over the repetitions that ended <code>ok</code>; ‖ε̂‖ the prediction "
        "with Λ at each repetition's settled configuration, averaged; err = ‖ε̂‖ − mean ‖ε‖. "
        "In mm.</p>"
    )
    overall = campaign.summary.get("table1", {}).get("controllers", {})
    for controller, cells in cells_all.groupby("controller", sort=False):
        parts.append(f"<h3><code>{controller}</code></h3>")
        if controller in overall:
            parts.append(_overall_table(overall[controller], table))
        parts.append(_cells_table(cells, table))
        name = f"table1-errors-{controller}.png"
        _error_figure(cells, report_dir / name)
        parts.append(f'<figure><img src="{name}" alt="Table I errors"></figure>')
    parts.append("<h3>The paper's Table I (real Panda)</h3>")
    parts.append(_cells_table(paper_table1(), table))
    parts.append("</section>")
    return "".join(parts)
