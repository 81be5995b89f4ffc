"""Self-collision of a configuration, with the URDF's collision meshes and the SRDF's pairs;
and collisions in a scene of two arms holding one object."""

from __future__ import annotations

import mujoco
import numpy as np

from harness.robot.model import Robot


class ContactChecker:
    """Finds the pairs of named parts in contact in a MuJoCo model with contacts on.

    Args:
        model: the model, collision detection on.
        parts: the part each geom belongs to (a URDF link, or a link of one arm of a scene),
            (ngeom,).
        counts: whether a contact between geoms i and j counts, (ngeom, ngeom).
    """

    def __init__(self, model: mujoco.MjModel, parts: list[str], counts: np.ndarray) -> None:
        self._model = model
        self._data = mujoco.MjData(model)
        self._parts = parts
        self._counts = counts

    def colliding_pairs(self, qpos: np.ndarray) -> list[tuple[str, str]]:
        """Pairs of parts in contact at ``qpos`` (nq,)."""
        d = self._data
        d.qpos[:] = qpos
        mujoco.mj_forward(self._model, d)
        pairs = []
        for contact in d.contact[: d.ncon]:
            g1, g2 = contact.geom
            if contact.dist < 0 and self._counts[g1, g2]:
                pairs.append((self._parts[g1], self._parts[g2]))
        return pairs

    def collides(self, q: np.ndarray) -> np.ndarray:
        """Whether each configuration has a contact that counts, (n, nq) -> (n,) bool."""
        return np.array([bool(self.colliding_pairs(qi)) for qi in np.atleast_2d(q)])


class SelfCollisionChecker(ContactChecker):
    """Finds configurations where two links touch, ignoring the pairs the SRDF disables.

    Uses the URDF's collision meshes through a MuJoCo model with contacts on (MuJoCo collides
    a mesh as its convex hull). MuJoCo fuses fixed links into their parents (the Panda's hand
    and fingers into ``panda_link7``); geoms carry their URDF link's name, so each contact is
    mapped back to the pair of links the SRDF speaks of.
    """

    def __init__(self, robot: Robot) -> None:
        model = robot.mujoco_model(dt=0.001, contacts=True)
        links = [model.geom(i).name.split("/")[0] for i in range(model.ngeom)]
        super().__init__(model, links, link_pairs_count(links, robot.disabled_collision_pairs()))


def link_pairs_count(links: list[str], disabled: frozenset[frozenset[str]]) -> np.ndarray:
    """Whether a contact between two geoms counts, from their links: not between geoms of one
    link, nor between the pairs the SRDF disables, (ngeom, ngeom)."""
    ngeom = len(links)
    counts = np.ones((ngeom, ngeom), dtype=bool)
    for i in range(ngeom):
        for j in range(ngeom):
            if links[i] == links[j] or frozenset((links[i], links[j])) in disabled:
                counts[i, j] = False
    return counts
