"""A measured recording as an experiment kind, over :mod:`harness.recording.kind`: its TOML
(:func:`harness.recording.config.load_recording_spec`), plan, one shard, finaliser, table,
page and regression figures. It runs with ``validate-recording`` (its own command, which
writes its own manifest), not with ``run-campaign``: no scenario document is a recording's.
Its output's manifest records ``kind = "recording"`` at its top level."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import pyarrow as pa

from harness.campaign import dataset_schemas
from harness.recording import kind
from harness.recording.config import RecordingSpec, load_recording_spec


class Recording:
    """A robot's recorded force steps, measured and predicted the paper's way."""

    name = kind.KIND
    shard_configs_help = ""  # not run by run-campaign
    replay = None

    def matches_document(self, document: dict[str, Any]) -> bool:
        return False  # validate-recording reads its TOML; run-campaign never hands it one

    def matches_output(self, out_dir: Path, manifest: dict[str, Any] | None) -> bool:
        return kind.is_recording(manifest)

    def owns(self, scenario: Any) -> bool:
        return isinstance(scenario, RecordingSpec)

    def load(self, path: Path, document: dict[str, Any]) -> RecordingSpec:
        return load_recording_spec(path)

    def describe(self, scenario: RecordingSpec, out_dir: Path, executor: str) -> str:
        return f"recording {scenario.name}: {scenario.controller.name} -> {out_dir}"

    def default_shard_configs(self, scenario: RecordingSpec, workers: int) -> int:
        return 1

    def plan(self, scenario: RecordingSpec, shard_configs: int) -> kind.RecordingPlan:
        return kind.plan(scenario)

    def shard_tasks(self, scenario: RecordingSpec, plan: kind.RecordingPlan) -> list[Any]:
        """Its one shard (:func:`harness.recording.kind.run_shard` runs it, in :meth:`run`)."""
        return list(kind.tasks(plan))

    def finalize(self, scenario: RecordingSpec, plan: kind.RecordingPlan, out_dir: Path) -> dict[str, Any]:
        return kind.finalize(plan, out_dir)

    def run(self, scenario: RecordingSpec, out_dir: Path, **options: Any) -> dict[str, Any]:
        return kind.run(scenario, out_dir, options.get("replay_plant"))

    def console_table(self, result: dict[str, Any]) -> str:
        return kind.console_table(result)

    def render_report(
        self, out_dir: Path, report_dir: Path, *, videos: bool = False, scenario_path: Path | None = None
    ) -> Path:
        return kind.render_report(out_dir, report_dir)

    def dataset_schemas(self, out_dir: Path, manifest: dict[str, Any]) -> Mapping[str, pa.Schema]:
        return dataset_schemas.recording(out_dir, manifest)

    def regression_figures(self, summary: dict[str, Any], path: Path) -> dict[str, float | None]:
        return kind.regression_figures(summary, path)


KIND = Recording()
