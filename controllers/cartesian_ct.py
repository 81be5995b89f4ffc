"""Cartesian computed torque / task-space inverse dynamics (paper eq. 9-11), prediction eq. 13.

Control law, holding the tool pose x* = fk(q*) (ẍ* = ẋ* = 0), with a null-space posture task:

    ẍ_d = K_Px (x* ⊖ x) - K_Dx J q̇                       (6-D pose task, eq. 9)
    q̈_p = k_p (q* - q) - k_d q̇                           (posture)
    q̈_d = q̈_p + M⁻¹Jᵀ Λ (ẍ_d - J̇q̇ - J q̈_p),  Λ = (J M⁻¹ Jᵀ)⁻¹
    τ   = M q̈_d + h + g

The posture acceleration is projected into the dynamically consistent null space of the task,
so that the task sees ë = J M⁻¹ Jᵀ f - K_Dx ė - K_Px e (eq. 12) and the static deviation is
eq. 13, ε̂ = K_Px⁻¹ J M⁻¹ Jᵀ f, exactly at the configuration where the robot settles. Without
the posture task the null space drifts under the force and most episodes end on a joint limit.

An arm of six joints or fewer has no null space left by the 6-D task: M⁻¹Jᵀ Λ J = I, the
posture term cancels exactly, and the law is plain task-space inverse dynamics. The posture is
then not computed at all (it would only add round-off), and its gains are ignored.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from types import MappingProxyType
from typing import ClassVar

import numpy as np

from controllers.base import JOINT, TASK, TASK_DIM, Controller, ToolPoseTarget, critical_damping, gain_vector
from harness.robot.kinematics import (
    BIAS,
    JACOBIAN_BATCH_LAST,
    JDOT_QDOT,
    MASS_FACTOR,
    MASS_MATRIX,
    TWIST,
    BatchKinematics,
)
from harness.simulation.batch_linalg import cholesky_solve, gram


class CartesianComputedTorque(Controller):
    """Task-space inverse-dynamics controller with a null-space posture task.

    Args:
        n_joints: the robot's joints.
        kp: pose stiffness K_Px [1/s²], (6,) or a scalar: translation x, y, z, then rotation.
        kd: pose damping K_Dx [1/s], (6,) or a scalar; critical when None.
        posture_kp: posture stiffness [1/s²], (n_joints,) or a scalar.
        posture_kd: posture damping [1/s], (n_joints,) or a scalar; critical when None.
    """

    name = "cartesian_ct"
    needs = frozenset((TWIST, JDOT_QDOT, MASS_MATRIX, MASS_FACTOR, JACOBIAN_BATCH_LAST, BIAS))
    gains: ClassVar[Mapping[str, str]] = MappingProxyType(
        {"kp": TASK, "kd": TASK, "posture_kp": JOINT, "posture_kd": JOINT}
    )

    def __init__(
        self,
        n_joints: int,
        kp: float | Sequence[float],
        kd: float | Sequence[float] | None = None,
        posture_kp: float | Sequence[float] = 100.0,
        posture_kd: float | Sequence[float] | None = None,
    ) -> None:
        super().__init__(n_joints)
        self.kp = gain_vector(kp, TASK_DIM, "kp")
        self.kd = critical_damping(self.kp) if kd is None else gain_vector(kd, TASK_DIM, "kd")
        self.posture_kp = gain_vector(posture_kp, n_joints, "posture_kp")
        self.posture_kd = (
            critical_damping(self.posture_kp)
            if posture_kd is None
            else gain_vector(posture_kd, n_joints, "posture_kd")
        )
        self.has_null_space = n_joints > TASK_DIM
        self._q_star = np.zeros((0, n_joints))
        self._target = ToolPoseTarget(np.zeros((0, 3)), np.zeros((0, 3, 3)))

    def resolved_gains(self) -> dict[str, object]:
        return {
            "kp": self.kp.tolist(),
            "kd": self.kd.tolist(),
            "posture_kp": self.posture_kp.tolist(),
            "posture_kd": self.posture_kd.tolist(),
        }

    def reset(self, q_star: np.ndarray, kin: BatchKinematics) -> None:
        self._q_star = q_star.copy()
        self._target = ToolPoseTarget.hold(kin)

    def torque(self, kin: BatchKinematics, qpos: np.ndarray, qvel: np.ndarray) -> np.ndarray:
        J = kin.J_world_tcp
        e = self._target.error(kin)
        rhs = self.kp * e - self.kd * kin.twist - kin.Jdot_qdot  # ẍ_d - J̇q̇
        if self.has_null_space:
            qdd_posture = self.posture_kp * (self._q_star - qpos) - self.posture_kd * qvel
            rhs -= np.matmul(J, qdd_posture[:, :, None])[:, :, 0]
        # Λ⁻¹ = J M⁻¹ Jᵀ = Wᵀ W with W = D^-½ L⁻ᵀ Jᵀ, from MuJoCo's factor M = Lᵀ D L.
        W = kin.mass_factor.half_solve(kin.Jt_batch_last)
        y = cholesky_solve(gram(W), rhs.T).T  # Λ (ẍ_d - J̇q̇ - J q̈_p)
        # τ = M q̈_d + h + g with q̈_d = q̈_p + M⁻¹ Jᵀ y, so M q̈_d = M q̈_p + Jᵀ y.
        tau = np.matmul(J.transpose(0, 2, 1), y[:, :, None])[:, :, 0]
        if self.has_null_space:
            tau = np.matmul(kin.M, qdd_posture[:, :, None])[:, :, 0] + tau
        return tau + kin.bias

    def compliance(self, M: np.ndarray, J_world_tcp: np.ndarray) -> np.ndarray:
        J = J_world_tcp[:, :3, :]
        A = np.matmul(J, np.linalg.solve(M, J.transpose(0, 2, 1)))  # J M⁻¹ Jᵀ, position block
        return A / self.kp[:3, None]

    def wrench_compliance(self, M: np.ndarray, J_world_tcp: np.ndarray) -> np.ndarray:
        """The position rows of eq. 13 on the whole wrench, (K_Px⁻¹ J M⁻¹ Jᵀ)_{1:3, :}: the
        6-D task couples a tool torque into the position through Λ⁻¹."""
        J = J_world_tcp
        A = np.matmul(J[:, :3, :], np.linalg.solve(M, J.transpose(0, 2, 1)))  # (J M⁻¹ Jᵀ)_{1:3, :}
        return A / self.kp[:3, None]
