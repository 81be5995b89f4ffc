"""``campaign-report`` on a sweep's directory: how much each imperfection moves the prediction.

From ``sweep.json``, ``sweep.parquet`` and each point's ``summary.json``
(:mod:`harness.campaign.sweep`): for every swept key, a figure of the static online error
‖ε̂‖ − ‖ε_s‖ (median, interquartile band and 95th percentile over the kept episodes, all axes
pooled) against the swept value, one line per controller; the table of every point; and, for
points with explicit configurations, their Table I overall figures beside the paper's.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from harness.analysis import figures
from harness.analysis.html_page import escape, html_table
from harness.campaign import schemas, store
from harness.campaign.sweep import SWEEP_MANIFEST, SWEEP_TABLE
from harness.errors import HarnessError, OutputError
from harness.paper import PAPER_OVERALL

_COLORS = ("#1f4e9c", "#d9730d", "#2e8b57", "#8e44ad", "#b03a2e")


class SweepReportError(HarnessError):
    """A sweep directory the report cannot use, the file named."""


def sweep_figure(table: pd.DataFrame, entry: str, path: Path) -> None:
    """The static error against the values of one sweep key, a line per controller."""
    rows = table[table["entry"] == entry].sort_values("order")
    labels = list(dict.fromkeys(rows["label"]))
    x = {label: i for i, label in enumerate(labels)}
    with figures.styled():
        fig, ax = figures.plt.subplots(figsize=(6.8, 4.2))
        for k, (controller, group) in enumerate(rows.groupby("controller", sort=False)):
            color = _COLORS[k % len(_COLORS)]
            xs = np.array([x[label] for label in group["label"]], dtype=float) + (k - 1) * 0.06
            ax.fill_between(xs, group["q25"], group["q75"], color=color, alpha=0.2, linewidth=0)
            ax.plot(xs, group["median"], "o-", color=color, label=f"{controller}: median, IQR")
            ax.plot(xs, group["p95"], ":", marker=".", color=color, label=f"{controller}: 95th percentile")
        ax.set_xticks(range(len(labels)), labels)
        ax.set_xlabel(entry)
        ax.set_yscale("symlog", linthresh=1e-9)
        ax.yaxis.set_major_formatter(figures.FuncFormatter(lambda v, _: figures.si_length(v)))
        ax.set_ylabel("static error ‖ε̂‖ − ‖ε_s‖")
        ax.set_title(f"Sweep of {entry}")
        ax.legend(frameon=False, fontsize=8, ncol=2)
        figures.save_figure(fig, path)


def _table1_rows(out_dir: Path, manifest: dict[str, Any]) -> list[list[str]]:
    rows = []
    for point in manifest["points"]:
        try:
            summary = store.read_json(out_dir / point["name"] / store.SUMMARY)
        except (OSError, ValueError):
            continue
        for controller, f in summary.get("table1", {}).get("controllers", {}).items():
            rows.append(
                [
                    f"<code>{escape(point['name'])}</code>",
                    f"<code>{escape(controller)}</code>",
                    _pm(f["per_axis_error_mean"], f["per_axis_error_std"]),
                    _pm(f["norm_error_mean"], f["norm_error_std"]),
                    _pm(f["expected_norm_mean"], f["expected_norm_std"]),
                    f"{100 * f['overestimated']:.0f} %",
                ]
            )
    if rows:
        p = PAPER_OVERALL
        rows.append(
            [
                "<i>paper, real Panda</i>",
                "<code>cartesian_ct</code>",
                _pm(p["per_axis_error_mean"], p["per_axis_error_std"]),
                _pm(p["norm_error_mean"], p["norm_error_std"]),
                _pm(p["expected_norm_mean"], p["expected_norm_std"]),
                f"{100 * p['overestimated']:.0f} %",
            ]
        )
    return rows


def _pm(mean: float, std: float) -> str:
    return f"{mean * 1e3:.2f} ± {std * 1e3:.2f} mm".replace("-", "−")


def render_sweep_report(out_dir: Path) -> Path:
    """Write ``out_dir/report/index.html`` for a sweep; its path.

    Raises:
        SweepReportError: the sweep's files are missing or unreadable (not finished).
        DatasetSchemaError: the sweep's table lacks a declared column or holds it with another type.
        OutputError: the report cannot be written.
    """
    manifest = store.read_json_object(out_dir / SWEEP_MANIFEST, SweepReportError, "a sweep's manifest")
    if not manifest.get("complete") or not (out_dir / SWEEP_TABLE).exists():
        raise SweepReportError(f"{out_dir / SWEEP_TABLE}: no such file; is {out_dir} a finished sweep?")
    schemas.check_file(out_dir / SWEEP_TABLE, schemas.sweep_schema())
    try:
        table = pd.read_parquet(out_dir / SWEEP_TABLE)
    except (OSError, ValueError) as exc:
        raise SweepReportError(f"{out_dir / SWEEP_TABLE}: cannot be read ({exc})") from None
    report_dir = out_dir / "report"
    try:
        report_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"cannot write the report to {report_dir}: {exc.strerror or exc}") from None
    scenario = manifest["scenario"]
    sections = []
    for i, entry in enumerate(dict.fromkeys(table["entry"])):
        name = f"sweep-{i}.png"
        sweep_figure(table, entry, report_dir / name)
        sections.append(
            f'<h3><code>{escape(entry)}</code></h3><figure><img src="{name}" alt="{escape(entry)}"></figure>'
        )
    rows = [
        [
            f"<code>{escape(r.point)}</code>",
            f"<code>{escape(r.controller)}</code>",
            str(r.kept_configs),
            str(r.n),
            figures.si_length(r.median),
            figures.si_length(r.iqr),
            figures.si_length(r.p95),
            figures.si_length(r.abs_p95),
            figures.si_length(r.dev_median),
        ]
        for r in table.sort_values(["order"]).itertuples()
    ]
    points_table = html_table(
        [
            "point",
            "controller",
            "kept configs",
            "episodes",
            "median",
            "IQR",
            "95 %",
            "|err| 95 %",
            "median ‖ε_s‖",
        ],
        rows,
        numeric_from=2,
    )
    table1 = _table1_rows(out_dir, manifest)
    table1_html = (
        "<h2>Table I overall figures per point</h2>"
        + html_table(
            ["point", "controller", "per-axis error", "norm error", "expected ‖ε̂‖", "overestimated"],
            table1,
            numeric_from=2,
        )
        if table1
        else ""
    )
    base = scenario.get("plant", {})
    page = f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>Sweep {escape(scenario["name"])}</title>
<style>body {{ font-family: system-ui, sans-serif; max-width: 1100px; margin: 2em auto; color: #222; }}
table {{ border-collapse: collapse; font-size: 0.9em; }}
td, th {{ padding: 0.25em 0.6em; border-bottom: 1px solid #ddd; }}
img {{ max-width: 100%; }} code {{ font-size: 0.9em; }}</style></head><body>
<h1>Sweep <code>{escape(scenario["name"])}</code>: how much each imperfection moves the prediction</h1>
<p>{len(manifest["points"])} points, each a campaign in
<code>{escape(out_dir.resolve())}/&lt;point&gt;/</code>
(<code>campaign-report</code> on a point's folder gives its full report); the base plant
<code>{escape(base or "ideal")}</code>; digest <code>{escape(manifest["scenario_digest"][:16])}…</code>;
report written {escape(time.strftime("%Y-%m-%d %H:%M"))}. The static error is ‖ε̂‖ − ‖ε_s‖ with H at the
configuration the robot settled in (the paper's online prediction), over each point's kept episodes,
all axes and signs pooled: the median (line), the interquartile range (band) and the 95th percentile
(dotted), on a symmetric log axis (linear within ±1 nm).</p>
<h2>Static error against each swept key</h2>
{"".join(sections)}
<h2>Every point</h2>
{points_table}
{table1_html}
</body></html>
"""
    index = report_dir / "index.html"
    try:
        index.write_text(page, encoding="utf-8")
    except OSError as exc:
        raise OutputError(f"cannot write {index}: {exc.strerror or exc}") from None
    return index
