"""Self-collision of a configuration, with the URDF's collision meshes and the SRDF's pairs."""

from __future__ import annotations

import mujoco
import numpy as np

from harness.robot.model import Robot


class SelfCollisionChecker:
    """Finds configurations where two links touch, ignoring the pairs the SRDF disables.

    Uses the URDF's collision meshes through a MuJoCo model with contacts on (MuJoCo collides
    a mesh as its convex hull). MuJoCo fuses fixed links into their parents (the Panda's hand
    and fingers into ``panda_link7``); geoms carry their URDF link's name, so each contact is
    mapped back to the pair of links the SRDF speaks of.
    """

    def __init__(self, robot: Robot) -> None:
        self._model = robot.mujoco_model(dt=0.001, contacts=True)
        self._data = mujoco.MjData(self._model)
        self._links = [self._model.geom(i).name.split("/")[0] for i in range(self._model.ngeom)]
        disabled = robot.disabled_collision_pairs()
        ngeom = self._model.ngeom
        self._counts = np.ones((ngeom, ngeom), dtype=bool)
        for i in range(ngeom):
            for j in range(ngeom):
                if (
                    self._links[i] == self._links[j]
                    or frozenset((self._links[i], self._links[j])) in disabled
                ):
                    self._counts[i, j] = False

    def colliding_pairs(self, q: np.ndarray) -> list[tuple[str, str]]:
        """Pairs of URDF links in contact at configuration ``q`` [rad], (nv,)."""
        d = self._data
        d.qpos[:] = q
        mujoco.mj_forward(self._model, d)
        pairs = []
        for contact in d.contact[: d.ncon]:
            g1, g2 = contact.geom
            if contact.dist < 0 and self._counts[g1, g2]:
                pairs.append((self._links[g1], self._links[g2]))
        return pairs

    def collides(self, q: np.ndarray) -> np.ndarray:
        """Whether each configuration collides with itself, (n, nv) -> (n,) bool."""
        return np.array([bool(self.colliding_pairs(qi)) for qi in np.atleast_2d(q)])
