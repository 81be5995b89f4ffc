"""The report's page: its sections in order, the navigation, ``index.html``."""

from __future__ import annotations

import time
from pathlib import Path

from harness.analysis.html_page import PAGE_CSS, escape, html_table
from harness.analysis.report.error_sections import (
    deviation_section,
    distribution_section,
    profile_section,
    static_section,
)
from harness.analysis.report.loading import Campaign
from harness.analysis.report.polytope_sections import polytope_section
from harness.analysis.report.prediction_sections import (
    exact_section,
    has_limits_section,
    limits_section,
    linearity_section,
)
from harness.analysis.report.robot_sections import ONE_ARM_REPLAY, robots_section
from harness.analysis.report.setup_sections import configurations_section, exclusion_section, scenario_section
from harness.analysis.report.table1_sections import table1_section
from harness.errors import OutputError

REPORT_DIR = "report"
INDEX = "index.html"


def render_report(
    campaign: Campaign, report_dir: Path, *, videos: bool = False, scenario_path: Path | None = None
) -> Path:
    """Write the page and its figures into ``report_dir``; ``videos`` adds the videos of the
    robots' episodes, ``scenario_path`` the scenario file they are replayed from.

    Returns:
        The path of ``index.html``.

    Raises:
        OutputError: ``report_dir`` cannot be written.
    """
    try:
        report_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"cannot write the report to {report_dir}: {exc.strerror or exc}") from None
    name = campaign.scenario["name"]
    sections = [
        scenario_section(campaign),
        configurations_section(campaign),
        exclusion_section(campaign, report_dir),
        robots_section(
            campaign.out_dir,
            campaign.controllers,
            report_dir,
            videos=videos,
            scenario_path=scenario_path,
            replayer=ONE_ARM_REPLAY,
        ),
        profile_section(campaign, report_dir),
        static_section(campaign),
        distribution_section(campaign, report_dir),
        deviation_section(campaign, report_dir),
        exact_section(campaign),
        limits_section(campaign),
        linearity_section(campaign, report_dir),
    ]
    if campaign.polytopes is not None:
        sections.append(polytope_section(campaign, report_dir))
    if campaign.table1 is not None:
        sections.append(table1_section(campaign, report_dir, html_table))
    nav = " ".join(
        f'<a href="#{anchor}">{title}</a>'
        for anchor, title in (
            ("scenario", "Scenario"),
            ("configurations", "Configurations"),
            ("exclusions", "Where they fail"),
            ("robots", "Robots"),
            ("profile", "Error profile"),
            ("static", "Static statistics"),
            ("distribution", "Distribution"),
            ("deviation", "Error vs deviation"),
            *((("exact", "Exact prediction"),) if "exact_prediction" in campaign.first_entry else ()),
            *((("limits", "Joint limits"),) if has_limits_section(campaign) else ()),
            *((("linearity", "Linearity"),) if "linearity" in campaign.summary else ()),
        )
    )
    if campaign.polytopes is not None:
        nav += ' <a href="#polytopes">Polytopes</a>'
    if campaign.table1 is not None:
        nav += ' <a href="#table1">Table I</a>'

    page = f"""<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<title>Campaign {escape(name)}: static deviation predictions</title>
<style>{PAGE_CSS}</style>
</head>
<body>
<h1>Campaign <code>{escape(name)}</code>: predicted against simulated static deviations</h1>
<p class="sub">{escape(campaign.robot_title)} in MuJoCo, predictions ε̂ = H(q) f with Pinocchio, after
Fortineau, Padois and Daney (hal-04410256). Data in <code>{escape(campaign.out_dir.resolve())}</code>;
report written {escape(time.strftime("%Y-%m-%d %H:%M"))}. Errors are ‖ε̂‖ − ‖ε_s‖, predicted minus
simulated norm.</p>
<nav>{nav}</nav>
{"".join(sections)}
</body>
</html>
"""
    index = report_dir / INDEX
    try:
        index.write_text(page, encoding="utf-8")
    except OSError as exc:
        raise OutputError(f"cannot write {index}: {exc.strerror or exc}") from None
    return index
