"""A third experiment kind, as small as a kind can be, for :mod:`tests.test_kinds`: its own
module and one :func:`harness.kinds.registry.register` call, nothing else touched.

A ``[toy]`` scenario samples ``n_configs`` configurations of the shipped Panda from its seed
(the robot's own sampler); each shard task writes a row per configuration (the configuration
and its squared norm [rad²]); the finaliser sums them into ``summary.json``; its table and
page print that sum.
"""

from __future__ import annotations

import hashlib
import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa

from harness.campaign import store
from harness.campaign.shard import AnyTask, ShardOutput
from harness.errors import RegressionInputError, ScenarioError
from harness.kinds.base import CampaignRun, manifest_scenario_kind
from harness.robot.model import DEFAULT_ROBOT, RobotDescription, load_robot

NAME = "toy"


@dataclass(frozen=True)
class ToyScenario:
    name: str
    seed: int
    n_configs: int
    robot: RobotDescription = DEFAULT_ROBOT

    def resolved(self) -> dict[str, Any]:
        return {"kind": NAME, "name": self.name, "seed": self.seed, "n_configs": self.n_configs}

    def digest(self) -> str:
        return hashlib.sha256(json.dumps(self.resolved(), sort_keys=True).encode()).hexdigest()


@dataclass(frozen=True)
class ToyTask:
    """One shard: configurations ``first`` to ``stop`` [rad], (stop - first, nv)."""

    first: int
    q: np.ndarray

    @property
    def name(self) -> str:
        return f"toy-{self.first:06d}"

    @property
    def expected_rows(self) -> tuple[int, int]:
        return len(self.q), 0

    @property
    def episode_ids(self) -> range:
        return range(self.first, self.first + len(self.q))

    @property
    def declared_schemas(self) -> None:
        return None  # a kind of a test, whose tables no schema declares

    def run(self, nthread: int = 1) -> ShardOutput:
        start = time.perf_counter()
        ids = np.arange(self.first, self.first + len(self.q))
        episodes = pa.table(
            {
                "episode_id": pa.array(ids, pa.int64()),
                "config_id": pa.array(ids, pa.int32()),
                "status": pa.array(["ok"] * len(ids), pa.string()),
                "q_norm2": pa.array((self.q**2).sum(axis=1), pa.float64()),
            }
        )
        traces = pa.table({"episode_id": pa.array([], pa.int64())})
        return ShardOutput(self.name, episodes, traces, {"ok": len(ids)}, time.perf_counter() - start)


class Toy(CampaignRun):
    name = NAME
    shard_configs_help = "toy: 2"
    replay = None

    def matches_document(self, document: dict[str, Any]) -> bool:
        return NAME in document

    def matches_output(self, out_dir: Path, manifest: dict[str, Any] | None) -> bool:
        return manifest_scenario_kind(manifest) == NAME

    def owns(self, scenario: Any) -> bool:
        return isinstance(scenario, ToyScenario)

    def load(self, path: Path, document: dict[str, Any]) -> ToyScenario:
        table = document[NAME]
        n = table.get("n_configs") if isinstance(table, dict) else None
        if not isinstance(n, int) or not 1 <= n <= 100:
            raise ScenarioError(path, "toy.n_configs", f"must be an integer within 1 to 100, got {n!r}")
        return ToyScenario(str(document.get("name", "toy")), int(document.get("seed", 0)), n)

    def describe(self, scenario: ToyScenario, out_dir: Path, executor: str) -> str:
        return f"toy campaign {scenario.name}: {scenario.n_configs} configurations -> {out_dir}"

    def default_shard_configs(self, scenario: ToyScenario, workers: int) -> int:
        return 2

    def plan(self, scenario: ToyScenario, shard_configs: int) -> list[AnyTask]:
        q = load_robot(scenario.robot).sample_configurations(
            np.random.default_rng(scenario.seed), scenario.n_configs
        )
        return [ToyTask(first, q[first : first + shard_configs]) for first in range(0, len(q), shard_configs)]

    def shard_tasks(self, scenario: ToyScenario, plan: list[AnyTask]) -> list[AnyTask]:
        return plan

    def finalize(self, scenario: ToyScenario, plan: list[AnyTask], out_dir: Path) -> dict[str, Any]:
        episodes = store.read_episodes_table(out_dir)
        summary = {"kind": NAME, "episodes": len(episodes), "q_norm2_sum": float(episodes["q_norm2"].sum())}
        store.write_json(summary, out_dir / store.SUMMARY)
        return summary

    def console_table(self, result: dict[str, Any]) -> str:
        return f"toy: {result['episodes']} episodes, sum of |q|² {result['q_norm2_sum']:.6f} rad²"

    def render_report(
        self, out_dir: Path, report_dir: Path, *, videos: bool = False, scenario_path: Path | None = None
    ) -> Path:
        summary = store.read_json(out_dir / store.SUMMARY)
        report_dir.mkdir(parents=True, exist_ok=True)
        index = report_dir / "index.html"
        index.write_text(f"<p>{self.console_table(summary)}</p>\n", encoding="utf-8")
        return index

    def dataset_schemas(self, out_dir: Path, manifest: dict[str, Any]) -> dict[str, pa.Schema]:
        return {}  # nothing declared: its readers read what it writes

    def regression_figures(self, summary: dict[str, Any], path: Path) -> dict[str, float | None]:
        raise RegressionInputError(f"{path}: a toy campaign has no regression figures")


KIND = Toy()
