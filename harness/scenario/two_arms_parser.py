"""The two-arm scenario parser: a ``[two_arms]`` scenario file's tables into a
:class:`~harness.scenario.two_arms.TwoArmScenario`, every key checked as in the
single-arm parser it extends (:mod:`harness.scenario.single_arm`), every configuration
solved by inverse kinematics when the file is read."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from controllers import CONTROLLERS, CartesianComputedTorque
from controllers.base import TASK
from controllers.registry import builtin_names
from harness.errors import RobotModelError, ScenarioError
from harness.robot.closed_chain import (
    ClosedChainChecker,
    ClosedChainConfiguration,
    InfeasibleConfigurationError,
    sample_configurations,
    solve_configuration,
)
from harness.robot.two_arms import InterfaceGeometry, TwoArmDescription, WeldParameters, load_scene
from harness.scenario.model import NAME_PATTERN, TWO_ARMS, Criteria, Timing
from harness.scenario.single_arm import ScenarioParser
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
        value = data.get(key, default)
        if value is None:
            raise self.error(full, "is required")
        if (
            not isinstance(value, list)
            or len(value) != length
            or any(
                isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) for v in value
            )
        ):
            raise self.error(full, f"must be a list of {length} numbers, got {value!r}")
        return tuple(float(v) for v in value)

    def pose(self, data: dict[str, Any], key: str, full: str, default: Any = None) -> tuple[float, ...]:
        try:
            return self.numbers(data, key, full, 6, default)
        except ScenarioError:
            raise self.error(full, "must be 6 numbers: x, y, z [m], roll, pitch, yaw [rad]") from None

    def scenario(self, data: dict[str, Any]) -> TwoArmScenario:  # type: ignore[override]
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
        robot_table = self.table(data, "robot", ("model", "urdf", "srdf", "tcp_frame", "locked_joints"))
        arm = self.robot(robot_table)
        arms = self.table(data, TWO_ARMS, ("base_pose_1", "base_pose_2", "limit_margin", "q_preferred"))
        defaults = TwoArmDescription(arm)
        scene_description = TwoArmDescription(
            arm=arm,
            base_pose_1=self.pose(arms, "base_pose_1", f"{TWO_ARMS}.base_pose_1", list(defaults.base_pose_1)),
            base_pose_2=self.pose(arms, "base_pose_2", f"{TWO_ARMS}.base_pose_2", list(defaults.base_pose_2)),
            interface=self.interface(self.table(data, "interface", tuple(vars(InterfaceGeometry())))),
            weld=self.weld(self.table(data, "weld", ("solref", "solimp"))),
        )
        try:
            scene = load_scene(scene_description)
            scene.mujoco_model(timing.dt)
        except RobotModelError as exc:
            raise self.error(f"robot.{exc.key}" if exc.key else "robot", str(exc)) from None
        except ValueError as exc:
            raise self.error("interface", f"MuJoCo cannot build the two-arm scene: {exc}") from None
        nv = scene.nv_arm
        limit_margin = self.number(arms, "limit_margin", f"{TWO_ARMS}.limit_margin", 0.1, positive=False)
        if limit_margin < 0:
            raise self.error(f"{TWO_ARMS}.limit_margin", f"must be >= 0 [rad], got {limit_margin!r}")
        robot = scene.arms[0]
        neutral = np.where(robot.limited, 0.5 * (robot.q_lower + robot.q_upper), 0.0)
        q_preferred = self.numbers(arms, "q_preferred", f"{TWO_ARMS}.q_preferred", nv, neutral.tolist())
        named = self.named(data.get("configurations"), nv)
        random = self.random(data)
        if not named and random is None:
            raise self.error("configurations", "needs at least one [[configurations]] table, or [random]")
        wrench, mass = self.load(self.table(data, "load", ("mass_kg", "wrench")))
        controller_table = data.get("controller", {})
        if not isinstance(controller_table, dict):
            raise self.error("controller", f"must be a table, got {type(controller_table).__name__}")
        controller, controller_gains = self.arm_controller(controller_table, nv)
        gain_pairs = self.gain_pairs(self.table(data, "gains", ("pairs",)))
        compensation = None
        if "compensation" in data:
            compensation = self.compensation(
                self.table(data, "compensation", ("reference", "arm_1_to", "variants", "at"))
            )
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

    def interface(self, data: dict[str, Any]) -> InterfaceGeometry:
        d = InterfaceGeometry()
        size = self.numbers(data, "size_m", "interface.size_m", 3, list(d.size_m))
        if min(size) <= 0:
            raise self.error("interface.size_m", f"must be 3 lengths > 0 [m], got {list(size)}")
        return InterfaceGeometry(
            mass_kg=self.number(data, "mass_kg", "interface.mass_kg", d.mass_kg),
            size_m=(size[0], size[1], size[2]),
            tcp_1=self.pose(data, "tcp_1", "interface.tcp_1", list(d.tcp_1)),
            tcp_2=self.pose(data, "tcp_2", "interface.tcp_2", list(d.tcp_2)),
            hook_m=tuple(self.numbers(data, "hook_m", "interface.hook_m", 3, list(d.hook_m))),  # type: ignore[arg-type]
        )

    def weld(self, data: dict[str, Any]) -> WeldParameters:
        d = WeldParameters()
        solref = self.numbers(data, "solref", "weld.solref", 2, list(d.solref))
        solimp = self.numbers(data, "solimp", "weld.solimp", 5, list(d.solimp))
        if not (0 < solimp[0] < 1 and 0 < solimp[1] < 1 and solimp[2] > 0):
            raise self.error("weld.solimp", f"needs 0 < d0, dwidth < 1 and width > 0, got {list(solimp)}")
        if (solref[0] > 0) != (solref[1] > 0) or solref[0] == 0:
            raise self.error(
                "weld.solref",
                "must be (time constant [s], damping ratio), both > 0, or (-stiffness, -damping), both < 0",
            )
        return WeldParameters(solref=(solref[0], solref[1]), solimp=solimp)  # type: ignore[arg-type]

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
        table = self.table(data, "random", ("n_configs", "center_pose", "half_ranges", "max_tries"))
        n = self.integer(table, "n_configs", "random.n_configs", minimum=1)
        half = self.numbers(table, "half_ranges", "random.half_ranges", 6)
        if min(half) < 0:
            raise self.error("random.half_ranges", f"must be >= 0, got {list(half)}")
        tries = self.integer(
            table | {"max_tries": table.get("max_tries", 100 * n)}, "max_tries", "random.max_tries", minimum=n
        )
        return RandomConfigurations(n, self.pose(table, "center_pose", "random.center_pose"), half, tries)

    def load(self, data: dict[str, Any]) -> tuple[tuple[float, ...], float | None]:
        if ("mass_kg" in data) == ("wrench" in data):
            raise self.error(
                "load", "give either mass_kg (a weight at the hook) or wrench (6 numbers), one of them"
            )
        if "mass_kg" in data:
            mass = self.number(data, "mass_kg", "load.mass_kg", 0.0)
            return (0.0, 0.0, -mass * STANDARD_GRAVITY, 0.0, 0.0, 0.0), mass
        wrench = self.numbers(data, "wrench", "load.wrench", 6)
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
        pairs = table.get("pairs")
        if (
            not isinstance(pairs, list)
            or not pairs
            or any(
                not isinstance(p, list)
                or len(p) != 2
                or any(
                    isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) or v <= 0
                    for v in p
                )
                for p in pairs
            )
        ):
            raise self.error(
                "gains.pairs", f"must be a non-empty list of [arm 1, arm 2] gains > 0, got {pairs!r}"
            )
        out = tuple((float(a), float(b)) for a, b in pairs)
        if len(set(out)) != len(out):
            raise self.error("gains.pairs", "must not repeat a pair")
        return out

    def compensation(self, table: dict[str, Any]) -> Compensation:
        reference = self.numbers(table, "reference", "compensation.reference", 2)
        if min(reference) <= 0:
            raise self.error("compensation.reference", f"must be two gains > 0, got {list(reference)}")
        to = self.number(table, "arm_1_to", "compensation.arm_1_to", 0.0)
        variants = table.get("variants", list(COMPENSATIONS))
        if not isinstance(variants, list) or not variants or any(v not in COMPENSATIONS for v in variants):
            raise self.error(
                "compensation.variants",
                f"must be a non-empty list among {list(COMPENSATIONS)}, got {variants!r}",
            )
        if len(set(variants)) != len(variants):
            raise self.error("compensation.variants", "must not repeat a variant")
        at = table.get("at", ["loaded"])
        if (
            not isinstance(at, list)
            or not at
            or any(v not in COMPENSATION_POINTS for v in at)
            or len(set(at)) != len(at)
        ):
            raise self.error(
                "compensation.at", f"must be a non-empty list among {list(COMPENSATION_POINTS)}, got {at!r}"
            )
        return Compensation(
            reference=(reference[0], reference[1]), arm_1_to=to, variants=tuple(variants), at=tuple(at)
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
