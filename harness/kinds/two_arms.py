"""The two-arm campaign (two Pandas holding one load) as an experiment kind: the ``[two_arms]``
scenario (:mod:`harness.scenario.two_arms`), its shards and finaliser
(:mod:`harness.campaign.two_arm_campaign`), its page (:mod:`harness.analysis.report.two_arms`)
and its replay (:mod:`harness.render.replay_two_arms`). The regression gate has no figures for
it. Its manifests record ``scenario.kind = "two_arms"``."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import pyarrow as pa

from harness.analysis.report.robot_sections import TWO_ARM_REPLAY
from harness.analysis.report.two_arms import render_two_arm_report, summary_table
from harness.campaign import dataset_schemas, store, two_arm_campaign
from harness.campaign.shard import AnyTask
from harness.errors import RegressionInputError
from harness.kinds.base import CampaignRun, manifest_scenario_kind
from harness.scenario.model import TWO_ARMS
from harness.scenario.two_arms import TwoArmScenario
from harness.scenario.two_arms_parser import parse_two_arm_scenario


class TwoArms(CampaignRun):
    """Two arms welded to one object, gain variants at solved configurations."""

    name = store.TWO_ARM_KIND
    shard_configs_help = (
        f"two arms: {two_arm_campaign.TWO_ARM_SHARD_CONFIGS}, each configuration having an episode per "
        "gain variant"
    )
    replay = TWO_ARM_REPLAY

    def matches_document(self, document: dict[str, Any]) -> bool:
        return TWO_ARMS in document

    def matches_output(self, out_dir: Path, manifest: dict[str, Any] | None) -> bool:
        return manifest_scenario_kind(manifest) == self.name

    def owns(self, scenario: Any) -> bool:
        return isinstance(scenario, TwoArmScenario)

    def load(self, path: Path, document: dict[str, Any]) -> TwoArmScenario:
        return parse_two_arm_scenario(path, document)

    def describe(self, scenario: TwoArmScenario, out_dir: Path, executor: str) -> str:
        return (
            f"two-arm campaign {scenario.name}: {scenario.n_configs} configurations, "
            f"{len(scenario.variants())} gain variants -> {out_dir} ({executor} executor)"
        )

    def default_shard_configs(self, scenario: TwoArmScenario, workers: int) -> int:
        return two_arm_campaign.TWO_ARM_SHARD_CONFIGS

    def plan(self, scenario: TwoArmScenario, shard_configs: int) -> list[AnyTask]:
        return list(two_arm_campaign.shard_tasks(scenario, shard_configs))

    def shard_tasks(self, scenario: TwoArmScenario, plan: list[AnyTask]) -> list[AnyTask]:
        return plan

    def finalize(self, scenario: TwoArmScenario, plan: list[AnyTask], out_dir: Path) -> dict[str, Any]:
        return two_arm_campaign.finalize(scenario, out_dir)

    def console_table(self, result: dict[str, Any]) -> str:
        return summary_table(result)

    def render_report(
        self, out_dir: Path, report_dir: Path, *, videos: bool = False, scenario_path: Path | None = None
    ) -> Path:
        return render_two_arm_report(out_dir, report_dir, videos=videos, scenario_path=scenario_path)

    def dataset_schemas(self, out_dir: Path, manifest: dict[str, Any]) -> Mapping[str, pa.Schema]:
        return dataset_schemas.two_arms(out_dir, manifest)

    def regression_figures(self, summary: dict[str, Any], path: Path) -> dict[str, float | None]:
        raise RegressionInputError(
            f"{path.parent / store.MANIFEST}: a two-arm campaign; the regression gate covers single-arm "
            "campaigns only"
        )


KIND = TwoArms()
