"""The recording TOML: which robot recorded what, where the streams are, how to find the steps.

It names the robot (``[robot]``, any shipped model or URDF), the controller that ran and its
gains (one ``[controllers.<name>]`` table, built-in or plugin), optionally the plant of the
simulation twin (``[plant]``): the same keys, checks and one-line messages as a scenario's
(:func:`harness.scenario.loader.parse_robot_sections`). Then the recording's own tables
(documented in ``docs/recordings.md``); every path is relative to the TOML file.

Unknown keys, wrong types and out-of-range values are refused with a
:class:`~harness.errors.ScenarioError` naming the file and the key.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from harness.errors import RobotModelError, ScenarioError
from harness.recording.schema import JOINTS, POSE, WRENCH
from harness.robot.description import RobotDescription
from harness.robot.model import load_robot
from harness.scenario import validator
from harness.scenario.loader import load_scenario, parse_robot_sections, read_toml
from harness.scenario.model import ControllerSpec
from harness.scenario.plant import IDEAL_PLANT, Plant, parse_plant
from harness.scenario.validator import Key, is_number

_TOP = (
    "name",
    "description",
    "robot",
    "controllers",
    "plant",
    "timing",
    "recording",
    JOINTS,
    WRENCH,
    POSE,
    "segmentation",
    "steps",
)
_STREAM_KEYS = ("topic", "file", "time_offset_s", "columns")
_WRENCH_KEYS = (*_STREAM_KEYS, "frame", "parent", "pose", "sign", "range")


@dataclass(frozen=True)
class Source:
    """Where one stream is.

    Attributes:
        path: the bag (a ROS 1 ``.bag`` file or a ROS 2 bag directory) or the table file.
        topic: the topic in the bag, or None for a table.
        time_offset_s: added to the stream's timestamps [s]: a known offset of its clock.
        columns: a table's own names for the stream's columns (the time, then the values in
            the order of :mod:`harness.recording.schema`), or None: the schema's names.
    """

    path: Path
    topic: str | None = None
    time_offset_s: float = 0.0
    columns: tuple[str, ...] | None = None

    @property
    def is_bag(self) -> bool:
        """Whether the stream is a bag's topic (else a table's columns)."""
        return self.topic is not None

    def label(self) -> str:
        """The source, for messages."""
        return f"{self.path}: topic {self.topic}" if self.topic else str(self.path)


@dataclass(frozen=True)
class Segmentation:
    """How the force steps are found and read (:mod:`harness.recording.segmentation`).

    Attributes:
        on_n: a step starts when the force departs from its resting level by more than this [N].
        off_n: ...and ends when it comes back within this [N] (hysteresis: ``off_n < on_n``).
        min_step_s: shorter departures are not steps (bumps, noise) [s].
        rest_s: the rest window before each step, the deviation's and the bias's reference [s].
        plateau_s: the plateau window at the end of each step, where the deviation is read [s].
        margin_s: the windows keep this far from the detected onset and release [s] (it also
            covers a clock offset between the streams up to it).
        settle_tol: the tool's least-squares drift over the plateau (and the rest) beyond
            which the step is ``not_settled`` [m], beyond three standard errors of the noise.
        config_tol_rad: steps whose rest configurations are within this of each other (largest
            joint difference) belong to one configuration [rad].
    """

    on_n: float = 5.0
    off_n: float = 2.0
    min_step_s: float = 0.3
    rest_s: float = 0.5
    plateau_s: float = 0.5
    margin_s: float = 0.1
    settle_tol: float = 1e-5
    config_tol_rad: float = 0.2


@dataclass(frozen=True)
class WrenchFrame:
    """The frame the wrench is measured in.

    Attributes:
        name: its name (a bag's ``header.frame_id`` must be this).
        parent: the robot's frame it is fixed to (a URDF frame).
        pose: its pose on ``parent``: x, y, z [m], roll, pitch, yaw [rad] (URDF convention).
        sign: +1 when the wrench is the one applied to the robot, −1 when the sensor reports
            the reaction.
        range: the sensor's range per component (N ×3, N·m ×3): a step that reaches it is
            ``saturated``; None: not checked.
    """

    name: str
    parent: str
    pose: tuple[float, ...] = (0.0,) * 6
    sign: float = 1.0
    range: tuple[float, ...] | None = None


@dataclass(frozen=True)
class RecordingSpec:
    """A recording TOML, read and checked.

    Attributes:
        path: the TOML file.
        name: the recording's name (its output folder's, by default).
        robot: the arm.
        controller: the controller that ran, with its gains.
        plant: the twin's plant by default (the ideal one without ``[plant]``).
        dt: the controller's period [s].
        streams: the :class:`Source` of ``joints``, ``wrench`` and, if measured, ``pose``.
        wrench_frame: the sensor's frame.
        segmentation: how the steps are found.
        configurations: the commanded configurations [rad], or None: the steps' configurations
            are then their measured rests, grouped.
        magnitudes_n: the nominal force magnitudes [N], for grouping the steps into Table I's
            cells, or None (measured magnitudes rounded to 1 N).
        description: free text.
    """

    path: Path
    name: str
    robot: RobotDescription
    controller: ControllerSpec
    plant: Plant
    dt: float
    streams: dict[str, Source]
    wrench_frame: WrenchFrame
    segmentation: Segmentation = field(default_factory=Segmentation)
    configurations: tuple[tuple[float, ...], ...] | None = None
    magnitudes_n: tuple[float, ...] | None = None
    description: str = ""

    def resolved(self) -> dict[str, Any]:
        """Every setting in force (JSON-ready), the campaign manifest's ``scenario``."""
        out: dict[str, Any] = {
            "name": self.name,
            "kind": "recording",
            "description": self.description,
            "robot": self.robot.resolved(),
            "controllers": {self.controller.name: self.controller.build().resolved_gains()},
            "timing": {"dt": self.dt},
            "streams": {
                k: {
                    "path": str(s.path),
                    "topic": s.topic,
                    "time_offset_s": s.time_offset_s,
                    "columns": s.columns,
                }
                for k, s in self.streams.items()
            },
            "wrench_frame": {
                "name": self.wrench_frame.name,
                "parent": self.wrench_frame.parent,
                "pose": list(self.wrench_frame.pose),
                "sign": self.wrench_frame.sign,
                "range": None if self.wrench_frame.range is None else list(self.wrench_frame.range),
            },
            "segmentation": dict(vars(self.segmentation)),
        }
        if self.plant.resolved():
            out["plant"] = self.plant.resolved()
        if self.configurations is not None:
            out["configurations"] = [list(q) for q in self.configurations]
        if self.magnitudes_n is not None:
            out["magnitudes_n"] = list(self.magnitudes_n)
        return out

    def digest(self, files: dict[str, str] | None = None) -> str:
        """SHA-256 of the resolved settings and of the recording's files' contents (``files``,
        from :meth:`file_digests`, when already computed)."""
        files = self.file_digests() if files is None else files
        text = json.dumps({"settings": self.resolved(), "files": files}, sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()

    def file_digests(self) -> dict[str, str]:
        """SHA-256 of every file the streams read (a bag directory's files each)."""
        out = {}
        for source in self.streams.values():
            files = sorted(source.path.rglob("*")) if source.path.is_dir() else [source.path]
            for f in files:
                if f.is_file() and str(f) not in out:
                    digest = hashlib.sha256()
                    with f.open("rb") as stream:
                        for block in iter(lambda: stream.read(1 << 20), b""):
                            digest.update(block)
                    out[str(f)] = digest.hexdigest()
        return out


def load_recording_spec(path: str | Path) -> RecordingSpec:
    """Read and check a recording TOML (its data files are read later, by the streams).

    Raises:
        ScenarioError: the file is unreadable, or a key is unknown, mistyped or out of range.
    """
    path = Path(path)
    data = read_toml(path)
    return _Reader(path).spec(data)


class _Reader:
    """The recording TOML's own tables, each problem naming its key."""

    def __init__(self, path: Path) -> None:
        self.path = path

    def error(self, key: str, problem: str) -> ScenarioError:
        return ScenarioError(self.path, key, problem)

    def table(self, data: dict[str, Any], key: str, allowed: tuple[str, ...]) -> dict[str, Any]:
        return validator.table(data, key, allowed, self.error)

    def number(
        self, table: dict[str, Any], key: str, full: str, default: float, minimum: float = 0.0
    ) -> float:
        spec = Key("number", default, minimum=minimum, strict=True)
        return float(validator.get(table, key, full, spec, self.error))

    def numbers(self, value: Any, full: str, length: int, what: str) -> tuple[float, ...]:
        spec = Key("vector", length=length, wrong=f"must be {length} numbers ({what}), got {{value!r}}")
        return tuple(validator.value(value, full, spec, self.error))

    def spec(self, data: dict[str, Any]) -> RecordingSpec:
        for key in data:
            if key not in _TOP:
                raise self.error(key, f"unknown key; allowed here: {', '.join(_TOP)}")
        name = data.get("name")
        if not isinstance(name, str) or not name or "/" in name:
            raise self.error("name", f"must be a name (no '/'), got {name!r}")
        description = data.get("description", "")
        if not isinstance(description, str):
            raise self.error("description", f"must be a string, got {description!r}")
        dt = self.number(self.table(data, "timing", ("dt",)), "dt", "timing.dt", 0.001)
        if dt > 0.01:
            raise self.error("timing.dt", f"must be at most 0.01 s, got {dt}")
        sections = parse_robot_sections(self.path, data, dt)
        if len(sections.controllers) != 1:
            raise self.error(
                "controllers", f"a recording ran one controller; got {len(sections.controllers)} tables"
            )
        try:
            robot = load_robot(sections.robot)
        except RobotModelError as exc:  # already checked by the sections; kept for the type checker
            raise self.error("robot", str(exc)) from None
        frames = {f.name for f in robot.pin_model.frames} - {"universe"}
        recording = self.table(data, "recording", ("bag", "file"))
        if "bag" in recording and "file" in recording:
            raise self.error("recording", "give either 'bag' or 'file' (a samples table), not both")
        streams = {}
        widths = {JOINTS: robot.nv, WRENCH: 6, POSE: 7}
        for stream in (JOINTS, WRENCH, POSE):
            if stream == POSE and POSE not in data:
                continue
            keys = _WRENCH_KEYS if stream == WRENCH else _STREAM_KEYS
            streams[stream] = self.source(stream, self.table(data, stream, keys), recording, widths[stream])
        wrench = self.table(data, WRENCH, _WRENCH_KEYS)
        segmentation = self.segmentation(self.table(data, "segmentation", tuple(vars(Segmentation()))))
        steps = self.table(data, "steps", ("configurations", "magnitudes_n"))
        return RecordingSpec(
            path=self.path,
            name=name,
            robot=sections.robot,
            controller=sections.controllers[0],
            plant=sections.plant if sections.plant != IDEAL_PLANT else IDEAL_PLANT,
            dt=dt,
            streams=streams,
            wrench_frame=self.wrench_frame(wrench, frames),
            segmentation=segmentation,
            configurations=self.configurations(steps, robot.nv, robot.q_lower, robot.q_upper),
            magnitudes_n=self.magnitudes(steps),
            description=description,
        )

    def source(self, stream: str, table: dict[str, Any], recording: dict[str, Any], width: int) -> Source:
        offset = table.get("time_offset_s", 0.0)
        if not is_number(offset):
            raise self.error(f"{stream}.time_offset_s", f"must be a number [s], got {offset!r}")
        if "topic" in table and "columns" in table:
            raise self.error(f"{stream}.columns", "goes with 'file', a samples table")
        if "topic" in table and "file" in table:
            raise self.error(stream, "give either 'topic' (in [recording] bag) or 'file', not both")
        if "topic" in table:
            if "bag" not in recording:
                raise self.error(f"{stream}.topic", "needs [recording] bag, the bag that holds it")
            if not isinstance(table["topic"], str) or not table["topic"]:
                raise self.error(f"{stream}.topic", f"must be a topic name, got {table['topic']!r}")
            return Source(self._path("recording.bag", recording["bag"]), table["topic"], float(offset))
        file = table.get("file", recording.get("file"))
        if file is None:
            raise self.error(
                f"{stream}.file", "is required: a samples table (or [recording] file), or a topic of a bag"
            )
        columns = None
        if "columns" in table:
            columns = table["columns"]
            if (
                not isinstance(columns, list)
                or len(columns) != width + 1
                or not all(isinstance(c, str) and c for c in columns)
            ):
                raise self.error(
                    f"{stream}.columns", f"must be {width + 1} column names: the time, then {width} values"
                )
            columns = tuple(columns)
        return Source(self._path(f"{stream}.file", file), None, float(offset), columns)

    def _path(self, key: str, value: Any) -> Path:
        if not isinstance(value, str) or not value:
            raise self.error(key, f"must be a path, got {value!r}")
        path = (self.path.parent / value).resolve()
        if not path.exists():
            raise self.error(key, f"no such file or directory: {path}")
        return path

    def wrench_frame(self, table: dict[str, Any], frames: set[str]) -> WrenchFrame:
        name = table.get("frame")
        if not isinstance(name, str) or not name:
            raise self.error(
                "wrench.frame", f"is required: the frame the wrench is measured in, got {name!r}"
            )
        parent = table.get("parent")
        if parent is None:
            if name not in frames:
                raise self.error(
                    "wrench.frame",
                    f"unknown frame {name!r}: not a frame of the robot, and no wrench.parent places it "
                    f"(frames: {', '.join(sorted(frames))})",
                )
            parent = name
        elif not isinstance(parent, str) or parent not in frames:
            raise self.error(
                "wrench.parent", f"unknown frame {parent!r}; frames: {', '.join(sorted(frames))}"
            )
        pose = self.numbers(
            table.get("pose", [0.0] * 6), "wrench.pose", 6, "x, y, z [m], roll, pitch, yaw [rad]"
        )
        sign = table.get("sign", 1)
        if sign not in (1, -1) or isinstance(sign, bool):
            raise self.error(
                "wrench.sign", f"must be 1 (applied to the robot) or -1 (the reaction), got {sign!r}"
            )
        limits = None
        if "range" in table:
            limits = self.numbers(table["range"], "wrench.range", 6, "N ×3 then N·m ×3, each > 0")
            if min(limits) <= 0:
                raise self.error("wrench.range", f"must be > 0, got {list(limits)}")
        return WrenchFrame(name=name, parent=parent, pose=pose, sign=float(sign), range=limits)

    def segmentation(self, table: dict[str, Any]) -> Segmentation:
        defaults = Segmentation()
        values = {k: self.number(table, k, f"segmentation.{k}", getattr(defaults, k)) for k in vars(defaults)}
        seg = Segmentation(**values)
        if seg.off_n >= seg.on_n:
            raise self.error("segmentation.off_n", f"must be below on_n = {seg.on_n:g} N (hysteresis)")
        return seg

    def configurations(
        self, steps: dict[str, Any], nv: int, q_lower: np.ndarray, q_upper: np.ndarray
    ) -> tuple[tuple[float, ...], ...] | None:
        if "configurations" not in steps:
            return None
        value = steps["configurations"]
        if not isinstance(value, list) or not value:
            raise self.error(
                "steps.configurations", f"must be a non-empty list of configurations of {nv} joints"
            )
        out = []
        for i, q in enumerate(value):
            full = f"steps.configurations[{i}]"
            numbers = self.numbers(q, full, nv, "rad")
            if np.any(np.asarray(numbers) < q_lower) or np.any(np.asarray(numbers) > q_upper):
                raise self.error(full, "is outside the joint limits")
            out.append(numbers)
        return tuple(out)

    def magnitudes(self, steps: dict[str, Any]) -> tuple[float, ...] | None:
        if "magnitudes_n" not in steps:
            return None
        value = steps["magnitudes_n"]
        if not isinstance(value, list) or not value:
            raise self.error("steps.magnitudes_n", "must be a non-empty list of forces [N]")
        return self.numbers(value, "steps.magnitudes_n", len(value), "signed forces [N]")


def load_plant_file(path: Path, nv: int, robot: str) -> Any:
    """The ``[plant]`` table of a TOML file: a file of that table alone, or a scenario (whose
    ``[plant]`` is taken, the scenario checked whole).

    Raises:
        ScenarioError: the file or its ``[plant]`` is unusable (the key named).
    """
    data = read_toml(path)
    if "plant" not in data:
        raise ScenarioError(path, "plant", "is required: the [plant] section of the twin")
    if set(data) == {"plant"}:
        if not isinstance(data["plant"], dict):
            raise ScenarioError(path, "plant", "must be a table")
        return parse_plant(data["plant"], nv, robot, lambda key, problem: ScenarioError(path, key, problem))
    return load_scenario(path).plant
