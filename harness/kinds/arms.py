"""The N-arm campaign (``[[arms]]`` tables: N arms holding one object) as an experiment kind:
its scenario (:mod:`harness.scenario.arms`), shards and finaliser
(:mod:`harness.campaign.arms_campaign`) and page (:mod:`harness.analysis.report.arms`). It has
no replay and no regression figures yet. Its manifests record ``scenario.kind = "arms"``."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import pyarrow as pa

from harness.analysis.report.arms import render_arms_report, summary_table
from harness.campaign import arms_campaign, dataset_schemas, store
from harness.campaign.shard import AnyTask
from harness.errors import RegressionInputError
from harness.kinds.base import CampaignRun, manifest_scenario_kind
from harness.scenario.arms import ArmsScenario
from harness.scenario.arms_parser import is_arms_document, parse_arms_scenario


class Arms(CampaignRun):
    """N arms welded to one object, gain variants on one or more plants."""

    name = store.ARMS_KIND
    shard_configs_help = f"N arms: {arms_campaign.ARMS_SHARD_CONFIGS}"
    replay = None

    def matches_document(self, document: dict[str, Any]) -> bool:
        return is_arms_document(document)

    def matches_output(self, out_dir: Path, manifest: dict[str, Any] | None) -> bool:
        return manifest_scenario_kind(manifest) == self.name

    def owns(self, scenario: Any) -> bool:
        return isinstance(scenario, ArmsScenario)

    def load(self, path: Path, document: dict[str, Any]) -> ArmsScenario:
        return parse_arms_scenario(path, document)

    def describe(self, scenario: ArmsScenario, out_dir: Path, executor: str) -> str:
        return (
            f"{scenario.n_arms}-arm campaign {scenario.name}: {scenario.n_configs} configurations, "
            f"{len(scenario.variants())} gain variants on {len(scenario.plants)} plants -> {out_dir} "
            f"({executor} executor)"
        )

    def default_shard_configs(self, scenario: ArmsScenario, workers: int) -> int:
        return arms_campaign.ARMS_SHARD_CONFIGS

    def plan(self, scenario: ArmsScenario, shard_configs: int) -> list[AnyTask]:
        return list(arms_campaign.shard_tasks(scenario, shard_configs))

    def shard_tasks(self, scenario: ArmsScenario, plan: list[AnyTask]) -> list[AnyTask]:
        return plan

    def finalize(self, scenario: ArmsScenario, plan: list[AnyTask], out_dir: Path) -> dict[str, Any]:
        return arms_campaign.finalize(scenario, out_dir)

    def console_table(self, result: dict[str, Any]) -> str:
        return summary_table(result)

    def render_report(
        self, out_dir: Path, report_dir: Path, *, videos: bool = False, scenario_path: Path | None = None
    ) -> Path:
        return render_arms_report(out_dir, report_dir)

    def dataset_schemas(self, out_dir: Path, manifest: dict[str, Any]) -> Mapping[str, pa.Schema]:
        return dataset_schemas.arms(out_dir, manifest)

    def regression_figures(self, summary: dict[str, Any], path: Path) -> dict[str, float | None]:
        raise RegressionInputError(f"{path.parent / store.MANIFEST}: no baseline figures for kind arms")


KIND = Arms()
