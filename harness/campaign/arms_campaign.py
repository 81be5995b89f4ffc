"""An N-arm campaign's shards and its final files, for :func:`harness.campaign.runner.run_campaign`.

The configurations are solved when the scenario is read, so planning is only cutting them into
shards. Once every shard is written, :func:`finalize` writes, as the other kinds do,
``configs.parquet`` (one row per configuration), ``profile.parquet`` (the error profile over
time, per plant and gain variant) and ``summary.json``
(:func:`harness.campaign.arms_statistics.summarize`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa

from harness.campaign import arms_statistics, statistics, store
from harness.campaign.arms_shard import ArmsShardTask
from harness.prediction.dynamics import PinocchioDynamics, conditioning
from harness.robot.scene import load_scene
from harness.scenario.arms import ArmsScenario

# Configurations per shard by default: each has an episode per gain variant and plant (12 in
# the three-arm scenario), so that 8 make batches of about 100 simulations.
ARMS_SHARD_CONFIGS = 8


def shard_tasks(scenario: ArmsScenario, shard_configs: int) -> list[ArmsShardTask]:
    """The shards: every variant on every plant of at most ``shard_configs`` configurations each."""
    return [
        ArmsShardTask(scenario, first, min(first + shard_configs, scenario.n_configs))
        for first in range(0, scenario.n_configs, shard_configs)
    ]


def finalize(scenario: ArmsScenario, out_dir: Path) -> dict[str, Any]:
    """Write ``configs.parquet``, ``profile.parquet`` and ``summary.json`` from the shards."""
    episodes = store.read_episodes_table(out_dir)
    configurations = scenario.configurations
    n_named = len(scenario.named)
    configs: dict[str, Any] = {
        "config_id": pa.array(np.arange(scenario.n_configs), pa.int32()),
        "name": pa.array([c.name for c in configurations], pa.string()),
        "kind": pa.array(["named"] * n_named + ["random"] * (scenario.n_configs - n_named), pa.string()),
        "object_pose": store.vectors(np.array([c.object_pose for c in configurations])),
    }
    scene = load_scene(scenario.scene)
    for arm in range(scenario.n_arms):
        configs[f"q_star_{arm + 1}"] = store.vectors(np.stack([c.q[arm] for c in configurations]))
    configs["exclusion"] = pa.array([None] * scenario.n_configs, pa.string())
    for arm in range(scenario.n_arms):
        q = np.stack([c.q[arm] for c in configurations])
        measures = conditioning(PinocchioDynamics(scene.arms[arm]), q)
        for column, values in vars(measures).items():
            configs[f"{column}_{arm + 1}"] = pa.array(values, pa.float64())
    store.write_parquet(pa.table(configs), out_dir / store.CONFIGS)
    as_controllers = arms_statistics.variants_as_controllers(episodes)
    blocks = store.trace_error_blocks(out_dir, statistics.profile_episode_ids(as_controllers))
    profile = statistics.error_profile(as_controllers, blocks).rename(columns={"controller": "variant"})
    profile = profile.drop(columns=["axis", "sign"])
    store.write_parquet(pa.Table.from_pandas(profile, preserve_index=False), out_dir / store.PROFILE)
    summary = arms_statistics.summarize(episodes, scenario)
    store.write_json(summary, out_dir / store.SUMMARY)
    return summary
