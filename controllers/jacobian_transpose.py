"""Quasi-static Jacobian-transpose control with gravity compensation (eq. 14-15), eq. 18.

Control law, holding the tool pose x* = fk(q*):

    f_d = K_Px (x* ⊖ x) - K_Dx J q̇                      (eq. 14, a spring-damper at the tool)
    τ_n = K_n (q* - q) - D_n q̇                          (a posture spring-damper)
    τ   = Jᵀ f_d + g + P τ_n,  P = I - Jᵀ (J Jᵀ)⁻¹ J      (eq. 15, plus the posture in null(J))

Following a moving reference (:meth:`Controller.track`), the spring-dampers pull towards x*(t)
and q*(t) and damp the velocity errors: f_d = K_Px (x* ⊖ x) + K_Dx (ẋ* − J q̇), τ_n = K_n (q* − q)
+ D_n (q̇* − q̇); the law being quasi-static, it has no acceleration feed-forward.

P is the orthogonal projector onto the null space of J, whose range is orthogonal to that of
Jᵀ: at rest both parts of Jᵀ (K_Px e + f) + P K_n (q* - q) = 0 vanish on their own, hence
e = -K_Px⁻¹ f and the tool deviation is ε̂ = K_Px⁻¹ f (eq. 18) whatever the posture gains.
Without the posture the redundant degree of freedom has no stiffness: the force sets it
drifting, and the apparent mass, hence the task dynamics, drift with it. An arm of six joints
or fewer has no null space (P = 0): the posture is not computed and its gains are ignored.
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np

from controllers.base import JOINT, NO_VECTORS, TASK, TASK_DIM, Controller, Gain, ToolPoseTarget
from controllers.cartesian_ct import row_parts
from harness.numerics.small_linalg import cholesky, cholesky_solve, jit, kernel_cache, pose_error
from harness.robot.kinematics import GRAVITY, MASS_MATRIX, TWIST, BatchKinematics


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
    needs = frozenset((TWIST, GRAVITY, MASS_MATRIX))
    step_needs = frozenset((TWIST, GRAVITY))
    gains: ClassVar[tuple[Gain, ...]] = (
        Gain("kp", TASK, "N/m, N·m/rad", positive=True, stiffness=True),
        Gain("kd", TASK, "N·s/m, N·m·s/rad", None, computed="critical: 2 Λ^½ (Λ^-½ K Λ^-½)^½ Λ^½ at q*"),
        Gain("posture_kp", JOINT, "N·m/rad", 10.0),
        Gain("posture_kd", JOINT, "N·m·s/rad", 10.0),
    )
    kp: np.ndarray
    kd: np.ndarray | None
    posture_kp: np.ndarray
    posture_kd: np.ndarray

    def __init__(self, n_joints: int, *gains: object, **named: object) -> None:
        super().__init__(n_joints, *gains, **named)
        self.has_null_space = n_joints > TASK_DIM
        self._D = np.zeros((0, 6, 6))
        self._target = ToolPoseTarget(np.zeros((0, 3)), np.zeros((0, 3, 3)))

    def reset(self, q_star: np.ndarray, kin: BatchKinematics) -> None:
        super().reset(q_star, kin)
        self._target = ToolPoseTarget.hold(kin)
        if self.kd is None:
            J = kin.J_world_tcp
            A = np.matmul(J, np.linalg.solve(kin.M, J.transpose(0, 2, 1)))  # Λ⁻¹
            self._D = critical_damping_matrix(A, self.kp)
        else:
            self._D = np.broadcast_to(np.diag(self.kd), (len(q_star), 6, 6)).copy()

    def torque(
        self, kin: BatchKinematics, qpos: np.ndarray, qvel: np.ndarray, ids: np.ndarray | None = None
    ) -> np.ndarray:
        ref = self._reference
        _jacobian_transpose_kernel(self.n_joints, ref is not None)(
            self.rows(ids),
            kin.J_world_tcp,
            kin.twist,
            kin.gravity,
            kin.p_world_tcp,
            kin.R_world_tcp,
            self._target.p_world if ref is None else ref.p_world,
            self._target.R_world if ref is None else ref.R_world,
            qpos,
            qvel,
            self.q_star if ref is None else ref.q,
            self.kp,
            self._D,
            self.posture_kp,
            self.posture_kd,
            self.tau,
            NO_VECTORS if ref is None else ref.twist,
            NO_VECTORS if ref is None else ref.qd,
        )
        return self.tau

    def compliance(self, M: np.ndarray, J_world_tcp: np.ndarray) -> np.ndarray:
        H = np.diag(1.0 / self.kp[:3])
        return np.broadcast_to(H, (len(M), 3, 3)).copy()

    def wrench_compliance(self, M: np.ndarray, J_world_tcp: np.ndarray) -> np.ndarray:
        """The position rows of eq. 18 on the whole wrench, [K_p⁻¹ 0]: with a 6-D task at rest,
        K e = -w coordinate by coordinate, so a torque does not move the tool point."""
        H = np.zeros((3, 6))
        H[:, :3] = np.diag(1.0 / self.kp[:3])
        return np.broadcast_to(H, (len(M), 3, 6)).copy()

    def pose_compliance(self, M: np.ndarray, J_world_tcp: np.ndarray) -> np.ndarray:
        """Eq. 18 on the whole pose, K_Px⁻¹: at rest K (x* ⊖ x) = −w coordinate by coordinate."""
        return np.broadcast_to(np.diag(1.0 / self.kp), (len(M), 6, 6)).copy()

    def stiffness_parts(self, M: np.ndarray, J_world_tcp: np.ndarray, wrench: bool) -> np.ndarray:
        """Eq. 18 is diag(1/k) [I 0]: part i is e_i e_iᵀ for the translational gains, zero for
        the rotational ones."""
        return row_parts(np.eye(3, 6 if wrench else 3))


# An eigenvalue of Λ⁻¹ = J M⁻¹ Jᵀ at most this fraction of its largest is zero: a direction the
# tool cannot move in (a singular J), left undamped (its task force never reaches the joints).
SINGULAR_RTOL = 1e-12


def critical_damping_matrix(inverse_apparent_mass: np.ndarray, kp: np.ndarray) -> np.ndarray:
    """D = 2 Λ^½ (Λ^-½ K Λ^-½)^½ Λ^½ [N·s/m, N·m·s/rad], (n, 6, 6), for K = diag(kp) and Λ⁻¹
    = A = J M⁻¹ Jᵀ (n, 6, 6): every mode of Λ ẍ + D ẋ + K x = 0 critically damped.

    Written with A's own square roots, D = 2 A^-½ (A^½ K A^½)^½ A^-½, from one ``eigh`` of the
    symmetric A and one of the symmetric A^½ K A^½ (orthogonal eigenvectors: no conditioning
    to depend on, no inverse of Λ's square root). At a singular J, A^-½ is the pseudo-inverse
    square root: the directions the tool cannot move in get no damping, which they need not,
    since J q̇ has no component there and Jᵀ D J q̇ none of D's either."""
    A = 0.5 * (inverse_apparent_mass + inverse_apparent_mass.transpose(0, 2, 1))
    a, U = np.linalg.eigh(A)
    moving = a > SINGULAR_RTOL * a[:, -1:]
    root = np.sqrt(np.where(moving, a, 0.0))
    inverse_root = np.where(moving, 1.0 / np.where(moving, root, 1.0), 0.0)
    A_half = np.matmul(U * root[:, None, :], U.transpose(0, 2, 1))
    A_minus_half = np.matmul(U * inverse_root[:, None, :], U.transpose(0, 2, 1))
    S = np.matmul(A_half * kp[None, None, :], A_half)  # A^½ K A^½, symmetric positive semi-definite
    s, V = np.linalg.eigh(0.5 * (S + S.transpose(0, 2, 1)))
    S_half = np.matmul(V * np.sqrt(np.clip(s, 0.0, None))[:, None, :], V.transpose(0, 2, 1))
    D = 2.0 * np.matmul(np.matmul(A_minus_half, S_half), A_minus_half)
    return 0.5 * (D + D.transpose(0, 2, 1))


@kernel_cache
def _jacobian_transpose_kernel(nv: int, tracking: bool, stamp: int):
    """The control law of :class:`JacobianTranspose` for an arm of ``nv`` joints.

    Per simulation: f_d = K_Px (x* ⊖ x) − D J q̇; with a null space, τ_n = K_n (q* − q) − D_n q̇
    and y = (J Jᵀ)⁻¹ J τ_n by Cholesky, so that P τ_n = τ_n − Jᵀ y; τ = Jᵀ (f_d − y) + g + τ_n.
    With ``tracking``, the velocity errors ẋ* − J q̇ and q̇* − q̇ replace −J q̇ and −q̇.
    """
    null_space = nv > TASK_DIM

    @jit
    def kernel(
        ids, J, twist, gravity, p, R, p_target, R_target, q, v, q_star, kp, D, pkp, pkd, tau,
        twist_ref, qd_ref,
    ):  # fmt: skip
        _ = stamp  # keys the disk cache to the inlined routines' sources
        G = np.empty((6, 6))
        G_inv_diag = np.empty(6)
        e = np.empty(6)
        f = np.empty(6)
        y = np.empty(6)
        R_err = np.empty((3, 3))
        tau_n = np.zeros(nv)
        for s in ids:
            pose_error(p_target[s], R_target[s], p[s], R[s], e, R_err)
            for i in range(6):
                acc = kp[i] * e[i]
                for k in range(6):
                    if tracking:
                        acc += D[s, i, k] * (twist_ref[s, k] - twist[s, k])
                    else:
                        acc -= D[s, i, k] * twist[s, k]
                f[i] = acc
            if null_space:
                for j in range(nv):
                    if tracking:
                        tau_n[j] = pkp[j] * (q_star[s, j] - q[s, j]) + pkd[j] * (qd_ref[s, j] - v[s, j])
                    else:
                        tau_n[j] = pkp[j] * (q_star[s, j] - q[s, j]) - pkd[j] * v[s, j]
                for i in range(6):
                    acc = 0.0
                    for j in range(nv):
                        acc += J[s, i, j] * tau_n[j]
                    y[i] = acc
                    for b in range(i + 1):
                        acc = 0.0
                        for k in range(nv):
                            acc += J[s, i, k] * J[s, b, k]
                        G[i, b] = acc
                cholesky(G, G, G_inv_diag, 6)  # in place: J Jᵀ = G Gᵀ
                cholesky_solve(G, G_inv_diag, y, 6)
                for i in range(6):
                    f[i] -= y[i]
            for j in range(nv):
                acc = gravity[s, j] + tau_n[j]
                for i in range(6):
                    acc += J[s, i, j] * f[i]
                tau[s, j] = acc

    return kernel
