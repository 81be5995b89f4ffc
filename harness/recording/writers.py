"""Writers of recordings, for the generated test recordings (:mod:`harness.recording.generator`):
Parquet samples tables, ROS 2 bags (sqlite3 or MCAP) and ROS 1 bags, written a chunk of
samples at a time with ``rosbags``' writers and pyarrow's, so memory does not grow with the
recording's length."""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from harness.recording.schema import JOINTS, MSG_TYPES, POSE_COLUMNS, POSITION, TIME, WRENCH, WRENCH_COLUMNS

# The generated bags' clock starts here [ns] (a recording made in late 2023), so that stamps
# are as large as real ones and their conversion is exercised.
EPOCH_NS = 1_700_000_000_000_000_000
TOPICS = {JOINTS: "/joint_states", WRENCH: "/ft_sensor/wrench", "pose": "/tool_pose"}
FORMATS = ("parquet", "ros2", "ros1")
STORAGES = ("sqlite3", "mcap")


class RecordingWriter:
    """Writes the streams of one recording in one of :data:`FORMATS`.

    Args:
        out_dir: the folder of the recording (created).
        fmt: ``parquet`` (``joints.parquet``, ``wrench.parquet``), ``ros2`` (the bag folder
            ``bag/``) or ``ros1`` (``recording.bag``).
        joints: the robot's joint names.
        wrench_frame: the sensor frame's name (the wrench messages' ``header.frame_id``).
        storage: a ROS 2 bag's storage, ``sqlite3`` or ``mcap``.
    """

    def __init__(
        self, out_dir: Path, fmt: str, joints: tuple[str, ...], wrench_frame: str, storage: str = "sqlite3"
    ) -> None:
        self.out_dir, self.fmt, self.joints, self.frame = out_dir, fmt, joints, wrench_frame
        out_dir.mkdir(parents=True, exist_ok=True)
        self._parquet: dict[str, pq.ParquetWriter] = {}
        self._bag: Any = None
        self._seq = 0
        if fmt != "parquet" and self.bag_path.exists():  # the generator's own earlier output
            shutil.rmtree(self.bag_path) if self.bag_path.is_dir() else self.bag_path.unlink()
        if fmt == "ros2":
            from rosbags.rosbag2 import StoragePlugin, Writer
            from rosbags.typesys import Stores, get_typestore

            self._store = get_typestore(Stores.ROS2_HUMBLE)
            plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
            self._bag = Writer(self.bag_path, version=8, storage_plugin=plugin)
            self._serialize: Any = self._store.serialize_cdr
        elif fmt == "ros1":
            from rosbags.rosbag1 import Writer as Writer1
            from rosbags.typesys import Stores, get_typestore

            self._store = get_typestore(Stores.ROS1_NOETIC)
            self._bag = Writer1(self.bag_path)
            self._serialize = self._store.serialize_ros1
        if self._bag is not None:
            self._bag.open()
            self._connections = {
                s: self._bag.add_connection(TOPICS[s], MSG_TYPES[s], typestore=self._store)
                for s in (JOINTS, WRENCH)
            }

    @property
    def bag_path(self) -> Path:
        """The bag a ROS format writes: a ROS 2 bag's folder, or a ROS 1 ``.bag`` file."""
        return self.out_dir / ("bag" if self.fmt == "ros2" else "recording.bag")

    def table_path(self, stream: str) -> Path:
        """The Parquet table of a stream."""
        return self.out_dir / f"{stream}.parquet"

    def write(self, stream: str, t: np.ndarray, values: np.ndarray) -> None:
        """Append samples: times [s from the recording's start] (k,) and values (k, m)."""
        if self.fmt == "parquet":
            names = (
                [f"{POSITION}.{j}" for j in self.joints]
                if stream == JOINTS
                else list(WRENCH_COLUMNS if stream == WRENCH else POSE_COLUMNS)
            )
            table = pa.table({TIME: t, **{name: values[:, i] for i, name in enumerate(names)}})
            if stream not in self._parquet:
                self._parquet[stream] = pq.ParquetWriter(
                    self.table_path(stream), table.schema, compression="zstd"
                )
            self._parquet[stream].write_table(table)
            return
        types = self._store.types
        Header, Time = types["std_msgs/msg/Header"], types["builtin_interfaces/msg/Time"]
        connection = self._connections[stream]
        stamps = EPOCH_NS + np.round(t * 1e9).astype(np.int64)
        frame = "" if stream == JOINTS else self.frame
        for stamp, row in zip(stamps.tolist(), values, strict=True):
            time = Time(sec=stamp // 1_000_000_000, nanosec=stamp % 1_000_000_000)
            if self.fmt == "ros1":
                self._seq += 1
                header = Header(seq=self._seq, stamp=time, frame_id=frame)
            else:
                header = Header(stamp=time, frame_id=frame)
            if stream == JOINTS:
                msg = types[MSG_TYPES[JOINTS]](
                    header=header,
                    name=list(self.joints),
                    position=np.ascontiguousarray(row, dtype=np.float64),
                    velocity=np.zeros(0),
                    effort=np.zeros(0),
                )
            else:
                Vector3, Wrench = types["geometry_msgs/msg/Vector3"], types["geometry_msgs/msg/Wrench"]
                msg = types[MSG_TYPES[WRENCH]](
                    header=header,
                    wrench=Wrench(force=Vector3(*row[:3].tolist()), torque=Vector3(*row[3:].tolist())),
                )
            self._bag.write(connection, stamp, self._serialize(msg, connection.msgtype))

    def close(self) -> None:
        """Finish the files."""
        for writer in self._parquet.values():
            writer.close()
        if self._bag is not None:
            self._bag.close()
