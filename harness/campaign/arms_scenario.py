"""N-arm scenarios: any number of arms carrying one load through a shared object.

A scenario with ``[[arms]]`` tables describes N arms (N ≥ 2) holding one rigid object
(``[object]``) welded to their tool frames (``[weld]``): each arm its robot (``[arms.robot]``,
the keys of a single-arm ``[robot]``), its base pose, its grasp (its tool frame in the object's
frame O), its controller (``[arms.controller]``: the name and its gains other than kp) and its
preferred configuration for inverse kinematics. Then, as for two arms: the configurations
(``[[configurations]]``, each the object's pose; ``[random]``, random feasible ones), the load
at the hook (``[load]``), the gain variants as tuples, one kp per arm (``[gains] tuples``),
one arm's loss of stiffness made up by the others (``[compensation]``, eq. 23-24 for r arms,
split as :func:`harness.prediction.chain_laws.split_weights` says), the plant (``[plant]``,
spelt as a single-arm one's, every arm's; ``beside_ideal`` runs every episode on the ideal
plant too), the timeline and the criteria. Every key is checked as in
:mod:`harness.campaign.two_arm_scenario`, whose parser this one extends; every configuration
is solved when the file is read, so that an unreachable pose or a collision is refused at once,
naming the key. ``scenarios/README.md`` documents every key.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from controllers import CartesianComputedTorque
from harness.campaign import store
from harness.campaign.scenario import NAME_PATTERN, Criteria, Timing
from harness.campaign.two_arm_scenario import (
    COMPENSATION_POINTS,
    COMPENSATIONS,
    NONE,
    RANDOM_CONFIGS_STREAM,
    RandomConfigurations,
    TwoArmParser,
)
from harness.errors import HarnessError, RobotModelError, ScenarioError
from harness.prediction.chain_laws import SPLITS
from harness.robot.chain_configurations import (
    ChainChecker,
    ChainConfiguration,
    InfeasibleChainError,
    sample_configurations,
    solve_configuration,
)
from harness.robot.model import RobotDescription, load_robot
from harness.robot.scene import SceneArm, SceneDescription, SharedObject, WeldParameters, load_scene
from harness.simulation.chain_plant import check_chain_plant
from harness.simulation.plant import IDEAL_PLANT, PLANT_KEYS, Plant, parse_plant

# The table that makes a scenario an N-arm one.
ARMS = "arms"
# The plants an episode runs on: the scenario's, and with ``beside_ideal`` the ideal one too.
IDEAL = "ideal"
SCENARIO_PLANT = "scenario"
MAX_ARMS = 8  # a bound on what can be meant: the scene's weld count, the report's columns


@dataclass(frozen=True)
class ArmSpec:
    """One arm as the scenario gives it.

    Attributes:
        robot: its robot, at its base pose.
        grasp: its tool frame in the object's frame O (x, y, z [m], roll, pitch, yaw [rad]).
        controller: its controller's name.
        controller_gains: its gains other than kp, (name, values) pairs.
        q_preferred: its preferred configuration for inverse kinematics [rad].
    """

    robot: RobotDescription
    grasp: tuple[float, ...]
    controller: str
    controller_gains: tuple[tuple[str, tuple[float, ...]], ...]
    q_preferred: tuple[float, ...]

    def resolved(self) -> dict[str, Any]:
        """Its settings (JSON-ready)."""
        return {
            "robot": self.robot.resolved(),
            "grasp": list(self.grasp),
            "controller": {"name": self.controller, **{k: list(v) for k, v in self.controller_gains}},
            "q_preferred": list(self.q_preferred),
        }


@dataclass(frozen=True)
class NamedObjectPose:
    """A configuration the scenario names: its label and the object's pose in the world
    (x, y, z [m], roll, pitch, yaw [rad])."""

    name: str
    object_pose: tuple[float, ...]


@dataclass(frozen=True)
class ArmsCompensation:
    """One arm loses stiffness, the others make it up (eq. 23-24 for r arms).

    Attributes:
        reference: the gain tuple before the loss [1/s²], one per arm.
        arm: the arm that loses it, 1-based as the columns' ``_<i>``.
        to: its gain after the loss [1/s²].
        variants: the forms, ``paper`` (position blocks at the tool points) and/or ``adjoint``
            (6-D stiffnesses at the hook).
        splits: how the others share the loss, each of :data:`~harness.prediction.chain_laws.SPLITS`.
        at: where the apparent masses and lever arms are evaluated, ``q_star`` and/or
            ``loaded`` (where the reference tuple settles under the load).
    """

    reference: tuple[float, ...]
    arm: int
    to: float
    variants: tuple[str, ...]
    splits: tuple[str, ...] = ("stiffness",)
    at: tuple[str, ...] = ("loaded",)

    @property
    def delta(self) -> float:
        """The losing arm's change of gain [1/s²]."""
        return self.to - self.reference[self.arm - 1]


@dataclass(frozen=True)
class ArmsVariant:
    """The gains of one episode of a configuration.

    Attributes:
        kp: each arm's gain (scalar × identity) [the controller's kp unit]; for a compensated
            variant, the others' before compensation.
        compensation: ``none``, ``paper`` or ``adjoint``.
        split: how the others share the loss, "" without a compensation.
        at: where a compensation is evaluated, "" without one.
    """

    kp: tuple[float, ...]
    compensation: str = NONE
    split: str = ""
    at: str = ""

    @property
    def label(self) -> str:
        """``500/250/500``, or ``250/500/500+adjoint@loaded`` (the two-arm labels), with the
        split named when it is not the stiffness split: ``...+adjoint-equal@loaded``."""
        text = "/".join(f"{k:g}" for k in self.kp)
        if self.compensation == NONE:
            return text
        form = self.compensation if self.split == "stiffness" else f"{self.compensation}-{self.split}"
        return f"{text}+{form}@{self.at}"


@dataclass(frozen=True)
class ArmsScenario:
    """A whole N-arm campaign (see the module's docstring).

    Attributes:
        name: the campaign's name, also its output folder's.
        seed: seed of the random configurations.
        arms: the arms.
        shared_object: the object they hold.
        weld: the welds' softness.
        limit_margin: the distance every joint keeps from its limits at q* [rad or m].
        named: the configurations the scenario names.
        random: the random ones, or None.
        wrench: the load at the hook, (force [N]; torque [N·m]) in world axes.
        load_mass_kg: the mass whose weight the load is, or None for a wrench given as such.
        gain_tuples: the gains to run, one per arm.
        compensation: the compensated tuple, or None.
        plant: every arm's plant.
        beside_ideal: every episode also on the ideal plant.
        timing: the episode timeline.
        criteria: the exclusion criteria.
        description: free text.
        configurations: every configuration, solved: the named ones, then the random ones.
        random_tries: object poses drawn to find the random ones.
    """

    name: str
    seed: int
    arms: tuple[ArmSpec, ...]
    shared_object: SharedObject
    weld: WeldParameters
    limit_margin: float
    named: tuple[NamedObjectPose, ...]
    random: RandomConfigurations | None
    wrench: tuple[float, ...]
    load_mass_kg: float | None
    gain_tuples: tuple[tuple[float, ...], ...]
    compensation: ArmsCompensation | None
    plant: Plant = IDEAL_PLANT
    beside_ideal: bool = False
    timing: Timing = field(default_factory=Timing)
    criteria: Criteria = field(default_factory=Criteria)
    description: str = ""
    configurations: tuple[ChainConfiguration, ...] = field(default=(), compare=False)
    random_tries: int = 0

    @property
    def n_arms(self) -> int:
        """The arms."""
        return len(self.arms)

    @property
    def robot(self) -> RobotDescription:
        """Arm 1's robot (the manifest's ``robot``)."""
        return self.arms[0].robot

    @property
    def n_configs(self) -> int:
        """Configurations, named and random."""
        return len(self.configurations)

    @property
    def scene(self) -> SceneDescription:
        """The scene of the arms and the object."""
        return SceneDescription(
            arms=tuple(SceneArm(a.robot, a.grasp) for a in self.arms),
            shared_object=self.shared_object,
            weld=self.weld,
        )

    @property
    def plants(self) -> tuple[str, ...]:
        """The plants every episode runs on, in the episodes' order: ``ideal`` first when
        ``beside_ideal``, then ``scenario``."""
        return (IDEAL, SCENARIO_PLANT) if self.beside_ideal else (SCENARIO_PLANT,)

    def variants(self) -> list[ArmsVariant]:
        """The episodes of each configuration on each plant, in order: every gain tuple, then
        each compensation at each evaluation point, in each form, with each split."""
        out = [ArmsVariant(t) for t in self.gain_tuples]
        if self.compensation is not None:
            c = self.compensation
            dropped = list(c.reference)
            dropped[c.arm - 1] = c.to
            out += [
                ArmsVariant(tuple(dropped), form, split, at)
                for at in c.at
                for form in c.variants
                for split in c.splits
            ]
        return out

    def resolved(self) -> dict[str, Any]:
        """Every setting in force (JSON-ready); the solved configurations are not settings."""
        out: dict[str, Any] = {
            "kind": store.ARMS_KIND,
            "name": self.name,
            "seed": self.seed,
            "robot": self.robot.resolved(),
            ARMS: [a.resolved() for a in self.arms],
            "object": self.shared_object.resolved(),
            "weld": self.weld.resolved(),
            "limit_margin": self.limit_margin,
            "configurations": [{"name": p.name, "object_pose": list(p.object_pose)} for p in self.named],
            "load": {"wrench": list(self.wrench)}
            | ({"mass_kg": self.load_mass_kg} if self.load_mass_kg is not None else {}),
            "gains": {"tuples": [list(t) for t in self.gain_tuples]},
            "plant": self.plant.resolved(),
            "beside_ideal": self.beside_ideal,
            "timing": self.timing.resolved(),
            "criteria": vars(self.criteria),
        }
        if self.random is not None:
            r = self.random
            out["random"] = {
                "n_configs": r.n_configs,
                "center_pose": list(r.center_pose),
                "half_ranges": list(r.half_ranges),
                "max_tries": r.max_tries,
            }
        if self.compensation is not None:
            c = self.compensation
            out["compensation"] = {
                "reference": list(c.reference),
                "arm": c.arm,
                "to": c.to,
                "variants": list(c.variants),
                "splits": list(c.splits),
                "at": list(c.at),
            }
        return out

    def digest(self) -> str:
        """SHA-256 of the resolved scenario."""
        return hashlib.sha256(json.dumps(self.resolved(), sort_keys=True).encode()).hexdigest()


_TOP_KEYS = (
    "name",
    "seed",
    "description",
    ARMS,
    "object",
    "weld",
    "limit_margin",
    "configurations",
    "random",
    "load",
    "gains",
    "compensation",
    "plant",
    "beside_ideal",
    "timing",
    "criteria",
)
_ARM_KEYS = ("robot", "base_pose", "grasp", "controller", "q_preferred")
_ROBOT_KEYS = ("model", "urdf", "srdf", "tcp_frame", "locked_joints")


def is_arms_document(data: dict[str, Any]) -> bool:
    """Whether a scenario's TOML document is an N-arm one (it has ``[[arms]]`` tables)."""
    return ARMS in data


def parse_arms_scenario(path: Path, data: dict[str, Any]) -> ArmsScenario:
    """Validate an N-arm scenario's TOML document and solve its configurations.

    Raises:
        ScenarioError: a key is unknown, mistyped or out of range, or a configuration cannot be
            held (unreachable, too near a joint limit, colliding).
    """
    return _ArmsParser(path).scenario(data)


class _ArmsParser(TwoArmParser):
    """The two-arm parser's checks, and the N-arm tables."""

    def __init__(self, path: Path, prefix: str = "") -> None:
        super().__init__(path)
        self.prefix = prefix

    def error(self, key: str, problem: str) -> ScenarioError:
        return ScenarioError(self.path, f"{self.prefix}.{key}" if self.prefix else key, problem)

    def scenario(self, data: dict[str, Any]) -> ArmsScenario:  # type: ignore[override]
        self.only(data, "", _TOP_KEYS)
        name = data.get("name")
        if not isinstance(name, str) or not NAME_PATTERN.match(name):
            raise self.error("name", f"must be a name of letters, digits, '_', '-' or '.', got {name!r}")
        description = data.get("description", "")
        if not isinstance(description, str):
            raise self.error("description", f"must be a string, got {description!r}")
        seed = self.integer(data, "seed", "seed", minimum=0)
        timing = self.timing(self.table(data, "timing", tuple(vars(Timing()))))
        criteria = self.criteria(self.table(data, "criteria", tuple(vars(Criteria()))))
        if criteria.settle_window >= timing.force:
            raise self.error(
                "criteria.settle_window", f"must be shorter than the load step ({timing.force:g} s)"
            )
        tables = data[ARMS]
        if not isinstance(tables, list) or not all(isinstance(t, dict) for t in tables):
            raise self.error(ARMS, "must be [[arms]] tables")
        if not 2 <= len(tables) <= MAX_ARMS:
            raise self.error(
                ARMS, f"must be 2 to {MAX_ARMS} [[arms]] tables (one arm is a [robot]), got {len(tables)}"
            )
        arms = tuple(_ArmsParser(self.path, f"{ARMS}[{i}]").arm(t) for i, t in enumerate(tables))
        shared_object = self.shared_object(self.table(data, "object", ("mass_kg", "size_m", "hook_m")))
        two_arm_weld = self.weld(self.table(data, "weld", ("solref", "solimp")))
        weld = WeldParameters(two_arm_weld.solref, two_arm_weld.solimp)
        description_scene = SceneDescription(
            arms=tuple(SceneArm(a.robot, a.grasp) for a in arms), shared_object=shared_object, weld=weld
        )
        try:
            scene = load_scene(description_scene)
            scene.mujoco_model(timing.dt)
        except (ValueError, HarnessError) as exc:
            raise self.error("object", f"MuJoCo cannot build the scene of the arms: {exc}") from None
        for i, (arm, model) in enumerate(zip(arms, scene.arms, strict=True)):
            if len(arm.q_preferred) not in (0, model.nv):
                raise self.error(f"{ARMS}[{i}].q_preferred", f"must be a list of {model.nv} numbers [rad]")
        arms = tuple(
            a
            if a.q_preferred
            else dataclasses.replace(
                a, q_preferred=tuple(np.where(m.limited, 0.5 * (m.q_lower + m.q_upper), 0.0).tolist())
            )
            for a, m in zip(arms, scene.arms, strict=True)
        )
        limit_margin = self.number(data, "limit_margin", "limit_margin", 0.1, positive=False)
        if limit_margin < 0:
            raise self.error("limit_margin", f"must be >= 0 [rad], got {limit_margin!r}")
        named = self.named_poses(data.get("configurations"))
        random = self.random(data)
        if not named and random is None:
            raise self.error("configurations", "needs at least one [[configurations]] table, or [random]")
        wrench, mass = self.load(self.table(data, "load", ("mass_kg", "wrench")))
        gain_tuples = self.gain_tuples(self.table(data, "gains", ("tuples",)), len(arms))
        compensation = None
        if "compensation" in data:
            compensation = self.arms_compensation(
                self.table(data, "compensation", ("reference", "arm", "to", "variants", "splits", "at")),
                len(arms),
            )
            if any(a.controller != CartesianComputedTorque.name for a in arms):
                raise self.error(
                    "compensation",
                    "eq. 23-24 compensate Λ K_Px: every arm's controller must be "
                    f"{CartesianComputedTorque.name!r}",
                )
            if "loaded" in compensation.at and compensation.reference not in gain_tuples:
                raise self.error(
                    "compensation.reference",
                    f"{list(compensation.reference)} must be one of gains.tuples: the 'loaded' compensation "
                    "is evaluated where that tuple's episode settles",
                )
        plant, beside_ideal = self.plants(data, arms, scene)
        configurations = self.solve_chain(scene, arms, named, random, limit_margin, seed)
        return ArmsScenario(
            name=name,
            seed=seed,
            arms=arms,
            shared_object=shared_object,
            weld=weld,
            limit_margin=limit_margin,
            named=named,
            random=random,
            wrench=wrench,
            load_mass_kg=mass,
            gain_tuples=gain_tuples,
            compensation=compensation,
            plant=plant,
            beside_ideal=beside_ideal,
            timing=timing,
            criteria=criteria,
            description=description,
            configurations=configurations[0],
            random_tries=configurations[1],
        )

    def arm(self, table: dict[str, Any]) -> ArmSpec:
        """One ``[[arms]]`` table (this parser's prefix names it)."""
        self.only(table, "", _ARM_KEYS)
        if "robot" not in table:
            raise self.error("robot", "is required: a table with the keys of a single-arm [robot]")
        robot = self.robot(self.table(table, "robot", _ROBOT_KEYS))
        base_pose = self.pose(table, "base_pose", "base_pose", [0.0] * 6)
        robot = dataclasses.replace(robot, base_pose=base_pose)
        grasp = self.pose(table, "grasp", "grasp")
        controller_table = table.get("controller", {})
        if not isinstance(controller_table, dict):
            raise self.error("controller", f"must be a table, got {type(controller_table).__name__}")
        try:
            nv = load_robot(robot).nv
        except RobotModelError as exc:
            raise self.error(f"robot.{exc.key}" if exc.key else "robot", str(exc)) from None
        controller, gains = self.arm_controller(controller_table, nv)
        q_preferred: tuple[float, ...] = ()
        if "q_preferred" in table:
            value = table["q_preferred"]
            if not isinstance(value, list) or any(
                isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) for v in value
            ):
                raise self.error("q_preferred", f"must be a list of numbers [rad], got {value!r}")
            q_preferred = tuple(float(v) for v in value)
        return ArmSpec(robot, grasp, controller, gains, q_preferred)

    def shared_object(self, data: dict[str, Any]) -> SharedObject:
        d = SharedObject()
        size = self.numbers(data, "size_m", "object.size_m", 3, list(d.size_m))
        if min(size) <= 0:
            raise self.error("object.size_m", f"must be 3 lengths > 0 [m], got {list(size)}")
        hook = self.numbers(data, "hook_m", "object.hook_m", 3, list(d.hook_m))
        return SharedObject(
            mass_kg=self.number(data, "mass_kg", "object.mass_kg", d.mass_kg),
            size_m=(size[0], size[1], size[2]),
            hook_m=(hook[0], hook[1], hook[2]),
        )

    def named_poses(self, tables: Any) -> tuple[NamedObjectPose, ...]:
        if tables is None:
            return ()
        if not isinstance(tables, list) or not all(isinstance(t, dict) for t in tables):
            raise self.error("configurations", "must be [[configurations]] tables")
        out: list[NamedObjectPose] = []
        for i, table in enumerate(tables):
            key = f"configurations[{i}]"
            self.only(table, key, ("name", "object_pose"))
            label = table.get("name", f"config-{i}")
            if not isinstance(label, str) or not label:
                raise self.error(f"{key}.name", f"must be a non-empty string, got {label!r}")
            if label in {p.name for p in out}:
                raise self.error(f"{key}.name", f"repeats the name {label!r}")
            out.append(NamedObjectPose(label, self.pose(table, "object_pose", f"{key}.object_pose")))
        return tuple(out)

    def gain_tuples(self, table: dict[str, Any], r: int) -> tuple[tuple[float, ...], ...]:
        tuples = table.get("tuples")
        if (
            not isinstance(tuples, list)
            or not tuples
            or any(
                not isinstance(t, list)
                or len(t) != r
                or any(
                    isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) or v <= 0
                    for v in t
                )
                for t in tuples
            )
        ):
            raise self.error(
                "gains.tuples", f"must be a non-empty list of gain tuples, {r} gains > 0 each, got {tuples!r}"
            )
        out = tuple(tuple(float(v) for v in t) for t in tuples)
        if len(set(out)) != len(out):
            raise self.error("gains.tuples", "must not repeat a tuple")
        return out

    def arms_compensation(self, table: dict[str, Any], r: int) -> ArmsCompensation:
        reference = self.numbers(table, "reference", "compensation.reference", r)
        if min(reference) <= 0:
            raise self.error("compensation.reference", f"must be {r} gains > 0, got {list(reference)}")
        arm = self.integer(table, "arm", "compensation.arm", minimum=1)
        if arm > r:
            raise self.error("compensation.arm", f"must be an arm's number, 1 to {r}, got {arm}")
        to = self.number(table, "to", "compensation.to", 0.0)

        def choices(key: str, allowed: tuple[str, ...], default: list[str]) -> tuple[str, ...]:
            value = table.get(key, default)
            if (
                not isinstance(value, list)
                or not value
                or any(v not in allowed for v in value)
                or len(set(value)) != len(value)
            ):
                raise self.error(
                    f"compensation.{key}",
                    f"must be a non-empty list among {list(allowed)} without repeats, got {value!r}",
                )
            return tuple(value)

        return ArmsCompensation(
            reference=reference,
            arm=arm,
            to=to,
            variants=choices("variants", COMPENSATIONS, list(COMPENSATIONS)),
            splits=choices("splits", SPLITS, ["stiffness"]),
            at=choices("at", COMPENSATION_POINTS, ["loaded"]),
        )

    def plants(self, data: dict[str, Any], arms: tuple[ArmSpec, ...], scene: Any) -> tuple[Plant, bool]:
        table = self.table(data, "plant", tuple(PLANT_KEYS))
        plants = [
            parse_plant(table, model.nv, a.robot.name, self.error)
            for a, model in zip(arms, scene.arms, strict=True)
        ]
        if len({p.resolved().__repr__() for p in plants}) > 1:
            raise self.error("plant", "must fit every arm the same way (the arms' joint counts differ)")
        try:
            check_chain_plant(plants)
        except HarnessError as exc:
            key = str(exc).split(":", 1)[0].replace(f"{ARMS}[0].", "")
            raise self.error(key, str(exc).split(": ", 1)[-1]) from None
        beside = data.get("beside_ideal", False)
        if not isinstance(beside, bool):
            raise self.error("beside_ideal", f"must be true or false, got {beside!r}")
        if beside and not plants[0].resolved():
            raise self.error(
                "beside_ideal", "runs the episodes on the ideal plant too: give a [plant] that is not"
            )
        return plants[0], beside

    def solve_chain(
        self,
        scene: Any,
        arms: tuple[ArmSpec, ...],
        named: tuple[NamedObjectPose, ...],
        random: RandomConfigurations | None,
        limit_margin: float,
        seed: int,
    ) -> tuple[tuple[ChainConfiguration, ...], int]:
        checker = ChainChecker(scene)
        preferred = [np.asarray(a.q_preferred) for a in arms]
        out = []
        for i, pose in enumerate(named):
            try:
                out.append(
                    solve_configuration(
                        scene,
                        pose.name,
                        pose.object_pose,
                        preferred,
                        limit_margin=limit_margin,
                        checker=checker,
                    )
                )
            except InfeasibleChainError as exc:
                raise self.error(
                    f"configurations[{i}].object_pose", f"configuration {pose.name!r} cannot be held: {exc}"
                ) from None
        tries = 0
        if random is not None:
            rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(RANDOM_CONFIGS_STREAM,)))
            try:
                drawn, tries = sample_configurations(
                    scene,
                    rng,
                    random.n_configs,
                    random.center_pose,
                    random.half_ranges,
                    preferred,
                    limit_margin=limit_margin,
                    max_tries=random.max_tries,
                )
            except InfeasibleChainError as exc:
                raise self.error(
                    "random", f"{exc}: widen the poses' ranges or allow more tries (max_tries)"
                ) from None
            out += drawn
        return tuple(out), tries
