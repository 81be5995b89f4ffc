"""The paper's static-deviation predictions, ε̂ = H(q) f, with Pinocchio's model of the arm.

Nothing here reads the simulator: the mass matrix and the tool Jacobian come from Pinocchio's
model of the same URDF, and each controller's ``compliance`` turns them into H, or, for a
controller without a formula, its control law gives H (:mod:`harness.prediction.compliance`).
"""

from __future__ import annotations

import numpy as np

from controllers import Controller
from harness.prediction.compliance import compliance
from harness.prediction.dynamics import PinocchioDynamics


def predict_deviation(
    controller: Controller,
    dynamics: PinocchioDynamics,
    q: np.ndarray,
    force_world: np.ndarray,
    chunk: int = 4096,
) -> np.ndarray:
    """Predicted static tool deviation H(q) f [m], (k, 3), for configurations q [rad] (k, nv)
    and tool forces f [N] (k, 3). Rows with a non-finite configuration give NaN.

    Configurations are taken ``chunk`` at a time, so memory does not grow with ``k``.
    """
    prediction = np.full((len(q), 3), np.nan)
    rows = np.flatnonzero(np.isfinite(q).all(axis=1))
    for start in range(0, len(rows), chunk):
        part = rows[start : start + chunk]
        H = compliance(controller, dynamics, q[part])
        prediction[part] = np.matmul(H, force_world[part][:, :, None])[:, :, 0]
    return prediction
