"""Mass matrices and tool Jacobians from Pinocchio, never from the simulator."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio

from harness.prediction.pinocchio_kinematics import PinocchioKinematics
from harness.robot.model import Robot


class PinocchioDynamics:
    """Mass matrices and world-aligned tool Jacobians of an arm, one configuration at a time.

    Args:
        robot: the arm.
        armature: rotor inertia on M's diagonal [kg·m²], (nv,): the one a controller's model
            includes (a plant's ``armature_known``); None: the URDF's model as it is.
    """

    def __init__(self, robot: Robot, armature: np.ndarray | None = None) -> None:
        self.robot = robot
        self.armature = armature
        self._model = robot.pin_model
        if armature is not None and np.any(armature):
            self._model = robot.pin_model.copy()
            self._model.armature[:] = armature
        self._data = robot.pin_model.createData()
        self._frame = robot.tcp_frame_id
        self._kinematics: PinocchioKinematics | None = None

    @property
    def kinematics(self) -> PinocchioKinematics:
        """The controllers' kinematics on the same model (for a compliance computed from a
        control law, :mod:`harness.prediction.compliance`)."""
        if self._kinematics is None:
            self._kinematics = PinocchioKinematics(self.robot, self.armature)
        return self._kinematics

    def mass_and_jacobian(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """M [kg·m²], (k, nv, nv), and J_world_tcp, linear rows first, (k, 6, nv), at q (k, nv)."""
        k, nv = len(q), self._model.nv
        M = np.empty((k, nv, nv))
        J = np.empty((k, 6, nv))
        frame = pinocchio.ReferenceFrame.LOCAL_WORLD_ALIGNED
        for i, qi in enumerate(self.robot.pin_configuration(q)):
            M[i] = pinocchio.crba(self._model, self._data, qi)
            J_i = pinocchio.computeFrameJacobian(self._model, self._data, qi, self._frame, frame)
            J[i] = J_i.reshape(6, -1)  # a one-joint arm's 6 × 1 comes back as a vector
        # crba fills the upper triangle only.
        lower = np.tril_indices(nv, -1)
        M[:, lower[0], lower[1]] = M[:, lower[1], lower[0]]
        return M, J

    def tool_poses(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The tool frame's world position [m], (k, 3), and orientation, (k, 3, 3), at q (k, nv)."""
        p, R = np.empty((len(q), 3)), np.empty((len(q), 3, 3))
        for i, qi in enumerate(self.robot.pin_configuration(q)):
            pinocchio.framesForwardKinematics(self._model, self._data, qi)
            T = self._data.oMf[self._frame]
            p[i], R[i] = T.translation, T.rotation
        return p, R


@dataclass(frozen=True)
class Conditioning:
    """How close configurations are to where the controllers struggle, (k,) each.

    Attributes:
        jacobian_sigma_min: smallest singular value of the tool Jacobian's position block J_p
            [m/rad]; zero at a singularity of the tool position.
        jacobian_sigma_min_6d: smallest singular value of the whole 6 × n tool Jacobian (rows
            in m/rad, then rad/rad); zero at any singularity of the tool pose, the wrist's
            included.
        lambda_condition: condition number of the apparent mass Λ = (J M⁻¹ Jᵀ)⁻¹ (6 × 6, SI
            units: kg, kg·m, kg·m²), its heaviest over its lightest direction; infinite at a
            singularity.
        limit_distance: distance of the nearest limited joint to its range's end [rad or m];
            NaN for an arm with no limited joint.
    """

    jacobian_sigma_min: np.ndarray
    jacobian_sigma_min_6d: np.ndarray
    lambda_condition: np.ndarray
    limit_distance: np.ndarray


def conditioning(dynamics: PinocchioDynamics, q: np.ndarray) -> Conditioning:
    """The :class:`Conditioning` of configurations q [rad] (k, nv), from Pinocchio."""
    M, J = dynamics.mass_and_jacobian(q)
    inverse_mass = np.matmul(J, np.linalg.solve(M, J.transpose(0, 2, 1)))  # Λ⁻¹
    eig = np.linalg.eigvalsh(inverse_mass)
    with np.errstate(divide="ignore", invalid="ignore"):
        condition = np.where(eig[:, 0] > 0, eig[:, -1] / eig[:, 0], np.inf)
    robot = dynamics.robot
    margin = np.minimum(q - robot.q_lower, robot.q_upper - q)[:, robot.limited]
    return Conditioning(
        jacobian_sigma_min=np.linalg.svd(J[:, :3, :], compute_uv=False)[:, -1],
        jacobian_sigma_min_6d=np.linalg.svd(J, compute_uv=False)[:, -1],
        lambda_condition=condition,
        limit_distance=margin.min(axis=1) if margin.shape[1] else np.full(len(q), np.nan),
    )
