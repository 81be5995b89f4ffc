"""The single-arm force-step campaign as an experiment kind: the scenario of
:mod:`harness.scenario.model`, the runner's plan, shards and finaliser
(:mod:`harness.campaign.runner`), the page of :mod:`harness.analysis.report` and the figures
of :func:`harness.analysis.regression.summary_figures`. Its manifests record no kind, so it
reads every campaign directory that no other kind claims (the committed baselines' too)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import pyarrow as pa

from harness.analysis.regression import summary_figures
from harness.analysis.report import load_campaign, render_report
from harness.analysis.report.robot_sections import ONE_ARM_REPLAY
from harness.campaign import dataset_schemas
from harness.campaign.runner import (
    DEFAULT_SHARD_EPISODES,
    MIN_SHARDS_PER_WORKER,
    SINGLE_ARM_CAMPAIGN,
    CampaignPlan,
    default_shard_configs,
)
from harness.campaign.shard import AnyTask
from harness.kinds.base import CampaignRun
from harness.paper import PAPER_CONTROLLER, PAPER_STATIC
from harness.scenario.loader import parse_scenario
from harness.scenario.model import Scenario


def _name_width(names: Any) -> int:
    """The controller column's width: 20, or more for a longer name (a plugin's)."""
    return max([20, *(len(str(name)) + 2 for name in names)])


def summary_table(summary: dict[str, Any]) -> str:
    """The end-of-campaign table: kept counts and static errors [µm] beside the paper's."""
    w = _name_width(summary["controllers"])
    header = (
        f"{'controller':<{w}}{'axis':<6}{'kept':>6}{'n':>7}"
        f"{'online med':>12}{'online IQR':>12}{'apriori med':>13}{'apriori IQR':>13}"
        f"{'exact med':>12}{'exact IQR':>12}{'|dev| med':>11}"
        f"{'paper med':>11}{'paper IQR':>11}"
    )
    lines = [
        f"configurations: {summary['configs']['sampled']} sampled, "
        f"{summary['configs']['self_collision']} self-colliding",
        "static error ‖ε̂‖ - ‖ε_s‖ in µm (|dev| in mm)",
        header,
        "-" * len(header),
    ]
    for controller, entry in summary["controllers"].items():
        for axis, stats in entry["axes"].items():
            online, apriori = stats["online"], stats["apriori"]
            exact = stats.get("exact", {"median": math.nan, "iqr": math.nan})
            paper = PAPER_STATIC.get(axis) if controller == PAPER_CONTROLLER else None
            lines.append(
                f"{controller:<{w}}{axis:<6}{entry['kept_configs']:>6}{online['n']:>7}"
                f"{online['median'] * 1e6:>12.4g}{online['iqr'] * 1e6:>12.4g}"
                f"{apriori['median'] * 1e6:>13.4g}{apriori['iqr'] * 1e6:>13.4g}"
                f"{exact['median'] * 1e6:>12.4g}{exact['iqr'] * 1e6:>12.4g}"
                f"{stats['deviation_norm']['median'] * 1e3:>11.3g}"
                + (f"{paper[0]:>11.2f}{paper[1]:>11.2f}" if paper else f"{'':>11}{'':>11}")
            )
        excluded = {k: v for k, v in entry["episodes_by_status"].items() if k != "ok"}
        lines.append(f"{'':<{w}}excluded episodes: {excluded or 'none'}")
        if "exact_prediction" in entry:
            lines.append(f"{'':<{w}}{exact_prediction_line(entry['exact_prediction'])}")
        if entry.get("limits", {}).get("with_active_limit"):
            lines.append(f"{'':<{w}}{limits_line(entry['limits'])}")
    if "linearity" in summary:
        lines += linearity_lines(summary["linearity"])
    return "\n".join(lines)


def limits_line(limits: dict[str, Any]) -> str:
    """The episodes that ended with a joint at its limit, and the predictions' median errors
    on them [µm], in one line."""
    medians = ", ".join(
        f"{name} {stats['median'] * 1e6:.3g}" if stats else f"{name} —"
        for name, stats in limits["limited"].items()
    )
    return (
        f"joint at a limit: {limits['with_active_limit']} of {limits['episodes']} kept episodes; "
        f"median error there [µm]: {medians}"
    )


def exact_prediction_line(stats: dict[str, Any]) -> str:
    """How the exact prediction went for one controller, in one line."""
    agreement = stats["q_agreement_rad"]
    text = f"exact prediction: {stats['predict_failed']} of {stats['predicted']} predict_failed"
    if agreement is not None:
        text += f", |q_pred - q_final| median {agreement:.2g} rad over ok episodes"
    return text


def linearity_lines(linearity: dict[str, Any]) -> list[str]:
    """The largest force at which the linear a-priori prediction stays within tolerance of the
    exact one, per controller."""
    tolerance, quantile = linearity["tolerance"], linearity["quantile"]
    lines = [
        f"linear a-priori prediction (eq. 8/13/18 at q*) within {tolerance * 100:g} % of the exact one "
        f"for {quantile} % of the episodes, up to:"
    ]
    for controller, entry in linearity["controllers"].items():
        forces = entry["forces_n"]
        limit, crossing = entry["limit_n"], entry["limit_interpolated_n"]
        if limit is None:
            text = f"below {min(forces):g} N, the smallest force tested" if forces else "no data"
        elif crossing is None:
            text = f"{limit:g} N, the largest force tested, and beyond"
        else:
            text = f"{limit:g} N tested (the {tolerance * 100:g} % crossing interpolated at {crossing:.3g} N)"
        if forces and entry["p95"][0] is not None:
            text += f"; p95 {entry['p95'][0]:.2g} at {forces[0]:g} N"
        lines.append(f"{controller:<{_name_width(linearity['controllers'])}}{text}")
    return lines


class SingleArm(CampaignRun):
    """One arm, force steps at sampled or listed configurations, one or more controllers."""

    name = "single_arm"  # its manifests record no kind
    shard_configs_help = (
        f"one arm: about {DEFAULT_SHARD_EPISODES} episodes' worth, fewer for a campaign too small to give "
        f"every worker {MIN_SHARDS_PER_WORKER} shards"
    )
    replay = ONE_ARM_REPLAY

    def matches_document(self, document: dict[str, Any]) -> bool:
        return True  # the registry asks it last: a document no other kind claims

    def matches_output(self, out_dir: Path, manifest: dict[str, Any] | None) -> bool:
        return True  # last too: a manifest without a kind, or none (load_campaign says why)

    def owns(self, scenario: Any) -> bool:
        return isinstance(scenario, Scenario)

    def load(self, path: Path, document: dict[str, Any]) -> Scenario:
        return parse_scenario(path, document)

    def describe(self, scenario: Scenario, out_dir: Path, executor: str) -> str:
        return (
            f"campaign {scenario.name}: {scenario.n_configs} configurations, "
            f"{len(scenario.forces.steps())} force steps, "
            f"{len(scenario.controllers)} controllers -> {out_dir} ({executor} executor)"
        )

    def default_shard_configs(self, scenario: Scenario, workers: int) -> int:
        return default_shard_configs(scenario, workers)

    def plan(self, scenario: Scenario, shard_configs: int) -> CampaignPlan:
        return SINGLE_ARM_CAMPAIGN.plan(scenario, shard_configs)

    def shard_tasks(self, scenario: Scenario, plan: CampaignPlan) -> list[AnyTask]:
        return SINGLE_ARM_CAMPAIGN.shard_tasks(scenario, plan)

    def finalize(self, scenario: Scenario, plan: CampaignPlan, out_dir: Path) -> dict[str, Any]:
        return SINGLE_ARM_CAMPAIGN.finalize(scenario, plan, out_dir)

    def console_table(self, result: dict[str, Any]) -> str:
        return summary_table(result)

    def render_report(
        self, out_dir: Path, report_dir: Path, *, videos: bool = False, scenario_path: Path | None = None
    ) -> Path:
        return render_report(load_campaign(out_dir), report_dir, videos=videos, scenario_path=scenario_path)

    def dataset_schemas(self, out_dir: Path, manifest: dict[str, Any]) -> Mapping[str, pa.Schema]:
        return dataset_schemas.single_arm(out_dir, manifest)

    def regression_figures(self, summary: dict[str, Any], path: Path) -> dict[str, float | None]:
        return summary_figures(summary, path)


KIND = SingleArm()
