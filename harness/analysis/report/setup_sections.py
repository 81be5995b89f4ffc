"""The report's first sections: the scenario, the configurations sampled and kept, and where
the controllers fail."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from harness.analysis import figures
from harness.analysis.html_page import escape, html_table
from harness.analysis.report.loading import Campaign
from harness.errors import HarnessError
from harness.paper import PAPER_CONTROLLER, PAPER_KEPT

# The exclusion reasons, in the order of the configurations table.
EXCLUSION_REASONS = ("self_collision", "joint_limit", "unstable", "not_settled")
_CRITERIA_UNITS = {"settle_window": "s", "settle_tol": "m", "max_joint_speed": "rad/s"}


def _gains(values: object) -> str:
    """Gains as runs of equal values: ``2000 ×3, 200 ×3``."""
    if not isinstance(values, list):
        return escape(values)
    runs: list[list[Any]] = []
    for v in values:
        if runs and runs[-1][0] == v:
            runs[-1][1] += 1
        else:
            runs.append([v, 1])
    return ", ".join(f"{v:g}" + (f" ×{n}" if n > 1 else "") for v, n in runs)


def _robot_text(manifest: dict[str, Any]) -> str:
    """The robot of a manifest; campaigns written before the [robot] section ran the Panda."""
    robot = manifest.get("robot")
    if robot is None:
        return "panda (example-robot-data), tool point <code>panda_hand_tcp</code>"
    name = robot["model"] or escape(robot.get("urdf"))
    text = f"{escape(name)}, tool point <code>{escape(robot['tcp_frame'])}</code>"
    if "joints" in robot:
        text += f", {len(robot['joints'])} joints"
    if robot.get("locked_joints"):
        text += ", locked: " + ", ".join(f"{escape(k)} = {v:g}" for k, v in robot["locked_joints"].items())
    if any(robot.get("base_pose", [])):
        text += f", base pose {escape(robot['base_pose'])}"
    return text


def scenario_section(campaign: Campaign) -> str:
    m, s = campaign.manifest, campaign.scenario
    timing, forces, criteria = s["timing"], s["forces"], s["criteria"]
    wall = m["wall_time_s"]
    rows = [
        ["scenario", f"<b>{escape(s['name'])}</b>, digest <code>{escape(m['scenario_digest'][:16])}…</code>"],
        [
            "configurations",
            f"{len(s['sampling']['configurations'])} given, each run {s['sampling']['repetitions']} times"
            if "configurations" in s["sampling"]
            else f"{s['sampling']['n_configs']} random, uniform within the joint limits",
        ],
        ["robot", _robot_text(m)],
        ["seed", escape(m["seed"])],
        [
            "forces",
            ", ".join(f"{f:+g} N".replace("-", "−") for f in forces["magnitudes_n"])
            + f" along {', '.join(forces['axes'])} (world axes, applied at the tool point)"
            + (
                f"; a box of forces ±[{', '.join(f'{v:g}' for v in forces['box_n'])}] N: its 8 vertices "
                f"and {forces.get('box_interior', 0)} seeded forces inside it"
                if "box_n" in forces
                else ""
            ),
        ],
        [
            "timeline",
            f"dt {timing['dt'] * 1e3:g} ms; hold {timing['hold']:g} s, force {timing['force']:g} s"
            + (
                f" and on until the tool is still, {timing['force_max']:g} s at most"
                if timing.get("force_max") is not None
                else ""
            )
            + f", release {timing['release']:g} s; traces at {timing['record_rate_hz']:g} Hz",
        ],
        [
            "exclusion criteria",
            ", ".join(f"{escape(k)} {v:g} {_CRITERIA_UNITS.get(k, '')}" for k, v in criteria.items()),
        ],
    ]
    if "trajectory" in s:
        move = s["trajectory"]
        rows.append(
            [
                "move",
                f"from {escape(move['start'])} to each configuration, minimum jerk, {move['duration']:g} s",
            ]
        )
    if "plant" in s:
        rows.append(["plant", "; ".join(f"{escape(k)} {_gains(v)}" for k, v in s["plant"].items())])
    for controller, gains in s["controllers"].items():
        text = "; ".join(f"{escape(k)} {_gains(v)}" for k, v in gains.items())
        rows.append([f"controller <code>{escape(controller)}</code>", text])
    versions = ", ".join(f"{escape(k)} {escape(v)}" for k, v in m["versions"].items())
    rows += [
        ["versions", versions],
        ["git commit", f"<code>{escape(m.get('git_commit'))}</code>"],
        [
            "run",
            f"started {escape(m.get('started', '?'))}, {escape(m.get('workers', '?'))} workers, "
            f"{escape(m.get('shard_configs', '?'))} configurations per shard, wall time "
            + (f"{wall:.0f} s" if isinstance(wall, int | float) else "unknown"),
        ],
    ]
    warning = (
        ""
        if m["complete"]
        else '<p class="warn">The manifest says this campaign is <b>not complete</b>: '
        "the figures cover the shards written so far.</p>"
    )
    return (
        '<section id="scenario"><h2>Scenario</h2>'
        + warning
        + html_table(None, rows, numeric_from=2)
        + f'<p class="note">Gains in SI units ({_gain_units(s["controllers"])}); see '
        "<code>scenarios/README.md</code>.</p></section>"
    )


def _gain_units(records: dict[str, dict[str, Any]]) -> str:
    """Each controller's gains with their declared units, and where its compliance comes from
    (its formula, or its control law), for the controllers whose class imports here."""
    from controllers.registry import resolve

    parts = []
    for name, record in records.items():
        try:
            _, cls = resolve(str(record.get("class", name)))
        except HarnessError:
            continue
        units = ", ".join(f"{g.name} [{g.unit}]" for g in cls.gains)
        source = "by formula" if cls.has_compliance_formula() else "computed from its control law"
        parts.append(f"<code>{escape(name)}</code>: {escape(units)}, compliance {source}")
    return "; ".join(parts) or "as declared by each controller"


def configurations_section(campaign: Campaign) -> str:
    n_configs = len(campaign.configs)
    reasons = list(EXCLUSION_REASONS)
    for controller in campaign.controllers:
        for status in campaign.configs[f"status_{controller}"].unique():
            if status != "ok" and status not in reasons:
                reasons.append(status)
    rows = []
    for controller in campaign.controllers:
        counts = campaign.configs[f"status_{controller}"].value_counts()
        kept = int(counts.get("ok", 0))
        rows.append(
            [
                f"<code>{escape(controller)}</code>",
                str(n_configs),
                *(str(int(counts.get(r, 0))) for r in reasons),
                f"<b>{kept}</b> ({100 * kept / n_configs:.1f} %)",
            ]
        )
    kept_paper, sampled_paper = PAPER_KEPT
    rows.append(
        [
            f"<i>paper, {escape(PAPER_CONTROLLER)}</i>",
            str(sampled_paper),
            *("" for _ in reasons),
            f"<b>{kept_paper}</b> ({100 * kept_paper / sampled_paper:.1f} %)",
        ]
    )
    return (
        '<section id="configurations"><h2>Configurations sampled, kept and excluded</h2>'
        + html_table(["controller", "sampled", *(escape(r) for r in reasons), "kept"], rows)
        + '<p class="note">A configuration is kept for a controller when every one of its '
        f"{campaign.forces_per_config} force episodes ended "
        "<code>ok</code>; an excluded one is counted under the first reason its episodes met. "
        "<code>self_collision</code> is checked at q* (before any simulation), <code>joint_limit</code>: a "
        "joint left its range, <code>unstable</code>: the simulation diverged, <code>not_settled</code>: the "
        "tool still moved at the end of the force phase. The paper does not break its "
        f"{sampled_paper - kept_paper} exclusions down by reason.</p></section>"
    )


def exclusion_section(campaign: Campaign, report_dir: Path) -> str:
    """Where the controllers fail: outcomes against singularity and joint-limit measures."""
    columns = [column for column, _, _ in figures.CONDITIONING]
    if any(column not in campaign.configs for column in columns):
        return ""  # a campaign written before configs.parquet had these columns
    name = "exclusions.png"
    figures.exclusion_figure(campaign.configs, campaign.controllers, report_dir / name)
    simulated = campaign.configs[campaign.configs["exclusion"].isna()]
    rows = []
    for controller in campaign.controllers:
        status = simulated[f"status_{controller}"]
        for reason in figures.STATUS_COLORS:
            chosen = simulated[status == reason]
            if chosen.empty:
                continue
            rows.append(
                [
                    f"<code>{escape(controller)}</code>",
                    escape(reason),
                    str(len(chosen)),
                    *(f"{chosen[column].median():.3g}" for column, _, _ in figures.CONDITIONING),
                ]
            )
    header = [
        "controller",
        "outcome",
        "configurations",
        "median σ_min(J_p) [m/rad]",
        "median σ_min(J)",
        "median cond(Λ)",
        "median limit distance [rad]",
    ]
    return (
        '<section id="exclusions"><h2>Where the controllers fail</h2>'
        f'<figure><img src="{name}" alt="outcomes against singularity and joint-limit measures">'
        "<figcaption>Each simulated configuration (self-colliding ones left out) by its outcome for each "
        "controller, against four measures of q*: the smallest singular value of the tool Jacobian’s "
        "position block J_p (zero at a singularity of the tool position) and of the whole 6-D Jacobian J "
        "(zero at any singularity, the wrist’s included; rows in m/rad and rad/rad), the condition number "
        "of the apparent mass Λ = (J M⁻¹ Jᵀ)⁻¹ in SI units, and the distance of the nearest joint to its "
        "limit. Excluded configurations that gather at small σ_min and large cond(Λ) fail near "
        "singularities.</figcaption></figure>" + html_table(header, rows, numeric_from=2) + "</section>"
    )
