"""Scenarios: typed, frozen descriptions of a campaign, read from TOML with every key checked.

A scenario file names the campaign, its seed, the robot, how many random configurations to
sample, the episode timeline, the force steps and the controllers to run with their gains.
Unknown keys, wrong types, out-of-range values and unknown controllers are refused with a
:class:`~harness.errors.ScenarioError` naming the file, the key and what is allowed
(:mod:`harness.scenario.single_arm`; :mod:`harness.scenario.loader` reads the files).
``scenarios/README.md`` documents every key.

A section left at its defaults stays out of the resolved scenario, so that a capability added
later leaves the digest of an older scenario, hence its campaigns and baselines, unchanged.

Beyond the random campaign: ``[sampling] configurations`` and ``repetitions`` give explicit
configurations, each repeated; ``[trajectory]`` makes every episode start elsewhere (the
paper's Table I protocol starts at the middle of the joint ranges) and move to its
configuration first; ``[plant]`` makes the simulated robot differ from the model
(:mod:`harness.scenario.plant`); ``[sweep]`` runs the scenario once per value of plant keys
(:mod:`harness.campaign.sweep`).
"""

from __future__ import annotations

import hashlib
import json
import re
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from controllers import Controller
from controllers.registry import load_class, resolve
from harness.numerics.box import Box
from harness.robot.description import DEFAULT_ROBOT, JointLimits, RobotDescription
from harness.scenario.plant import IDEAL_PLANT, Plant
from harness.scenario.sweep import Sweep

AXES = ("x", "y", "z")
ROBOT_KEYS = ("model", "urdf", "srdf", "tcp_frame", "locked_joints", "base_pose")
NAME_PATTERN = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")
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
        :meth:`harness.numerics.box.Box.vertices` order), then the interior forces."""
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


# The table that makes a scenario a two-arm one (see harness.scenario.two_arms).
TWO_ARMS = "two_arms"
