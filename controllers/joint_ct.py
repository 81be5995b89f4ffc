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

from collections.abc import Mapping, Sequence
from types import MappingProxyType
from typing import ClassVar

import numpy as np

from controllers.base import JOINT, NO_VECTORS, Controller, critical_damping, gain_vector
from harness.robot.kinematics import BIAS, MASS_MATRIX, BatchKinematics
from harness.simulation.small_linalg import jit, kernel_cache


class JointComputedTorque(Controller):
    """Joint-space computed-torque controller.

    Args:
        n_joints: the robot's joints.
        kp: joint stiffness K_Pq [1/s²], (n_joints,) or a scalar.
        kd: joint damping K_Dq [1/s], (n_joints,) or a scalar; critical (2√kp) when None.
    """

    name = "joint_ct"
    needs = frozenset((MASS_MATRIX, BIAS))
    gains: ClassVar[Mapping[str, str]] = MappingProxyType({"kp": JOINT, "kd": JOINT})

    def __init__(
        self, n_joints: int, kp: float | Sequence[float], kd: float | Sequence[float] | None = None
    ) -> None:
        super().__init__(n_joints)
        self.kp = gain_vector(kp, n_joints, "kp")
        self.kd = critical_damping(self.kp) if kd is None else gain_vector(kd, n_joints, "kd")

    def resolved_gains(self) -> dict[str, object]:
        return {"kp": self.kp.tolist(), "kd": self.kd.tolist()}

    def reset(self, q_star: np.ndarray, kin: BatchKinematics) -> None:
        self._start(q_star)

    def torque(
        self, kin: BatchKinematics, qpos: np.ndarray, qvel: np.ndarray, ids: np.ndarray | None = None
    ) -> np.ndarray:
        ref = self._reference
        if ref is None:
            _joint_kernel(self.n_joints, False)(
                self._rows(ids), kin.M, kin.bias, qpos, qvel, self._q_star, self.kp, self.kd, self._tau,
                NO_VECTORS, NO_VECTORS,
            )  # fmt: skip
        else:
            _joint_kernel(self.n_joints, True)(
                self._rows(ids),
                kin.M,
                kin.bias,
                qpos,
                qvel,
                ref.q,
                self.kp,
                self.kd,
                self._tau,
                ref.qd,
                ref.qdd,
            )
        return self._tau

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
