"""Two-arm scenarios: two copies of one arm carrying a load through a rigid interface.

A scenario with a ``[two_arms]`` table describes the paper's section V-C experiment: where the
two arms stand, the interface they hold (``[interface]``) and how stiff the welds closing the
chain are (``[weld]``), the configurations (``[[configurations]]``, each an interface pose; and
``[random]``, random feasible ones), the load at the hook (``[load]``), the controller both arms
run (``[controller]``) with the gain pairs to try (``[gains]``), the compensation of arm 1's loss
of stiffness by arm 2 (``[compensation]``, eq. 23–24), and the timeline and criteria of a
single-arm scenario. Every key is checked as in a single-arm scenario, by a parser that extends
its parser (:mod:`harness.scenario.two_arms_parser`); every configuration is solved by
inverse kinematics when the file is read, so that an unreachable interface pose or a collision
is refused at once, naming the key.
``scenarios/README.md`` documents every key.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from typing import Any

from harness.robot.closed_chain import (
    ClosedChainConfiguration,
)
from harness.robot.description import RobotDescription
from harness.robot.two_arms import TwoArmDescription
from harness.scenario.model import TWO_ARMS, Criteria, Timing
from harness.scenario.names import TWO_ARM_KIND

STANDARD_GRAVITY = 9.81  # [m/s²], MuJoCo's default gravity, for a load given as a mass
COMPENSATIONS = ("paper", "adjoint")
NONE = "none"
# Where the compensation's apparent masses and lever arms are evaluated: at q*, before anything
# acts, or at the state the reference pair settles in under the load (the arms carrying it when
# arm 1 tires).
COMPENSATION_POINTS = ("q_star", "loaded")
# The random closed-chain configurations are drawn from their own stream of the seed.
RANDOM_CONFIGS_STREAM = 2


@dataclass(frozen=True)
class NamedPose:
    """A configuration as the scenario gives it.

    Attributes:
        name: its label.
        interface_pose: the interface's pose in the world, (x, y, z [m], roll, pitch, yaw [rad]).
        q_preferred: each arm's preferred configuration for IK [rad], or None for the
            scenario's.
    """

    name: str
    interface_pose: tuple[float, ...]
    q_preferred: tuple[tuple[float, ...], tuple[float, ...]] | None = None


@dataclass(frozen=True)
class RandomConfigurations:
    """Random feasible closed-chain configurations, for statistics.

    Attributes:
        n_configs: how many.
        center_pose: the interface pose they are drawn about (x, y, z [m], roll, pitch, yaw
            [rad]).
        half_ranges: the half-widths of the uniform draw of each of the six numbers.
        max_tries: interface poses drawn at most.
    """

    n_configs: int
    center_pose: tuple[float, ...]
    half_ranges: tuple[float, ...]
    max_tries: int


@dataclass(frozen=True)
class Compensation:
    """Arm 1 loses stiffness, arm 2 makes it up (eq. 23–24).

    Attributes:
        reference: the gain pair before the loss [1/s²], (arm 1, arm 2).
        arm_1_to: arm 1's gain after it [1/s²].
        variants: ``paper`` (position blocks at the tool points) and/or ``adjoint`` (6-D
            stiffnesses moved to the hook).
        at: where Λ_i and the lever arms are evaluated, each of :data:`COMPENSATION_POINTS`:
            ``q_star`` (a priori), ``loaded`` (the reference pair's settled state under the
            load, from its simulated episode).
    """

    reference: tuple[float, float]
    arm_1_to: float
    variants: tuple[str, ...]
    at: tuple[str, ...] = ("loaded",)


@dataclass(frozen=True)
class Variant:
    """The gains of one episode of a configuration.

    Attributes:
        kp_1, kp_2: each arm's gain (scalar × identity) [the controller's kp unit]; for a
            compensated variant, arm 2's before compensation.
        compensation: ``none``, ``paper`` or ``adjoint``.
        at: where a compensation is evaluated (``q_star`` or ``loaded``), "" without one.
    """

    kp_1: float
    kp_2: float
    compensation: str = NONE
    at: str = ""

    @property
    def label(self) -> str:
        """``500/250``, or ``250/500+adjoint@loaded``."""
        text = f"{self.kp_1:g}/{self.kp_2:g}"
        return text if self.compensation == NONE else f"{text}+{self.compensation}@{self.at}"


@dataclass(frozen=True)
class TwoArmScenario:
    """A whole two-arm campaign (see the module's docstring).

    Attributes:
        name: the campaign's name, also its output folder's.
        seed: seed of the random configurations.
        scene: the arms, their base poses, the interface and the welds.
        limit_margin: the distance every joint keeps from its limits at q* [rad or m].
        q_preferred: each arm's preferred configuration for IK [rad].
        named: the configurations the scenario names.
        random: the random ones, or None.
        wrench: the load at the hook, (force [N]; torque [N·m]) in world axes.
        load_mass_kg: the mass whose weight the load is, or None for a wrench given as such.
        controller: the controller of both arms.
        controller_gains: its other gains, (name, values) pairs, the same for both arms.
        gain_pairs: the (arm 1, arm 2) gains to run.
        compensation: the compensated pair, or None.
        timing: the episode timeline.
        criteria: the exclusion criteria.
        description: free text.
        configurations: every configuration, solved: the named ones, then the random ones.
        random_tries: interface poses drawn to find the random ones.
    """

    name: str
    seed: int
    scene: TwoArmDescription
    limit_margin: float
    q_preferred: tuple[float, ...]
    named: tuple[NamedPose, ...]
    random: RandomConfigurations | None
    wrench: tuple[float, ...]
    load_mass_kg: float | None
    controller: str
    controller_gains: tuple[tuple[str, tuple[float, ...]], ...]
    gain_pairs: tuple[tuple[float, float], ...]
    compensation: Compensation | None
    timing: Timing = field(default_factory=Timing)
    criteria: Criteria = field(default_factory=Criteria)
    description: str = ""
    configurations: tuple[ClosedChainConfiguration, ...] = field(default=(), compare=False)
    random_tries: int = 0

    @property
    def robot(self) -> RobotDescription:
        """The arm (both copies), at the identity base pose."""
        return self.scene.arm

    @property
    def n_configs(self) -> int:
        """Configurations, named and random."""
        return len(self.configurations)

    def variants(self) -> list[Variant]:
        """The episodes of each configuration, in order: every gain pair, then each
        compensation variant at each of its evaluation points."""
        out = [Variant(a, b) for a, b in self.gain_pairs]
        if self.compensation is not None:
            c = self.compensation
            out += [Variant(c.arm_1_to, c.reference[1], v, at) for at in c.at for v in c.variants]
        return out

    def resolved(self) -> dict[str, Any]:
        """Every setting in force (JSON-ready); the solved configurations are not settings."""
        out: dict[str, Any] = {
            "kind": TWO_ARM_KIND,
            "name": self.name,
            "seed": self.seed,
            "robot": self.robot.resolved(),
            TWO_ARMS: self.scene.resolved()
            | {"limit_margin": self.limit_margin, "q_preferred": list(self.q_preferred)},
            "configurations": [
                {"name": p.name, "interface_pose": list(p.interface_pose)}
                | ({"q_preferred": [list(q) for q in p.q_preferred]} if p.q_preferred else {})
                for p in self.named
            ],
            "load": {"wrench": list(self.wrench)}
            | ({"mass_kg": self.load_mass_kg} if self.load_mass_kg is not None else {}),
            "controller": {"name": self.controller, **{k: list(v) for k, v in self.controller_gains}},
            "gains": {"pairs": [list(p) for p in self.gain_pairs]},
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
                "arm_1_to": c.arm_1_to,
                "variants": list(c.variants),
                "at": list(c.at),
            }
        return out

    def digest(self) -> str:
        """SHA-256 of the resolved scenario."""
        return hashlib.sha256(json.dumps(self.resolved(), sort_keys=True).encode()).hexdigest()
