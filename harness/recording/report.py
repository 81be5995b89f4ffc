"""The report of a recording: ``campaign-report DIR`` on ``validate-recording``'s output.

It writes ``DIR/report/index.html`` and its PNG figures, a page that opens offline, with the
recording (files and their digests, streams and rates, robot, controller, segmentation), the
force over time with every step found and its status, one row per step (force, measured and
predicted deviations, errors, noise, the twin's), the static error statistics over the ``ok``
steps (online, a priori, exact), measured against predicted deviations, the twin's, and the
paper's Table I section when the steps group into its cells.
"""

from __future__ import annotations

import time
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import pandas as pd

from harness.analysis import figures
from harness.analysis.figures import si_length
from harness.analysis.html_page import PAGE_CSS, escape, html_table
from harness.analysis.report.table1_sections import table1_section
from harness.campaign import dataset_schemas, store
from harness.errors import HarnessError, OutputError
from harness.recording.segmentation import SEGMENTATION

STATUS_COLORS = {"ok": "#2e8b57", "too_short": "#d9730d", "not_settled": "#c0392b", "saturated": "#8e44ad"}


class RecordingReportError(HarnessError):
    """A recording's output directory the report cannot use; the message names the file."""


def _length(value: float) -> str:
    return "—" if not np.isfinite(value) else si_length(float(value), 3)


def _value(value: Any) -> str:
    """A setting for the page: lists as runs of equal values (``500 ×6``), numbers with %g."""
    if isinstance(value, list):
        runs: list[list[Any]] = []
        for v in value:
            if runs and runs[-1][0] == v:
                runs[-1][1] += 1
            else:
                runs.append([v, 1])
        return ", ".join(f"{_value(v)}" + (f" ×{n}" if n > 1 else "") for v, n in runs)
    if isinstance(value, float):
        return f"{value:.4g}"
    return escape(value)


def _settings(table: dict[str, Any]) -> str:
    """``key = value; ...`` of a settings table."""
    return "; ".join(f"{escape(k)} = {_value(v)}" for k, v in table.items() if v is not None)


def _read(out_dir: Path) -> tuple[dict[str, Any], dict[str, Any], pd.DataFrame]:
    try:
        manifest = store.read_json_object(
            out_dir / store.MANIFEST, RecordingReportError, "a recording's manifest"
        )
        summary = store.read_json_object(
            out_dir / store.SUMMARY, RecordingReportError, "a recording's summary"
        )
        dataset_schemas.check(out_dir, dataset_schemas.recording(out_dir, manifest))
        episodes = store.read_episodes(out_dir)
    except (OSError, ValueError, KeyError) as exc:
        raise RecordingReportError(f"{out_dir}: cannot be read as a recording's output ({exc})") from None
    for key in ("steps", "controllers"):
        if key not in summary:
            raise RecordingReportError(f"{out_dir / store.SUMMARY}: missing key '{key}'")
    return manifest, summary, episodes


def _recording_section(manifest: dict[str, Any], summary: dict[str, Any]) -> str:
    s = manifest["scenario"]
    rec = manifest.get("recording", {})
    steps = summary["steps"]
    rows = [
        ["recording", f"<code>{escape(rec.get('toml'))}</code>"],
        [
            "files",
            "<br>".join(
                f"<code>{escape(f)}</code> sha256 {escape(d[:12])}…" for f, d in rec.get("files", {}).items()
            ),
        ],
        [
            "streams",
            ", ".join(f"{escape(k)} {v:.4g} Hz" for k, v in rec.get("rates_hz", {}).items())
            + f"; span {rec.get('span_s', [0, 0])[1] - rec.get('span_s', [0, 0])[0]:.1f} s",
        ],
        [
            "robot",
            f"{escape(s['robot'].get('model') or s['robot'].get('urdf'))}, "
            f"tool point <code>{escape(s['robot']['tcp_frame'])}</code>",
        ],
        [
            "controller",
            "; ".join(f"<code>{escape(c)}</code>: {_settings(g)}" for c, g in s["controllers"].items()),
        ],
        ["sensor frame", _settings(s["wrench_frame"])],
        ["segmentation", _settings(s["segmentation"])],
        [
            "steps found",
            f"{steps['found']}: " + ", ".join(f"{escape(k)} {v}" for k, v in steps["by_status"].items()),
        ],
    ]
    if "dev_se_median_m" in steps:
        rows.append(
            [
                "noise",
                f"standard error of the measured deviations: median {_length(steps['dev_se_median_m'])}, "
                f"largest {_length(steps['dev_se_max_m'])} "
                f"(median deviation {_length(steps['deviation_median_m'])})",
            ]
        )
    if "replay_plant" in s:
        rows.append(["twin's plant", _settings(s["replay_plant"]) or "ideal"])
    return (
        '<section id="recording"><h2>The recording</h2>'
        + html_table(["", ""], rows, numeric_from=9)
        + "</section>"
    )


def _segmentation_section(out_dir: Path, episodes: pd.DataFrame, report_dir: Path) -> str:
    path = out_dir / SEGMENTATION
    if not path.exists():
        return ""
    frame = pd.read_parquet(path)
    with figures.plt.rc_context({"font.size": 9}):
        fig, ax = figures.plt.subplots(figsize=(9.0, 2.8))
        ax.plot(frame["t"], frame["departure_n"], color="0.3", linewidth=0.6)
        for row in episodes.itertuples():
            ax.axvspan(
                row.t_onset,
                row.t_release,
                color=STATUS_COLORS.get(row.status, "0.5"),
                alpha=0.25,
                linewidth=0,
            )
        ax.set_xlabel("time (s)")
        ax.set_ylabel("‖f − f_rest‖ (N)")
        ax.set_ylim(bottom=0.0, top=float(frame["departure_n"].max()) * 1.4)
        ax.set_title("Force departure from its resting level; steps found, coloured by status")
        handles = [figures.plt.Rectangle((0, 0), 1, 1, color=c, alpha=0.4) for c in STATUS_COLORS.values()]
        ax.legend(handles, list(STATUS_COLORS), frameon=False, ncol=4, loc="upper right")
        fig.tight_layout()
        fig.savefig(report_dir / "segmentation.png", dpi=110)
        figures.plt.close(fig)
    return (
        '<section id="segmentation"><h2>Steps found</h2>'
        '<figure><img src="segmentation.png" alt="segmentation"></figure></section>'
    )


def _steps_section(episodes: pd.DataFrame) -> str:
    twin = "dev_twin" in episodes
    header = [
        "step",
        "t onset (s)",
        "config",
        "axis",
        "nominal (N)",
        "force (N)",
        "‖ε‖",
        "noise (se)",
        "‖ε̂‖ online",
        "a priori",
        "exact",
        "err online",
        "status",
    ]
    if twin:
        header += ["‖ε_twin‖", "twin status"]
    rows = []
    for row in episodes.itertuples():
        dev = float(np.linalg.norm(row.dev_sim))
        cells = [
            str(row.episode_id),
            f"{row.t_onset:.2f}",
            str(row.config_id + 1),
            escape(row.axis),
            f"{row.nominal_n:+g}",
            ", ".join(f"{v:.2f}" for v in row.force),
            _length(dev),
            _length(row.dev_se),
            _length(float(np.linalg.norm(row.dev_pred_online))),
            _length(float(np.linalg.norm(row.dev_pred_apriori))),
            _length(float(np.linalg.norm(row.dev_pred_exact))),
            _length(row.err_online),
            escape(row.status),
        ]
        if twin:
            cells += [_length(float(np.linalg.norm(row.dev_twin))), escape(row.twin_status)]
        rows.append(cells)
    return (
        '<section id="steps"><h2>Every step</h2><p class="note">‖ε‖: the measured deviation, plateau mean '
        "minus rest mean of the tool point (forward kinematics of the measured joints, or the external "
        "pose); "
        "noise: its standard error from the windows' samples; err = ‖ε̂‖ − ‖ε‖.</p>"
        + html_table(header, rows)
        + "</section>"
    )


def _statistics_section(summary: dict[str, Any]) -> str:
    rows = []
    for controller, entry in summary["controllers"].items():
        for axis, stats in entry["axes"].items():
            row = [f"<code>{escape(controller)}</code>", escape(axis), str(stats["online"]["n"])]
            for kind in ("online", "apriori", "exact"):
                if kind in stats:
                    row += [_length(stats[kind]["median"]), _length(stats[kind]["iqr"])]
                else:
                    row += ["—", "—"]
            row.append(_length(stats["deviation_norm"]["median"]))
            rows.append(row)
    header = [
        "controller",
        "axis",
        "ok steps",
        "online median",
        "IQR",
        "a priori median",
        "IQR",
        "exact median",
        "IQR",
        "‖ε‖ median",
    ]
    return (
        '<section id="static"><h2>Static errors over the ok steps</h2>'
        + html_table(header, rows, numeric_from=2)
        + "</section>"
    )


def _scatter_section(episodes: pd.DataFrame, report_dir: Path) -> str:
    ok = episodes[episodes["status"] == "ok"]
    if not len(ok):
        return ""
    measured = np.linalg.norm(np.stack(ok["dev_sim"]), axis=1) * 1e3
    series = [
        ("dev_pred_online", "online (H at the plateau)", figures.ONLINE_COLOR),
        ("dev_pred_apriori", "a priori (H at q*)", figures.APRIORI_COLOR),
        ("dev_pred_exact", "exact equilibrium", "#2e8b57"),
    ]
    if "dev_twin" in ok:
        series.append(("dev_twin", "simulation twin", "#8e44ad"))
    with figures.plt.rc_context({"font.size": 9}):
        fig, ax = figures.plt.subplots(figsize=(5.6, 4.6))
        for column, label, color in series:
            ax.scatter(
                measured, np.linalg.norm(np.stack(ok[column]), axis=1) * 1e3, s=14, color=color, label=label
            )
        top = float(np.nanmax(measured)) * 1.1
        ax.plot([0, top], [0, top], color="0.5", linewidth=0.8)
        ax.set_xlabel("measured ‖ε‖ (mm)")
        ax.set_ylabel("predicted or simulated (mm)")
        ax.legend(frameon=False)
        fig.tight_layout()
        fig.savefig(report_dir / "measured-predicted.png", dpi=110)
        figures.plt.close(fig)
    return (
        '<section id="scatter"><h2>Measured against predicted</h2><figure><img src="measured-predicted.png" '
        'alt="measured against predicted"></figure></section>'
    )


def _twin_section(summary: dict[str, Any]) -> str:
    twin = summary.get("twin")
    if not twin or not twin.get("gap"):
        return ""
    gap = twin["gap"]
    return (
        '<section id="twin"><h2>The simulation twin</h2><p>Every step simulated from its measured rest, '
        "with its "
        f"measured force, under the chosen plant: over {twin['steps']} steps ok in both, ‖ε_twin − ε‖ median "
        f"{_length(gap['median'])}, 95 % {_length(gap['p95'])}, "
        f"rms {_length(twin['rms_gap_m'])}.</p></section>"
    )


def sections(out_dir: Path, report_dir: Path) -> list[str]:
    """The report's sections (HTML), the figures written into ``report_dir``."""
    manifest, summary, episodes = _read(out_dir)
    parts = [
        _recording_section(manifest, summary),
        _segmentation_section(out_dir, episodes, report_dir),
        _steps_section(episodes),
        _statistics_section(summary),
        _scatter_section(episodes, report_dir),
        _twin_section(summary),
    ]
    if (out_dir / store.TABLE1).exists():
        cells = pd.read_parquet(out_dir / store.TABLE1)
        view = SimpleNamespace(
            table1=cells, summary=summary, scenario={"sampling": {"repetitions": "the recorded"}}
        )
        parts.append(
            table1_section(
                view, report_dir, lambda h, r, numeric_from=1, groups=None: html_table(h, r, numeric_from)
            )
        )
    return [p for p in parts if p]


def render_recording_report(out_dir: Path, report_dir: Path) -> Path:
    """Write the page and its figures; return the path of ``index.html``.

    Raises:
        RecordingReportError: the directory is not a recording's finished output.
        OutputError: ``report_dir`` cannot be written.
    """
    try:
        report_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"cannot write the report to {report_dir}: {exc.strerror or exc}") from None
    body = "".join(sections(out_dir, report_dir))
    name = store.read_json(out_dir / store.MANIFEST)["scenario"]["name"]
    page = f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>Recording {escape(name)}</title>
<style>{PAGE_CSS}</style></head>
<body><h1>Recording <code>{escape(name)}</code>: measured against predicted static deviations</h1>
<p class="sub">Force steps found in a robot's recording, measured the paper's way, predicted with
Pinocchio after Fortineau, Padois and Daney (hal-04410256). Data in
<code>{escape(out_dir.resolve())}</code>; report written {escape(time.strftime("%Y-%m-%d %H:%M"))}.</p>
{body}
</body></html>
"""
    index = report_dir / "index.html"
    try:
        index.write_text(page, encoding="utf-8")
    except OSError as exc:
        raise OutputError(f"cannot write {index}: {exc.strerror or exc}") from None
    return index
