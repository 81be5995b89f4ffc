"""The parser of N-arm scenarios (:mod:`harness.scenario.arms`): the two-arm parser's
checks (:class:`harness.scenario.two_arms_parser.TwoArmParser`), and the N-arm tables;
every configuration solved when the file is read."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np

from controllers import CartesianComputedTorque
from harness.errors import HarnessError, RobotModelError, ScenarioError
from harness.robot.chain_configurations import (
    ChainChecker,
    ChainConfiguration,
    InfeasibleChainError,
    sample_configurations,
    solve_configuration,
)
from harness.robot.model import load_robot
from harness.robot.scene import SceneArm, SceneDescription, SharedObject, WeldParameters, load_scene
from harness.scenario.arms import (
    ARMS,
    MAX_ARMS,
    SPLITS,
    ArmsCompensation,
    ArmSpec,
    ArmsScenario,
    NamedObjectPose,
)
from harness.scenario.plant import PLANT_KEYS, Plant, check_chain_plant, parse_plant
from harness.scenario.two_arms import (
    RANDOM_CONFIGS_STREAM,
    RandomConfigurations,
)
from harness.scenario.two_arms_parser import (
    AT,
    GAIN,
    INTERFACE,
    LIMIT_MARGIN,
    REFERENCE,
    VARIANTS,
    WELD,
    TwoArmParser,
)
from harness.scenario.validator import Key, Spec, is_number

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
# The object: the two-arm interface's keys but its tool frames (each arm's grasp).
OBJECT: Spec = {key: INTERFACE[key] for key in ("mass_kg", "size_m", "hook_m")}
ARM = Key("integer", minimum=1, required=True)
SPLIT = Key("subset", ("stiffness",), choices=SPLITS)
BESIDE_IDEAL = Key("bool", False)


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
        name, description, seed = self.header(data, _TOP_KEYS)
        timing, criteria = self.timeline(data, "load step")
        tables = data[ARMS]
        if not isinstance(tables, list) or not all(isinstance(t, dict) for t in tables):
            raise self.error(ARMS, "must be [[arms]] tables")
        if not 2 <= len(tables) <= MAX_ARMS:
            raise self.error(
                ARMS, f"must be 2 to {MAX_ARMS} [[arms]] tables (one arm is a [robot]), got {len(tables)}"
            )
        arms = tuple(_ArmsParser(self.path, f"{ARMS}[{i}]").arm(t) for i, t in enumerate(tables))
        shared_object = SharedObject(**self.section(data, "object", OBJECT))
        two_arm_weld = self.weld(self.section(data, "weld", WELD))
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
        limit_margin = self.get(data, "limit_margin", "limit_margin", LIMIT_MARGIN)
        named = self.named_poses(data.get("configurations"))
        random = self.random(data)
        if not named and random is None:
            raise self.error("configurations", "needs at least one [[configurations]] table, or [random]")
        wrench, mass = self.load(self.table(data, "load", ("mass_kg", "wrench")))
        gain_tuples = self.gain_tuples(self.table(data, "gains", ("tuples",)), len(arms))
        compensation = None
        if "compensation" in data:
            compensation = self.arms_compensation(data, len(arms))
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
            if not isinstance(value, list) or not all(is_number(v) for v in value):
                raise self.error("q_preferred", f"must be a list of numbers [rad], got {value!r}")
            q_preferred = tuple(float(v) for v in value)
        return ArmSpec(robot, grasp, controller, gains, q_preferred)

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
        return self.gain_lists(
            table.get("tuples"), "gains.tuples", r, f"gain tuples, {r} gains > 0 each", "tuple"
        )

    def arms_compensation(self, data: dict[str, Any], r: int) -> ArmsCompensation:
        """``[compensation]`` for ``r`` arms."""
        reference = dataclasses.replace(REFERENCE, length=r, wrong=f"must be {r} gains > 0, got {{value!r}}")
        spec = {
            "reference": reference,
            "arm": ARM,
            "to": GAIN,
            "variants": VARIANTS,
            "splits": SPLIT,
            "at": AT,
        }
        values = self.section(data, "compensation", spec)
        if values["arm"] > r:
            raise self.error("compensation.arm", f"must be an arm's number, 1 to {r}, got {values['arm']}")
        return ArmsCompensation(
            reference=values["reference"],
            arm=values["arm"],
            to=values["to"],
            variants=values.get("variants", VARIANTS.default),
            splits=values.get("splits", SPLIT.default),
            at=values.get("at", AT.default),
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
        beside = self.get(data, "beside_ideal", "beside_ideal", BESIDE_IDEAL)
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
