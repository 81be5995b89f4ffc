"""A recording's streams read, checked and put on one clock: the joint states'.

Each stream keeps its own timestamps (plus a known offset of its clock, ``time_offset_s``);
the wrench and the external pose are interpolated linearly onto the joint states' times, over
the span all streams cover. A wrench in another frame than the sensor's is refused.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from harness.errors import RecordingError
from harness.recording.bags import read_bag_streams
from harness.recording.config import RecordingSpec
from harness.recording.schema import JOINTS, POSE, WRENCH, Stream
from harness.recording.tables import read_table_stream
from harness.robot.model import load_robot


@dataclass(frozen=True)
class AlignedRecording:
    """Every stream at the joint states' times.

    Attributes:
        t: the joint states' times [s], (k,).
        q: joint positions [rad], (k, nv).
        wrench: the wrench in the sensor frame, sign applied (applied to the robot): force [N]
            then moment [N·m], (k, 6), interpolated.
        pose: the external tool pose, position [m] and quaternion (x, y, z, w), (k, 7), or None.
        effort: the measured joint torques [N·m], (k, nv), or None.
        rates_hz: each stream's median sample rate [Hz].
    """

    t: np.ndarray
    q: np.ndarray
    wrench: np.ndarray
    pose: np.ndarray | None
    effort: np.ndarray | None
    rates_hz: dict[str, float]


def read_streams(spec: RecordingSpec) -> dict[str, Stream]:
    """Every stream of the recording, read from its tables or bag and checked.

    Raises:
        RecordingError: as :meth:`Stream.checked`, a missing topic or column, joint names that
            are not the robot's, a wrench in another frame than ``wrench.frame``.
    """
    joints = load_robot(spec.robot).joint_names
    streams: dict[str, Stream] = {}
    bag_topics: dict[str, dict[str, str]] = {}
    for name, source in spec.streams.items():
        if source.is_bag:
            assert source.topic is not None
            bag_topics.setdefault(str(source.path), {})[name] = source.topic
        else:
            streams[name] = read_table_stream(name, source.path, joints, source.columns)
    for path, topics in bag_topics.items():
        streams.update(read_bag_streams(Path(path), topics, joints))
    wrench = streams[WRENCH]
    if wrench.frames is not None:
        wrong = [i for i, f in enumerate(wrench.frames) if f != spec.wrench_frame.name]
        if wrong:
            raise RecordingError(
                f"{wrench.source}: wrench in an unknown frame {wrench.frames[wrong[0]]!r} (message "
                f"{wrong[0]}, {len(wrong)} such); the recording's wrench.frame is {spec.wrench_frame.name!r}"
            )
    max_gap = spec.segmentation.plateau_s
    out = {}
    for name, stream in streams.items():
        offset = spec.streams[name].time_offset_s
        shifted = Stream(
            stream.name, stream.source, stream.t + offset, stream.values, stream.velocity, stream.effort
        )
        out[name] = shifted.checked(max_gap)
    return out


def align(spec: RecordingSpec, streams: dict[str, Stream]) -> AlignedRecording:
    """The streams on the joint states' clock, over the span they all cover.

    Raises:
        RecordingError: the streams do not overlap.
    """
    joints = streams[JOINTS]
    others = [s for s in streams.values() if s.name != JOINTS]
    lo = max(s.t[0] for s in streams.values())
    hi = min(s.t[-1] for s in streams.values())
    keep = (joints.t >= lo) & (joints.t <= hi)
    if keep.sum() < 2:
        spans = ", ".join(f"{s.source} {s.t[0]:.3f}-{s.t[-1]:.3f} s" for s in streams.values())
        raise RecordingError(f"the streams do not overlap in time: {spans}")
    t = joints.t[keep]

    def at_joint_times(stream: Stream) -> np.ndarray:
        return np.stack([np.interp(t, stream.t, column) for column in stream.values.T], axis=1)

    wrench = at_joint_times(streams[WRENCH]) * spec.wrench_frame.sign
    pose = None
    if POSE in streams:
        pose = at_joint_times(streams[POSE])
        pose[:, 3:] /= np.linalg.norm(pose[:, 3:], axis=1, keepdims=True)
    rates = {s.name: float(1.0 / np.median(np.diff(s.t))) for s in [joints, *others]}
    return AlignedRecording(
        t=t,
        q=joints.values[keep],
        wrench=wrench,
        pose=pose,
        effort=None if joints.effort is None else joints.effort[keep],
        rates_hz=rates,
    )
