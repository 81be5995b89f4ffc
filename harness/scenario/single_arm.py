"""The scenario parser: a scenario file's TOML tables into the dataclasses of
:mod:`harness.scenario.model`, every key checked, every problem one
:class:`~harness.errors.ScenarioError` naming the file and the key (``scenarios/README.md``
documents them). Its tables' leaf keys are declared as specs (:data:`TIMING`, :data:`CRITERIA`
and single keys) that :mod:`harness.scenario.validator` walks; what depends on several keys or
on the robot is code. The two-arm parser extends it (:mod:`harness.scenario.two_arms_parser`)."""

from __future__ import annotations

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
from harness.scenario import validator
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
from harness.scenario.validator import Key, Spec, is_number

# A controller's name in the data (file names, columns): a registered name, any other name with
# its ``class``, or an import path itself.
_CONTROLLER_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.:-]*$")

TOP_KEYS = (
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
)
SEED = Key("integer", minimum=0, required=True)
DESCRIPTION = Key("string", "")
# Every scenario's timeline and exclusion criteria (the defaults are the dataclasses').
TIMING: Spec = {
    "dt": Key("number", Timing.dt, minimum=0.0, strict=True, unit="s"),
    "hold": Key("number", Timing.hold, minimum=0.0, strict=True, unit="s"),
    "force": Key("number", Timing.force, minimum=0.0, strict=True, unit="s"),
    "release": Key("number", Timing.release, minimum=0.0, strict=True, unit="s"),
    "record_rate_hz": Key("number", Timing.record_rate_hz, minimum=0.0, strict=True, unit="Hz"),
    "force_max": Key("number", FORCE_MAX_DEFAULT, minimum=0.0, strict=True, unit="s"),
}
CRITERIA: Spec = {
    "settle_window": Key("number", Criteria.settle_window, minimum=0.0, strict=True, unit="s"),
    "settle_tol": Key("number", Criteria.settle_tol, minimum=0.0, strict=True, unit="m"),
    "max_joint_speed": Key("number", Criteria.max_joint_speed, minimum=0.0, strict=True, unit="rad/s"),
    "settle_tol_rad": Key("optional", None, minimum=0.0, strict=True, unit="rad or m"),
}
SAMPLING_KEYS = ("n_configs", "configurations", "repetitions")
N_CONFIGS = Key("integer", minimum=1, required=True)
REPETITIONS = Key("integer", 1, minimum=1)
FORCES_KEYS = ("magnitudes_n", "axes", "box_n", "box_interior", "box_inside_tol")
BOX_N = Key(
    "vector",
    length=3,
    minimum=0.0,
    strict=True,
    unit="N",
    wrong="must be 3 numbers > 0, the box's half-widths [N], got {value!r}",
)
BOX_INTERIOR = Key("integer", 0, minimum=0)
BOX_INSIDE_TOL = Key("number", Forces.box_inside_tol, minimum=0.0, strict=True, unit="m")
DURATION = Key("number", minimum=0.0, strict=True, unit="s")
ROBOT_STRING = Key("string")
LOCKED_VALUE = Key("number", unit="rad or m")
POSE = Key("vector", length=6, wrong="must be 6 numbers: x, y, z [m], roll, pitch, yaw [rad]")
BASE_POSE = Key("vector", (0.0,) * 6, length=6, wrong=POSE.wrong)


class ScenarioParser:
    """Turns a scenario's TOML tables into dataclasses, naming the key of every problem."""

    def __init__(self, path: Path) -> None:
        self.path = path

    def error(self, key: str, problem: str) -> ScenarioError:
        return ScenarioError(self.path, key, problem)

    def table(self, data: dict[str, Any], key: str, allowed: tuple[str, ...] | Spec) -> dict[str, Any]:
        """The table ``key`` of ``data`` ({} when absent), with no key outside ``allowed``."""
        return validator.table(data, key, allowed, self.error)

    def only(self, data: dict[str, Any], prefix: str, allowed: tuple[str, ...]) -> None:
        """Refuse a key of ``data`` outside ``allowed``."""
        validator.only(data, prefix, allowed, self.error)

    def get(self, data: dict[str, Any], key: str, full: str, spec: Key) -> Any:
        """The value of ``key`` checked by ``spec`` (see :func:`harness.scenario.validator.get`)."""
        return validator.get(data, key, full, spec, self.error)

    def header(self, data: dict[str, Any], top_keys: tuple[str, ...]) -> tuple[str, str, int]:
        """A scenario's own keys, the same for every kind: no key outside ``top_keys``, and its
        name, description and seed."""
        self.only(data, "", top_keys)
        name = data.get("name")
        if not isinstance(name, str) or not NAME_PATTERN.match(name):
            raise self.error("name", f"must be a name of letters, digits, '_', '-' or '.', got {name!r}")
        return (
            name,
            self.get(data, "description", "description", DESCRIPTION),
            self.get(data, "seed", "seed", SEED),
        )

    def timeline(self, data: dict[str, Any], step: str) -> tuple[Timing, Criteria]:
        """``[timing]`` and ``[criteria]``, the settling window shorter than the ``step`` (the
        force or the load step)."""
        timing = self.timing(self.table(data, "timing", TIMING))
        criteria = self.criteria(self.table(data, "criteria", CRITERIA))
        if criteria.settle_window >= timing.force:
            raise self.error(
                "criteria.settle_window", f"must be shorter than the {step} ({timing.force:g} s)"
            )
        return timing, criteria

    def scenario(self, data: dict[str, Any]) -> Scenario:
        name, description, seed = self.header(data, TOP_KEYS)
        sampling = self.table(data, "sampling", SAMPLING_KEYS)
        timing, criteria = self.timeline(data, "force step")
        robot = self.robot(self.table(data, "robot", ROBOT_KEYS))
        try:
            arm = load_robot(robot)
            arm.mujoco_model(timing.dt)  # a URDF MuJoCo cannot build fails here, not in a worker
        except RobotModelError as exc:
            raise self.error(f"robot.{exc.key}" if exc.key else "robot", str(exc)) from None
        configurations, repetitions = self.configurations(sampling, arm.nv, arm.q_lower, arm.q_upper)
        if configurations is None:
            n_configs = self.get(sampling, "n_configs", "sampling.n_configs", N_CONFIGS)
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
            forces=self.forces(self.table(data, "forces", FORCES_KEYS), seed),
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
            if not isinstance(q, list) or len(q) != nv or not all(is_number(v) for v in q):
                raise self.error(full, f"must be {nv} numbers [rad], got {q!r}")
            if np.any(np.asarray(q) < q_lower) or np.any(np.asarray(q) > q_upper):
                raise self.error(full, "is outside the joint limits")
            configurations.append(tuple(float(v) for v in q))
        repetitions = self.get(sampling, "repetitions", "sampling.repetitions", REPETITIONS)
        return tuple(configurations), repetitions

    def trajectory(
        self, data: dict[str, Any], nv: int, q_lower: np.ndarray, q_upper: np.ndarray
    ) -> Trajectory:
        if "duration" not in data:
            raise self.error("trajectory.duration", "is required: the move's duration [s]")
        duration = self.get(data, "duration", "trajectory.duration", DURATION)
        start = data.get("start", MID_RANGE)
        if isinstance(start, list):
            if len(start) != nv or not all(is_number(v) for v in start):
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
            self.get(data, key, f"robot.{key}", ROBOT_STRING)
        if "srdf" in data and "urdf" not in data:
            raise self.error("robot.srdf", "goes with 'urdf': a shipped robot has its own SRDF")
        locked = data.get("locked_joints", {})
        if not isinstance(locked, dict):
            raise self.error("robot.locked_joints", "must be a table of joint = value [rad or m]")
        for joint in locked:
            self.get(locked, joint, f"robot.locked_joints.{joint}", LOCKED_VALUE)
        pose = self.get(data, "base_pose", "robot.base_pose", BASE_POSE)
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
        values = validator.read(data, "timing", TIMING, self.error)
        force = values.get("force", Timing.force)
        if "force_max" in values:
            if values["force_max"] < force:
                raise self.error("timing.force_max", f"must be at least timing.force = {force:g} s")
        else:
            values["force_max"] = max(force, FORCE_MAX_DEFAULT)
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
        box = self.get(data, "box_n", "forces.box_n", BOX_N)
        box_n = None if box is None else (box[0], box[1], box[2])
        n_interior = self.get(data, "box_interior", "forces.box_interior", BOX_INTERIOR)
        inside_tol = self.get(data, "box_inside_tol", "forces.box_inside_tol", BOX_INSIDE_TOL)
        if box_only:
            magnitudes, axes = [], []
        else:
            magnitudes = data.get("magnitudes_n", list(Forces().magnitudes_n))
            if not isinstance(magnitudes, list) or not magnitudes:
                raise self.error("forces.magnitudes_n", "must be a non-empty list of forces [N]")
            for value in magnitudes:
                if not is_number(value) or value == 0:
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
        return Criteria(**validator.read(data, "criteria", CRITERIA, self.error))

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
            if not is_number(v):
                raise self.error(full, f"must hold numbers, got {v!r}")
            if v < 0 or (v == 0 and positive):
                raise self.error(full, f"must be {'> 0' if positive else '>= 0'}, got {v!r}")
        return tuple(float(v) for v in values) * (length if len(values) == 1 else 1)
