"""The two-arm scenario parser: a ``[two_arms]`` scenario file's tables into a
:class:`~harness.scenario.two_arms.TwoArmScenario`, every key checked as in the
single-arm parser it extends (:mod:`harness.scenario.single_arm`), every configuration
solved by inverse kinematics when the file is read."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np

from controllers import CONTROLLERS, CartesianComputedTorque
from controllers.base import TASK
from controllers.registry import builtin_names
from harness.errors import RobotModelError
from harness.robot.closed_chain import (
    ClosedChainChecker,
    ClosedChainConfiguration,
    InfeasibleConfigurationError,
    sample_configurations,
    solve_configuration,
)
from harness.robot.two_arms import InterfaceGeometry, TwoArmDescription, WeldParameters, load_scene
from harness.scenario import validator
from harness.scenario.model import TWO_ARMS
from harness.scenario.single_arm import POSE, ScenarioParser
from harness.scenario.two_arms import (
    COMPENSATION_POINTS,
    COMPENSATIONS,
    RANDOM_CONFIGS_STREAM,
    STANDARD_GRAVITY,
    Compensation,
    NamedPose,
    RandomConfigurations,
    TwoArmScenario,
)
from harness.scenario.validator import Key, Spec, is_number

_TOP_KEYS = (
    "name",
    "seed",
    "description",
    "robot",
    TWO_ARMS,
    "interface",
    "weld",
    "configurations",
    "random",
    "load",
    "controller",
    "gains",
    "compensation",
    "timing",
    "criteria",
)
LIMIT_MARGIN = Key("number", 0.1, minimum=0.0, unit="rad")
# The object the arms hold; the N-arm [object] is the same without the tool frames.
INTERFACE: Spec = {
    "mass_kg": Key("number", InterfaceGeometry.mass_kg, minimum=0.0, strict=True, unit="kg"),
    "size_m": Key(
        "vector",
        InterfaceGeometry.size_m,
        length=3,
        minimum=0.0,
        strict=True,
        unit="m",
        wrong="must be 3 lengths > 0 [m], got {value!r}",
    ),
    "tcp_1": Key("vector", InterfaceGeometry.tcp_1, length=6, wrong=POSE.wrong),
    "tcp_2": Key("vector", InterfaceGeometry.tcp_2, length=6, wrong=POSE.wrong),
    "hook_m": Key("vector", InterfaceGeometry.hook_m, length=3, unit="m"),
}
WELD: Spec = {
    "solref": Key("vector", WeldParameters.solref, length=2),
    "solimp": Key("vector", WeldParameters.solimp, length=5),
}
RANDOM: Spec = {
    "n_configs": Key("integer", minimum=1, required=True),
    "center_pose": Key("vector", length=6, required=True, wrong=POSE.wrong),
    "half_ranges": Key("vector", length=6, minimum=0.0, required=True),
    "max_tries": Key("integer"),  # at least n_configs: checked below
}
# A compensation's gains [1/s²].
REFERENCE = Key(
    "vector", length=2, minimum=0.0, strict=True, required=True, wrong="must be two gains > 0, got {value!r}"
)
GAIN = Key("number", minimum=0.0, strict=True, required=True)
VARIANTS = Key("subset", COMPENSATIONS, choices=COMPENSATIONS)
AT = Key("subset", ("loaded",), choices=COMPENSATION_POINTS)
COMPENSATION: Spec = {"reference": REFERENCE, "arm_1_to": GAIN, "variants": VARIANTS, "at": AT}
LOAD: Spec = {
    "mass_kg": Key("number", minimum=0.0, strict=True, unit="kg"),
    "wrench": Key("vector", length=6),
}


def parse_two_arm_scenario(path: Path, data: dict[str, Any]) -> TwoArmScenario:
    """Validate a two-arm scenario's TOML document and solve its configurations.

    Raises:
        ScenarioError: a key is unknown, mistyped or out of range, or a configuration cannot be
            held (unreachable, too near a joint limit, colliding).
    """
    return TwoArmParser(path).scenario(data)


class TwoArmParser(ScenarioParser):
    """The single-arm parser's checks, and the two-arm tables."""

    def numbers(
        self, data: dict[str, Any], key: str, full: str, length: int, default: Any = None
    ) -> tuple[float, ...]:
        """``length`` numbers, required unless there is a ``default``."""
        default = None if default is None else tuple(default)
        spec = Key("vector", default, length=length, required=default is None)
        return tuple(self.get(data, key, full, spec))

    def pose(self, data: dict[str, Any], key: str, full: str, default: Any = None) -> tuple[float, ...]:
        """A pose, (x, y, z [m], roll, pitch, yaw [rad]), required unless there is a ``default``."""
        spec = dataclasses.replace(
            POSE, default=None if default is None else tuple(default), required=default is None
        )
        return tuple(self.get(data, key, full, spec))

    def scenario(self, data: dict[str, Any]) -> TwoArmScenario:  # type: ignore[override]
        name, description, seed = self.header(data, _TOP_KEYS)
        timing, criteria = self.timeline(data, "load step")
        robot_table = self.table(data, "robot", ("model", "urdf", "srdf", "tcp_frame", "locked_joints"))
        arm = self.robot(robot_table)
        arms = self.table(data, TWO_ARMS, ("base_pose_1", "base_pose_2", "limit_margin", "q_preferred"))
        defaults = TwoArmDescription(arm)
        scene_description = TwoArmDescription(
            arm=arm,
            base_pose_1=self.pose(arms, "base_pose_1", f"{TWO_ARMS}.base_pose_1", list(defaults.base_pose_1)),
            base_pose_2=self.pose(arms, "base_pose_2", f"{TWO_ARMS}.base_pose_2", list(defaults.base_pose_2)),
            interface=InterfaceGeometry(**self.section(data, "interface", INTERFACE)),
            weld=self.weld(self.section(data, "weld", WELD)),
        )
        try:
            scene = load_scene(scene_description)
            scene.mujoco_model(timing.dt)
        except RobotModelError as exc:
            raise self.error(f"robot.{exc.key}" if exc.key else "robot", str(exc)) from None
        except ValueError as exc:
            raise self.error("interface", f"MuJoCo cannot build the two-arm scene: {exc}") from None
        nv = scene.nv_arm
        limit_margin = self.get(arms, "limit_margin", f"{TWO_ARMS}.limit_margin", LIMIT_MARGIN)
        robot = scene.arms[0]
        neutral = np.where(robot.limited, 0.5 * (robot.q_lower + robot.q_upper), 0.0)
        q_preferred = self.numbers(arms, "q_preferred", f"{TWO_ARMS}.q_preferred", nv, neutral.tolist())
        named = self.named(data.get("configurations"), nv)
        random = self.random(data)
        if not named and random is None:
            raise self.error("configurations", "needs at least one [[configurations]] table, or [random]")
        wrench, mass = self.load(self.table(data, "load", LOAD))
        controller_table = data.get("controller", {})
        if not isinstance(controller_table, dict):
            raise self.error("controller", f"must be a table, got {type(controller_table).__name__}")
        controller, controller_gains = self.arm_controller(controller_table, nv)
        gain_pairs = self.gain_pairs(self.table(data, "gains", ("pairs",)))
        compensation = None
        if "compensation" in data:
            compensation = self.compensation(self.section(data, "compensation", COMPENSATION))
            if controller != CartesianComputedTorque.name:
                raise self.error(
                    "compensation",
                    f"eq. 23-24 compensate Λ K_Px: the controller must be {CartesianComputedTorque.name!r}",
                )
        if (
            compensation is not None
            and "loaded" in compensation.at
            and compensation.reference not in gain_pairs
        ):
            raise self.error(
                "compensation.reference",
                f"{list(compensation.reference)} must be one of gains.pairs: the 'loaded' compensation is "
                "evaluated where that pair's episode settles",
            )
        configurations = self.solve(scene, named, random, tuple(q_preferred), limit_margin, seed)
        return TwoArmScenario(
            name=name,
            seed=seed,
            scene=scene_description,
            limit_margin=limit_margin,
            q_preferred=tuple(q_preferred),
            named=named,
            random=random,
            wrench=wrench,
            load_mass_kg=mass,
            controller=controller,
            controller_gains=controller_gains,
            gain_pairs=gain_pairs,
            compensation=compensation,
            timing=timing,
            criteria=criteria,
            description=description,
            configurations=configurations[0],
            random_tries=configurations[1],
        )

    def section(self, data: dict[str, Any], key: str, spec: Spec) -> dict[str, Any]:
        """The keys the table ``key`` sets, checked by ``spec``
        (:func:`harness.scenario.validator.section`)."""
        return validator.section(data, key, spec, self.error)

    def weld(self, values: dict[str, Any]) -> WeldParameters:
        """The welds' softness, from the keys ``[weld]`` sets, each a MuJoCo solref or solimp."""
        solref = values.get("solref", WeldParameters.solref)
        solimp = values.get("solimp", WeldParameters.solimp)
        if not (0 < solimp[0] < 1 and 0 < solimp[1] < 1 and solimp[2] > 0):
            raise self.error("weld.solimp", f"needs 0 < d0, dwidth < 1 and width > 0, got {list(solimp)}")
        if (solref[0] > 0) != (solref[1] > 0) or solref[0] == 0:
            raise self.error(
                "weld.solref",
                "must be (time constant [s], damping ratio), both > 0, or (-stiffness, -damping), both < 0",
            )
        return WeldParameters(solref=solref, solimp=solimp)

    def named(self, tables: Any, nv: int) -> tuple[NamedPose, ...]:
        if tables is None:
            return ()
        if not isinstance(tables, list) or not all(isinstance(t, dict) for t in tables):
            raise self.error("configurations", "must be [[configurations]] tables")
        out: list[NamedPose] = []
        for i, table in enumerate(tables):
            key = f"configurations[{i}]"
            self.only(table, key, ("name", "interface_pose", "q_preferred_1", "q_preferred_2"))
            label = table.get("name", f"config-{i}")
            if not isinstance(label, str) or not label:
                raise self.error(f"{key}.name", f"must be a non-empty string, got {label!r}")
            if label in {p.name for p in out}:
                raise self.error(f"{key}.name", f"repeats the name {label!r}")
            preferred = None
            if "q_preferred_1" in table or "q_preferred_2" in table:
                preferred = (
                    self.numbers(table, "q_preferred_1", f"{key}.q_preferred_1", nv),
                    self.numbers(table, "q_preferred_2", f"{key}.q_preferred_2", nv),
                )
            out.append(
                NamedPose(label, self.pose(table, "interface_pose", f"{key}.interface_pose"), preferred)
            )
        return tuple(out)

    def random(self, data: dict[str, Any]) -> RandomConfigurations | None:
        if "random" not in data:
            return None
        values = self.section(data, "random", RANDOM)
        n = values["n_configs"]
        tries = values.get("max_tries", 100 * n)
        if tries < n:
            raise self.error("random.max_tries", f"must be >= {n}, got {tries!r}")
        return RandomConfigurations(n, values["center_pose"], values["half_ranges"], tries)

    def load(self, data: dict[str, Any]) -> tuple[tuple[float, ...], float | None]:
        if ("mass_kg" in data) == ("wrench" in data):
            raise self.error(
                "load", "give either mass_kg (a weight at the hook) or wrench (6 numbers), one of them"
            )
        values = validator.read(data, "load", LOAD, self.error)
        if "mass_kg" in values:
            mass = values["mass_kg"]
            return (0.0, 0.0, -mass * STANDARD_GRAVITY, 0.0, 0.0, 0.0), mass
        wrench = values["wrench"]
        if not any(wrench):
            raise self.error("load.wrench", "must not be zero")
        return wrench, None

    def arm_controller(
        self, table: dict[str, Any], nv: int
    ) -> tuple[str, tuple[tuple[str, tuple[float, ...]], ...]]:
        name = table.get("name", CartesianComputedTorque.name)
        # The built-ins only, whose kp is one number per arm and whose 6-D compliance is a
        # formula (issue 19 brings the two-arm pipeline onto the single-arm one's controllers).
        if name not in builtin_names():
            raise self.error(
                "controller.name", f"unknown controller {name!r}; available: {', '.join(builtin_names())}"
            )
        declared = [g for g in CONTROLLERS[name].gains if g.name != "kp"]
        allowed = tuple(g.name for g in declared)
        self.only({k: v for k, v in table.items() if k != "name"}, "controller", ("name", *allowed))
        notes = {TASK: "x, y, z, then rotation"}
        gains = tuple(
            (
                g.name,
                self.gain(
                    table[g.name],
                    f"controller.{g.name}",
                    g.length(nv),
                    notes.get(g.kind, f"one per joint: {nv}"),
                    g.positive,
                ),
            )
            for g in declared
            if g.name in table
        )
        if "kd" in dict(gains):
            raise self.error("controller.kd", "is critical damping for each gain pair: leave it out")
        return name, gains

    def gain_pairs(self, table: dict[str, Any]) -> tuple[tuple[float, float], ...]:
        pairs = self.gain_lists(table.get("pairs"), "gains.pairs", 2, "[arm 1, arm 2] gains > 0", "pair")
        return tuple((a, b) for a, b in pairs)

    def gain_lists(
        self, value: Any, full: str, r: int, what: str, item: str
    ) -> tuple[tuple[float, ...], ...]:
        """A non-empty list of gain lists (each an ``item``), ``r`` gains > 0 each [1/s²], none
        repeated."""
        if (
            not isinstance(value, list)
            or not value
            or not all(
                isinstance(t, list) and len(t) == r and all(is_number(v) and v > 0 for v in t) for t in value
            )
        ):
            raise self.error(full, f"must be a non-empty list of {what}, got {value!r}")
        out = tuple(tuple(float(v) for v in t) for t in value)
        if len(set(out)) != len(out):
            raise self.error(full, f"must not repeat a {item}")
        return out

    def compensation(self, values: dict[str, Any]) -> Compensation:
        """The compensated pair, from the keys ``[compensation]`` sets."""
        reference = values["reference"]
        return Compensation(
            reference=(reference[0], reference[1]),
            arm_1_to=values["arm_1_to"],
            variants=values.get("variants", VARIANTS.default),
            at=values.get("at", AT.default),
        )

    def solve(
        self,
        scene: Any,
        named: tuple[NamedPose, ...],
        random: RandomConfigurations | None,
        q_preferred: tuple[float, ...],
        limit_margin: float,
        seed: int,
    ) -> tuple[tuple[ClosedChainConfiguration, ...], int]:
        checker = ClosedChainChecker(scene)
        preferred = (np.asarray(q_preferred), np.asarray(q_preferred))
        out = []
        for i, pose in enumerate(named):
            try:
                out.append(
                    solve_configuration(
                        scene,
                        pose.name,
                        pose.interface_pose,
                        preferred
                        if pose.q_preferred is None
                        else tuple(np.asarray(q) for q in pose.q_preferred),  # type: ignore[arg-type]
                        limit_margin=limit_margin,
                        checker=checker,
                    )
                )
            except InfeasibleConfigurationError as exc:
                raise self.error(
                    f"configurations[{i}].interface_pose",
                    f"configuration {pose.name!r} cannot be held: {exc}",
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
            except InfeasibleConfigurationError as exc:
                raise self.error(
                    "random", f"{exc}: widen the poses' ranges or allow more tries (max_tries)"
                ) from None
            out += drawn
        return tuple(out), tries
