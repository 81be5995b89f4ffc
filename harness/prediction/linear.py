"""The paper's static-deviation predictions, ε̂ = H(q) f, with Pinocchio's model of the arm.

Nothing here reads the simulator: the mass matrix and the tool Jacobian come from Pinocchio's
model of the same URDF, and each controller's ``compliance`` turns them into H.
"""

from __future__ import annotations

import numpy as np
import pinocchio

from controllers import Controller
from harness.robot.model import PinocchioPanda


class PinocchioDynamics:
    """Mass matrices and world-aligned tool Jacobians of the arm, one configuration at a time."""

    def __init__(self, panda: PinocchioPanda) -> None:
        self._model = panda.model
        self._data = panda.model.createData()
        self._frame = panda.tcp_frame_id

    def mass_and_jacobian(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """M [kg·m²], (k, 7, 7), and J_world_tcp, linear rows first, (k, 6, 7), at q (k, 7)."""
        k, nv = len(q), self._model.nv
        M = np.empty((k, nv, nv))
        J = np.empty((k, 6, nv))
        frame = pinocchio.ReferenceFrame.LOCAL_WORLD_ALIGNED
        for i, qi in enumerate(q):
            M[i] = pinocchio.crba(self._model, self._data, qi)
            J[i] = pinocchio.computeFrameJacobian(self._model, self._data, qi, self._frame, frame)
        # crba fills the upper triangle only.
        lower = np.tril_indices(nv, -1)
        M[:, lower[0], lower[1]] = M[:, lower[1], lower[0]]
        return M, J


def predict_deviation(
    controller: Controller,
    dynamics: PinocchioDynamics,
    q: np.ndarray,
    force_world: np.ndarray,
    chunk: int = 4096,
) -> np.ndarray:
    """Predicted static tool deviation H(q) f [m], (k, 3), for configurations q [rad] (k, 7)
    and tool forces f [N] (k, 3). Rows with a non-finite configuration give NaN.

    Configurations are taken ``chunk`` at a time, so memory does not grow with ``k``.
    """
    prediction = np.full((len(q), 3), np.nan)
    rows = np.flatnonzero(np.isfinite(q).all(axis=1))
    for start in range(0, len(rows), chunk):
        part = rows[start : start + chunk]
        H = controller.compliance(*dynamics.mass_and_jacobian(q[part]))
        prediction[part] = np.matmul(H, force_world[part][:, :, None])[:, :, 0]
    return prediction
