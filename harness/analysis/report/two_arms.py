"""The report of a two-arm campaign: ``campaign-report DIR`` on a campaign of two arms.

It writes ``DIR/report/index.html`` and its PNG figures, a page that opens offline, with:

- the scenario in brief and the configurations (interface poses, both arms' q*);
- the errors of the predictions per configuration and gain pair: the online 6-D prediction at
  the hook (and its first-order form), the a-priori one, and the paper's eq. 22 against the
  mean of the tool points, beside the paper's 0.12 ± 0.22 mm;
- the paper's Fig. 5 analogue for the quasi-neutral configuration (the first named one): the
  hook's deviation norm over time, simulated and predicted, for the reference pair, the pair
  after arm 1's loss and each compensation;
- the compensation's figures, beside the paper's 0.34 ± 0.03 mm, with the compensated gains
  and the closed chain's stability;
- the load split, simulated (from the joint torques) against predicted;
- the welds' own deflection, against the predicted deviation.

:func:`summary_table` is the text ``run-campaign`` prints at the end of a two-arm campaign.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import pandas as pd
import pyarrow as pa

from harness.analysis.html_page import PAGE_CSS, escape
from harness.analysis.report.robot_sections import TWO_ARM_REPLAY, robots_section
from harness.analysis.report.two_arms_sections import (
    TwoArmReportError,
    compensation_section,
    errors_section,
    fig5_section,
    largest_change,
    length_text,
    mean_std_text,
    scenario_section,
    share_section,
    weld_section,
)
from harness.campaign import dataset_schemas, store
from harness.errors import OutputError
from harness.paper import PAPER_COMPENSATION, PAPER_EQ22_ERROR

_ARM_NAMES = {"panda": "Franka Pandas", "ur5": "UR5s", "xarm7": "xArm7s", "kinova": "Kinova Jaco 2s"}


def summary_table(summary: dict[str, Any]) -> str:
    """The end-of-campaign table of a two-arm campaign (lengths with SI prefixes)."""
    header = (
        f"{'variant':<26}{'ok':>6}{'|dev| med':>12}{'6-D online':>13}{'1st order':>12}"
        f"{'a priori':>12}{'eq. 22':>12}{'weld':>10}"
    )
    lines = [
        f"configurations: {summary['configs']['named']} named, {summary['configs']['random']} random; "
        f"episodes by status: {summary['episodes_by_status']}",
        "static error ‖ε̂‖ − ‖ε_s‖, median (6-D at the hook, eq. 22 at the tool points' mean); weld: "
        "largest residual under load",
        header,
        "-" * len(header),
    ]
    for variant, v in summary["variants"].items():
        lines.append(
            f"{variant:<26}{v['ok']:>3}/{v['episodes']:<2}{length_text(v['deviation_norm']['median']):>12}"
            f"{length_text(v['err_6d']['median']):>13}{length_text(v['err_6d_first_order']['median']):>12}"
            f"{length_text(v['err_6d_apriori']['median']):>12}{length_text(v['err_eq22']['median']):>12}"
            f"{length_text(v.get('weld_residual_max_m')):>10}"
        )
    paper = summary["paper_comparison"]
    lines.append(
        f"eq. 22 error over the gain pairs: {mean_std_text(paper['eq22_error_m'])} "
        f"(paper: {length_text(PAPER_EQ22_ERROR[0])} ± {length_text(PAPER_EQ22_ERROR[1])}); 6-D online: "
        f"{mean_std_text(paper['err_6d_m'])}"
    )
    compensation = summary.get("compensation")
    if compensation:
        lines.append(f"compensation of {compensation['uncompensated']} back to {compensation['reference']}:")
        for label, c in compensation["variants"].items():
            pole = c["max_pole_real"]
            lines.append(
                f"  {label:<26} |Δdev|/|dev| median {100 * c['relative_change']['median']:.3g} % "
                f"(largest {100 * largest_change(c):.3g} %); ‖dev‖ − ‖dev_ref‖ "
                f"{mean_std_text(c['norm_difference_m'])} (paper {length_text(PAPER_COMPENSATION[0])} ± "
                f"{length_text(PAPER_COMPENSATION[1])}); poles ≤ {pole:.3g} 1/s"
                if pole is not None
                else f"  {label:<26} no episode"
            )
    weld = summary["weld"]
    lines.append(
        f"welds: residual under load median {length_text(weld['residual_m']['median'])}, "
        f"{weld['residual_rad']['median']:.3g} rad; hook shift at most "
        f"{length_text(weld['hook_shift_m']['p95'])} (p95), "
        f"{100 * weld['hook_shift_over_deviation']['p95']:.3g} "
        "% "
        "of the predicted deviation"
    )
    return "\n".join(lines)


def _read(out_dir: Path) -> tuple[dict[str, Any], dict[str, Any], pd.DataFrame, pd.DataFrame]:
    manifest = store.read_json_object(out_dir / store.MANIFEST, TwoArmReportError, "a campaign file")
    summary = store.read_json_object(out_dir / store.SUMMARY, TwoArmReportError, "a campaign file")
    if summary.get("kind") != store.TWO_ARM_KIND:
        raise TwoArmReportError(f"{out_dir / store.SUMMARY}: not a two-arm campaign's summary")
    for name in (store.EPISODES, store.CONFIGS, store.TRACES):
        if not (out_dir / name).exists():
            raise TwoArmReportError(
                f"{out_dir / name}: no such file or directory; is {out_dir} a finished campaign?"
            )
    dataset_schemas.check(out_dir, dataset_schemas.two_arms(out_dir, manifest))
    try:
        episodes = store.read_episodes_table(out_dir)
        configs = pd.read_parquet(out_dir / store.CONFIGS)
    except (OSError, ValueError, KeyError, pa.ArrowException) as exc:
        raise TwoArmReportError(f"{out_dir}: cannot be read as a two-arm campaign ({exc})") from None
    return manifest, summary, episodes, configs


def render_two_arm_report(
    out_dir: Path, report_dir: Path, *, videos: bool = False, scenario_path: Path | None = None
) -> Path:
    """Write the two-arm report into ``report_dir``; the path of its ``index.html``
    (``videos``, ``scenario_path``: as :func:`harness.analysis.report.render_report`'s).

    Raises:
        TwoArmReportError: a file of the campaign is missing or unreadable.
        OutputError: ``report_dir`` cannot be written.
    """
    manifest, summary, episodes, configs = _read(out_dir)
    try:
        report_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"cannot write the report to {report_dir}: {exc.strerror or exc}") from None
    scenario = manifest["scenario"]
    variants = list(dict.fromkeys(episodes["variant"]))
    sections = [
        scenario_section(manifest, configs),
        errors_section(episodes, summary, variants, report_dir),
        fig5_section(out_dir, episodes, scenario, summary, report_dir),
        compensation_section(episodes, summary),
        share_section(episodes),
        weld_section(episodes, summary),
        robots_section(
            out_dir,
            [str(scenario["controller"]["name"])],
            report_dir,
            videos=videos,
            scenario_path=scenario_path,
            error="err_6d",
            replayer=TWO_ARM_REPLAY,
        ),
    ]
    page = f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8">
<title>Two-arm campaign {escape(scenario["name"])}</title>
<style>{_CSS}</style></head>
<body>
<h1>Two-arm campaign <code>{escape(scenario["name"])}</code>: two arms carrying one load</h1>
<p class="sub">Two {escape(_ARM_NAMES.get(scenario["robot"]["model"], scenario["robot"]["model"] or "arms"))}
holding a rigid interface, a load at its hook,
each arm its own <code>{escape(scenario["controller"]["name"])}</code>; MuJoCo against Pinocchio's predictions
after Fortineau, Padois and Daney (hal-04410256), sections III-B/C and VI-B. Data in
<code>{escape(out_dir.resolve())}</code>; report written {escape(time.strftime("%Y-%m-%d %H:%M"))}. Errors are
‖ε̂‖ − ‖ε_s‖, predicted minus simulated norm.</p>
<nav><a href="#scenario">Scenario</a> <a href="#errors">Errors</a> <a href="#fig5">Fig. 5</a>
<a href="#compensation">Compensation</a> <a href="#shares">Load split</a> <a href="#welds">Welds</a>
<a href="#robots">Robots</a></nav>
{"".join(sections)}
</body></html>
"""
    index = report_dir / "index.html"
    try:
        index.write_text(page, encoding="utf-8")
    except OSError as exc:
        raise OutputError(f"cannot write {index}: {exc.strerror or exc}") from None
    return index


_CSS = (
    PAGE_CSS
    + """
.note { color: #555; font-size: 0.9em; }
"""
)
