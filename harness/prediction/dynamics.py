"""Mass matrices and tool Jacobians from Pinocchio, never from the simulator."""

from __future__ import annotations

import numpy as np
import pinocchio

from harness.robot.model import Robot


class PinocchioDynamics:
    """Mass matrices and world-aligned tool Jacobians of an arm, one configuration at a time."""

    def __init__(self, robot: Robot) -> None:
        self.robot = robot
        self._model = robot.pin_model
        self._data = robot.pin_model.createData()
        self._frame = robot.tcp_frame_id

    def mass_and_jacobian(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """M [kg·m²], (k, nv, nv), and J_world_tcp, linear rows first, (k, 6, nv), at q (k, nv)."""
        k, nv = len(q), self._model.nv
        M = np.empty((k, nv, nv))
        J = np.empty((k, 6, nv))
        frame = pinocchio.ReferenceFrame.LOCAL_WORLD_ALIGNED
        for i, qi in enumerate(self.robot.pin_configuration(q)):
            M[i] = pinocchio.crba(self._model, self._data, qi)
            J[i] = pinocchio.computeFrameJacobian(self._model, self._data, qi, self._frame, frame)
        # crba fills the upper triangle only.
        lower = np.tril_indices(nv, -1)
        M[:, lower[0], lower[1]] = M[:, lower[1], lower[0]]
        return M, J
