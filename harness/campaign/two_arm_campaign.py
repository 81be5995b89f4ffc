"""A two-arm campaign's shards and its final files, for :func:`harness.campaign.runner.run_campaign`.

The configurations are solved when the scenario is read (named ones, and the random ones drawn
from the seed), so planning is only cutting them into shards. Once every shard is written,
:func:`finalize` writes, as a single-arm campaign does, ``configs.parquet`` (one row per
configuration), ``profile.parquet`` (the error profile over time, per gain variant) and
``summary.json`` (:func:`harness.campaign.two_arm_statistics.summarize`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa

from harness.campaign import statistics, store, two_arm_statistics
from harness.campaign.two_arm_shard import TwoArmShardTask
from harness.prediction.dynamics import PinocchioDynamics, conditioning
from harness.robot.two_arms import load_scene
from harness.scenario.two_arms import TwoArmScenario

# Configurations per shard by default: each has an episode per gain variant (ten in the paper's
# scenario), so that 16 make batches of about 160 simulations, and a few shards for the workers.
TWO_ARM_SHARD_CONFIGS = 16


def shard_tasks(scenario: TwoArmScenario, shard_configs: int) -> list[TwoArmShardTask]:
    """The shards: every variant of at most ``shard_configs`` configurations each."""
    return [
        TwoArmShardTask(scenario, first, min(first + shard_configs, scenario.n_configs))
        for first in range(0, scenario.n_configs, shard_configs)
    ]


def finalize(scenario: TwoArmScenario, out_dir: Path) -> dict[str, Any]:
    """Write ``configs.parquet``, ``profile.parquet`` and ``summary.json`` from the shards."""
    episodes = store.read_episodes_table(out_dir)
    configurations = scenario.configurations
    q_1 = np.stack([c.q_1 for c in configurations])
    q_2 = np.stack([c.q_2 for c in configurations])
    n_named = len(scenario.named)
    configs: dict[str, Any] = {
        "config_id": pa.array(np.arange(scenario.n_configs), pa.int32()),
        "name": pa.array([c.name for c in configurations], pa.string()),
        "kind": pa.array(["named"] * n_named + ["random"] * (scenario.n_configs - n_named), pa.string()),
        "interface_pose": store.vectors(np.array([c.interface_pose for c in configurations])),
        "q_star_1": store.vectors(q_1),
        "q_star_2": store.vectors(q_2),
        "exclusion": pa.array([None] * scenario.n_configs, pa.string()),
    }
    scene = load_scene(scenario.scene)
    for arm, q in zip((1, 2), (q_1, q_2), strict=True):
        measures = conditioning(PinocchioDynamics(scene.arms[arm - 1]), q)
        for column, values in vars(measures).items():
            configs[f"{column}_{arm}"] = pa.array(values, pa.float64())
    store.write_parquet(pa.table(configs), out_dir / store.CONFIGS)
    as_controllers = two_arm_statistics.variants_as_controllers(episodes)
    blocks = store.trace_error_blocks(out_dir, statistics.profile_episode_ids(as_controllers))
    profile = statistics.error_profile(as_controllers, blocks).rename(columns={"controller": "variant"})
    profile = profile.drop(columns=["axis", "sign"])
    store.write_parquet(pa.Table.from_pandas(profile, preserve_index=False), out_dir / store.PROFILE)
    summary = two_arm_statistics.summarize(episodes, scenario)
    store.write_json(summary, out_dir / store.SUMMARY)
    return summary
