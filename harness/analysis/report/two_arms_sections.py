"""The sections of a two-arm campaign's report (:mod:`harness.analysis.report.two_arms`): the
scenario, the errors of every prediction, the paper's Fig. 5, the compensation (eq. 23-24),
the load shares and the welds' deflection."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pyarrow as pa

from harness.analysis import two_arm_figures
from harness.analysis.figures import si_length
from harness.analysis.html_page import escape, html_table
from harness.campaign import store
from harness.errors import HarnessError
from harness.paper import PAPER_COMPENSATION, PAPER_EQ22_ERROR


class TwoArmReportError(HarnessError):
    """A two-arm campaign directory the report cannot use; the message names the file."""


def length_text(value: float | None, digits: int = 3) -> str:
    """A length [m] with an SI prefix, ``—`` for None."""
    return "—" if value is None else si_length(float(value), digits)


def mean_std_text(stats: dict[str, Any]) -> str:
    """``mean ± std`` of a described statistic, as lengths."""
    return f"{length_text(stats['mean'])} ± {length_text(stats['std'])}"


def largest_change(c: dict[str, Any]) -> float:
    """The largest relative change of a compensation over its configurations."""
    values = [f["relative_change"] for f in c["by_config"].values()]
    return float(np.nanmax(values)) if values else float("nan")


def _norm(frame: pd.DataFrame, column: str) -> np.ndarray:
    return np.linalg.norm(store.column_matrix(frame, column), axis=1) if len(frame) else np.zeros(0)


def scenario_section(manifest: dict[str, Any], configs: pd.DataFrame) -> str:
    s = manifest["scenario"]
    arms, interface, weld = s["two_arms"], s["two_arms"]["interface"], s["two_arms"]["weld"]
    timing = s["timing"]
    rows = [
        [
            "scenario",
            f"<b>{escape(s['name'])}</b>, digest <code>{escape(manifest['scenario_digest'][:16])}…</code>",
        ],
        [
            "bases",
            f"arm 1 {escape(arms['base_pose_1'])}, arm 2 {escape(arms['base_pose_2'])} "
            "(x, y, z m; roll, pitch, yaw rad)",
        ],
        [
            "interface",
            f"{interface['mass_kg']:g} kg box {escape(interface['size_m'])} m; tool frames at "
            f"{escape(interface['tcp_1'])} "
            f"and {escape(interface['tcp_2'])}; hook at {escape(interface['hook_m'])} m",
        ],
        ["welds", f"solref {escape(weld['solref'])}, solimp {escape(weld['solimp'])}"],
        ["load", f"{escape(s['load'])} (N, N·m at the hook, world axes)"],
        ["controller", escape(s["controller"])],
        ["gain pairs", escape(s["gains"]["pairs"])],
        ["compensation", escape(s.get("compensation", "none"))],
        [
            "timeline",
            f"dt {timing['dt'] * 1e3:g} ms; hold {timing['hold']:g} s, load {timing['force']:g} s"
            + (
                f" and on until the hook is still, {timing['force_max']:g} s at most"
                if timing.get("force_max")
                else ""
            )
            + f", release {timing['release']:g} s",
        ],
        ["criteria", escape(s["criteria"])],
        ["versions", escape(manifest.get("versions"))],
        ["git commit", f"<code>{escape(manifest.get('git_commit'))}</code>"],
        ["wall time", f"{manifest.get('wall_time_s') or 0:.0f} s"],
    ]
    config_rows = [
        [
            escape(r["name"]),
            escape(r["kind"]),
            escape(np.round(np.asarray(r["interface_pose"]), 3).tolist()),
            escape(np.round(np.asarray(r["q_star_1"]), 3).tolist()),
            escape(np.round(np.asarray(r["q_star_2"]), 3).tolist()),
        ]
        for _, r in configs.head(20).iterrows()
    ]
    more = (
        f"<p class='note'>and {len(configs) - 20} more in configs.parquet.</p>" if len(configs) > 20 else ""
    )
    return (
        '<section id="scenario"><h2>Scenario</h2>'
        + html_table(["", ""], rows, numeric_from=2)
        + "<h3>Configurations</h3>"
        + html_table(
            ["name", "kind", "interface pose", "q*₁ [rad]", "q*₂ [rad]"], config_rows, numeric_from=5
        )
        + more
        + "</section>"
    )


def errors_section(
    episodes: pd.DataFrame, summary: dict[str, Any], variants: list[str], report_dir: Path
) -> str:
    ok = episodes[episodes["status"] == "ok"]
    name = "two-arm-errors.png"
    two_arm_figures.error_figure(ok, variants, report_dir / name)
    rows = []
    for _, r in episodes.iterrows():
        good = r["status"] == "ok"

        def cell(column: str, row: pd.Series = r, good: bool = good) -> str:
            return length_text(row[column]) if good else ""

        share = np.asarray(r["load_share_sim_1"], dtype=float)
        share_pred = np.asarray(r["load_share_pred_1"], dtype=float)
        load_z = float(np.asarray(r["wrench"])[2])
        rows.append(
            [
                escape(r["config_name"]),
                escape(r["variant"]),
                escape(r["status"]),
                length_text(float(np.linalg.norm(np.asarray(r["dev_sim"])))) if good else "",
                cell("err_6d"),
                cell("err_6d_vector"),
                cell("err_6d_first_order"),
                cell("err_6d_apriori"),
                cell("err_eq22"),
                cell("err_eq22_apriori"),
                f"{share[2] / load_z:.3f} / {share_pred[2] / load_z:.3f}" if good and load_z else "",
            ]
        )
    paper = summary["paper_comparison"]
    return (
        '<section id="errors"><h2>Prediction errors per configuration and gain pair</h2>'
        "<p>At the static state of each episode: <b>6-D online</b>, each arm's 6-D stiffness K_i = H_i⁻¹ at "
        "its "
        "settled configuration moved to the hook with the interface's adjoint and summed, (Σ K_i)⁻¹ w, each "
        "state predicted from x* with everything acting on it (the interface's weight, then the load too) "
        "and "
        "the two subtracted, the tool points' displacement taken through the interface's actual rotation; "
        "<b>first order</b>, the same with the adjoint at the settled pose only; <b>a priori</b>, the linear "
        "law "
        "at q*; <b>eq. 22</b>, the paper's, positions only, each arm's 3 × 3 compliance at its own tool "
        "point, "
        "against the mean of the two tool points' deviations (the paper's comparison). The vector column is "
        "‖ε̂ − ε_s‖ of the 6-D online prediction. The load share is arm 1's vertical share of the load, "
        "simulated (from its joint torques) / predicted.</p>"
        + html_table(
            [
                "configuration",
                "gains",
                "status",
                "‖ε_s‖ (hook)",
                "6-D online",
                "6-D online, vector",
                "6-D first order",
                "6-D a priori",
                "eq. 22 online",
                "eq. 22 a priori",
                "arm 1's share sim / pred",
            ],
            rows,
            numeric_from=3,
        )
        + "<p>Over the gain pairs (compensations aside), eq. 22's error is "
        f"<b>{mean_std_text(paper['eq22_error_m'])}</b> "
        f"(mean ± std; the paper, measured on two Pandas: {length_text(PAPER_EQ22_ERROR[0])} ± "
        f"{length_text(PAPER_EQ22_ERROR[1])}); the online 6-D prediction's "
        f"{mean_std_text(paper['err_6d_m'])}.</p>"
        f'<figure><img src="{name}" alt="static errors per variant"><figcaption>|static error| of each '
        "prediction per gain variant, each point a configuration.</figcaption></figure></section>"
    )


def fig5_section(
    out_dir: Path, episodes: pd.DataFrame, scenario: dict[str, Any], summary: dict[str, Any], report_dir: Path
) -> str:
    names = list(dict.fromkeys(episodes["config_name"]))
    config = "quasi-neutral" if "quasi-neutral" in names else names[0]
    compensation = summary.get("compensation") or {}
    wanted = [
        compensation.get("reference"),
        compensation.get("uncompensated"),
        *compensation.get("variants", {}),
    ]
    wanted = [w for w in dict.fromkeys(wanted) if w] or list(dict.fromkeys(episodes["variant"]))[:3]
    chosen = episodes[(episodes["config_name"] == config) & episodes["variant"].isin(wanted)]
    ids = chosen["episode_id"].to_numpy()
    try:
        traces = store.read_traces(out_dir)
    except (OSError, ValueError, KeyError, pa.ArrowException) as exc:
        raise TwoArmReportError(f"{out_dir / store.TRACES}: cannot be read ({exc})") from None
    traces = traces[traces["episode_id"].isin(ids)]
    by_variant = {
        v: traces[traces["episode_id"] == chosen.loc[chosen["variant"] == v, "episode_id"].iloc[0]]
        for v in wanted
        if (chosen["variant"] == v).any()
    }
    name = "fig5.png"
    force_s = float(scenario["timing"]["force"])
    two_arm_figures.fig5_figure(by_variant, force_s, f"configuration {config}", report_dir / name)
    plateau = []
    for v, frame in by_variant.items():
        last = frame[(frame["t"] > 0.75 * force_s) & (frame["t"] < force_s)]
        sim = np.linalg.norm(last[[f"dev_sim_{a}" for a in "xyz"]].to_numpy(dtype=float), axis=1)
        pred = np.linalg.norm(last[[f"dev_pred_{a}" for a in "xyz"]].to_numpy(dtype=float), axis=1)
        plateau.append(
            [
                escape(v),
                length_text(float(np.mean(sim))) if len(sim) else "",
                length_text(float(np.mean(pred - sim))) if len(sim) else "",
            ]
        )
    return (
        '<section id="fig5"><h2>Deviation over time (the paper’s Fig. 5)</h2>'
        f'<figure><img src="{name}" alt="deviation norm over time"><figcaption>The hook’s deviation norm in '
        f"configuration <b>{escape(config)}</b>, simulated (solid blue) and predicted online "
        "(dashed orange, the "
        "6-D prediction at the configuration of each sample with the load acting then, zero before and "
        "after), "
        "for the reference pair, the pair after arm 1’s loss and each compensation; the dashed purple line "
        "is "
        "the load’s onset, the dotted grey one its release. The prediction follows the step at once while "
        "the "
        "arms take time to move. The deviation is measured from the state just before the load: what moves "
        "before the onset is the interface’s own weight settling onto the arms during the hold."
        "</figcaption></figure>"
        + html_table(["gains", "‖ε_s‖ over the plateau", "predicted − simulated over the plateau"], plateau)
        + "<p class='note'>Plateau: the last quarter of the load step, as the paper averages its plateau.</p>"
        "</section>"
    )


def compensation_section(episodes: pd.DataFrame, summary: dict[str, Any]) -> str:
    compensation = summary.get("compensation")
    if not compensation:
        return ""
    rows = []
    for label, c in compensation["variants"].items():
        mine = episodes[episodes["variant"] == label].set_index("config_name")
        for config, figures in c["by_config"].items():
            K2 = np.asarray(mine.loc[config, "kp_matrix_2"], dtype=float).reshape(6, 6)
            eig = np.linalg.eigvals(K2).real if np.isfinite(K2).all() else np.full(6, np.nan)
            rows.append(
                [
                    escape(label),
                    escape(config),
                    escape(mine.loc[config, "compensation_at"]) if "compensation_at" in mine else "",
                    length_text(figures["deviation_norm_m"]),
                    length_text(figures["reference_norm_m"]),
                    f"{100 * figures['relative_change']:.3g} %",
                    length_text(figures["norm_difference_m"]),
                    f"{eig.min():.4g} – {eig.max():.4g}",
                    f"{float(mine.loc[config, 'max_pole_real']):.3g}",
                ]
            )
    summary_rows = [
        [
            escape(label),
            str(c["configs"]),
            f"{100 * c['relative_change']['median']:.3g} % (largest {100 * largest_change(c):.3g} %)",
            mean_std_text(c["norm_difference_m"]),
            f"{c['max_pole_real']:.3g}" if c["max_pole_real"] is not None else "—",
        ]
        for label, c in compensation["variants"].items()
    ]
    return (
        '<section id="compensation"><h2>Compensation (eq. 23–24)</h2>'
        f"<p>Arm 1 drops from the reference pair <b>{escape(compensation['reference'])}</b> to "
        f"<b>{escape(compensation['uncompensated'])}</b>; arm 2's K_Px follows eq. 23, "
        "ΔK₂ = −Λ₂⁻¹ Λ₁ ΔK₁ (eq. "
        "24 as "
        "printed drops the minus sign), a full matrix: <b>paper</b> on the position blocks at the tool "
        "points, "
        "<b>adjoint</b> on the 6-D stiffnesses moved to the hook; each with Λ_i and the lever arms at q* "
        "(<code>q_star</code>) or where the reference pair settles under the load (<code>loaded</code>). "
        "|Δdev|/|dev| is the norm of the difference between the compensated and the reference deviation "
        "vectors over the reference's norm; ‖dev‖ − ‖dev_ref‖ the difference of norms, the paper's "
        f"{length_text(PAPER_COMPENSATION[0])} ± {length_text(PAPER_COMPENSATION[1])}. "
        "The poles are those of the "
        "closed chain linearised at q* (the largest real part, negative: stable); arm 2's K_Px eigenvalues "
        "are all real and positive, and its damping 2 K_Px^½ makes each of its own modes critically "
        "damped.</p>"
        + html_table(
            [
                "variant",
                "configs",
                "|Δdev|/|dev| median",
                "‖dev‖ − ‖dev_ref‖",
                "largest pole real part [1/s]",
            ],
            summary_rows,
        )
        + html_table(
            [
                "variant",
                "configuration",
                "evaluated at",
                "‖dev‖",
                "‖dev_ref‖",
                "|Δdev|/|dev_ref|",
                "‖dev‖ − ‖dev_ref‖",
                "arm 2's K_Px eigenvalues [1/s²]",
                "largest pole real part [1/s]",
            ],
            rows,
            numeric_from=3,
        )
        + "</section>"
    )


def share_section(episodes: pd.DataFrame) -> str:
    ok = episodes[episodes["status"] == "ok"]
    rows = []
    for _, r in ok.iterrows():
        sim, pred = (
            np.asarray(r["load_share_sim_1"], dtype=float),
            np.asarray(r["load_share_pred_1"], dtype=float),
        )
        rows.append(
            [
                escape(r["config_name"]),
                escape(r["variant"]),
                escape(np.round(sim, 4).tolist()),
                escape(np.round(pred, 4).tolist()),
                f"{np.linalg.norm(sim - pred):.3g}",
            ]
        )
    return (
        '<section id="shares"><h2>Who carries the load</h2>'
        "<p>Arm 1's share of the load's force [N]: simulated, from its joint torques at the static states "
        "before "
        "and under the load (w = −(J Jᵀ)⁻¹ J (τ − g) with Pinocchio's J and g), and predicted online, "
        "K_1 (Σ K_i)⁻¹ w at the hook. Arm 2 carries the rest.</p>"
        + html_table(
            ["configuration", "gains", "simulated [N]", "predicted [N]", "difference [N]"],
            rows,
            numeric_from=2,
        )
        + "</section>"
    )


def weld_section(episodes: pd.DataFrame, summary: dict[str, Any]) -> str:
    ok = episodes[episodes["status"] == "ok"]
    deviation = _norm(ok, "dev_pred_6d")
    rows = [
        [
            escape(r["config_name"]),
            escape(r["variant"]),
            length_text(r["weld_residual_hold_m"]),
            length_text(r["weld_residual_m"]),
            f"{r['weld_residual_rad']:.3g}",
            length_text(r["weld_hook_shift_m"]),
            f"{100 * r['weld_hook_shift_m'] / d:.2g} %" if d > 0 else "",
        ]
        for (_, r), d in zip(ok.iterrows(), deviation, strict=True)
    ]
    w = summary["weld"]
    return (
        '<section id="welds"><h2>The welds’ own deflection</h2>'
        "<p>MuJoCo's weld is a soft constraint: each arm's tool frame sits a little off its end of the "
        "interface, by the residual below (the larger of the two welds), at rest under the interface's "
        "weight "
        "and at the static state under the load. The hook shift bounds what that give moves the hook: the "
        "residual's change plus its rotation times the lever from the hook to the weld. It must stay below "
        f"1 % of the predicted deviation: at most {100 * w['hook_shift_over_deviation']['p95']:.2g} % (p95) "
        "here.</p>"
        + html_table(
            [
                "configuration",
                "gains",
                "residual at rest",
                "residual under load",
                "rotation under load [rad]",
                "hook shift",
                "of the deviation",
            ],
            rows,
            numeric_from=2,
        )
        + "</section>"
    )
