"""The report of an N-arm campaign: ``campaign-report DIR`` on a campaign of kind ``arms``.

It writes ``DIR/report/index.html`` and a PNG figure per plant, a page that opens offline, with:

- the scenario: the arms (robot, base pose, grasp, controller), the object, the load, the
  plants, the configurations;
- the issue's targets with their values and pass or fail, per plant (online 6-D error < 1 µm
  in median, adjoint compensation within 1 %, weld deflection < 1 % of the deviation);
- the errors of the predictions per plant and gain variant: the online 6-D prediction at the
  hook (eq. 21 for r arms, the 6-D adjoint law), its first-order form, the a-priori one, and the
  paper's eq. 22 against the mean of the tool points, beside the ideal plant's and the paper's
  two-arm measurement (0.12 ± 0.22 mm);
- each arm's share of the load per configuration and gain tuple, from the weld's force, from
  its joint torques and predicted, per plant;
- the compensations against the reference tuple, with the gains the other arms took and the
  closed chain's stability;
- the welds' own deflection against the deviation.

:func:`summary_table` is the text ``run-campaign`` prints at the end of an N-arm campaign.
"""

from __future__ import annotations

import html
import time
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pyarrow as pa

from harness.analysis import two_arm_figures
from harness.analysis.figures import si_length
from harness.analysis.html_page import PAGE_CSS
from harness.campaign import dataset_schemas, store
from harness.errors import HarnessError, OutputError


class ArmsReportError(HarnessError):
    """An N-arm campaign directory the report cannot use; the message names the file."""


def _length(value: float | None, digits: int = 3) -> str:
    if value is None or not np.isfinite(value):
        return "—"
    return si_length(float(value), digits)


def _pm(stats: dict[str, Any]) -> str:
    """``mean ± std`` of a described statistic, as lengths."""
    return f"{_length(stats['mean'])} ± {_length(stats['std'])}"


def _percent(value: float | None) -> str:
    return "—" if value is None or not np.isfinite(value) else f"{100 * value:.3g} %"


def _target_value(name: str, value: float | None) -> str:
    return _length(value) if name == "online_6d_median" else _percent(value)


def summary_table(summary: dict[str, Any]) -> str:
    """The end-of-campaign table of an N-arm campaign (lengths with SI prefixes)."""
    header = (
        f"{'plant':<10}{'variant':<34}{'ok':>7}{'|dev| med':>12}{'6-D vector':>12}{'6-D online':>12}"
        f"{'a priori':>12}{'eq. 22':>12}"
    )
    lines = [
        f"{summary['n_arms']} arms; configurations: {summary['configs']['named']} named, "
        f"{summary['configs']['random']} random; episodes by status: {summary['episodes_by_status']}",
        "static error, median: ‖ε̂ − ε_s‖ (6-D vector) and ‖ε̂‖ − ‖ε_s‖ (6-D at the hook, eq. 22 at the "
        "tool points' mean)",
        header,
        "-" * len(header),
    ]
    for plant, p in summary["plants"].items():
        for variant, v in p["variants"].items():
            lines.append(
                f"{plant:<10}{variant:<34}{v['ok']:>4}/{v['episodes']:<2}"
                f"{_length(v['deviation_norm']['median']):>12}{_length(v['err_6d_vector']['median']):>12}"
                f"{_length(v['err_6d']['median']):>12}{_length(v['err_6d_apriori']['median']):>12}"
                f"{_length(v['err_eq22']['median']):>12}"
            )
    paper = summary["paper_eq22_error_m"]
    for plant, p in summary["plants"].items():
        lines.append(
            f"{plant}: eq. 22 error over the gain tuples {_pm(p['eq22_error_m'])} (the paper's two arms: "
            f"{_length(paper['mean'])} ± {_length(paper['std'])})"
        )
        for name, t in p["targets"].items():
            lines.append(
                f"  target {name}: {_target_value(name, t['value'])} "
                f"(limit {_target_value(name, t['limit'])}) {'PASS' if t['pass'] else 'FAIL'}"
            )
    return "\n".join(lines)


def _e(value: object) -> str:
    return html.escape(str(value))


def _table(header: list[str], rows: list[list[str]], numeric_from: int = 1) -> str:
    def cells(tag: str, values: list[str]) -> str:
        return "".join(
            f'<{tag} class="num">{v}</{tag}>' if i >= numeric_from else f"<{tag}>{v}</{tag}>"
            for i, v in enumerate(values)
        )

    body = "\n".join(f"<tr>{cells('td', row)}</tr>" for row in rows)
    head = f"<thead><tr>{cells('th', header)}</tr></thead>"
    return f'<div class="wide"><table>{head}<tbody>{body}</tbody></table></div>'


def _read(out_dir: Path) -> tuple[dict[str, Any], dict[str, Any], pd.DataFrame, pd.DataFrame]:
    manifest = store.read_json_object(out_dir / store.MANIFEST, ArmsReportError, "a campaign file")
    summary = store.read_json_object(out_dir / store.SUMMARY, ArmsReportError, "a campaign file")
    if summary.get("kind") != store.ARMS_KIND:
        raise ArmsReportError(f"{out_dir / store.SUMMARY}: not an N-arm campaign's summary")
    for name in (store.EPISODES, store.CONFIGS):
        if not (out_dir / name).exists():
            raise ArmsReportError(
                f"{out_dir / name}: no such file or directory; is {out_dir} a finished campaign?"
            )
    dataset_schemas.check(out_dir, dataset_schemas.arms(out_dir, manifest))
    try:
        episodes = store.read_episodes_table(out_dir)
        configs = pd.read_parquet(out_dir / store.CONFIGS)
    except (OSError, ValueError, KeyError, pa.ArrowException) as exc:
        raise ArmsReportError(f"{out_dir}: cannot be read as an N-arm campaign ({exc})") from None
    return manifest, summary, episodes, configs


def render_arms_report(out_dir: Path, report_dir: Path) -> Path:
    """Write the N-arm report into ``report_dir``; the path of its ``index.html``.

    Raises:
        ArmsReportError: a file of the campaign is missing or unreadable.
        OutputError: ``report_dir`` cannot be written.
    """
    manifest, summary, episodes, configs = _read(out_dir)
    try:
        report_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"cannot write the report to {report_dir}: {exc.strerror or exc}") from None
    scenario = manifest["scenario"]
    try:
        sections = [
            _scenario_section(scenario, summary, configs),
            _targets_section(summary),
            _errors_section(episodes, summary, report_dir),
            _share_section(summary),
            _compensation_section(summary),
            _weld_section(summary),
        ]
    except (KeyError, TypeError, ValueError) as exc:
        raise ArmsReportError(
            f"{out_dir / store.SUMMARY}: not the summary this harness writes "
            f"({exc.__class__.__name__}: {exc})"
        ) from None
    page = f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8">
<title>N-arm campaign {_e(scenario["name"])}</title>
<style>{PAGE_CSS}</style></head>
<body>
<h1>N-arm campaign <code>{_e(scenario["name"])}</code>: {summary["n_arms"]} arms carrying one load</h1>
<p class="sub">{summary["n_arms"]} arms holding a rigid object, a load at its hook, each arm its own
controller knowing only its own arm; MuJoCo against Pinocchio's predictions after Fortineau, Padois and Daney
(hal-04410256), sections III-B/C and VI-B, eq. 21 for r = {summary["n_arms"]}. Data in
<code>{_e(out_dir.resolve())}</code>; report written {_e(time.strftime("%Y-%m-%d %H:%M"))}.</p>
<nav><a href="#scenario">Scenario</a> <a href="#targets">Targets</a> <a href="#errors">Errors</a>
<a href="#shares">Load shares</a> <a href="#compensation">Compensation</a> <a href="#welds">Welds</a></nav>
{"".join(sections)}
</body></html>
"""
    index = report_dir / "index.html"
    try:
        index.write_text(page, encoding="utf-8")
    except OSError as exc:
        raise OutputError(f"cannot write {index}: {exc.strerror or exc}") from None
    return index


def _scenario_section(scenario: dict[str, Any], summary: dict[str, Any], configs: pd.DataFrame) -> str:
    arms = [
        [
            str(i + 1),
            _e(a["robot"].get("model") or a["robot"].get("urdf")),
            _e(", ".join(f"{v:.4g}" for v in a["robot"].get("base_pose", []))),
            _e(", ".join(f"{v:.4g}" for v in a["grasp"])),
            _e(", ".join(f"{k} = {v}" if k != "name" else v for k, v in a["controller"].items())),
        ]
        for i, a in enumerate(scenario["arms"])
    ]
    o = scenario["object"]
    plant = scenario.get("plant") or {}
    plants = ", ".join(summary["plants"])
    rows = [
        [_e(c["name"]), _e(c["kind"]), _e(", ".join(f"{v:.3g}" for v in c["object_pose"]))]
        for _, c in configs.iterrows()
    ]
    return (
        '<section id="scenario"><h2>Scenario</h2>'
        + _table(
            ["arm", "robot", "base pose (x, y, z [m], roll, pitch, yaw [rad])", "grasp in O", "controller"],
            arms,
            numeric_from=9,
        )
        + f"<p>Object: {_e(o)}; load {_e(scenario['load'])}; gain tuples {_e(scenario['gains']['tuples'])}; "
        f"plant {_e(plant or 'ideal')}; episodes on the plants: <b>{_e(plants)}</b> "
        "(<code>scenario</code> is the scenario's <code>[plant]</code>, <code>ideal</code> the ideal one "
        "beside it).</p>"
        + _table(["configuration", "kind", "object pose"], rows, numeric_from=9)
        + "</section>"
    )


def _targets_section(summary: dict[str, Any]) -> str:
    rows = []
    for plant, p in summary["plants"].items():
        for name, t in p["targets"].items():
            rows.append(
                [
                    _e(plant),
                    _e(t["what"]),
                    _target_value(name, t["value"]),
                    "&lt; " + _target_value(name, t["limit"]),
                    "<b>pass</b>" if t["pass"] else "<b>FAIL</b>",
                ]
            )
    return (
        "<section id=\"targets\"><h2>Targets</h2><p>Issue 19's targets, as for two arms, over each plant's "
        "<code>ok</code> episodes. The adjoint compensation is the stiffness split's, evaluated where the "
        "arms carry the load; it fails too if one of its episodes is not <code>ok</code>.</p>"
        + _table(["plant", "figure", "value", "target", ""], rows, numeric_from=2)
        + "</section>"
    )


def _errors_section(episodes: pd.DataFrame, summary: dict[str, Any], report_dir: Path) -> str:
    out = [
        '<section id="errors"><h2>Prediction errors per plant and gain variant</h2>'
        "<p>At the static state of each episode (medians over its <code>ok</code> configurations): "
        "<b>6-D online</b>, eq. 21 for r arms, each arm's 6-D stiffness at its settled configuration moved "
        "to the hook with the object's adjoint and summed, ‖ε̂‖ − ‖ε_s‖ and the vector error ‖ε̂ − ε_s‖; "
        "<b>first order</b>, the same with the adjoint at the settled pose only; <b>a priori</b>, at q*; "
        "<b>eq. 22</b>, the paper's, positions only, against the mean of the tool points' deviations. The "
        "predictions know nothing of the plant's friction.</p>"
    ]
    paper = summary["paper_eq22_error_m"]
    lines = []
    for plant, p in summary["plants"].items():
        rows = [
            [
                _e(variant),
                f"{v['ok']}/{v['episodes']}",
                _length(v["deviation_norm"]["median"]),
                _length(v["err_6d"]["median"]),
                _length(v["err_6d_vector"]["median"]),
                _length(v["err_6d_first_order"]["median"]),
                _length(v["err_6d_apriori"]["median"]),
                _length(v["err_eq22"]["median"]),
            ]
            for variant, v in p["variants"].items()
        ]
        out.append(
            f"<h3>plant <code>{_e(plant)}</code></h3>"
            + _table(
                ["variant", "ok", "‖ε_s‖", "6-D online", "6-D vector", "first order", "a priori", "eq. 22"],
                rows,
            )
        )
        ok = episodes[(episodes["status"] == "ok") & (episodes["plant"] == plant)]
        name = f"arms-errors-{plant}.png"
        two_arm_figures.error_figure(ok, list(p["variants"]), report_dir / name)
        out.append(
            f'<figure><img src="{name}" alt="static errors, plant {_e(plant)}"><figcaption>|static error| '
            f"of each prediction per gain variant on the plant <code>{_e(plant)}</code>, each point a "
            "configuration.</figcaption></figure>"
        )
        lines.append(
            f"<li>plant <code>{_e(plant)}</code>: eq. 22's error <b>{_pm(p['eq22_error_m'])}</b>, the online "
            f"6-D prediction's {_pm(p['err_6d_m'])}</li>"
        )
    out.append(
        "<p>Over the gain tuples (compensations aside), mean ± std; the paper's two-arm measurement on two "
        f"Pandas: <b>{_length(paper['mean'])} ± {_length(paper['std'])}</b>.</p><ul>"
        + "".join(lines)
        + "</ul></section>"
    )
    return "".join(out)


def _share_section(summary: dict[str, Any]) -> str:
    out = [
        '<section id="shares"><h2>Load shares</h2><p>Each arm\'s vertical share of the load (a fraction '
        "of its vertical force) per configuration and gain tuple: from the weld's force on the arm (what it "
        "carries, friction included), from its joint torques (what a real robot measures) and predicted "
        "online; weld / torques / predicted.</p>"
    ]
    for plant, p in summary["plants"].items():
        rows = []
        for config, variants in p["shares"].items():
            for variant, s in variants.items():
                rows.append(
                    [_e(config), _e(variant)]
                    + [
                        f"{w:.3f} / {t:.3f} / {q:.3f}"
                        for w, t, q in zip(s["weld"], s["torques"], s["pred"], strict=True)
                    ]
                )
        n = summary["n_arms"]
        out.append(
            f"<h3>plant <code>{_e(plant)}</code></h3>"
            + _table(["configuration", "gains", *(f"arm {i + 1}" for i in range(n))], rows, numeric_from=2)
        )
    return "".join(out) + "</section>"


def _compensation_section(summary: dict[str, Any]) -> str:
    out = ['<section id="compensation"><h2>Compensation</h2>']
    for plant, p in summary["plants"].items():
        c = p.get("compensation")
        if not c:
            continue
        rows = []
        for label, v in c["variants"].items():
            eig = v["others_kp_eigenvalues"]
            rows.append(
                [
                    _e(label),
                    f"{v['ok']}/{v['episodes']}",
                    _percent(v["relative_change"]["median"]),
                    _percent(v["relative_change"]["max"]),
                    _pm(v["norm_difference_m"]),
                    f"{eig[0]:.4g} – {eig[1]:.4g}" if eig else "—",
                    f"{v['max_pole_real']:.3g}" if v["max_pole_real"] is not None else "—",
                ]
            )
        out.append(
            f"<h3>plant <code>{_e(plant)}</code>: {_e(c['uncompensated'])} back to {_e(c['reference'])}</h3>"
            + _table(
                [
                    "variant",
                    "ok",
                    "‖Δε‖/‖ε_ref‖ median",
                    "largest",
                    "‖ε‖ − ‖ε_ref‖",
                    "other arms' K_Px eigenvalues [1/s²]",
                    "largest pole real part [1/s]",
                ],
                rows,
            )
        )
    return "".join(out) + "</section>"


def _weld_section(summary: dict[str, Any]) -> str:
    rows = [
        [
            _e(plant),
            _length(p["weld"]["residual_m"]["median"]),
            f"{p['weld']['residual_rad']['median']:.3g}",
            _length(p["weld"]["hook_shift_m"]["max"]),
            _percent(p["weld"]["hook_shift_over_deviation"]["max"]),
        ]
        for plant, p in summary["plants"].items()
    ]
    return (
        '<section id="welds"><h2>Welds</h2><p>The welds are soft constraints: their residual under the load, '
        "and a bound on what their give moves the hook (the residual's change plus the rotation times the "
        "lever to the farthest weld), against the hook's deviation.</p>"
        + _table(
            [
                "plant",
                "residual, median",
                "rotation [rad], median",
                "hook shift, largest",
                "over ‖ε_s‖, largest",
            ],
            rows,
        )
        + "</section>"
    )
