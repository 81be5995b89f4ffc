"""Joint-space computed torque (paper eq. 2-3) and its prediction (eq. 8).

Control law, with q̈* = q̇* = 0 (holding q*):

    q̈_d = K_Pq (q* - q) - K_Dq q̇,        τ = M q̈_d + h + g;

following a moving reference (:meth:`Controller.track`), eq. 2 in full,
q̈_d = q̈*(t) + K_Dq (q̇*(t) - q̇) + K_Pq (q*(t) - q).

A tool force f gives the static joint deviation K_Pq⁻¹ M⁻¹ Jᵀ f (eq. 7) exactly; eq. 8 maps it
to the tool point through the Jacobian, ε̂ = J K_Pq⁻¹ M⁻¹ Jᵀ f, a first-order approximation of
the forward kinematics.
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np

from controllers.base import JOINT, NO_VECTORS, Controller, Gain, critical_damping
from harness.numerics.small_linalg import jit, kernel_cache
from harness.robot.kinematics import BIAS, MASS_MATRIX, BatchKinematics


class JointComputedTorque(Controller):
    """Joint-space computed-torque controller.

    Args:
        n_joints: the robot's joints.
        kp: joint stiffness K_Pq [1/s²], (n_joints,) or a scalar.
        kd: joint damping K_Dq [1/s], (n_joints,) or a scalar; critical (2√kp) when None.
    """

    name = "joint_ct"
    needs = frozenset((MASS_MATRIX, BIAS))
    gains: ClassVar[tuple[Gain, ...]] = (
        Gain("kp", JOINT, "1/s²", positive=True, stiffness=True),
        Gain("kd", JOINT, "1/s", None, computed="critical: 2√kp"),
    )
    kp: np.ndarray
    kd: np.ndarray

    def __init__(self, n_joints: int, *gains: object, **named: object) -> None:
        super().__init__(n_joints, *gains, **named)
        if self.kd is None:
            self.kd = critical_damping(self.kp)

    def torque(
        self, kin: BatchKinematics, qpos: np.ndarray, qvel: np.ndarray, ids: np.ndarray | None = None
    ) -> np.ndarray:
        ref = self._reference
        if ref is None:
            _joint_kernel(self.n_joints, False)(
                self.rows(ids), kin.M, kin.bias, qpos, qvel, self.q_star, self.kp, self.kd, self.tau,
                NO_VECTORS, NO_VECTORS,
            )  # fmt: skip
        else:
            _joint_kernel(self.n_joints, True)(
                self.rows(ids),
                kin.M,
                kin.bias,
                qpos,
                qvel,
                ref.q,
                self.kp,
                self.kd,
                self.tau,
                ref.qd,
                ref.qdd,
            )
        return self.tau

    def compliance(self, M: np.ndarray, J_world_tcp: np.ndarray) -> np.ndarray:
        J = J_world_tcp[:, :3, :]
        dq_per_f = np.linalg.solve(M, J.transpose(0, 2, 1)) / self.kp[:, None]  # K⁻¹ M⁻¹ Jᵀ
        return np.matmul(J, dq_per_f)

    def wrench_compliance(self, M: np.ndarray, J_world_tcp: np.ndarray) -> np.ndarray:
        """J_p K_Pq⁻¹ M⁻¹ Jᵀ: the tool torque's joint torques Jᵀ w move the joints too."""
        dq_per_w = np.linalg.solve(M, J_world_tcp.transpose(0, 2, 1)) / self.kp[:, None]
        return np.matmul(J_world_tcp[:, :3, :], dq_per_w)

    def pose_compliance(self, M: np.ndarray, J_world_tcp: np.ndarray) -> np.ndarray:
        """Eq. 8 on the whole pose, J K_Pq⁻¹ M⁻¹ Jᵀ (first order in the joint deviation)."""
        dq_per_w = np.linalg.solve(M, J_world_tcp.transpose(0, 2, 1)) / self.kp[:, None]
        return np.matmul(J_world_tcp, dq_per_w)

    def stiffness_parts(self, M: np.ndarray, J_world_tcp: np.ndarray, wrench: bool) -> np.ndarray:
        """G_j = J_p,:j (M⁻¹ Jᵀ)_j,:, (nv, 3, m): eq. 8 is Σ_j G_j / k_j, each part of rank one."""
        J_load = J_world_tcp if wrench else J_world_tcp[:3]
        MinvJt = np.linalg.solve(M, J_load.T)  # (nv, m)
        return np.einsum("ij,jm->jim", J_world_tcp[:3], MinvJt)


@kernel_cache
def _joint_kernel(nv: int, tracking: bool, stamp: int):
    """τ = M (K_Pq (q* − q) − K_Dq q̇) + h + g for each simulation of ``ids``; with
    ``tracking``, τ = M (q̈* + K_Dq (q̇* − q̇) + K_Pq (q* − q)) + h + g."""

    @jit
    def kernel(ids, M, bias, q, v, q_star, kp, kd, tau, qd_ref, qdd_ref):
        _ = stamp  # keys the disk cache to the inlined routines' sources
        qdd = np.empty(nv)
        for s in ids:
            for j in range(nv):
                if tracking:
                    qdd[j] = (
                        qdd_ref[s, j] + kp[j] * (q_star[s, j] - q[s, j]) + kd[j] * (qd_ref[s, j] - v[s, j])
                    )
                else:
                    qdd[j] = kp[j] * (q_star[s, j] - q[s, j]) - kd[j] * v[s, j]
            for i in range(nv):
                acc = bias[s, i]
                for j in range(nv):
                    acc += M[s, i, j] * qdd[j]
                tau[s, i] = acc

    return kernel
