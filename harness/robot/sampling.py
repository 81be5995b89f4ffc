"""Random commanded configurations and their self-collision check."""

from __future__ import annotations

import mujoco
import numpy as np

from harness.robot import model as robot


def sample_configurations(
    rng: np.random.Generator, n: int, lower: np.ndarray, upper: np.ndarray
) -> np.ndarray:
    """``n`` configurations drawn uniformly within the joint limits [rad], (n, 7)."""
    return rng.uniform(lower, upper, size=(n, len(lower)))


class SelfCollisionChecker:
    """Finds configurations where two links touch, ignoring the pairs ``panda.srdf`` disables.

    Uses the URDF's collision meshes through a MuJoCo model with contacts on. MuJoCo fuses the
    hand and fingers into ``panda_link7``; geoms carry their URDF link's name, so each contact
    is mapped back to the pair of links the SRDF speaks of.
    """

    def __init__(self) -> None:
        self._model = robot.mujoco_model(dt=0.001, contacts=True)
        self._data = mujoco.MjData(self._model)
        links = [self._model.geom(i).name.split("/")[0] for i in range(self._model.ngeom)]
        disabled = robot.srdf_disabled_pairs()
        ngeom = self._model.ngeom
        self._counts = np.ones((ngeom, ngeom), dtype=bool)
        for i in range(ngeom):
            for j in range(ngeom):
                if links[i] == links[j] or frozenset((links[i], links[j])) in disabled:
                    self._counts[i, j] = False

    def colliding_pairs(self, q: np.ndarray) -> list[tuple[str, str]]:
        """Pairs of URDF links in contact at configuration ``q`` [rad], (7,)."""
        d = self._data
        d.qpos[:] = q
        mujoco.mj_forward(self._model, d)
        pairs = []
        for contact in d.contact[: d.ncon]:
            g1, g2 = contact.geom
            if contact.dist < 0 and self._counts[g1, g2]:
                pairs.append(
                    (self._model.geom(g1).name.split("/")[0], self._model.geom(g2).name.split("/")[0])
                )
        return pairs

    def collides(self, q: np.ndarray) -> np.ndarray:
        """Whether each configuration collides with itself, (n, 7) -> (n,) bool."""
        return np.array([bool(self.colliding_pairs(qi)) for qi in np.atleast_2d(q)])
