"""The streams of a recording and the columns of its samples tables.

A recording has three streams, each with its own clock:

- ``joints`` (required): the joint positions [rad or m], one column per joint of the robot,
  optionally their velocities [rad/s] and measured torques [N·m];
- ``wrench`` (required): the wrench measured by the force/torque sensor, in the sensor frame:
  force [N] then moment [N·m], applied *to* the robot (``sign = -1`` in the recording TOML for
  a sensor that reports the reaction);
- ``pose`` (optional): the tool point's pose measured outside the robot (motion capture, laser
  tracker), in the world frame: position [m] and unit quaternion (x, y, z, w).

A samples table (Parquet or CSV) holds one or more streams: a ``t`` column [s], then the
columns below. Several streams in one table share its ``t``; streams at different rates live
in tables of their own.

=========  ==========================================================
stream     columns
=========  ==========================================================
joints     ``q.<joint>`` per joint; optional ``qd.<joint>``, ``tau.<joint>``
wrench     ``fx fy fz`` [N], ``tx ty tz`` [N·m]
pose       ``x y z`` [m], ``qx qy qz qw``
=========  ==========================================================

In a ROS bag the streams are topics of ``sensor_msgs/msg/JointState`` (names matched to the
robot's joints), ``geometry_msgs/msg/WrenchStamped`` (``header.frame_id`` must be the sensor's
frame) and ``geometry_msgs/msg/PoseStamped``; each message's ``header.stamp`` is its time.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from harness.errors import RecordingError

TIME = "t"
JOINTS, WRENCH, POSE = "joints", "wrench", "pose"
STREAMS = (JOINTS, WRENCH, POSE)
WRENCH_COLUMNS = ("fx", "fy", "fz", "tx", "ty", "tz")
POSE_COLUMNS = ("x", "y", "z", "qx", "qy", "qz", "qw")
POSITION, VELOCITY, EFFORT = "q", "qd", "tau"
MSG_TYPES = {
    JOINTS: "sensor_msgs/msg/JointState",
    WRENCH: "geometry_msgs/msg/WrenchStamped",
    POSE: "geometry_msgs/msg/PoseStamped",
}


def joint_columns(prefix: str, joints: tuple[str, ...]) -> list[str]:
    """The columns of one joint quantity (``q``, ``qd``, ``tau``) in a samples table."""
    return [f"{prefix}.{name}" for name in joints]


@dataclass(frozen=True)
class Stream:
    """One stream of a recording, as read.

    Attributes:
        name: ``joints``, ``wrench`` or ``pose``.
        source: where it came from, for messages: ``file.parquet`` or ``bag: /topic``.
        t: sample times [s], (k,), on the stream's own clock.
        values: samples, (k, m): joint positions (nv), the wrench (6) or the pose (7).
        velocity: the joints' velocities [rad/s], (k, nv), or None.
        effort: the joints' measured torques [N·m], (k, nv), or None.
        frames: the frame each sample is expressed in (a bag's ``header.frame_id``), or None.
    """

    name: str
    source: str
    t: np.ndarray
    values: np.ndarray
    velocity: np.ndarray | None = None
    effort: np.ndarray | None = None
    frames: tuple[str, ...] | None = None

    def checked(self, max_gap_s: float) -> Stream:
        """This stream, after refusing what cannot be used: no sample, NaN samples, unsorted or
        duplicated timestamps, or a gap longer than ``max_gap_s`` [s].

        Raises:
            RecordingError: naming the source and the first offending sample.
        """
        if len(self.t) < 2:
            raise RecordingError(f"{self.source}: {len(self.t)} samples; a recording needs at least 2")
        for what, array in (("time", self.t), ("sample", self.values), ("velocity", self.velocity)):
            if array is None:
                continue
            bad = ~np.isfinite(array.reshape(len(self.t), -1)).all(axis=1)
            if bad.any():
                i = int(np.flatnonzero(bad)[0])
                raise RecordingError(
                    f"{self.source}: NaN or infinite {what} at sample {i} (t = {self.t[i]:.6f} s); "
                    f"{int(bad.sum())} such samples"
                )
        if self.effort is not None and not np.isfinite(self.effort).all():
            i = int(np.flatnonzero(~np.isfinite(self.effort).all(axis=1))[0])
            raise RecordingError(
                f"{self.source}: NaN or infinite torque at sample {i} (t = {self.t[i]:.6f} s)"
            )
        step = np.diff(self.t)
        if (step <= 0).any():
            i = int(np.flatnonzero(step <= 0)[0])
            what = "duplicated" if step[i] == 0 else "unsorted"
            raise RecordingError(
                f"{self.source}: {what} timestamps at samples {i} and {i + 1} "
                f"(t = {self.t[i]:.6f} s, then {self.t[i + 1]:.6f} s); timestamps must increase"
            )
        if step.max() > max_gap_s:
            i = int(np.argmax(step))
            raise RecordingError(
                f"{self.source}: a gap of {step[i]:.3f} s after t = {self.t[i]:.6f} s, longer than the "
                f"plateau ({max_gap_s:g} s): a step could hide in it"
            )
        return self
