"""Which declared schema (:mod:`harness.campaign.schemas`) each dataset of a finished campaign
directory must match, from its manifest, and the check of them all before a reader uses them.

The names and counts (controllers, arms, the box's forces) come from the manifest; the joint
counts from the manifest's robot, or for the arms it does not describe from the width of the
episodes' ``q_star_<i>`` in the Parquet footer. Only footers are read.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

from harness.campaign import schemas, store

Declared = dict[str, pa.Schema]


def check(out_dir: Path, declared: Mapping[str, pa.Schema]) -> None:
    """Refuse a campaign whose datasets do not match ``declared`` (file or folder name, relative
    to ``out_dir``, to schema); a dataset that is not there is left to the reader that needs it.
    Costs a footer read per file: about a millisecond.

    Raises:
        DatasetSchemaError: one line naming the file and the column.
    """
    for name, schema in declared.items():
        path = out_dir / name
        if path.is_dir():
            schemas.check_dataset(path, schema)
        elif path.is_file():
            schemas.check_file(path, schema)


def _scenario(manifest: Any, key: str, default: Any) -> Any:
    """The manifest's ``scenario.<key>``, or ``default`` where it has none (the columns that
    depend on it are then not declared; the readers that need the key name it)."""
    scenario = manifest.get("scenario") if isinstance(manifest, dict) else None
    value = scenario.get(key, default) if isinstance(scenario, dict) else default
    return value if isinstance(value, type(default)) else default


def _robot_joints(manifest: dict[str, Any], out_dir: Path, column: str) -> int:
    """The robot's joint count: the manifest's ``robot.joints``, else the width of the episodes'
    ``column`` (0 when it has none: the check then names the column)."""
    joints = (manifest.get("robot") or {}).get("joints") if isinstance(manifest, dict) else None
    if isinstance(joints, list):
        return len(joints)
    return _episodes_width(out_dir, column)


def _episodes_width(out_dir: Path, column: str) -> int:
    first = next(iter(sorted((out_dir / store.EPISODES).glob("*.parquet"))), None)
    if first is None:
        return 0
    try:
        schema = pq.read_schema(first)
    except (OSError, pa.ArrowException):
        return 0  # the check reports the unreadable file
    index = schema.get_field_index(column)
    dtype = schema.field(index).type if index >= 0 else None
    return dtype.list_size if isinstance(dtype, pa.FixedSizeListType) else 0


def single_arm(out_dir: Path, manifest: dict[str, Any]) -> Declared:
    """A single-arm campaign's datasets: episodes, traces, configs, profile, and when written
    polytopes and table1."""
    controllers = list(_scenario(manifest, "controllers", {}))
    forces = _scenario(manifest, "forces", {})
    n = _robot_joints(manifest, out_dir, "q_star")
    declared = {
        store.EPISODES: schemas.episodes_schema(n),
        store.TRACES: schemas.traces_schema(),
        store.CONFIGS: schemas.configs_schema(n, controllers),
        store.PROFILE: schemas.profile_schema(),
        store.TABLE1: schemas.table1_schema(),
    }
    if "box_n" in forces:
        declared[store.POLYTOPES] = schemas.polytopes_schema(8 + int(forces.get("box_interior", 0)))
    return declared


def recording(out_dir: Path, manifest: dict[str, Any]) -> Declared:
    """A recording's datasets: its episodes (the twin's columns, there with a replay, are not
    required) and, when written, table1."""
    n = _robot_joints(manifest, out_dir, "q_star")
    return {
        store.EPISODES: schemas.recording_episodes_schema(n, twin=False),
        store.TABLE1: schemas.table1_schema(),
    }


def two_arms(out_dir: Path, manifest: dict[str, Any]) -> Declared:
    """A two-arm campaign's datasets: episodes, traces, configs, profile."""
    nv = _robot_joints(manifest, out_dir, "q_star_1")
    return {
        store.EPISODES: schemas.two_arm_episodes_schema(nv),
        store.TRACES: schemas.traces_schema(),
        store.CONFIGS: schemas.chain_configs_schema([nv, nv], "interface_pose"),
        store.PROFILE: schemas.variants_profile_schema(),
    }


def arms(out_dir: Path, manifest: dict[str, Any]) -> Declared:
    """An N-arm campaign's datasets: episodes, traces, configs, profile."""
    n_arms = len(_scenario(manifest, "arms", []))
    nvs = [_episodes_width(out_dir, f"q_star_{i}") for i in range(1, n_arms + 1)]
    return {
        store.EPISODES: schemas.arms_episodes_schema(nvs),
        store.TRACES: schemas.traces_schema(),
        store.CONFIGS: schemas.chain_configs_schema(nvs, "object_pose"),
        store.PROFILE: schemas.variants_profile_schema(),
    }
