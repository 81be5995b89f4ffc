"""Streams read from samples tables: Parquet or CSV files with a ``t`` column [s] and the
columns of :mod:`harness.recording.schema`. The files are only read, never written."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa

from harness.errors import RecordingError
from harness.recording.schema import (
    EFFORT,
    JOINTS,
    POSE,
    POSE_COLUMNS,
    POSITION,
    TIME,
    VELOCITY,
    WRENCH,
    WRENCH_COLUMNS,
    Stream,
    joint_columns,
)


def read_table(path: Path) -> pd.DataFrame:
    """A samples table (``.parquet`` or ``.csv``).

    Raises:
        RecordingError: the file cannot be read as a table of that format.
    """
    try:
        if path.suffix.lower() == ".csv":
            return pd.read_csv(path)
        if path.suffix.lower() in (".parquet", ".pq"):
            return pd.read_parquet(path)
    except (OSError, ValueError, pa.ArrowException, pd.errors.ParserError) as exc:
        raise RecordingError(f"{path}: cannot be read as a samples table ({exc})") from None
    raise RecordingError(f"{path}: a samples table is a .parquet or .csv file")


def _columns(frame: pd.DataFrame, path: Path, wanted: list[str], what: str) -> np.ndarray:
    missing = [c for c in wanted if c not in frame.columns]
    if missing:
        raise RecordingError(
            f"{path}: missing column{'s' if len(missing) > 1 else ''} {', '.join(map(repr, missing))} "
            f"({what}); columns: {', '.join(map(str, frame.columns))}"
        )
    try:
        return frame[wanted].to_numpy(dtype=float)
    except (TypeError, ValueError) as exc:
        raise RecordingError(f"{path}: columns {wanted} are not numbers ({exc})") from None


def read_table_stream(
    stream: str, path: Path, joints: tuple[str, ...], columns: tuple[str, ...] | None = None
) -> Stream:
    """One stream (``joints``, ``wrench`` or ``pose``) of a samples table, its columns named
    as the schema says, or ``columns`` (the time, then the values in the schema's order; a
    joints table's velocities and torques then keep the schema's names).

    Raises:
        RecordingError: a column is missing (named), or not numeric; joint columns that are
            not the robot's (the robot's joints are then named).
    """
    frame = read_table(path)
    if columns is not None:
        t = _columns(frame, path, [columns[0]], "time [s]")[:, 0]
        what = {JOINTS: "joint positions", WRENCH: "the wrench, sensor frame", POSE: "the tool pose"}[stream]
        return Stream(stream, str(path), t, _columns(frame, path, list(columns[1:]), what))
    t = _columns(frame, path, [TIME], "time [s]")[:, 0]
    if stream == JOINTS:
        q_columns = joint_columns(POSITION, joints)
        found = [c for c in frame.columns if str(c).startswith(f"{POSITION}.")]
        if found and not set(q_columns) & set(found):
            raise RecordingError(
                f"{path}: joint names do not match the robot: columns {', '.join(found)}; the robot's "
                f"joints are {', '.join(joints)} (columns {', '.join(q_columns)})"
            )
        values = _columns(frame, path, q_columns, "joint positions")
        velocity = effort = None
        if any(c in frame.columns for c in joint_columns(VELOCITY, joints)):
            velocity = _columns(frame, path, joint_columns(VELOCITY, joints), "joint velocities")
        if any(c in frame.columns for c in joint_columns(EFFORT, joints)):
            effort = _columns(frame, path, joint_columns(EFFORT, joints), "joint torques")
        return Stream(JOINTS, str(path), t, values, velocity, effort)
    names = list(WRENCH_COLUMNS if stream == WRENCH else POSE_COLUMNS)
    what = "the wrench, sensor frame" if stream == WRENCH else "the tool pose"
    return Stream(stream, str(path), t, _columns(frame, path, names, what))
