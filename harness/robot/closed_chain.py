"""Closed-chain configurations of a two-arm scene: an interface pose, and both arms' joints.

A configuration is defined by the pose of the interface in the world, ``T_world_I``: each arm's
tool must then be at ``T_world_I T_I_tcp_i``, which inverse kinematics solves for each arm
(:func:`~harness.robot.inverse_kinematics.solve_ik`, nearest a preferred configuration). It is
*feasible* when both arms reach their tool pose within their joint ranges, with a margin, and
nothing touches what it should not: each arm its own links (the SRDF's disabled pairs aside),
the other arm, or the interface (but for the body that holds it, the arm's tool body).

:func:`sample_configurations` draws random feasible ones, for statistics: interface poses
uniform in a box of positions and of roll, pitch, yaw about a central pose, each kept if
feasible, from a seeded generator.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio

from harness.errors import HarnessError
from harness.robot.collision import ContactChecker, link_pairs_count
from harness.robot.inverse_kinematics import solve_ik
from harness.robot.two_arms import INTERFACE, PREFIXES, TOOL_SITES, TwoArmScene, pose_se3


class InfeasibleConfigurationError(HarnessError):
    """An interface pose that the two arms cannot hold: the message says why."""


@dataclass(frozen=True)
class ClosedChainConfiguration:
    """Both arms holding the interface at one pose.

    Attributes:
        name: a label (``quasi-neutral``, ``random-0003``...).
        interface_pose: ``T_world_I`` as (x, y, z [m], roll, pitch, yaw [rad]).
        q_1, q_2: each arm's joints [rad], (nv_arm,).
    """

    name: str
    interface_pose: tuple[float, ...]
    q_1: np.ndarray
    q_2: np.ndarray

    @property
    def T_world_I(self) -> pinocchio.SE3:
        """The interface's pose."""
        return pose_se3(self.interface_pose)


class ClosedChainChecker:
    """The contacts that make a closed-chain configuration infeasible (see the module)."""

    def __init__(self, scene: TwoArmScene) -> None:
        self._scene = scene
        model = scene.mujoco_model(0.001, contacts=True)
        self._model = model
        names = [model.geom(i).name for i in range(model.ngeom)]
        # The part of a geom: "<arm prefix><URDF link>" or the interface.
        arm_of = [next((k for k, p in enumerate(PREFIXES) if n.startswith(p)), -1) for n in names]
        links = [n.split("/")[1] if a >= 0 else INTERFACE for n, a in zip(names, arm_of, strict=True)]
        parts = [PREFIXES[a] + link if a >= 0 else INTERFACE for a, link in zip(arm_of, links, strict=True)]
        disabled = scene.arms[0].disabled_collision_pairs()
        within_arm = link_pairs_count(links, disabled)
        holding = {int(model.site_bodyid[model.site(site).id]) for site in TOOL_SITES}
        counts = np.ones((model.ngeom, model.ngeom), dtype=bool)
        for i in range(model.ngeom):
            for j in range(model.ngeom):
                if arm_of[i] >= 0 and arm_of[i] == arm_of[j]:
                    counts[i, j] = within_arm[i, j]
                elif arm_of[i] < 0 and arm_of[j] < 0:
                    counts[i, j] = False
                elif INTERFACE in (parts[i], parts[j]):
                    other = j if parts[i] == INTERFACE else i
                    counts[i, j] = int(model.geom_bodyid[other]) not in holding
        self._contacts = ContactChecker(model, parts, counts)

    def colliding_pairs(self, configuration: ClosedChainConfiguration) -> list[tuple[str, str]]:
        """The parts in contact that should not be (``arm1/panda_link5``, ``interface``...)."""
        qpos = self._scene.qpos(configuration.q_1[None], configuration.q_2[None], [configuration.T_world_I])[
            0
        ]
        return self._contacts.colliding_pairs(qpos)


def solve_configuration(
    scene: TwoArmScene,
    name: str,
    interface_pose: tuple[float, ...],
    q_preferred: tuple[np.ndarray, np.ndarray],
    *,
    limit_margin: float,
    checker: ClosedChainChecker | None = None,
) -> ClosedChainConfiguration:
    """Both arms' joints holding the interface at ``interface_pose``, nearest ``q_preferred``.

    Args:
        scene: the two arms and the interface.
        name: the configuration's label.
        interface_pose: ``T_world_I``, (x, y, z [m], roll, pitch, yaw [rad]).
        q_preferred: each arm's preferred configuration [rad], also IK's starting point.
        limit_margin: the distance each joint must keep from its range's ends [rad or m].
        checker: the contact checker (built from ``scene`` when None).

    Raises:
        InfeasibleConfigurationError: an arm cannot reach its tool pose, or only outside its
            joint ranges less the margin, or something touches (the message names the arm,
            the joints or the parts).
    """
    T_world_I = pose_se3(interface_pose)
    solutions = []
    for k, (arm, T_target) in enumerate(zip(scene.arms, scene.tool_targets(T_world_I), strict=True)):
        solution = solve_ik(arm, T_target, q_preferred[k], q_preferred[k])
        if not solution.converged:
            raise InfeasibleConfigurationError(
                f"arm {k + 1} cannot reach its tool pose {np.round(T_target.translation, 4).tolist()} m: "
                f"inverse kinematics stopped {solution.error:.3g} (m and rad) away from it"
            )
        low = arm.limited & (solution.q < arm.q_lower + limit_margin)
        high = arm.limited & (solution.q > arm.q_upper - limit_margin)
        if low.any() or high.any():
            joints = [arm.joint_names[j] for j in np.flatnonzero(low | high)]
            raise InfeasibleConfigurationError(
                f"arm {k + 1} reaches its tool pose only with {', '.join(joints)} within "
                f"{limit_margin:g} rad of their limits (q = {np.round(solution.q, 3).tolist()} rad)"
            )
        solutions.append(solution.q)
    configuration = ClosedChainConfiguration(
        name=name, interface_pose=tuple(float(v) for v in interface_pose), q_1=solutions[0], q_2=solutions[1]
    )
    pairs = (checker or ClosedChainChecker(scene)).colliding_pairs(configuration)
    if pairs:
        touching = ", ".join(f"{a} with {b}" for a, b in sorted(set(pairs)))
        raise InfeasibleConfigurationError(f"collision: {touching}")
    return configuration


def sample_configurations(
    scene: TwoArmScene,
    rng: np.random.Generator,
    n: int,
    center_pose: tuple[float, ...],
    half_ranges: tuple[float, ...],
    q_preferred: tuple[np.ndarray, np.ndarray],
    *,
    limit_margin: float,
    max_tries: int,
) -> tuple[list[ClosedChainConfiguration], int]:
    """``n`` random feasible configurations, and the number of poses drawn to find them.

    Each of the interface pose's six numbers (x, y, z [m], roll, pitch, yaw [rad]) is drawn
    uniformly in ``center_pose ± half_ranges``, and the pose is kept when feasible
    (:func:`solve_configuration`).

    Raises:
        InfeasibleConfigurationError: fewer than ``n`` were found in ``max_tries`` draws.
    """
    checker = ClosedChainChecker(scene)
    center, half = np.asarray(center_pose, dtype=float), np.asarray(half_ranges, dtype=float)
    found: list[ClosedChainConfiguration] = []
    tries = 0
    while len(found) < n:
        if tries == max_tries:
            raise InfeasibleConfigurationError(
                f"only {len(found)} of {n} random interface poses were feasible in {max_tries} draws"
            )
        tries += 1
        pose = center + rng.uniform(-half, half)
        try:
            found.append(
                solve_configuration(
                    scene,
                    f"random-{len(found):04d}",
                    tuple(pose),
                    q_preferred,
                    limit_margin=limit_margin,
                    checker=checker,
                )
            )
        except InfeasibleConfigurationError:
            continue
    return found, tries
