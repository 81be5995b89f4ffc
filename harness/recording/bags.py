"""Streams read from ROS bags with the pure-Python ``rosbags`` library: ROS 1 bags and ROS 2
bags (sqlite3 or MCAP storage), no ROS installation. The bag is only read, never written.

Topics: ``sensor_msgs/msg/JointState`` (its ``name`` matched to the robot's joints, in any
order, extra names ignored), ``geometry_msgs/msg/WrenchStamped`` and
``geometry_msgs/msg/PoseStamped``. A message's time is its ``header.stamp``, the clock of the
device that measured it, given in seconds from the bag's start time.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from harness.errors import RecordingError
from harness.recording.schema import JOINTS, MSG_TYPES, POSE, WRENCH, Stream


def _typestore():
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_HUMBLE)


def read_bag_streams(path: Path, topics: dict[str, str], joints: tuple[str, ...]) -> dict[str, Stream]:
    """The streams ``topics`` (stream name -> topic) of the bag at ``path``.

    Raises:
        RecordingError: the bag cannot be opened, a topic is missing or of another type, a
            joint state's names do not hold the robot's joints (both named).
    """
    from rosbags.highlevel import AnyReader

    try:
        reader = AnyReader([path], default_typestore=_typestore())
        reader.open()
    except Exception as exc:  # rosbags raises its own errors, of several classes
        raise RecordingError(f"{path}: cannot be read as a ROS bag ({exc.__class__.__name__}: {exc})") from None
    try:
        start = reader.start_time
        found = {c.topic: c for c in reader.connections}
        out = {}
        for stream, topic in topics.items():
            connection = found.get(topic)
            label = f"{path}: topic {topic}"
            if connection is None:
                raise RecordingError(
                    f"{path}: no topic {topic!r} ({stream}); topics: {', '.join(sorted(found)) or 'none'}"
                )
            if connection.msgtype != MSG_TYPES[stream]:
                raise RecordingError(f"{label}: is {connection.msgtype}, expected {MSG_TYPES[stream]}")
            out[stream] = _read_topic(reader, connection, stream, label, start, joints)
        return out
    finally:
        reader.close()


def _read_topic(reader, connection, stream: str, label: str, start: int, joints: tuple[str, ...]) -> Stream:
    stamps: list[int] = []
    values: list[list[float]] = []
    velocity: list[list[float]] = []
    effort: list[list[float]] = []
    frames: list[str] = []
    order: np.ndarray | None = None
    last_names: tuple[str, ...] | None = None
    for _, _, raw in reader.messages(connections=[connection]):
        msg = reader.deserialize(raw, connection.msgtype)
        stamps.append(int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec))
        frames.append(msg.header.frame_id)
        if stream == JOINTS:
            names = tuple(msg.name)
            if names != last_names:
                missing = [j for j in joints if j not in names]
                if missing:
                    raise RecordingError(
                        f"{label}: joint names {', '.join(names) or '(none)'} do not match the robot: "
                        f"missing {', '.join(missing)} (the robot's joints: {', '.join(joints)})"
                    )
                order = np.array([names.index(j) for j in joints])
                last_names = names
            assert order is not None
            position = np.asarray(msg.position, dtype=float)
            if len(position) != len(names):
                raise RecordingError(
                    f"{label}: message {len(stamps) - 1} has {len(position)} positions for {len(names)} names"
                )
            values.append(position[order].tolist())
            if len(msg.velocity) == len(names):
                velocity.append(np.asarray(msg.velocity, dtype=float)[order].tolist())
            if len(msg.effort) == len(names):
                effort.append(np.asarray(msg.effort, dtype=float)[order].tolist())
        elif stream == WRENCH:
            f, m = msg.wrench.force, msg.wrench.torque
            values.append([f.x, f.y, f.z, m.x, m.y, m.z])
        else:
            p, o = msg.pose.position, msg.pose.orientation
            values.append([p.x, p.y, p.z, o.x, o.y, o.z, o.w])
    n = len(stamps)
    t = (np.asarray(stamps, dtype=np.int64) - start) * 1e-9 if n else np.zeros(0)
    width = {JOINTS: len(joints), WRENCH: 6, POSE: 7}[stream]
    return Stream(
        stream,
        label,
        t,
        np.asarray(values, dtype=float).reshape(n, width),
        np.asarray(velocity, dtype=float) if n and len(velocity) == n else None,
        np.asarray(effort, dtype=float) if n and len(effort) == n else None,
        tuple(frames),
    )
