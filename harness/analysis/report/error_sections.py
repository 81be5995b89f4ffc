"""The report's sections on the errors: the paper's Fig. 2 profile, the static statistics beside
the paper's, their distribution and the error against the deviation's size."""

from __future__ import annotations

import math
from pathlib import Path

import pandas as pd

from harness.analysis import figures
from harness.analysis.html_page import escape, html_table
from harness.analysis.report.loading import Campaign
from harness.paper import PAPER_CONTROLLER, PAPER_KEPT, PAPER_STATIC


def _profile_caption(frame: pd.DataFrame, force_s: float) -> str:
    """The numbers a reader looks for in one panel: the transient's peak and the plateau."""
    during = frame[(frame["t"] >= 0) & (frame["t"] < force_s)]
    if during.empty:
        return ""
    peak = during.loc[during["median"].abs().idxmax()]
    last = during.iloc[-1]
    return (
        f"peak median {figures.si_length(float(peak['median']))} at t = {peak['t']:.2f} s; "
        f"at t = {last['t']:.2f} s median {figures.si_length(float(last['median']))}, "
        f"IQR {figures.si_length(float(last['q75'] - last['q25']))}, "
        f"5–95 % [{figures.si_length(float(last['p05']))}, {figures.si_length(float(last['p95']))}]"
    )


def profile_section(campaign: Campaign, report_dir: Path) -> str:
    force_s = float(campaign.scenario["timing"]["force"])
    forces_n = [float(f) for f in campaign.scenario["forces"]["magnitudes_n"]]
    parts = [
        '<section id="profile"><h2>Error profile around the force step (the paper’s Fig. 2)</h2>',
        "<p>For every controller and force axis, the error ‖ε̂(t)‖ − ‖ε_s(t)‖ of the online prediction "
        "ε̂(t) = H(q(t)) f(t) against the simulated deviation ε_s(t), over the kept episodes with both "
        "force signs pooled as in the paper’s Fig. 2: median (line), interquartile range (blue band) and "
        "5 %–95 % (dotted band). The dashed purple line is the force onset, the dotted grey one its "
        "release. The prediction follows the force step at once while the robot takes time to move, "
        "hence the millimetre transients at the onset and the release. The inset zooms on the static "
        f"phase, t from {figures.INSET_WINDOW[0] * force_s:g} s to the release at {force_s:g} s, its height "
        f"fitted to the bands from {figures.INSET_FIT[0] * force_s:g} s on, where the robot has settled, so "
        "that the plateau can be read (the paper gives no numbers for its zoom windows; these are ours); "
        "its unit and vertical zoom ratio are in its title, and the grey rectangle in the main panel "
        "marks where it is taken from. Bands above the inset’s range are clipped.</p>",
    ]
    for controller in campaign.controllers:
        rows = campaign.profile[campaign.profile["controller"] == controller]
        name = f"fig2-{controller}.png"
        figures.profile_figure(rows, controller, campaign.axes, force_s, forces_n, report_dir / name)
        captions = [
            f"<li>force along {escape(axis)}: {_profile_caption(rows[rows['axis'] == axis], force_s)}</li>"
            for axis in campaign.axes
            if not rows[rows["axis"] == axis].empty
        ] or ["<li>no kept episode</li>"]
        parts.append(
            f'<figure><img src="{escape(name)}" alt="error profile of {escape(controller)}">'
            f"<figcaption><code>{escape(controller)}</code>:<ul>{''.join(captions)}</ul></figcaption></figure>"
        )
    parts.append("</section>")
    return "\n".join(parts)


def static_section(campaign: Campaign) -> str:
    def length(value: float) -> str:
        return figures.si_length(value, trailing_zeros=True)

    rows = []
    has_exact = any(
        "exact" in stats
        for entry in campaign.summary["controllers"].values()
        for stats in entry["axes"].values()
    )
    for controller in campaign.controllers:
        entry = campaign.summary["controllers"].get(controller)
        if entry is None:
            continue
        for i, (axis, stats) in enumerate(entry["axes"].items()):
            cells = [
                f"<code>{escape(controller)}</code>" if i == 0 else "",
                escape(axis),
                str(entry["kept_configs"]),
            ]
            cells.append(str(stats["online"]["n"]))
            for kind in ("online", "apriori"):
                cells += [length(stats[kind][key]) for key in ("median", "iqr", "p05", "p95")]
            if has_exact:
                exact = stats.get("exact", {})
                cells += [length(exact.get(key, math.nan)) for key in ("median", "iqr", "p05", "p95")]
            cells.append(length(stats["deviation_norm"]["median"]))
            paper = PAPER_STATIC.get(axis) if controller == PAPER_CONTROLLER else None
            cells += [f"{paper[0]:.2f} µm", f"{paper[1]:.2f} µm"] if paper else ["", ""]
            rows.append(cells)
    quantiles = ["median", "IQR", "5 %", "95 %"]
    header = [
        "controller",
        "axis",
        "kept configs",
        "episodes",
        *quantiles,
        *quantiles,
        *(quantiles if has_exact else []),
        "median",
        "median",
        "IQR",
    ]
    groups = [
        ("", 4),
        ("online error (H at q_final)", 4),
        ("a-priori error (H at q*)", 4),
        *([("exact a-priori error (equilibrium)", 4)] if has_exact else []),
        ("‖ε_s‖", 1),
        ("paper", 2),
    ]
    return (
        '<section id="static"><h2>Static-phase statistics</h2>'
        "<p>The error ‖ε̂‖ − ‖ε_s‖ at the last step of the force phase, over the kept episodes (both "
        "signs), <b>online</b> (H at the configuration the robot settled in), <b>a priori</b> (H at the "
        "commanded q*, what one would predict before applying the force) and, where the campaign has it, "
        "<b>exact a priori</b> (fk(q̂) − fk(q*), q̂ the controlled robot's static equilibrium solved "
        "before the force is applied, see below), the median simulated deviation "
        "‖ε_s‖, and the paper’s section IV-B figures for "
        f"<code>{escape(PAPER_CONTROLLER)}</code> ({PAPER_KEPT[0]} of {PAPER_KEPT[1]} configurations, "
        "simulated with Pinocchio and Gazebo).</p>"
        + html_table(header, rows, numeric_from=2, groups=groups)
        + "</section>"
    )


def distribution_section(campaign: Campaign, report_dir: Path) -> str:
    name = "static-distribution.png"
    figures.static_distribution_figure(campaign.static, campaign.controllers, report_dir / name)
    return (
        '<section id="distribution"><h2>Distribution of the static errors</h2>'
        f'<figure><img src="{name}" alt="histograms of the static errors">'
        "<figcaption>|‖ε̂‖ − ‖ε_s‖| at the end of the force phase over the kept episodes, all axes and "
        "signs, on a log axis (60 bins per panel, the same for all panels); the thin vertical lines are "
        "the medians. An online error at round-off level (picometres) says the static law holds exactly "
        "for the simulated robot; a millimetre-level one, that it is a linearisation. For "
        "<code>jacobian_transpose</code> H = Kp⁻¹ does not depend on the configuration: its online and "
        "a-priori errors are the same.</figcaption>"
        "</figure></section>"
    )


def deviation_section(campaign: Campaign, report_dir: Path) -> str:
    name = "error-vs-deviation.png"
    figures.error_vs_deviation_figure(campaign.static, campaign.controllers, report_dir / name)
    return (
        '<section id="deviation"><h2>Static error against the deviation’s size</h2>'
        f'<figure><img src="{name}" alt="static error against the deviation norm">'
        "<figcaption>Each point is a kept episode: the static |error| against the norm of its simulated "
        "deviation ‖ε_s‖ (the norm of <code>dev_sim</code>); the lines join the medians of 11 bins "
        "of ‖ε_s‖ (log-spaced). The dotted lines mark an error of 10 % and of 1 % of the deviation: "
        "where the points grow with ‖ε_s‖ and climb towards them, the linear prediction ε̂ = H f no "
        "longer describes the robot.</figcaption></figure></section>"
    )
