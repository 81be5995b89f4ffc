"""Closed-chain configurations of a scene whose arms hold one object: its pose, every arm's joints.

A configuration is defined by the object's pose in the world, ``T_world_O``: each arm's tool
must then be at ``T_world_O T_O_tcp_i``, which inverse kinematics solves for each arm on its own
(:func:`~harness.robot.inverse_kinematics.solve_ik`, nearest a preferred configuration). It is
*feasible* when every arm reaches its tool pose within its joint ranges, with a margin, and
nothing touches what it should not: an arm its own links (its SRDF's disabled pairs aside),
another arm, or the object (but for the bodies that hold it, the arms' tool bodies).

:func:`sample_configurations` draws random feasible ones, for statistics: object poses uniform
in a box of positions and of roll, pitch, yaw about a central pose, each kept if feasible, from
a seeded generator. For two arms every function gives what :mod:`harness.robot.closed_chain`
gives (a test checks it).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio

from harness.errors import HarnessError
from harness.robot.collision import ContactChecker, link_pairs_count
from harness.robot.inverse_kinematics import solve_ik
from harness.robot.scene import OBJECT, Scene, arm_prefix, pose_se3


class InfeasibleChainError(HarnessError):
    """An object pose that the arms cannot hold: the message says why."""


@dataclass(frozen=True)
class ChainConfiguration:
    """Every arm holding the object at one pose.

    Attributes:
        name: a label (``symmetric``, ``random-0003``...).
        object_pose: ``T_world_O`` as (x, y, z [m], roll, pitch, yaw [rad]).
        q: each arm's joints [rad], (nv_i,) each.
    """

    name: str
    object_pose: tuple[float, ...]
    q: tuple[np.ndarray, ...]

    @property
    def T_world_O(self) -> pinocchio.SE3:
        """The object's pose."""
        return pose_se3(self.object_pose)

    @property
    def q_all(self) -> np.ndarray:
        """Every arm's joints one after the other [rad], (nv_arms,)."""
        return np.concatenate(self.q)


class ChainChecker:
    """The contacts that make a configuration of a scene infeasible (see the module)."""

    def __init__(self, scene: Scene) -> None:
        if not scene.has_object:
            raise ValueError("a closed chain needs a scene with an object")
        self._scene = scene
        model = scene.mujoco_model(0.001, contacts=True)
        names = [model.geom(i).name for i in range(model.ngeom)]
        prefixes = [arm_prefix(i) for i in range(scene.n_arms)]
        # The part of a geom: "<arm prefix><URDF link>" or the object.
        arm_of = [next((k for k, p in enumerate(prefixes) if n.startswith(p)), -1) for n in names]
        links = [n.split("/")[1] if a >= 0 else OBJECT for n, a in zip(names, arm_of, strict=True)]
        parts = [prefixes[a] + link if a >= 0 else OBJECT for a, link in zip(arm_of, links, strict=True)]
        within_arm = [link_pairs_count(links, arm.disabled_collision_pairs()) for arm in scene.arms]
        holding = {int(model.site_bodyid[model.site(site).id]) for site in scene.tool_sites}
        counts = np.ones((model.ngeom, model.ngeom), dtype=bool)
        for i in range(model.ngeom):
            for j in range(model.ngeom):
                if arm_of[i] >= 0 and arm_of[i] == arm_of[j]:
                    counts[i, j] = within_arm[arm_of[i]][i, j]
                elif arm_of[i] < 0 and arm_of[j] < 0:
                    counts[i, j] = False
                elif OBJECT in (parts[i], parts[j]):
                    other = j if parts[i] == OBJECT else i
                    counts[i, j] = int(model.geom_bodyid[other]) not in holding
        self._contacts = ContactChecker(model, parts, counts)

    def colliding_pairs(self, configuration: ChainConfiguration) -> list[tuple[str, str]]:
        """The parts in contact that should not be (``arm1/panda_link5``, ``interface``...)."""
        qpos = self._scene.qpos(configuration.q_all[None], [configuration.T_world_O])[0]
        return self._contacts.colliding_pairs(qpos)


def solve_configuration(
    scene: Scene,
    name: str,
    object_pose: Sequence[float],
    q_preferred: Sequence[np.ndarray],
    *,
    limit_margin: float,
    checker: ChainChecker | None = None,
) -> ChainConfiguration:
    """Every arm's joints holding the object at ``object_pose``, each nearest its preferred one.

    Args:
        scene: the arms and the object.
        name: the configuration's label.
        object_pose: ``T_world_O``, (x, y, z [m], roll, pitch, yaw [rad]).
        q_preferred: each arm's preferred configuration [rad], also IK's starting point.
        limit_margin: the distance each joint must keep from its range's ends [rad or m].
        checker: the contact checker (built from ``scene`` when None).

    Raises:
        InfeasibleChainError: an arm cannot reach its tool pose, or only outside its joint
            ranges less the margin, or something touches (the message names the arm, the
            joints or the parts).
    """
    if len(q_preferred) != scene.n_arms:
        raise ValueError(f"{len(q_preferred)} preferred configurations for {scene.n_arms} arms")
    T_world_O = pose_se3(object_pose)
    solutions = []
    for k, (arm, T_target) in enumerate(zip(scene.arms, scene.tool_targets(T_world_O), strict=True)):
        solution = solve_ik(arm, T_target, q_preferred[k], q_preferred[k])
        if not solution.converged:
            raise InfeasibleChainError(
                f"arm {k + 1} cannot reach its tool pose {np.round(T_target.translation, 4).tolist()} m: "
                f"inverse kinematics stopped {solution.error:.3g} (m and rad) away from it"
            )
        low = arm.limited & (solution.q < arm.q_lower + limit_margin)
        high = arm.limited & (solution.q > arm.q_upper - limit_margin)
        if low.any() or high.any():
            joints = [arm.joint_names[j] for j in np.flatnonzero(low | high)]
            raise InfeasibleChainError(
                f"arm {k + 1} reaches its tool pose only with {', '.join(joints)} within "
                f"{limit_margin:g} rad of their limits (q = {np.round(solution.q, 3).tolist()} rad)"
            )
        solutions.append(solution.q)
    configuration = ChainConfiguration(
        name=name, object_pose=tuple(float(v) for v in object_pose), q=tuple(solutions)
    )
    pairs = (checker or ChainChecker(scene)).colliding_pairs(configuration)
    if pairs:
        touching = ", ".join(f"{a} with {b}" for a, b in sorted(set(pairs)))
        raise InfeasibleChainError(f"collision: {touching}")
    return configuration


def sample_configurations(
    scene: Scene,
    rng: np.random.Generator,
    n: int,
    center_pose: Sequence[float],
    half_ranges: Sequence[float],
    q_preferred: Sequence[np.ndarray],
    *,
    limit_margin: float,
    max_tries: int,
) -> tuple[list[ChainConfiguration], int]:
    """``n`` random feasible configurations, and the number of poses drawn to find them.

    Each of the object pose's six numbers (x, y, z [m], roll, pitch, yaw [rad]) is drawn
    uniformly in ``center_pose ± half_ranges``, and the pose is kept when feasible
    (:func:`solve_configuration`).

    Raises:
        InfeasibleChainError: fewer than ``n`` were found in ``max_tries`` draws.
    """
    checker = ChainChecker(scene)
    center, half = np.asarray(center_pose, dtype=float), np.asarray(half_ranges, dtype=float)
    found: list[ChainConfiguration] = []
    tries = 0
    while len(found) < n:
        if tries == max_tries:
            raise InfeasibleChainError(
                f"only {len(found)} of {n} random object poses were feasible in {max_tries} draws"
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
        except InfeasibleChainError:
            continue
    return found, tries


def holding_qpos(scene: Scene, configurations: Sequence[ChainConfiguration]) -> np.ndarray:
    """MuJoCo's ``qpos`` of configurations, (k, nq): every arm at its joints, the object where
    the tools hold it."""
    q = np.stack([c.q_all for c in configurations])
    return scene.qpos(q, [c.T_world_O for c in configurations])
