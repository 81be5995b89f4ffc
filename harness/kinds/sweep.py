"""A sweep as an entry of the registry, over :mod:`harness.campaign.sweep`: a single-arm scenario
with a ``[sweep]`` table, run as one single-arm campaign per point
(:func:`harness.campaign.sweep.run_sweep` with the single-arm kind), each point's directory a
single-arm campaign of its own (its manifest, report and baseline). The sweep itself has
``sweep.json`` and ``sweep.parquet``, its table and its page (:mod:`harness.analysis.report.sweep`).

It stays a wrapper rather than a kind with shards of its own: its points are campaigns that
resume, report and gate one by one, so its plan, shards and finaliser are the single-arm
kind's, point by point; the registry lists it so that no command tests for a sweep itself.
"""

from __future__ import annotations

import functools
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import pyarrow as pa

from harness.analysis.report.sweep import render_sweep_report
from harness.campaign import schemas, store
from harness.campaign.runner import SINGLE_ARM_CAMPAIGN, CampaignPlan, run_campaign
from harness.campaign.shard import AnyTask
from harness.campaign.sweep import SWEEP_MANIFEST, SWEEP_TABLE, point_scenario, run_sweep
from harness.errors import RegressionInputError
from harness.kinds import single_arm
from harness.scenario.loader import parse_scenario
from harness.scenario.model import Scenario


def sweep_summary_table(table: Any) -> str:
    """The end-of-sweep table: per point and controller, kept configurations and the static
    online error's median, IQR and 95th percentile [µm], all axes pooled."""
    header = (
        f"{'point':<34}{'controller':<20}{'kept':>6}{'n':>7}{'median':>11}{'IQR':>11}{'p95':>11}"
        f"{'|err| p95':>11}{'|dev| med':>11}"
    )
    lines = ["static error ‖ε̂‖ - ‖ε_s‖ (H at the settled configuration) in µm, |dev| in mm", header]
    lines.append("-" * len(header))
    for row in table.itertuples():
        lines.append(
            f"{row.point:<34}{row.controller:<20}{row.kept_configs:>6}{row.n:>7}"
            f"{row.median * 1e6:>11.4g}{row.iqr * 1e6:>11.4g}{row.p95 * 1e6:>11.4g}"
            f"{row.abs_p95 * 1e6:>11.4g}{row.dev_median * 1e3:>11.3g}"
        )
    return "\n".join(lines)


class Sweep:
    """A single-arm campaign per point of a ``[sweep]`` table (plants varied key by key)."""

    name = "sweep"
    shard_configs_help = "a sweep: its points' single-arm size"
    replay = None

    def matches_document(self, document: dict[str, Any]) -> bool:
        return "sweep" in document

    def matches_output(self, out_dir: Path, manifest: dict[str, Any] | None) -> bool:
        return (out_dir / SWEEP_MANIFEST).exists() and not (out_dir / store.MANIFEST).exists()

    def owns(self, scenario: Any) -> bool:
        return isinstance(scenario, Scenario) and scenario.sweep is not None

    def load(self, path: Path, document: dict[str, Any]) -> Scenario:
        return parse_scenario(path, document)

    def describe(self, scenario: Scenario, out_dir: Path, executor: str) -> str:
        assert scenario.sweep is not None
        return (
            single_arm.KIND.describe(scenario, out_dir, executor)
            + f"\nsweep: {len(scenario.sweep.points)} points, each a campaign under {out_dir}/<point>/"
        )

    def default_shard_configs(self, scenario: Scenario, workers: int) -> int:
        return single_arm.KIND.default_shard_configs(scenario, workers)

    def plan(self, scenario: Scenario, shard_configs: int) -> list[CampaignPlan]:
        """Each point's plan, in the sweep's order."""
        assert scenario.sweep is not None
        points = scenario.sweep.points
        return [SINGLE_ARM_CAMPAIGN.plan(point_scenario(scenario, p), shard_configs) for p in points]

    def shard_tasks(self, scenario: Scenario, plan: list[CampaignPlan]) -> list[AnyTask]:
        """Every point's shard tasks, point after point."""
        assert scenario.sweep is not None
        return [
            task
            for point, point_plan in zip(scenario.sweep.points, plan, strict=True)
            for task in SINGLE_ARM_CAMPAIGN.shard_tasks(point_scenario(scenario, point), point_plan)
        ]

    def finalize(self, scenario: Scenario, plan: list[CampaignPlan], out_dir: Path) -> dict[str, Any]:
        """Finalise every point in its directory (``out_dir/<point>``); the points' summaries."""
        assert scenario.sweep is not None
        return {
            p.name: SINGLE_ARM_CAMPAIGN.finalize(point_scenario(scenario, p), point_plan, out_dir / p.name)
            for p, point_plan in zip(scenario.sweep.points, plan, strict=True)
        }

    def run(self, scenario: Scenario, out_dir: Path, **options: Any) -> Any:
        """Run every point not finished yet (:func:`~harness.campaign.sweep.run_sweep`); the
        sweep table."""
        point = functools.partial(run_campaign, kind=SINGLE_ARM_CAMPAIGN)
        return run_sweep(scenario, out_dir, run_point=point, **options)

    def console_table(self, result: Any) -> str:
        return sweep_summary_table(result)

    def render_report(
        self, out_dir: Path, report_dir: Path, *, videos: bool = False, scenario_path: Path | None = None
    ) -> Path:
        return render_sweep_report(out_dir)

    def dataset_schemas(self, out_dir: Path, manifest: dict[str, Any]) -> Mapping[str, pa.Schema]:
        return {SWEEP_TABLE: schemas.sweep_schema()}

    def regression_figures(self, summary: dict[str, Any], path: Path) -> dict[str, float | None]:
        raise RegressionInputError(
            f"{path.parent}: a sweep; check-regression takes each point's directory ({path.parent}/<point>)"
        )


KIND = Sweep()
