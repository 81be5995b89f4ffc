"""Streams read from ROS bags with the pure-Python ``rosbags`` library: ROS 1 bags and ROS 2
bags (sqlite3 or MCAP storage), no ROS installation. The bag is only read, never written.

Topics: ``sensor_msgs/msg/JointState`` (its ``name`` matched to the robot's joints, in any
order, extra names ignored), ``geometry_msgs/msg/WrenchStamped`` and
``geometry_msgs/msg/PoseStamped``. A message's time is its ``header.stamp``, the clock of the
device that measured it, given in seconds from the bag's start time.
"""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np

from harness.errors import RecordingError
from harness.recording.schema import JOINTS, MSG_TYPES, POSE, WRENCH, Stream
from harness.recording.wire import Decoded, Decoder, decode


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
        raise RecordingError(
            f"{path}: cannot be read as a ROS bag ({exc.__class__.__name__}: {exc})"
        ) from None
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
            try:
                out[stream] = _read_topic(reader, connection, stream, label, start, joints)
            except RecordingError:
                raise
            except Exception as exc:  # a damaged bag: rosbags' errors are of several classes
                raise RecordingError(f"{label}: cannot be read ({exc.__class__.__name__}: {exc})") from None
        return out
    finally:
        reader.close()


def _decoded(reader, connection, raw, stream: str) -> Decoded:
    """A message's fields through ``rosbags``' own deserialisation (the reference)."""
    msg = reader.deserialize(raw, connection.msgtype)
    stamp = int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)
    empty = np.zeros(0)
    if stream == JOINTS:
        return Decoded(
            stamp,
            msg.header.frame_id,
            tuple(msg.name),
            np.asarray(msg.position, dtype=float),
            np.asarray(msg.velocity, dtype=float),
            np.asarray(msg.effort, dtype=float),
        )
    if stream == WRENCH:
        f, m = msg.wrench.force, msg.wrench.torque
        return Decoded(stamp, msg.header.frame_id, (), np.array([f.x, f.y, f.z, m.x, m.y, m.z]), empty, empty)
    p, o = msg.pose.position, msg.pose.orientation
    return Decoded(
        stamp, msg.header.frame_id, (), np.array([p.x, p.y, p.z, o.x, o.y, o.z, o.w]), empty, empty
    )


def _same(a: Decoded, b: Decoded) -> bool:
    return (
        a.stamp_ns == b.stamp_ns
        and a.frame_id == b.frame_id
        and a.names == b.names
        and all(
            np.array_equal(x, y)
            for x, y in ((a.values, b.values), (a.velocity, b.velocity), (a.effort, b.effort))
        )
    )


def _read_topic(reader, connection, stream: str, label: str, start: int, joints: tuple[str, ...]) -> Stream:
    stamps: list[int] = []
    values: list[np.ndarray] = []
    velocity: list[np.ndarray] = []
    effort: list[np.ndarray] = []
    frames: list[str] = []
    order: np.ndarray | None = None
    last_names: tuple[str, ...] | None = None
    ros1 = type(connection.ext).__name__ == "ConnectionExtRosbag1"
    fast: bool | None = None  # decided on the first message
    decoder = Decoder(stream, ros1)
    for _, _, raw in reader.messages(connections=[connection]):
        if fast is None:
            reference = _decoded(reader, connection, raw, stream)
            try:
                fast = _same(decode(raw, stream, ros1), reference)
            except (ValueError, struct.error, UnicodeDecodeError):
                fast = False
        if fast:
            try:
                msg = decoder(raw)
            except (ValueError, struct.error, UnicodeDecodeError) as exc:
                raise RecordingError(f"{label}: message {len(stamps)} cannot be read ({exc})") from None
        else:
            msg = _decoded(reader, connection, raw, stream)
        stamps.append(msg.stamp_ns)
        frames.append(msg.frame_id)
        if stream == JOINTS:
            if msg.names != last_names:
                missing = [j for j in joints if j not in msg.names]
                if missing:
                    raise RecordingError(
                        f"{label}: joint names {', '.join(msg.names) or '(none)'} do not match the robot: "
                        f"missing {', '.join(missing)} (the robot's joints: {', '.join(joints)})"
                    )
                order = np.array([msg.names.index(j) for j in joints])
                last_names = msg.names
            assert order is not None
            if len(msg.values) != len(msg.names):
                raise RecordingError(
                    f"{label}: message {len(stamps) - 1} has {len(msg.values)} positions for "
                    f"{len(msg.names)} names"
                )
            values.append(msg.values[order])
            if len(msg.velocity) == len(msg.names):
                velocity.append(msg.velocity[order])
            if len(msg.effort) == len(msg.names):
                effort.append(msg.effort[order])
        else:
            values.append(msg.values)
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
