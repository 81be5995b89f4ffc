"""Small generated recordings for the recording tests: one ISO-cube corner, ±25 N along x and
z, the Table I protocol shortened (a 0.6 s move, 0.8 s hold, 1.2 s force, 0.4 s release), and
the same samples rewritten in every other format, or spoiled, without simulating again."""

from __future__ import annotations

import hashlib
import shutil
from pathlib import Path

import numpy as np
import pandas as pd

from harness.recording.generator import RECORDING_TOML, TRUTH, generate_recording
from harness.recording.schema import JOINTS, WRENCH
from harness.recording.writers import RecordingWriter

SCENARIO = """
name = "tiny-table1"
seed = 3
[sampling]
configurations = [[0.255442, 0.217475, 0.000000, -1.575907, 0.000000, 1.793382, 0.785398]]
[trajectory]
duration = 0.6
[timing]
hold = 0.8
force = 1.2
release = 0.4
[forces]
magnitudes_n = [25.0, -25.0]
axes = ["x", "z"]
[criteria]
settle_tol = 1e-6
[controllers.cartesian_ct]
kp = 500.0
posture_kp = 100.0
[plant]
friction = "coulomb"
coulomb_nm = [0.2450, 0.1523, 0.1827, 0.3591, 0.2669, 0.1658, 0.2109]
"""
JOINT_NAMES = tuple(f"panda_joint{i}" for i in range(1, 8))


def make(root: Path, friction_scale: float) -> Path:
    """The Parquet recording generated at ``friction_scale``; its folder."""
    scenario = root / "tiny.toml"
    scenario.write_text(SCENARIO)
    out = root / f"parquet-{friction_scale:g}"
    generate_recording(scenario, friction_scale, out, seed=5)
    return out


def tables(recording: Path) -> tuple[pd.DataFrame, pd.DataFrame]:
    """The joints and wrench tables of a Parquet recording."""
    return pd.read_parquet(recording / "joints.parquet"), pd.read_parquet(recording / "wrench.parquet")


def rewrite(
    source: Path,
    out: Path,
    fmt: str,
    *,
    storage: str = "sqlite3",
    joints: pd.DataFrame | None = None,
    wrench: pd.DataFrame | None = None,
    joint_names: tuple[str, ...] = JOINT_NAMES,
    frame: str = "ft_sensor",
) -> Path:
    """The recording ``source`` (Parquet) written again in ``fmt``, its tables optionally
    replaced, with a RECORDING.toml pointing at the new files; the new folder."""
    j, w = tables(source)
    j = j if joints is None else joints
    w = w if wrench is None else wrench
    writer = RecordingWriter(out, fmt, joint_names, frame, storage)
    names = [c for c in j.columns if c != "t"]
    writer.write(JOINTS, j["t"].to_numpy(), j[names].to_numpy())
    writer.write(WRENCH, w["t"].to_numpy(), w[["fx", "fy", "fz", "tx", "ty", "tz"]].to_numpy())
    writer.close()
    toml = (source / RECORDING_TOML).read_text()
    if fmt != "parquet":
        bag = writer.bag_path.name
        toml = toml.replace(
            '[joints]\nfile = "joints.parquet"',
            f'[recording]\nbag = "{bag}"\n\n[joints]\ntopic = "/joint_states"',
        )
        toml = toml.replace('[wrench]\nfile = "wrench.parquet"', '[wrench]\ntopic = "/ft_sensor/wrench"')
    (out / RECORDING_TOML).write_text(toml)
    shutil.copy(source / TRUTH, out / TRUTH)
    return out


def digests(folder: Path) -> dict[str, str]:
    """SHA-256 of every file under ``folder``: a recording must not change."""
    return {
        str(p): hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(folder.rglob("*")) if p.is_file()
    }


def truth(recording: Path) -> pd.DataFrame:
    """The generating simulation's episodes."""
    return pd.read_parquet(recording / TRUTH)


def stack(column: pd.Series) -> np.ndarray:
    return np.stack(column.to_numpy())
