"""The report's sections on the predictions: the exact a-priori prediction and its flags' confusion
tables, the joint limits, and where the linear formula stops being good enough."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pandas as pd

from harness.analysis import figures
from harness.analysis.html_page import escape, html_table
from harness.analysis.report.loading import PREDICTED_FLAGS, Campaign
from harness.campaign import statistics

_FLAG_TITLES = {
    "pred_joint_limit": ("q̂ outside the joint range (<code>pred_joint_limit</code>)", "outside", "within"),
    "pred_stable": ("linearised closed loop at q̂ stable (<code>pred_stable</code>)", "stable", "unstable"),
}


def _confusion_table(campaign: Campaign, flag: str) -> str:
    """One confusion table: per controller and predicted value, the simulated statuses."""
    table = campaign.confusion[flag]
    title, true_text, false_text = _FLAG_TITLES[flag]
    statuses = [str(c) for c in table.columns]
    rows = []
    for controller in campaign.controllers:
        if controller not in table.index.get_level_values(0):
            continue
        part = table.loc[controller]
        for j, (value, text) in enumerate(
            (("True", true_text), ("False", false_text), ("predict_failed", "<code>predict_failed</code>"))
        ):
            counts = part.loc[value] if value in part.index else pd.Series(0, index=table.columns)
            rows.append(
                [
                    f"<code>{escape(controller)}</code>" if j == 0 else "",
                    text,
                    *(str(int(counts[c])) for c in statuses),
                ]
            )
    header = ["controller", "predicted", *(f"<code>{escape(c)}</code>" for c in statuses)]
    groups = [("", 2), ("simulated status (episodes)", len(statuses))]
    return f"<h3>{title}</h3>" + html_table(header, rows, numeric_from=2, groups=groups)


def exact_section(campaign: Campaign) -> str:
    rows = []
    for controller in campaign.controllers:
        stats = campaign.summary["controllers"].get(controller, {}).get("exact_prediction")
        if stats is None:
            continue
        agreement, rotation = stats["q_agreement_rad"], stats["rotation_error_rad"]
        rows.append(
            [
                f"<code>{escape(controller)}</code>",
                str(stats["predicted"]),
                str(stats["predict_failed"]),
                "—" if stats["iterations"] is None else f"{stats['iterations']:g}",
                "—" if agreement is None else f"{agreement:.2g} rad",
                "—" if rotation is None else f"{rotation:.2g} rad",
            ]
        )
    if not rows:
        return ""
    header = [
        "controller",
        "episodes predicted",
        "<code>predict_failed</code>",
        "Newton steps (median)",
        "|q_pred − q_final| (median, ok)",
        "|rot_pred − rot_sim| (median, ok)",
    ]
    tables = "".join(
        _confusion_table(campaign, flag) for flag in PREDICTED_FLAGS if flag in campaign.confusion
    )
    return (
        '<section id="exact"><h2>Exact a-priori prediction: the static equilibrium</h2>'
        "<p>Before any simulation, the harness solves the controlled robot's static equilibrium "
        "τ_ctrl(q, 0) − g(q) + J(q)ᵀ f = 0 for its rest configuration q̂ (Newton's method from q*, each "
        "controller's own control law evaluated on Pinocchio's kinematics), and predicts the deviation "
        "fk(q̂) − fk(q*), whether q̂ lies outside the joint range, and whether the linearised closed loop "
        "at q̂, sampled at the control step, is asymptotically stable. An equilibrium it could not find is "
        "<code>predict_failed</code>. Agreements are medians over the episodes that ended "
        "<code>ok</code>, of the largest joint difference and of the rotation vectors' difference.</p>"
        + html_table(header, rows, numeric_from=1)
        + tables
        + '<p class="note">Self-colliding episodes are left out. The simulated '
        "<code>joint_limit</code> says a joint left its range at some time of the episode, transients "
        "included, where <code>pred_joint_limit</code> is about the rest alone; <code>not_settled</code> "
        "says the tool still moved at the end of the force phase, which a stable but slow loop also "
        "gives.</p></section>"
    )


def has_limits_section(campaign: Campaign) -> bool:
    """Whether the campaign's plant holds joints at their limits, or some episode ended at one."""
    stops = campaign.scenario.get("plant", {}).get("joint_limits") == "stop"
    entries = [e["limits"] for e in campaign.summary["controllers"].values() if "limits" in e]
    return bool(entries) and (stops or any(e["with_active_limit"] for e in entries))


def limits_section(campaign: Campaign) -> str:
    if not has_limits_section(campaign):
        return ""

    def stats(entry: dict[str, Any] | None) -> list[str]:
        if entry is None:
            return ["—", "—"]
        return [figures.si_length(entry[key], trailing_zeros=True) for key in ("median", "iqr")]

    rows = []
    for controller in campaign.controllers:
        entry = campaign.summary["controllers"].get(controller, {})
        limits = entry.get("limits")
        if limits is None:
            continue
        fraction, predicted = limits["active_fraction"], limits["lock_set_predicted"]
        rows.append(
            [
                f"<code>{escape(controller)}</code>",
                str(entry["kept_configs"]),
                str(limits["episodes"]),
                str(limits["with_active_limit"]),
                "—" if fraction is None else f"{100 * fraction:.3g} %",
                "—" if predicted is None else f"{100 * predicted:.3g} %",
                *stats(limits["free"]["apriori"]),
                *(cell for name in statistics.LIMIT_PREDICTIONS for cell in stats(limits["limited"][name])),
            ]
        )
    same = "".join(
        f"<p>On the {pair['episodes']} episodes that both <code>{escape(name)}</code> and "
        f"<code>{escape(pair['reference'])}</code> keep with no joint at a limit, their a-priori errors "
        f"differ by {figures.si_length(pair['median_abs'])} in the median and "
        f"{figures.si_length(pair['p99_abs'])} at the 99th percentile: without an active constraint "
        f"<code>{escape(name)}</code>'s law is <code>{escape(pair['reference'])}</code>'s, but for what its "
        f"solver adds (a QP's regularisation bias). In {pair['other_rest']} of them the two came to rest "
        f"more than {statistics.OTHER_REST_RAD * 1e3:g} mrad apart, at different equilibria (largest "
        f"difference {figures.si_length(pair['max_abs'])}).</p>"
        for name, pair in campaign.summary.get("reductions", {}).items()
        if pair["max_abs"] is not None
    )
    header = ["controller", "kept configs", "kept episodes", "at a limit", "fraction", "lock set predicted"]
    header += ["median", "IQR"] * (1 + len(statistics.LIMIT_PREDICTIONS))
    groups = [
        ("", 6),
        ("no joint at a limit: eq. 8/13/18 a priori", 2),
        ("a joint at a limit: eq. 8/13/18 a priori", 2),
        ("limit-aware, a priori (exact)", 2),
        ("limit-aware, online (exact)", 2),
        ("limit-aware, linear a priori", 2),
    ]
    return (
        '<section id="limits"><h2>Joints at their limits</h2>'
        "<p>Episodes whose rest has a joint at its limit (within 1 µrad, or beyond), held there by "
        'the plant\'s stops (<code>[plant] joint_limits = "stop"</code>) or by '
        "<code>cartesian_qp</code>'s position bounds. The paper's formula knows nothing of the limit; "
        "the limit-aware predictions solve the equilibrium with the locked joints fixed at their "
        "limits and their stop torques as unknowns: <b>a priori</b>, from q* and the force alone, its "
        "lock set found by an active set; <b>online</b>, with the lock set the simulation ended with, "
        "from its rest; <b>linear</b>, a priori at q* with the predicted lock set, the compliance with "
        "the locked joints removed, H_L f, plus the motion while they travel to their limits, G_L δq_l "
        "(eq. 8/13/18 where nothing locks). Errors are ‖ε̂‖ − ‖ε_s‖ over the "
        'kept episodes; "lock set predicted": the a-priori prediction locked exactly the joints the '
        "simulation ended at their limits.</p>"
        + html_table(header, rows, numeric_from=1, groups=groups)
        + same
        + "</section>"
    )


def linearity_section(campaign: Campaign, report_dir: Path) -> str:
    linearity = campaign.summary.get("linearity")
    if linearity is None:
        return ""
    name = "linearity.png"
    figures.linearity_figure(linearity, campaign.controllers, report_dir / name)
    tolerance, quantile = linearity["tolerance"], linearity["quantile"]
    rows = []
    for controller in campaign.controllers:
        entry = linearity["controllers"].get(controller)
        if entry is None:
            continue
        limit, crossing = entry["limit_n"], entry["limit_interpolated_n"]
        forces = entry["forces_n"]
        if limit is None:
            limit_text = f"below {min(forces):g} N" if forces else "—"
        else:
            limit_text = f"{limit:g} N" + (" (every force tested)" if crossing is None else "")
        rows.append(
            [
                f"<code>{escape(controller)}</code>",
                limit_text,
                "—" if crossing is None else f"{crossing:.3g} N",
                *("—" if p is None else f"{100 * p:.3g} %" for p in entry["p95"]),
            ]
        )
    forces = next(iter(linearity["controllers"].values()))["forces_n"] if linearity["controllers"] else []
    header = ["controller", "within 1 % up to", "crossing (log-log)", *(f"{f:g} N" for f in forces)]
    groups = [("", 3), (f"{quantile}th percentile of the relative error at |f| =", len(forces))]
    return (
        '<section id="linearity"><h2>Where the linear prediction stops being good enough</h2>'
        f'<figure><img src="{name}" alt="relative error of the linear prediction against the force">'
        "<figcaption>The relative error ‖ε̂_linear − ε̂_exact‖ / ‖ε̂_exact‖ of the paper's formula evaluated "
        "a priori at q* (eq. 8, 13 or 18) against the exact prediction, for each force magnitude: median "
        f"(solid) and {quantile}th percentile (dashed) over the episodes of that magnitude (every "
        "configuration, axis and sign one sample; rests outside the joint range or unstable left out). "
        "A first-order formula's relative error grows like |f| (slope 1); eq. 18 is exact at any force "
        f"(round-off only). The dotted line is {tolerance * 100:g} %.</figcaption></figure>"
        + html_table(header, rows, numeric_from=1, groups=groups)
        + f'<p class="note">"Within {tolerance * 100:g} % up to": the largest force tested up to which '
        f"the {quantile}th percentile stays within {tolerance * 100:g} %; the crossing interpolates "
        "log-log between the tested forces around it.</p></section>"
    )
