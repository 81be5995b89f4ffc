"""Quasi-static Jacobian-transpose control with gravity compensation (eq. 14-15), eq. 18.

Control law, holding the tool pose x* = fk(q*):

    f_d = K_Px (x* ⊖ x) - K_Dx J q̇                      (eq. 14, a spring-damper at the tool)
    τ_n = K_n (q* - q) - D_n q̇                          (a posture spring-damper)
    τ   = Jᵀ f_d + g + P τ_n,  P = I - Jᵀ (J Jᵀ)⁻¹ J      (eq. 15, plus the posture in null(J))

P is the orthogonal projector onto the null space of J, whose range is orthogonal to that of
Jᵀ: at rest both parts of Jᵀ (K_Px e + f) + P K_n (q* - q) = 0 vanish on their own, hence
e = -K_Px⁻¹ f and the tool deviation is ε̂ = K_Px⁻¹ f (eq. 18) whatever the posture gains.
Without the posture the redundant degree of freedom has no stiffness: the force sets it
drifting, and the apparent mass, hence the task dynamics, drift with it. An arm of six joints
or fewer has no null space (P = 0): the posture is not computed and its gains are ignored.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from types import MappingProxyType
from typing import ClassVar

import numpy as np

from controllers.base import JOINT, TASK, TASK_DIM, Controller, ToolPoseTarget, gain_vector
from harness.robot.kinematics import GRAVITY, JACOBIAN_BATCH_LAST, MASS_MATRIX, TWIST, BatchKinematics
from harness.simulation.batch_linalg import cholesky_solve, gram


class JacobianTranspose(Controller):
    """Jacobian-transpose controller.

    Args:
        kp: tool stiffness K_Px, (6,): [N/m] on x, y, z, then [N·m/rad].
        kd: tool damping K_Dx, (6,): [N·s/m], then [N·m·s/rad]. When None, the damping
            matrix is that of a critically damped spring-mass system with the apparent mass
            Λ = (J M⁻¹ Jᵀ)⁻¹ at the commanded configuration,
            D = 2 Λ^½ (Λ^-½ K Λ^-½)^½ Λ^½, so that every task-space mode of Λ ẍ + D ẋ + K x
            is critically damped (a diagonal D tuned on Λ_ii over-damps the light directions
            until explicit integration diverges).
        posture_kp: joint stiffness K_n of the posture in the null space [N·m/rad],
            (n_joints,) or a scalar.
        posture_kd: joint damping D_n of the posture in the null space [N·m·s/rad],
            (n_joints,) or a scalar.
    """

    name = "jacobian_transpose"
    # M only at reset, for the critical damping; the control law itself is model-free.
    needs = frozenset((TWIST, GRAVITY, JACOBIAN_BATCH_LAST, MASS_MATRIX))
    gains: ClassVar[Mapping[str, str]] = MappingProxyType(
        {"kp": TASK, "kd": TASK, "posture_kp": JOINT, "posture_kd": JOINT}
    )

    def __init__(
        self,
        n_joints: int,
        kp: float | Sequence[float],
        kd: float | Sequence[float] | None = None,
        posture_kp: float | Sequence[float] = 10.0,
        posture_kd: float | Sequence[float] = 10.0,
    ) -> None:
        super().__init__(n_joints)
        self.kp = gain_vector(kp, TASK_DIM, "kp")
        self.kd = None if kd is None else gain_vector(kd, TASK_DIM, "kd")
        self.posture_kp = gain_vector(posture_kp, n_joints, "posture_kp")
        self.posture_kd = gain_vector(posture_kd, n_joints, "posture_kd")
        self.has_null_space = n_joints > TASK_DIM
        self._q_star = np.zeros((0, n_joints))
        self._D = np.zeros((0, 6, 6))
        self._target = ToolPoseTarget(np.zeros((0, 3)), np.zeros((0, 3, 3)))

    def resolved_gains(self) -> dict[str, object]:
        kd = "critical: 2 Λ^½ (Λ^-½ K Λ^-½)^½ Λ^½ at q*" if self.kd is None else self.kd.tolist()
        return {
            "kp": self.kp.tolist(),
            "kd": kd,
            "posture_kp": self.posture_kp.tolist(),
            "posture_kd": self.posture_kd.tolist(),
        }

    def reset(self, q_star: np.ndarray, kin: BatchKinematics) -> None:
        self._q_star = q_star.copy()
        self._target = ToolPoseTarget.hold(kin)
        if self.kd is None:
            J = kin.J_world_tcp
            A = np.matmul(J, np.linalg.solve(kin.M, J.transpose(0, 2, 1)))  # Λ⁻¹
            self._D = critical_damping_matrix(np.linalg.inv(A), self.kp)
        else:
            self._D = np.broadcast_to(np.diag(self.kd), (len(q_star), 6, 6)).copy()

    def torque(self, kin: BatchKinematics, qpos: np.ndarray, qvel: np.ndarray) -> np.ndarray:
        J = kin.J_world_tcp
        e = self._target.error(kin)
        f_d = self.kp * e - np.matmul(self._D, kin.twist[:, :, None])[:, :, 0]
        if not self.has_null_space:
            return np.matmul(J.transpose(0, 2, 1), f_d[:, :, None])[:, :, 0] + kin.gravity
        tau_posture = self.posture_kp * (self._q_star - qpos) - self.posture_kd * qvel
        # P τ_n = τ_n - Jᵀ (J Jᵀ)⁻¹ J τ_n, folded into one product with Jᵀ.
        J_tau = np.matmul(J, tau_posture[:, :, None])[:, :, 0]
        in_range = cholesky_solve(gram(kin.Jt_batch_last), J_tau.T).T
        tau = np.matmul(J.transpose(0, 2, 1), (f_d - in_range)[:, :, None])[:, :, 0]
        return tau + kin.gravity + tau_posture

    def compliance(self, M: np.ndarray, J_world_tcp: np.ndarray) -> np.ndarray:
        H = np.diag(1.0 / self.kp[:3])
        return np.broadcast_to(H, (len(M), 3, 3)).copy()

    def wrench_compliance(self, M: np.ndarray, J_world_tcp: np.ndarray) -> np.ndarray:
        """The position rows of eq. 18 on the whole wrench, [K_p⁻¹ 0]: with a 6-D task at rest,
        K e = -w coordinate by coordinate, so a torque does not move the tool point."""
        H = np.zeros((3, 6))
        H[:, :3] = np.diag(1.0 / self.kp[:3])
        return np.broadcast_to(H, (len(M), 3, 6)).copy()


def _sqrtm_spd(A: np.ndarray) -> np.ndarray:
    """Square roots of symmetric positive-definite matrices, (n, k, k)."""
    w, V = np.linalg.eigh(A)
    return np.matmul(V * np.sqrt(w)[:, None, :], V.transpose(0, 2, 1))


def critical_damping_matrix(apparent_mass: np.ndarray, kp: np.ndarray) -> np.ndarray:
    """D = 2 Λ^½ (Λ^-½ K Λ^-½)^½ Λ^½ for Λ (n, 6, 6) and K = diag(kp): critical damping."""
    L_half = _sqrtm_spd(apparent_mass)
    L_minus_half = np.linalg.inv(L_half)
    S = np.matmul(L_minus_half * kp[None, None, :], L_minus_half)  # Λ^-½ K Λ^-½
    return 2.0 * np.matmul(np.matmul(L_half, _sqrtm_spd(S)), L_half)
