"""Scenarios: typed, frozen descriptions of a campaign, read from TOML with every key checked.

A scenario file names the campaign, its seed, the robot, how many random configurations to
sample, the episode timeline, the force steps and the controllers to run with their gains.
Unknown keys, wrong types, out-of-range values and unknown controllers are refused with a
:class:`~harness.errors.ScenarioError` naming the file, the key and what is allowed.
``scenarios/README.md`` documents every key.

A section left at its defaults stays out of the resolved scenario, so that a capability added
later leaves the digest of an older scenario, hence its campaigns and baselines, unchanged.

Beyond the random campaign: ``[sampling] configurations`` and ``repetitions`` give explicit
configurations, each repeated; ``[trajectory]`` makes every episode start elsewhere (the
paper's Table I protocol starts at the middle of the joint ranges) and move to its
configuration first; ``[plant]`` makes the simulated robot differ from the model
(:mod:`harness.simulation.plant`); ``[sweep]`` runs the scenario once per value of plant keys
(:mod:`harness.campaign.sweep`).
"""

from __future__ import annotations

import hashlib
import json
import math
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from controllers import Controller
from controllers.base import JOINT, SCALAR, TASK
from controllers.registry import builtin_names, load_class, registered, resolve
from harness.campaign.sweep_scenario import Sweep, parse_sweep
from harness.errors import ControllerClassError, RobotModelError, ScenarioError
from harness.prediction.polytopes import Box
from harness.robot import catalog
from harness.robot.model import DEFAULT_ROBOT, JointLimits, RobotDescription, load_robot
from harness.simulation.plant import IDEAL_PLANT, PLANT_KEYS, Plant, parse_plant

AXES = ("x", "y", "z")
_ROBOT_KEYS = ("model", "urdf", "srdf", "tcp_frame", "locked_joints", "base_pose")
NAME_PATTERN = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")
# A controller's name in the data (file names, columns): a registered name, any other name with
# its ``class``, or an import path itself.
_CONTROLLER_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.:-]*$")
CLASS_KEY = "class"


# The longest force step of a scenario that does not set ``timing.force_max`` [s]: the harness
# measures static deviations, so by default the force acts until the tool is still (slow loops,
# as jacobian_transpose near a singularity, need several seconds), not for a fixed time.
FORCE_MAX_DEFAULT = 10.0


@dataclass(frozen=True)
class Timing:
    """Episode timeline.

    Attributes:
        dt: simulation and control step [s] (the paper's 1 kHz: 0.001).
        hold: time holding q* before the force step [s].
        force: shortest duration of the force step [s] (the paper's fixed 2 s).
        release: time after the force is released [s].
        record_rate_hz: rate of the recorded traces [Hz].
        force_max: longest force step [s]: from ``force`` on, an episode is released as soon
            as its tool is still (see :class:`Criteria`), and at ``force_max`` at the latest.
            ``force_max <= force``: a fixed force step of ``force``, the paper's. A scenario
            that does not set it gets ``max(force, FORCE_MAX_DEFAULT)``.
    """

    dt: float = 0.001
    hold: float = 0.5
    force: float = 2.0
    release: float = 0.5
    record_rate_hz: float = 100.0
    force_max: float = FORCE_MAX_DEFAULT

    @property
    def fixed_step(self) -> bool:
        """Whether the force acts for exactly ``force``, still or not (the paper's step)."""
        return self.force_max <= self.force

    def resolved(self) -> dict[str, Any]:
        """The settings in force (JSON-ready), ``force_max`` only when the step is not fixed:
        a fixed-step scenario resolves as it did when the fixed step was the default, so its
        digest, campaigns and baselines stay valid."""
        out = {k: v for k, v in vars(self).items() if k != "force_max"}
        if not self.fixed_step:
            out["force_max"] = self.force_max
        return out


@dataclass(frozen=True)
class Forces:
    """Force steps applied at the tool point: every magnitude along every axis, then, for a
    box of forces (eq. 19's), its 8 vertices and seeded random forces inside it.

    Attributes:
        magnitudes_n: signed magnitudes [N].
        axes: world axes among ``x``, ``y``, ``z``.
        box_n: half-widths of the force box ``|f_i| ≤ box_n[i]`` [N], or None for no box.
        box_interior: forces drawn uniformly inside the box, also in ``interior_n``.
        interior_n: those forces [N], drawn from the scenario's seed (see
            :func:`interior_forces`).
        box_inside_tol: a simulated deviation is inside a predicted polytope when its signed
            distance is at most this [m] (so that one on a vertex counts as inside).
    """

    magnitudes_n: tuple[float, ...] = (20.0, -20.0)
    axes: tuple[str, ...] = AXES
    box_n: tuple[float, float, float] | None = None
    box_interior: int = 0
    interior_n: tuple[tuple[float, float, float], ...] = ()
    box_inside_tol: float = 1e-9

    def steps(self) -> list[tuple[str, float]]:
        """The (axis, signed magnitude [N]) of each episode of a configuration, in order; a box
        force's axis is ``vertex`` or ``interior`` and its magnitude the force's norm."""
        steps = [(axis, magnitude) for axis in self.axes for magnitude in self.magnitudes_n]
        labels = [VERTEX] * (8 if self.box_n is not None else 0) + [INTERIOR] * len(self.interior_n)
        return steps + [
            (label, float(np.linalg.norm(f)))
            for label, f in zip(labels, self.vectors()[len(steps) :], strict=True)
        ]

    def vectors(self) -> np.ndarray:
        """The force of each episode of a configuration, in :meth:`steps` order [N], (n, 3)
        (world frame): axis steps, the box's vertices (in
        :meth:`harness.prediction.polytopes.Box.vertices` order), then the interior forces."""
        axis_steps = [(axis, magnitude) for axis in self.axes for magnitude in self.magnitudes_n]
        forces = np.zeros((len(axis_steps), 3))
        for i, (axis, magnitude) in enumerate(axis_steps):
            forces[i, AXES.index(axis)] = magnitude
        if self.box_n is None:
            return forces
        return np.vstack([forces, self.box().vertices(), np.reshape(self.interior_n, (-1, 3))])

    def box(self) -> Box:
        """The force box [N].

        Raises:
            ValueError: the scenario has none.
        """
        if self.box_n is None:
            raise ValueError("these forces have no box")
        return Box.symmetric(self.box_n)

    def resolved(self) -> dict[str, Any]:
        """The forces' settings (JSON-ready); the box keys only when there is a box."""
        out: dict[str, Any] = {"magnitudes_n": list(self.magnitudes_n), "axes": list(self.axes)}
        if self.box_n is not None:
            out.update(
                box_n=list(self.box_n), box_interior=self.box_interior, box_inside_tol=self.box_inside_tol
            )
        return out


VERTEX = "vertex"
INTERIOR = "interior"
# The stream of the interior box forces, apart from the configurations' (the seed itself).
INTERIOR_FORCES_STREAM = 1


def interior_forces(
    seed: int, box_n: tuple[float, float, float], n: int
) -> tuple[tuple[float, float, float], ...]:
    """``n`` forces uniform in ``|f_i| ≤ box_n[i]`` [N], from a generator seeded by the scenario's
    seed on a stream of their own (the configurations use the seed's first stream)."""
    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(INTERIOR_FORCES_STREAM,)))
    drawn = Box.symmetric(box_n).sample(rng, n)
    return tuple((float(f[0]), float(f[1]), float(f[2])) for f in drawn)


@dataclass(frozen=True)
class Criteria:
    """When an episode is excluded.

    Attributes:
        settle_window: time at the end of the force phase over which the tool must be still
            [s].
        settle_tol: largest spread of the tool position over that window [m].
        max_joint_speed: joint speed above which the simulation counts as diverged [rad/s].
        settle_tol_rad: largest spread of any joint over that window [rad or m]: the whole
            robot, not only its tool, must be still; None: the joints are not checked.
    """

    settle_window: float = 0.1
    settle_tol: float = 1e-8
    max_joint_speed: float = 20.0
    settle_tol_rad: float | None = None

    def resolved(self) -> dict[str, Any]:
        """The settings in force, ``settle_tol_rad`` only when set (JSON-ready)."""
        return {k: v for k, v in vars(self).items() if not (k == "settle_tol_rad" and v is None)}


MID_RANGE = "mid_range"


@dataclass(frozen=True)
class Trajectory:
    """A move before the hold: every episode starts at rest at ``start`` and its controller
    tracks a minimum-jerk reference to the episode's configuration over ``duration``
    (:mod:`harness.simulation.trajectory`), then holds it for ``timing.hold``.

    Attributes:
        duration: the move's duration [s].
        start: ``"mid_range"`` (the mean of each joint's limits, the paper's q0) or a
            configuration [rad], (nv,).
    """

    duration: float
    start: str | tuple[float, ...] = MID_RANGE

    def configuration(self, q_lower: np.ndarray, q_upper: np.ndarray) -> np.ndarray:
        """The start configuration [rad], (nv,), for an arm with these joint ranges."""
        if self.start == MID_RANGE:
            return np.where(np.isfinite(q_lower) & np.isfinite(q_upper), (q_lower + q_upper) / 2.0, 0.0)
        return np.asarray(self.start, dtype=float)

    def resolved(self) -> dict[str, Any]:
        """JSON-ready."""
        return {
            "duration": self.duration,
            "start": self.start if isinstance(self.start, str) else list(self.start),
        }


@dataclass(frozen=True)
class ControllerSpec:
    """A controller and the gains the scenario sets (the others take their defaults).

    Attributes:
        name: its name in the scenario and in the data: the ``[controllers.<name>]`` table's.
        gains: (gain name, values) pairs, each of the controller's declared length; a flag's
            value is a bool.
        n_joints: the robot's joints.
        limits: the robot's joint limits, for the controllers that take them.
        dt: the control period [s], likewise.
        class_path: the controller class's import path, ``"package.module:Class"``: what a
            worker imports to build it; empty: the class registered as ``name``.
        recorded_class: whether the resolved scenario records ``class_path`` (every controller
            but a built-in under its own registered name).
    """

    name: str
    gains: tuple[tuple[str, tuple[float, ...] | bool], ...]
    n_joints: int = 7
    limits: JointLimits | None = None
    dt: float = 0.001
    class_path: str = ""
    recorded_class: bool = False

    def controller_class(self) -> type[Controller]:
        """The controller's class, imported by its path (or looked up by its registered name).

        Raises:
            ControllerClassError: it cannot be imported here.
        """
        return load_class(self.class_path) if self.class_path else resolve(self.name)[1]

    def build(self) -> Controller:
        """A fresh controller with these gains (and the robot's limits, if it takes them)."""
        controller = self.controller_class()
        gains: dict[str, Any] = {}
        for key, values in self.gains:
            if isinstance(values, bool):
                gains[key] = values
            else:
                gains[key] = values[0] if controller.gain(key).length(self.n_joints) == 1 else values
        if controller.takes_limits:
            gains.update(limits=self.limits, dt=self.dt)
        return controller(self.n_joints, **gains)

    def resolved(self) -> dict[str, Any]:
        """The controller's record in the resolved scenario: its gains in force, and its class
        when that is not a built-in's under its own name."""
        record = self.build().resolved_gains()
        return record | {CLASS_KEY: self.class_path} if self.recorded_class else record


@dataclass(frozen=True)
class Scenario:
    """A whole campaign.

    Attributes:
        name: the campaign's name, also its output folder's.
        seed: seed of the random configurations.
        n_configs: number of random configurations.
        timing: the episode timeline.
        forces: the force steps.
        criteria: the exclusion criteria.
        controllers: the controllers to run, in the file's order.
        description: free text.
        robot: the arm.
        configurations: explicit configurations [rad], each repeated ``repetitions`` times in
            a row (configuration id ``k · repetitions + r``), instead of random ones; None:
            random.
        repetitions: how many times each explicit configuration is run.
        trajectory: a move before the hold, or None.
        plant: how the simulated robot differs from the model.
        sweep: the plant keys to sweep, one sub-campaign per value, or None.
    """

    name: str
    seed: int
    n_configs: int
    timing: Timing = field(default_factory=Timing)
    forces: Forces = field(default_factory=Forces)
    criteria: Criteria = field(default_factory=Criteria)
    controllers: tuple[ControllerSpec, ...] = ()
    description: str = ""
    robot: RobotDescription = DEFAULT_ROBOT
    configurations: tuple[tuple[float, ...], ...] | None = None
    repetitions: int = 1
    trajectory: Trajectory | None = None
    plant: Plant = IDEAL_PLANT
    sweep: Sweep | None = None

    def explicit_configurations(self) -> np.ndarray | None:
        """The commanded configuration of every configuration id [rad], (n_configs, nv), for
        explicit configurations; None for random ones."""
        if self.configurations is None:
            return None
        return np.repeat(np.asarray(self.configurations, dtype=float), self.repetitions, axis=0)

    def resolved(self) -> dict[str, Any]:
        """Every setting in force, defaults and controller gains included (JSON-ready); the
        robot only when it is not the default Panda."""
        resolved: dict[str, Any] = {
            "name": self.name,
            "seed": self.seed,
            "sampling": {"n_configs": self.n_configs},
            "timing": self.timing.resolved(),
            "forces": self.forces.resolved(),
            "criteria": self.criteria.resolved(),
            "controllers": {c.name: c.resolved() for c in self.controllers},
        }
        if self.robot != DEFAULT_ROBOT:
            resolved["robot"] = self.robot.resolved()
        if self.configurations is not None:
            resolved["sampling"]["configurations"] = [list(q) for q in self.configurations]
            resolved["sampling"]["repetitions"] = self.repetitions
        if self.trajectory is not None:
            resolved["trajectory"] = self.trajectory.resolved()
        if self.plant.resolved():
            resolved["plant"] = self.plant.resolved()
        if self.sweep is not None:
            resolved["sweep"] = self.sweep.resolved()
        return resolved

    def reductions(self) -> dict[str, str]:
        """Controller -> the campaign's controller whose law it is when none of its constraints
        is active (``Controller.reduces_to``), for the pairs the campaign runs both of."""
        names = {c.name for c in self.controllers}
        pairs = {c.name: c.controller_class().reduces_to for c in self.controllers}
        return {name: ref for name, ref in pairs.items() if ref is not None and ref in names}

    def digest(self) -> str:
        """SHA-256 of the resolved scenario: two campaigns with the same digest are the same."""
        text = json.dumps(self.resolved(), sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario file.

    Raises:
        ScenarioError: the file is unreadable or any key is unknown, mistyped or out of range.
    """
    path = Path(path)
    data = read_toml(path)
    for key, kind in ((TWO_ARMS, "a two-arm"), ("arms", "an N-arm")):
        if key in data:
            raise ScenarioError(
                path,
                key,
                f"is {kind} scenario: run it with run-campaign; this command takes one arm",
            )
    return parse_scenario(path, data)


# The table that makes a scenario a two-arm one (see harness.campaign.two_arm_scenario).
TWO_ARMS = "two_arms"


def parse_scenario(path: Path, data: dict[str, Any]) -> Scenario:
    """Validate a single-arm scenario's TOML document, read from ``path``.

    Raises:
        ScenarioError: a key is unknown, mistyped or out of range.
    """
    return ScenarioParser(path).scenario(data)


def read_toml(path: Path) -> dict[str, Any]:
    """The TOML document of a scenario file.

    Raises:
        ScenarioError: the file is missing, unreadable or not valid TOML.
    """
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise ScenarioError(path, None, "no such file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(path, None, f"cannot be read ({exc})") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(path, None, f"is not valid TOML ({exc})") from None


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
        robot = self.robot(self.table(data, "robot", _ROBOT_KEYS))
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


@dataclass(frozen=True)
class RobotSections:
    """The ``[robot]``, ``[controllers.<name>]`` and ``[plant]`` sections of a file of another
    kind than a scenario (a recording, :mod:`harness.recording.config`), read with a scenario's
    keys, checks and messages.

    Attributes:
        robot: the arm's description.
        controllers: the controllers, with their gains, in the file's order.
        plant: the ``[plant]`` section (the ideal plant without one).
    """

    robot: RobotDescription
    controllers: tuple[ControllerSpec, ...]
    plant: Plant


def parse_robot_sections(path: Path, data: dict[str, Any], dt: float) -> RobotSections:
    """Read ``[robot]``, ``[controllers.<name>]`` and ``[plant]`` of the TOML document ``data``
    of ``path`` as a scenario's (the control period ``dt`` [s] for the controllers that take it).

    Raises:
        ScenarioError: a key is unknown, mistyped or out of range, naming the file and the key.
    """
    parser = ScenarioParser(path)
    robot = parser.robot(parser.table(data, "robot", _ROBOT_KEYS))
    try:
        arm = load_robot(robot)
    except RobotModelError as exc:
        raise parser.error(f"robot.{exc.key}" if exc.key else "robot", str(exc)) from None
    plant = parse_plant(parser.table(data, "plant", tuple(PLANT_KEYS)), arm.nv, robot.name, parser.error)
    controllers = parser.controllers(data, robot.name, arm.nv, arm.joint_limits(), dt)
    return RobotSections(robot=robot, controllers=controllers, plant=plant)
