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
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pyarrow as pa

from harness.analysis import figures
from harness.analysis.html_page import PAGE_CSS, escape, html_table
from harness.analysis.report_polytopes import polytope_section
from harness.analysis.report_robots import ONE_ARM_REPLAY, robots_section
from harness.analysis.report_table1 import table1_section
from harness.campaign import statistics, store
from harness.errors import HarnessError, OutputError
from harness.paper import PAPER_CONTROLLER, PAPER_KEPT, PAPER_STATIC

REPORT_DIR = "report"
INDEX = "index.html"
EXCLUSION_REASONS = ("self_collision", "joint_limit", "unstable", "not_settled")

_MANIFEST_FIELDS = (
    "scenario.name",
    "scenario.sampling.n_configs",
    "scenario.timing.dt",
    "scenario.timing.hold",
    "scenario.timing.force",
    "scenario.timing.release",
    "scenario.timing.record_rate_hz",
    "scenario.forces.magnitudes_n",
    "scenario.forces.axes",
    "scenario.criteria",
    "scenario.controllers",
    "scenario_digest",
    "seed",
    "versions",
    "complete",
    "wall_time_s",
)
_CRITERIA_UNITS = {"settle_window": "s", "settle_tol": "m", "max_joint_speed": "rad/s"}
_EPISODE_COLUMNS = {
    "episode_id",
    "config_id",
    "controller",
    "axis",
    "force_n",
    "status",
    "dev_sim",
    "err_online",
    "err_apriori",
}
_PREDICTED_FLAGS = ("pred_joint_limit", "pred_stable")
_Block = tuple[np.ndarray, np.ndarray]
_STAT_FIELDS = tuple(
    f"{kind}.{stat}"
    for kind in ("online", "apriori", "deviation_norm")
    for stat in ("n", "p05", "q25", "median", "q75", "p95", "iqr")
)


class ReportInputError(HarnessError):
    """A campaign directory the report cannot use: missing or unreadable files, the file named."""


@dataclass(frozen=True)
class Campaign:
    """What the report reads from a campaign directory.

    Attributes:
        out_dir: the campaign directory.
        manifest: ``manifest.json``.
        summary: ``summary.json`` (statistics [m]).
        configs: ``configs.parquet``, one row per sampled configuration.
        static: one row per kept episode: ``controller``, ``axis``, ``force_n`` [N],
            ``deviation`` (‖ε_s‖ [m]), ``err_online``, ``err_apriori`` [m].
        profile: error profile pooled over the force signs: ``controller``, ``axis``, ``t``
            [s from the onset], ``n`` and quantiles [m].
        polytopes: ``polytopes.parquet`` for a campaign with a force box, else None.
        box_deviations: its box episodes that ended ``ok``: ``controller``, ``config_id``,
            ``axis`` (``vertex`` or ``interior``), ``dev_sim`` [m], else None.
        confusion: the a-priori flags against the simulated statuses, by flag
            (``pred_joint_limit``, ``pred_stable``), see
            :func:`harness.campaign.statistics.confusion`; empty for a campaign without the
            exact prediction.
        table1: ``table1.parquet`` for a campaign with explicit configurations, else None.
    """

    out_dir: Path
    manifest: dict[str, Any]
    summary: dict[str, Any]
    configs: pd.DataFrame
    static: pd.DataFrame
    profile: pd.DataFrame
    polytopes: pd.DataFrame | None = None
    box_deviations: pd.DataFrame | None = None
    confusion: dict[str, pd.DataFrame] = field(default_factory=dict)
    table1: pd.DataFrame | None = None

    @property
    def scenario(self) -> dict[str, Any]:
        """The resolved scenario of the manifest."""
        return self.manifest["scenario"]

    @property
    def controllers(self) -> list[str]:
        """The controllers run, in the scenario's order."""
        return list(self.scenario["controllers"])

    @property
    def robot_title(self) -> str:
        """The robot's name for the page's subtitle."""
        robot = self.manifest.get("robot") or {"model": "panda"}
        names = {"panda": "Franka Panda", "ur5": "UR5", "xarm7": "xArm7", "kinova": "Kinova Jaco 2"}
        return names.get(robot["model"], robot["model"] or "Robot")

    @property
    def axes(self) -> list[str]:
        """The force axes, in the scenario's order, then the box's ``vertex`` and ``interior``."""
        forces = self.scenario["forces"]
        box = []
        if "box_n" in forces:
            box = ["vertex"] + (["interior"] if forces.get("box_interior", 0) else [])
        return list(forces["axes"]) + box

    @property
    def forces_per_config(self) -> int:
        """Force episodes of a configuration and controller."""
        forces = self.scenario["forces"]
        box = 8 + int(forces.get("box_interior", 0)) if "box_n" in forces else 0
        return len(forces["magnitudes_n"]) * len(forces["axes"]) + box


def _missing_field(doc: Any, dotted: str) -> bool:
    for key in dotted.split("."):
        if not isinstance(doc, dict) or key not in doc:
            return True
        doc = doc[key]
    return False


def _check_fields(doc: Any, path: Path, fields: tuple[str, ...], prefix: str = "") -> None:
    for dotted in fields:
        if _missing_field(doc, dotted):
            raise ReportInputError(f"{path}: missing key '{prefix}{dotted}'; is it a campaign's file?")


def _read_json(path: Path) -> dict[str, Any]:
    return store.read_json_object(
        path, ReportInputError, "a campaign file", f"; is {path.parent} a finished campaign?"
    )


def _read_table(path: Path, read: Callable[[], pd.DataFrame]) -> pd.DataFrame:
    if not path.exists():
        raise ReportInputError(f"{path}: no such file or directory; is {path.parent} a finished campaign?")
    try:
        return read()
    except (OSError, ValueError, KeyError, pa.ArrowException) as exc:
        raise ReportInputError(f"{path}: cannot be read as the campaign's Parquet data ({exc})") from None


def _guarded(path: Path, blocks: Iterator[_Block]) -> Iterator[_Block]:
    """The blocks of traces read from ``path``, a read failure raised as ReportInputError."""
    try:
        yield from blocks
    except (OSError, ValueError, KeyError, pa.ArrowException) as exc:
        raise ReportInputError(f"{path}: cannot be read as the campaign's traces ({exc})") from None


def load_campaign(out_dir: Path) -> Campaign:
    """Read what the report needs from a campaign directory.

    Raises:
        ReportInputError: the directory, or one of its files, is missing or unreadable.
    """
    if not out_dir.is_dir():
        raise ReportInputError(f"{out_dir}: no such campaign directory")
    manifest = _read_json(out_dir / store.MANIFEST)
    _check_fields(manifest, out_dir / store.MANIFEST, _MANIFEST_FIELDS)
    summary = _read_json(out_dir / store.SUMMARY)
    _check_fields(summary, out_dir / store.SUMMARY, ("configs.sampled", "controllers"))
    for controller, entry in summary["controllers"].items():
        _check_fields(entry, out_dir / store.SUMMARY, ("kept_configs", "axes"), f"controllers.{controller}.")
        for axis, stats in entry["axes"].items():
            _check_fields(
                stats, out_dir / store.SUMMARY, _STAT_FIELDS, f"controllers.{controller}.axes.{axis}."
            )
    configs = _read_table(out_dir / store.CONFIGS, lambda: pd.read_parquet(out_dir / store.CONFIGS))
    missing = [f"status_{c}" for c in manifest["scenario"]["controllers"] if f"status_{c}" not in configs]
    if missing:
        raise ReportInputError(f"{out_dir / store.CONFIGS}: missing columns {missing}")
    episodes = _read_table(out_dir / store.EPISODES, lambda: store.read_episodes(out_dir))
    missing = sorted(_EPISODE_COLUMNS - set(episodes.columns))
    if missing:
        raise ReportInputError(f"{out_dir / store.EPISODES}: missing columns {missing}")
    kept = statistics.kept_episodes(episodes)
    errors = ["err_online", "err_apriori"] + [c for c in ("err_exact",) if c in episodes.columns]
    static = episodes.loc[kept, ["controller", "axis", "force_n", *errors]]
    static = static.assign(
        deviation=np.linalg.norm(store.column_matrix(episodes.loc[kept], "dev_sim"), axis=1)
    )
    # The paper's Fig. 2 pools both force signs: fold them into one before the quantiles.
    pooled = episodes.assign(force_n=episodes["force_n"].abs())
    traces = out_dir / store.TRACES
    if not traces.exists():
        raise ReportInputError(f"{traces}: no such directory; is {out_dir} a finished campaign?")
    blocks = store.trace_error_blocks(out_dir, statistics.profile_episode_ids(pooled))
    profile = statistics.error_profile(pooled, _guarded(traces, blocks)).drop(columns="sign")
    if "trajectory" in manifest["scenario"]:
        # The move before the hold is no part of the force step's profile.
        profile = profile[profile["t"] >= -manifest["scenario"]["timing"]["hold"] - 1e-9].reset_index(
            drop=True
        )
    polytopes = box_deviations = None
    if (out_dir / store.POLYTOPES).exists() or "box_n" in manifest["scenario"]["forces"]:
        path = out_dir / store.POLYTOPES
        polytopes = _read_table(path, lambda: pd.read_parquet(path))
        _check_fields(summary, out_dir / store.SUMMARY, ("polytopes.controllers", "polytopes.inside_tol"))
        box = episodes["axis"].isin(("vertex", "interior")) & (episodes["status"] == "ok")
        box_deviations = episodes.loc[box, ["controller", "config_id", "axis", "dev_sim"]].reset_index(
            drop=True
        )
    flags = [f for f in _PREDICTED_FLAGS if {f, "pred_status"} <= set(episodes.columns)]
    confusion = {flag: statistics.confusion(episodes, flag) for flag in flags}
    table1 = None
    if (out_dir / store.TABLE1).exists():
        table1 = _read_table(out_dir / store.TABLE1, lambda: pd.read_parquet(out_dir / store.TABLE1))
    return Campaign(
        out_dir,
        manifest,
        summary,
        configs,
        static.reset_index(drop=True),
        profile,
        polytopes,
        box_deviations,
        confusion,
        table1,
    )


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


def _scenario_section(campaign: Campaign) -> str:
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


def _configurations_section(campaign: Campaign) -> str:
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


def _exclusion_section(campaign: Campaign, report_dir: Path) -> str:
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


def _profile_section(campaign: Campaign, report_dir: Path) -> str:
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


def _static_section(campaign: Campaign) -> str:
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


def _distribution_section(campaign: Campaign, report_dir: Path) -> str:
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


def _deviation_section(campaign: Campaign, report_dir: Path) -> str:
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


def _exact_section(campaign: Campaign) -> str:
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
        _confusion_table(campaign, flag) for flag in _PREDICTED_FLAGS if flag in campaign.confusion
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


def _has_limits_section(campaign: Campaign) -> bool:
    """Whether the campaign's plant holds joints at their limits, or some episode ended at one."""
    stops = campaign.scenario.get("plant", {}).get("joint_limits") == "stop"
    entries = [e["limits"] for e in campaign.summary["controllers"].values() if "limits" in e]
    return bool(entries) and (stops or any(e["with_active_limit"] for e in entries))


def _limits_section(campaign: Campaign) -> str:
    if not _has_limits_section(campaign):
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


def _linearity_section(campaign: Campaign, report_dir: Path) -> str:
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


def _any_entry(campaign: Campaign) -> dict[str, Any]:
    """The summary entry of the first controller (empty when none)."""
    return next(iter(campaign.summary["controllers"].values()), {})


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
        _scenario_section(campaign),
        _configurations_section(campaign),
        _exclusion_section(campaign, report_dir),
        robots_section(
            campaign.out_dir,
            campaign.controllers,
            report_dir,
            videos=videos,
            scenario_path=scenario_path,
            replayer=ONE_ARM_REPLAY,
        ),
        _profile_section(campaign, report_dir),
        _static_section(campaign),
        _distribution_section(campaign, report_dir),
        _deviation_section(campaign, report_dir),
        _exact_section(campaign),
        _limits_section(campaign),
        _linearity_section(campaign, report_dir),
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
            *((("exact", "Exact prediction"),) if "exact_prediction" in _any_entry(campaign) else ()),
            *((("limits", "Joint limits"),) if _has_limits_section(campaign) else ()),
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
