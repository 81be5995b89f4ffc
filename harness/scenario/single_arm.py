"""The scenario parser: a scenario file's TOML tables into the dataclasses of
:mod:`harness.scenario.model`, every key checked, every problem one
:class:`~harness.errors.ScenarioError` naming the file and the key (``scenarios/README.md``
documents them). The two-arm parser extends it (:mod:`harness.scenario.two_arms`)."""

from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Any

import numpy as np

from controllers import Controller
from controllers.base import JOINT, SCALAR, TASK
from controllers.registry import builtin_names, registered, resolve
from harness.errors import ControllerClassError, RobotModelError, ScenarioError
from harness.robot import catalog
from harness.robot.description import JointLimits, RobotDescription
from harness.robot.model import load_robot
from harness.scenario.model import (
    AXES,
    CLASS_KEY,
    FORCE_MAX_DEFAULT,
    MID_RANGE,
    NAME_PATTERN,
    ROBOT_KEYS,
    ControllerSpec,
    Criteria,
    Forces,
    Scenario,
    Timing,
    Trajectory,
    interior_forces,
)
from harness.scenario.plant import PLANT_KEYS, parse_plant
from harness.scenario.sweep import parse_sweep

# A controller's name in the data (file names, columns): a registered name, any other name with
# its ``class``, or an import path itself.
_CONTROLLER_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.:-]*$")


class ScenarioParser:
    """Turns a scenario's TOML tables into dataclasses, naming the key of every problem."""

    def __init__(self, path: Path) -> None:
        self.path = path

    def error(self, key: str, problem: str) -> ScenarioError:
        return ScenarioError(self.path, key, problem)

    def table(self, data: dict[str, Any], key: str, allowed: tuple[str, ...]) -> dict[str, Any]:
        value = data.get(key.rsplit(".", 1)[-1], {})
        if not isinstance(value, dict):
            raise self.error(key, f"must be a table, got {type(value).__name__}")
        self.only(value, key, allowed)
        return value

    def only(self, data: dict[str, Any], prefix: str, allowed: tuple[str, ...]) -> None:
        for key in data:
            if key not in allowed:
                full = f"{prefix}.{key}" if prefix else key
                raise self.error(full, f"unknown key; allowed here: {', '.join(allowed)}")

    def number(
        self, data: dict[str, Any], key: str, full: str, default: float, *, positive: bool = True
    ) -> float:
        value = data.get(key, default)
        if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
            raise self.error(full, f"must be a number, got {value!r}")
        if positive and value <= 0:
            raise self.error(full, f"must be > 0, got {value!r}")
        return float(value)

    def integer(self, data: dict[str, Any], key: str, full: str, *, minimum: int) -> int:
        if key not in data:
            raise self.error(full, "is required")
        value = data[key]
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.error(full, f"must be an integer, got {value!r}")
        if value < minimum:
            raise self.error(full, f"must be >= {minimum}, got {value!r}")
        return value

    def scenario(self, data: dict[str, Any]) -> Scenario:
        self.only(
            data,
            "",
            (
                "name",
                "seed",
                "description",
                "robot",
                "sampling",
                "timing",
                "forces",
                "criteria",
                "controllers",
                "trajectory",
                "plant",
                "sweep",
            ),
        )
        name = data.get("name")
        if not isinstance(name, str) or not NAME_PATTERN.match(name):
            raise self.error("name", f"must be a name of letters, digits, '_', '-' or '.', got {name!r}")
        description = data.get("description", "")
        if not isinstance(description, str):
            raise self.error("description", f"must be a string, got {description!r}")
        seed = self.integer(data, "seed", "seed", minimum=0)
        sampling = self.table(data, "sampling", ("n_configs", "configurations", "repetitions"))
        timing = self.timing(self.table(data, "timing", tuple(vars(Timing()))))
        criteria = self.criteria(self.table(data, "criteria", tuple(vars(Criteria()))))
        if criteria.settle_window >= timing.force:
            raise self.error(
                "criteria.settle_window", f"must be shorter than the force step ({timing.force:g} s)"
            )
        robot = self.robot(self.table(data, "robot", ROBOT_KEYS))
        try:
            arm = load_robot(robot)
            arm.mujoco_model(timing.dt)  # a URDF MuJoCo cannot build fails here, not in a worker
        except RobotModelError as exc:
            raise self.error(f"robot.{exc.key}" if exc.key else "robot", str(exc)) from None
        configurations, repetitions = self.configurations(sampling, arm.nv, arm.q_lower, arm.q_upper)
        if configurations is None:
            n_configs = self.integer(sampling, "n_configs", "sampling.n_configs", minimum=1)
        else:
            n_configs = len(configurations) * repetitions
        trajectory = None
        if "trajectory" in data:
            trajectory = self.trajectory(
                self.table(data, "trajectory", ("duration", "start")), arm.nv, arm.q_lower, arm.q_upper
            )
        plant_table = self.table(data, "plant", tuple(PLANT_KEYS))
        plant = parse_plant(plant_table, arm.nv, robot.name, self.error)
        sweep = None
        if "sweep" in data:
            sweep = parse_sweep(data["sweep"], plant_table, arm.nv, robot.name, self.error)
        controllers = self.controllers(data, robot.name, arm.nv, arm.joint_limits(), timing.dt)
        if trajectory is not None and any(not c.controller_class().tracks for c in controllers):
            fixed = next(c.name for c in controllers if not c.controller_class().tracks)
            raise self.error("trajectory", f"{fixed} holds its configuration and cannot track a move")
        return Scenario(
            name=name,
            seed=seed,
            n_configs=n_configs,
            timing=timing,
            forces=self.forces(
                self.table(
                    data, "forces", ("magnitudes_n", "axes", "box_n", "box_interior", "box_inside_tol")
                ),
                seed,
            ),
            criteria=criteria,
            controllers=controllers,
            description=description,
            robot=robot,
            configurations=configurations,
            repetitions=repetitions,
            trajectory=trajectory,
            plant=plant,
            sweep=sweep,
        )

    def configurations(
        self, sampling: dict[str, Any], nv: int, q_lower: np.ndarray, q_upper: np.ndarray
    ) -> tuple[tuple[tuple[float, ...], ...] | None, int]:
        """Explicit configurations and their repetitions, or (None, 1) for random ones."""
        if "configurations" not in sampling:
            if "repetitions" in sampling:
                raise self.error("sampling.repetitions", "goes with 'configurations'")
            return None, 1
        if "n_configs" in sampling:
            raise self.error("sampling", "give either 'n_configs' (random) or 'configurations', not both")
        value = sampling["configurations"]
        if not isinstance(value, list) or not value:
            raise self.error(
                "sampling.configurations", f"must be a non-empty list of configurations of {nv} joints"
            )
        configurations = []
        for i, q in enumerate(value):
            full = f"sampling.configurations[{i}]"
            if (
                not isinstance(q, list)
                or len(q) != nv
                or any(
                    isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) for v in q
                )
            ):
                raise self.error(full, f"must be {nv} numbers [rad], got {q!r}")
            if np.any(np.asarray(q) < q_lower) or np.any(np.asarray(q) > q_upper):
                raise self.error(full, "is outside the joint limits")
            configurations.append(tuple(float(v) for v in q))
        repetitions = (
            self.integer(sampling, "repetitions", "sampling.repetitions", minimum=1)
            if "repetitions" in sampling
            else 1
        )
        return tuple(configurations), repetitions

    def trajectory(
        self, data: dict[str, Any], nv: int, q_lower: np.ndarray, q_upper: np.ndarray
    ) -> Trajectory:
        if "duration" not in data:
            raise self.error("trajectory.duration", "is required: the move's duration [s]")
        duration = self.number(data, "duration", "trajectory.duration", 0.0)
        start = data.get("start", MID_RANGE)
        if isinstance(start, list):
            if len(start) != nv or any(
                isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) for v in start
            ):
                raise self.error(
                    "trajectory.start", f"must be '{MID_RANGE}' or {nv} numbers [rad], got {start!r}"
                )
            outside = (np.asarray(start) < q_lower) | (np.asarray(start) > q_upper)
            if outside.any():
                j = int(np.flatnonzero(outside)[0])
                raise self.error(
                    "trajectory.start",
                    f"is outside the joint limits: joint {j + 1} = {start[j]:g} is not in "
                    f"[{q_lower[j]:g}, {q_upper[j]:g}]",
                )
            return Trajectory(duration=duration, start=tuple(float(v) for v in start))
        if start != MID_RANGE:
            raise self.error(
                "trajectory.start", f"must be '{MID_RANGE}' or {nv} numbers [rad], got {start!r}"
            )
        return Trajectory(duration=duration)

    def robot(self, data: dict[str, Any]) -> RobotDescription:
        if "model" in data and "urdf" in data:
            raise self.error("robot", "give either 'model' (a shipped robot) or 'urdf' (your own), not both")
        for key in ("model", "urdf", "srdf", "tcp_frame"):
            if key in data and not isinstance(data[key], str):
                raise self.error(f"robot.{key}", f"must be a string, got {data[key]!r}")
        if "srdf" in data and "urdf" not in data:
            raise self.error("robot.srdf", "goes with 'urdf': a shipped robot has its own SRDF")
        locked = data.get("locked_joints", {})
        if not isinstance(locked, dict):
            raise self.error("robot.locked_joints", "must be a table of joint = value [rad or m]")
        for joint, value in locked.items():
            if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
                raise self.error(
                    f"robot.locked_joints.{joint}", f"must be a number [rad or m], got {value!r}"
                )
        pose = data.get("base_pose", [0.0] * 6)
        if (
            not isinstance(pose, list)
            or len(pose) != 6
            or any(
                isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) for v in pose
            )
        ):
            raise self.error("robot.base_pose", "must be 6 numbers: x, y, z [m], roll, pitch, yaw [rad]")
        locked_values = {str(k): float(v) for k, v in locked.items()}
        if "urdf" not in data:
            model = data.get("model", catalog.DEFAULT_MODEL)
            if model not in catalog.SHIPPED:
                raise self.error(
                    "robot.model", f"unknown robot {model!r}; shipped: {', '.join(catalog.SHIPPED)}"
                )
            return RobotDescription.shipped(
                model, tcp_frame=data.get("tcp_frame"), locked_joints=locked_values, base_pose=tuple(pose)
            )
        if "tcp_frame" not in data:
            raise self.error("robot.tcp_frame", "is required with 'urdf'")
        urdf = (self.path.parent / data["urdf"]).resolve()
        if not urdf.is_file():
            raise self.error("robot.urdf", f"no such file: {urdf}")
        srdf = None
        if "srdf" in data:
            srdf = (self.path.parent / data["srdf"]).resolve()
            if not srdf.is_file():
                raise self.error("robot.srdf", f"no such file: {srdf}")
        return RobotDescription(
            model=None,
            urdf=urdf,
            srdf=srdf,
            tcp_frame=data["tcp_frame"],
            locked_joints=tuple(locked_values.items()),
            base_pose=tuple(float(v) for v in pose),
        )

    def timing(self, data: dict[str, Any]) -> Timing:
        defaults = Timing()
        values: dict[str, Any] = {
            key: self.number(data, key, f"timing.{key}", getattr(defaults, key))
            for key in vars(defaults)
            if key != "force_max"
        }
        if "force_max" in data:
            values["force_max"] = self.number(data, "force_max", "timing.force_max", 0.0)
            if values["force_max"] < values["force"]:
                raise self.error("timing.force_max", f"must be at least timing.force = {values['force']:g} s")
        else:
            values["force_max"] = max(values["force"], FORCE_MAX_DEFAULT)
        timing = Timing(**values)
        if timing.dt > 0.01:
            raise self.error("timing.dt", f"must be at most 0.01 s for a stable simulation, got {timing.dt}")
        for key in ("hold", "force", "release"):
            if getattr(timing, key) < timing.dt:
                raise self.error(f"timing.{key}", f"must be at least one step (dt = {timing.dt} s)")
        if timing.record_rate_hz * timing.dt > 1.0:
            raise self.error("timing.record_rate_hz", f"must be at most 1/dt = {1 / timing.dt:g} Hz")
        return timing

    def forces(self, data: dict[str, Any], seed: int) -> Forces:
        box_only = "box_n" in data and "magnitudes_n" not in data and "axes" not in data
        for key in ("box_interior", "box_inside_tol"):
            if key in data and "box_n" not in data:
                raise self.error(f"forces.{key}", "goes with 'box_n', the force box")
        box_n = None
        if "box_n" in data:
            box = data["box_n"]
            if (
                not isinstance(box, list)
                or len(box) != 3
                or any(
                    isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) or v <= 0
                    for v in box
                )
            ):
                raise self.error(
                    "forces.box_n", f"must be 3 numbers > 0, the box's half-widths [N], got {box!r}"
                )
            box_n = (float(box[0]), float(box[1]), float(box[2]))
        n_interior = 0
        if "box_interior" in data:
            n_interior = self.integer(data, "box_interior", "forces.box_interior", minimum=0)
        inside_tol = self.number(data, "box_inside_tol", "forces.box_inside_tol", Forces().box_inside_tol)
        if box_only:
            magnitudes, axes = [], []
        else:
            magnitudes = data.get("magnitudes_n", list(Forces().magnitudes_n))
            if not isinstance(magnitudes, list) or not magnitudes:
                raise self.error("forces.magnitudes_n", "must be a non-empty list of forces [N]")
            for value in magnitudes:
                if (
                    isinstance(value, bool)
                    or not isinstance(value, int | float)
                    or value == 0
                    or not math.isfinite(value)
                ):
                    raise self.error("forces.magnitudes_n", f"must hold non-zero numbers [N], got {value!r}")
            axes = data.get("axes", list(AXES))
            if not isinstance(axes, list) or not axes:
                raise self.error("forces.axes", f"must be a non-empty list of axes among {list(AXES)}")
            for axis in axes:
                if axis not in AXES:
                    raise self.error("forces.axes", f"unknown axis {axis!r}; allowed: {list(AXES)}")
            if len(set(axes)) != len(axes) or len(set(magnitudes)) != len(magnitudes):
                raise self.error("forces", "axes and magnitudes_n must not repeat")
        return Forces(
            magnitudes_n=tuple(float(m) for m in magnitudes),
            axes=tuple(axes),
            box_n=box_n,
            box_interior=n_interior,
            interior_n=interior_forces(seed, box_n, n_interior) if box_n is not None else (),
            box_inside_tol=inside_tol,
        )

    def criteria(self, data: dict[str, Any]) -> Criteria:
        defaults = Criteria()
        values: dict[str, Any] = {
            key: self.number(data, key, f"criteria.{key}", getattr(defaults, key))
            for key in vars(defaults)
            if key != "settle_tol_rad"
        }
        if "settle_tol_rad" in data:
            values["settle_tol_rad"] = self.number(data, "settle_tol_rad", "criteria.settle_tol_rad", 0.0)
        return Criteria(**values)

    def controllers(
        self, data: dict[str, Any], robot: str, n_joints: int, limits: JointLimits, dt: float
    ) -> tuple[ControllerSpec, ...]:
        notes = {
            TASK: "x, y, z, then rotation",
            JOINT: f"one per joint: {robot} has {n_joints}",
            SCALAR: "a single number",
        }
        tables = data.get("controllers")
        if not isinstance(tables, dict) or not tables:
            raise self.error(
                "controllers",
                "needs at least one [controllers.<name>] table; available: "
                f'{", ".join(registered())}, or any name with class = "package.module:Class"',
            )
        specs = []
        for name, table in tables.items():
            full = f"controllers.{name}"
            if not isinstance(table, dict):
                raise self.error(full, "must be a table of gains")
            if not _CONTROLLER_NAME.match(name):
                raise self.error(full, "a controller's name has letters, digits, '_', '.', '-' (and ':')")
            path, cls, recorded = self.controller_class(name, table, full)
            allowed = (CLASS_KEY, *(g.name for g in cls.gains), *(f.name for f in cls.flags))
            self.only(table, full, allowed)
            for gain in cls.gains:
                if gain.required and gain.name not in table:
                    raise self.error(f"{full}.{gain.name}", "is required")
            values: list[tuple[str, tuple[float, ...] | bool]] = []
            for gain in cls.gains:
                if gain.name in table:
                    note = notes[gain.kind]
                    length = gain.length(n_joints)
                    parsed = self.gain(table[gain.name], f"{full}.{gain.name}", length, note, gain.positive)
                    values.append((gain.name, parsed))
            for flag in cls.flags:
                if flag.name in table:
                    if not isinstance(table[flag.name], bool):
                        raise self.error(
                            f"{full}.{flag.name}", f"must be true or false, got {table[flag.name]!r}"
                        )
                    values.append((flag.name, table[flag.name]))
            spec = ControllerSpec(
                name=name,
                gains=tuple(values),
                n_joints=n_joints,
                limits=limits,
                dt=dt,
                class_path=path,
                recorded_class=recorded,
            )
            self.check_builds(spec, full, cls, tuple(g.name for g in cls.gains))
            specs.append(spec)
        return tuple(specs)

    def check_builds(
        self, spec: ControllerSpec, full: str, cls: type[Controller], gain_names: tuple[str, ...]
    ) -> None:
        """Build the controller once, so that a constraint of its own (a QP's limit damper
        against the control period, a default that does not fit this robot, a plugin's bug) is
        refused here, naming the gain where its message starts with one, rather than in a
        worker."""
        try:
            spec.build()
        except Exception as exc:
            problem = " ".join(str(exc).split())
            first = re.match(r"(?:gain )?(\w+)", problem)
            if isinstance(exc, ValueError) and first and first.group(1) in gain_names:
                raise self.error(f"{full}.{first.group(1)}", problem) from None
            raise self.error(
                full, f"{cls.__name__} cannot be built: {type(exc).__name__}: {problem}"
            ) from None

    def controller_class(
        self, name: str, table: dict[str, Any], full: str
    ) -> tuple[str, type[Controller], bool]:
        """The import path and class of the controller of table ``[controllers.<name>]``: its
        ``class`` key (an import path or a registered name), else its name; and whether the
        resolved scenario records the path (all but a built-in under its own name)."""
        given = table.get(CLASS_KEY)
        if given is not None and (not isinstance(given, str) or not given):
            raise self.error(f"{full}.{CLASS_KEY}", f"must be a string 'package.module:Class', got {given!r}")
        try:
            path, cls = resolve(name if given is None else given)
        except ControllerClassError as exc:
            if given is None and ":" not in name:
                raise self.error(
                    full,
                    f"unknown controller; available: {', '.join(registered())}, or give "
                    f'{CLASS_KEY} = "package.module:Class"',
                ) from None
            raise self.error(full if given is None else f"{full}.{CLASS_KEY}", str(exc)) from None
        builtin = name in builtin_names() and registered()[name] == path
        return path, cls, not builtin

    def gain(self, value: Any, full: str, length: int, note: str, positive: bool) -> tuple[float, ...]:
        values = value if isinstance(value, list) else [value]
        if len(values) not in (1, length):
            raise self.error(
                full, f"must be a number or a list of {length} numbers ({note}), got {len(values)} values"
            )
        for v in values:
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise self.error(full, f"must hold numbers, got {v!r}")
            if v < 0 or (v == 0 and positive):
                raise self.error(full, f"must be {'> 0' if positive else '>= 0'}, got {v!r}")
        return tuple(float(v) for v in values) * (length if len(values) == 1 else 1)
