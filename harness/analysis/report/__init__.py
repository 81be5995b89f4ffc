"""``campaign-report DIR``: a page a researcher could put beside the paper.

It writes ``DIR/report/index.html`` and its PNG figures next to it, a page that opens offline,
with:

- the scenario in brief (from ``manifest.json``);
- the configurations sampled, kept and excluded by reason (from ``configs.parquet``);
- the paper's Fig. 2 per controller and axis, both force signs pooled as in the paper: the
  error profile ‖ε̂(t)‖ - ‖ε_s(t)‖ recomputed from ``traces/`` over the kept episodes with
  :func:`harness.campaign.statistics.error_profile`, the function that wrote ``profile.parquet`` per sign;
- the static-phase statistics (from ``summary.json``) beside the paper's section IV-B figures;
- the distribution of the static errors and the static error against the deviation's size
  (from ``episodes/``);
- the exact a-priori prediction (the controlled robot's static equilibrium): how it went, and
  the confusion tables of its joint-limit and stability flags against the simulated statuses
  (from ``episodes/``);
- where the paper's linear formula stops being good enough: its relative error against the
  exact prediction as a function of the force (from ``summary.json``).

Lengths are stored in metres and shown with an SI prefix.

The package follows the data: :mod:`~harness.analysis.report.loading` reads the campaign
directory, :mod:`~harness.analysis.report.setup_sections`,
:mod:`~harness.analysis.report.error_sections` and
:mod:`~harness.analysis.report.prediction_sections` write the sections (the HTML primitives
and the style sheet are :mod:`harness.analysis.html_page`), and
:mod:`~harness.analysis.report.page` puts the page together; the polytopes', Table I's and
the rendered robots' sections are :mod:`~harness.analysis.report.polytope_sections`,
:mod:`~harness.analysis.report.table1_sections` and
:mod:`~harness.analysis.report.robot_sections`. The other kinds' pages are in the package too:
two arms (:mod:`~harness.analysis.report.two_arms`, its sections in
:mod:`~harness.analysis.report.two_arms_sections`), N arms
(:mod:`~harness.analysis.report.arms`) and sweeps (:mod:`~harness.analysis.report.sweep`).
"""

from harness.analysis.report.loading import (
    Campaign,
    ReportInputError,
    load_campaign,
)
from harness.analysis.report.page import (
    INDEX,
    REPORT_DIR,
    render_report,
)
from harness.analysis.report.setup_sections import EXCLUSION_REASONS

__all__ = [
    "EXCLUSION_REASONS",
    "INDEX",
    "REPORT_DIR",
    "Campaign",
    "ReportInputError",
    "load_campaign",
    "render_report",
]
