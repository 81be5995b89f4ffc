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
:mod:`harness.scenario.two_arms`, whose parser this one extends; every configuration
is solved when the file is read, so that an unreachable pose or a collision is refused at once,
naming the key. ``scenarios/README.md`` documents every key.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from typing import Any

from harness.robot.chain_configurations import (
    ChainConfiguration,
)
from harness.robot.model import RobotDescription
from harness.robot.scene import SceneArm, SceneDescription, SharedObject, WeldParameters
from harness.scenario.model import Criteria, Timing
from harness.scenario.names import ARMS_KIND
from harness.scenario.plant import IDEAL_PLANT, Plant
from harness.scenario.two_arms import (
    NONE,
    RandomConfigurations,
)

# The table that makes a scenario an N-arm one.
ARMS = "arms"
# The plants an episode runs on: the scenario's, and with ``beside_ideal`` the ideal one too.
IDEAL = "ideal"
SCENARIO_PLANT = "scenario"
MAX_ARMS = 8  # a bound on what can be meant: the scene's weld count, the report's columns
# How the other arms share one arm's loss of stiffness (harness.prediction.chain_laws.split_weights).
SPLITS = ("stiffness", "equal")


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
        splits: how the others share the loss, each of :data:`SPLITS`.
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
            "kind": ARMS_KIND,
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
