"""A whole campaign: sample the configurations, cut the episodes into shards, run them,
then gather the statistics from the files the shards wrote."""

from __future__ import annotations

import os
import subprocess
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa

from harness import statistics, store
from harness.errors import OutputError
from harness.executors import run_local
from harness.robot import PinocchioPanda
from harness.sampling import SelfCollisionChecker, sample_configurations
from harness.scenario import Scenario
from harness.shard import Shard, ShardReport, ShardTask

DEFAULT_SHARD_CONFIGS = 64
_VERSIONED = ("mujoco", "pin", "example-robot-data", "numpy", "pandas", "pyarrow")


@dataclass(frozen=True)
class CampaignPlan:
    """The sampled configurations and the shards that cover every episode.

    Attributes:
        q_star: commanded configurations [rad], (n_configs, 7).
        self_collision: whether each collides with itself, (n_configs,).
        shards: the shards, controller-major.
    """

    q_star: np.ndarray
    self_collision: np.ndarray
    shards: tuple[Shard, ...]


def plan_campaign(scenario: Scenario, shard_configs: int = DEFAULT_SHARD_CONFIGS) -> CampaignPlan:
    """Sample the configurations from the scenario's seed and cut the campaign into shards."""
    panda = PinocchioPanda.load()
    rng = np.random.default_rng(scenario.seed)
    q_star = sample_configurations(rng, scenario.n_configs, panda.q_lower, panda.q_upper)
    self_collision = SelfCollisionChecker().collides(q_star)
    shards = tuple(
        Shard(
            controller_index=c, first_config=first, stop_config=min(first + shard_configs, scenario.n_configs)
        )
        for c in range(len(scenario.controllers))
        for first in range(0, scenario.n_configs, shard_configs)
    )
    return CampaignPlan(q_star=q_star, self_collision=self_collision, shards=shards)


def shard_tasks(
    scenario: Scenario, plan: CampaignPlan, out_dir: Path, shards: tuple[Shard, ...]
) -> Iterator[ShardTask]:
    """The worker tasks of the given shards."""
    for shard in shards:
        window = slice(shard.first_config, shard.stop_config)
        yield ShardTask(
            scenario=scenario,
            shard=shard,
            q_star=plan.q_star[window],
            self_collision=plan.self_collision[window],
            out_dir=out_dir,
        )


def prepare_output(out_dir: Path) -> None:
    """Create the output directory, or say clearly why it cannot be written."""
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
        probe = out_dir / ".write-test"
        probe.write_text("")
        probe.unlink()
    except OSError as exc:
        raise OutputError(f"cannot write to the output directory {out_dir}: {exc.strerror or exc}") from None


def run_campaign(
    scenario: Scenario,
    out_dir: Path,
    *,
    workers: int = 1,
    shard_configs: int = DEFAULT_SHARD_CONFIGS,
    progress: Callable[[int, int, ShardReport], None] | None = None,
) -> dict[str, Any]:
    """Run every shard of the campaign, then write configs, profile, summary and manifest.

    Returns:
        The summary (as written to ``summary.json``).
    """
    prepare_output(out_dir)
    start = time.perf_counter()
    plan = plan_campaign(scenario, shard_configs)
    manifest = _manifest(scenario, shard_configs, workers)
    store.write_json(manifest, out_dir / store.MANIFEST)
    tasks = list(shard_tasks(scenario, plan, out_dir, plan.shards))
    for done, report in enumerate(run_local(tasks, workers), start=1):
        if progress is not None:
            progress(done, len(tasks), report)
    summary = finalize(scenario, plan, out_dir)
    manifest["wall_time_s"] = time.perf_counter() - start
    manifest["complete"] = True
    store.write_json(manifest, out_dir / store.MANIFEST)
    return summary


def finalize(scenario: Scenario, plan: CampaignPlan, out_dir: Path) -> dict[str, Any]:
    """Write ``configs.parquet``, ``profile.parquet`` and ``summary.json`` from the shards."""
    episodes = store.read_episodes(out_dir)
    kept = statistics.kept_episodes(episodes)
    configs: dict[str, Any] = {
        "config_id": pa.array(np.arange(scenario.n_configs), pa.int32()),
        "q_star": store.vectors(plan.q_star),
        "exclusion": pa.array(["self_collision" if c else None for c in plan.self_collision], pa.string()),
    }
    for spec in scenario.controllers:
        rows = episodes[episodes["controller"] == spec.name]
        first_failure = rows[rows["status"] != "ok"].groupby("config_id")["status"].first()
        status = first_failure.reindex(np.arange(scenario.n_configs)).fillna("ok")
        configs[f"status_{spec.name}"] = pa.array(status.to_numpy(dtype=object), pa.string())
    store.write_parquet(pa.table(configs), out_dir / store.CONFIGS)
    blocks = store.trace_error_blocks(out_dir, statistics.profile_episode_ids(episodes))
    profile = statistics.error_profile(episodes, blocks)
    store.write_parquet(pa.Table.from_pandas(profile, preserve_index=False), out_dir / store.PROFILE)
    summary = statistics.summarize(episodes, scenario.n_configs)
    summary["scenario"] = scenario.name
    summary["kept_episodes"] = int(kept.sum())
    store.write_json(summary, out_dir / store.SUMMARY)
    return summary


def _manifest(scenario: Scenario, shard_configs: int, workers: int) -> dict[str, Any]:
    versions: dict[str, str | None] = {}
    for name in _VERSIONED:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = None
    return {
        "scenario": scenario.resolved(),
        "scenario_digest": scenario.digest(),
        "seed": scenario.seed,
        "versions": versions,
        "git_commit": _git_commit(),
        "shard_configs": shard_configs,
        "workers": workers,
        "started": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "complete": False,
        "wall_time_s": None,
    }


def _git_commit() -> str | None:
    try:
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"],
            cwd=Path(__file__).resolve().parent,
            capture_output=True,
            text=True,
            timeout=5,
            check=True,
        )
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() or None


def default_workers() -> int:
    """This machine's CPU count."""
    return os.cpu_count() or 1
