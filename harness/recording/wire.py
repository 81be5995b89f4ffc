"""A fast reading of the three message types a recording needs, straight from their bytes.

``rosbags`` deserialises any message in pure Python, about 0.1 ms each here: an hour of joint
states at 1 kHz would take minutes. These three layouts are fixed, so they are read with
``struct`` and ``numpy`` instead, in the two encodings a bag holds: ROS 2's CDR (little-endian,
fields aligned to their size from the end of its 4-byte encapsulation header) and ROS 1's
(packed, the header with a ``seq``). The bag reader checks the first message of every topic
against ``rosbags``' own deserialisation and uses this only when they agree.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

import numpy as np

from harness.recording.schema import JOINTS, WRENCH


@dataclass
class Decoded:
    """One message's fields: stamp [ns], frame id, joint names, and the values (positions, the
    wrench, or the pose), velocities and efforts (empty where absent)."""

    stamp_ns: int
    frame_id: str
    names: tuple[str, ...]
    values: np.ndarray
    velocity: np.ndarray
    effort: np.ndarray


class _Cursor:
    def __init__(self, raw: bytes | memoryview, ros1: bool) -> None:
        self.raw, self.ros1 = raw, ros1
        self.pos = 0 if ros1 else 4  # CDR: the encapsulation header
        if not ros1 and bytes(raw[:2]) != b"\x00\x01":
            raise ValueError("not little-endian CDR")

    def align(self, size: int) -> None:
        if not self.ros1:
            offset = (self.pos - 4) % size
            if offset:
                self.pos += size - offset

    def u32(self) -> int:
        self.align(4)
        (value,) = struct.unpack_from("<I", self.raw, self.pos)
        self.pos += 4
        return value

    def string(self) -> str:
        n = self.u32()
        text = bytes(self.raw[self.pos : self.pos + n])
        self.pos += n
        return (text[:-1] if not self.ros1 and text.endswith(b"\x00") else text).decode()

    def doubles(self, n: int | None = None) -> np.ndarray:
        if n is None:
            n = self.u32()
        if n == 0:  # an empty sequence has no padding
            return np.zeros(0)
        self.align(8)
        values = np.frombuffer(self.raw, dtype="<f8", count=n, offset=self.pos)
        self.pos += 8 * n
        return values


class Decoder:
    """Reads the messages of one topic (:func:`decode`), remembering the last joint names:
    they are the same bytes in every message of a joint-state topic, so are parsed once."""

    def __init__(self, stream: str, ros1: bool) -> None:
        self.stream, self.ros1 = stream, ros1
        self._names_at = -1
        self._names_raw = b""
        self._names: tuple[str, ...] = ()

    def __call__(self, raw: bytes | memoryview) -> Decoded:
        """The fields of one serialised message (see :mod:`harness.recording.schema`)."""
        c = _Cursor(raw, self.ros1)
        if self.ros1:
            c.u32()  # seq
        sec, nsec = c.u32(), c.u32()
        stamp = (sec - (1 << 32) if sec >= 1 << 31 else sec) * 1_000_000_000 + nsec
        frame = c.string()
        empty = np.zeros(0)
        if self.stream == JOINTS:
            start = c.pos
            end = start + len(self._names_raw)
            if start == self._names_at and raw[start:end] == self._names_raw:
                c.pos = end
            else:
                self._names = tuple(c.string() for _ in range(c.u32()))
                self._names_at, self._names_raw = start, bytes(raw[start : c.pos])
            position = c.doubles()
            return Decoded(stamp, frame, self._names, position, c.doubles(), c.doubles())
        if self.stream == WRENCH:
            return Decoded(stamp, frame, (), c.doubles(6), empty, empty)
        return Decoded(stamp, frame, (), c.doubles(7), empty, empty)  # pose: position, then x y z w


def decode(raw: bytes | memoryview, stream: str, ros1: bool) -> Decoded:
    """The fields of one serialised message of ``stream`` (see :mod:`harness.recording.schema`)."""
    return Decoder(stream, ros1)(raw)
