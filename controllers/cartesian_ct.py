"""Cartesian computed torque / task-space inverse dynamics (paper eq. 9-11), prediction eq. 13.

Control law, holding the tool pose x* = fk(q*) (ẍ* = ẋ* = 0), with a null-space posture task:

    ẍ_d = K_Px (x* ⊖ x) - K_Dx J q̇                       (6-D pose task, eq. 9)
    q̈_p = k_p (q* - q) - k_d q̇                           (posture)
    q̈_d = q̈_p + M⁻¹Jᵀ Λ (ẍ_d - J̇q̇ - J q̈_p),  Λ = (J M⁻¹ Jᵀ)⁻¹
    τ   = M q̈_d + h + g

Following a moving reference (:meth:`Controller.track`: x*(t), ẋ*(t), ẍ*(t) and the posture
q*(t), q̇*(t), q̈*(t)), the task and the posture take their feed-forward and velocity errors:
ẍ_d = ẍ* + K_Px (x* ⊖ x) + K_Dx (ẋ* − J q̇), q̈_p = q̈* + k_p (q* − q) + k_d (q̇* − q̇).

The posture acceleration is projected into the dynamically consistent null space of the task,
so that the task sees ë = J M⁻¹ Jᵀ f - K_Dx ė - K_Px e (eq. 12) and the static deviation is
eq. 13, ε̂ = K_Px⁻¹ J M⁻¹ Jᵀ f, exactly at the configuration where the robot settles. Without
the posture task the null space drifts under the force and most episodes end on a joint limit.

An arm of six joints or fewer has no null space left by the 6-D task: M⁻¹Jᵀ Λ J = I, the
posture term cancels exactly, and the law is plain task-space inverse dynamics. The posture is
then not computed at all (it would only add round-off), and its gains are ignored.

K_Px is diagonal as a rule (six gains); it may also be a full 6 × 6 matrix, as the gains of an
arm that compensates another's loss of stiffness (eq. 23) are. Eq. 13 holds as it is:
ε̂ = K_Px⁻¹ J M⁻¹ Jᵀ f, the task error obeying ë + K_Dx ė + K_Px e = J M⁻¹ Jᵀ f.
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np

from controllers.base import (
    JOINT,
    NO_VECTORS,
    TASK,
    TASK_DIM,
    Controller,
    Gain,
    ToolPoseTarget,
    critical_damping,
    critical_damping_full,
)
from harness.numerics.small_linalg import (
    cholesky,
    cholesky_solve,
    cholesky_solve_columns,
    jit,
    kernel_cache,
    pose_error,
)
from harness.robot.kinematics import BIAS, JDOT_QDOT, MASS_MATRIX, TWIST, BatchKinematics


class CartesianComputedTorque(Controller):
    """Task-space inverse-dynamics controller with a null-space posture task.

    Args:
        n_joints: the robot's joints.
        kp: pose stiffness K_Px [1/s²], (6,) or a scalar: translation x, y, z, then rotation;
            or a full (6, 6) matrix (row i: the task acceleration of coordinate i per unit
            error of each coordinate), whose eigenvalues must be real and positive; or one
            such matrix per simulation, (n, 6, 6), in the order of the batch.
        kd: pose damping K_Dx [1/s], (6,) or a scalar, or (6, 6) or (n, 6, 6) with a full
            ``kp``; critical when None: 2√kp, or with a full ``kp`` its principal square root
            2 K_Px^½, so that every mode of ë + K_Dx ė + K_Px e = 0 is critically damped (for
            per-simulation gains, computed when the batch starts).
        posture_kp: posture stiffness [1/s²], (n_joints,) or a scalar.
        posture_kd: posture damping [1/s], (n_joints,) or a scalar; critical when None.
    """

    name = "cartesian_ct"
    needs = frozenset((TWIST, JDOT_QDOT, MASS_MATRIX, BIAS))
    gains: ClassVar[tuple[Gain, ...]] = (
        Gain("kp", TASK, "1/s²", positive=True, stiffness=True, matrix=True),
        Gain("kd", TASK, "1/s", None, computed="critical: 2 K_Px^½ per simulation", matrix=True),
        Gain("posture_kp", JOINT, "1/s²", 100.0),
        Gain("posture_kd", JOINT, "1/s", None, computed="critical: 2√posture_kp"),
    )
    kp: np.ndarray
    kd: np.ndarray | None
    posture_kp: np.ndarray
    posture_kd: np.ndarray

    def __init__(self, n_joints: int, *gains: object, **named: object) -> None:
        super().__init__(n_joints, *gains, **named)
        self.full_gains = self.kp.ndim >= 2
        if self.full_gains and self.kd is not None and self.kd.ndim < 2:
            raise ValueError(f"with a full kp, kd is a full matrix too, got shape {self.kd.shape}")
        if not self.full_gains and self.kd is not None and self.kd.ndim >= 2:
            raise ValueError(f"with a diagonal kp, kd is diagonal too, got shape {self.kd.shape}")
        if self.kd is None and self.kp.ndim == 1:
            self.kd = critical_damping(self.kp)
        elif self.kd is None and self.kp.ndim == 2:
            self.kd = critical_damping_full(self.kp)
        # per-simulation kp without kd: critical damping computed by reset, for its batch
        self._gain_rows = (np.zeros((0, 6, 6)), np.zeros((0, 6, 6)))
        if self.posture_kd is None:
            self.posture_kd = critical_damping(self.posture_kp)
        self.has_null_space = n_joints > TASK_DIM
        self._target = ToolPoseTarget(np.zeros((0, 3)), np.zeros((0, 3, 3)))

    def reset(self, q_star: np.ndarray, kin: BatchKinematics) -> None:
        super().reset(q_star, kin)
        self._target = ToolPoseTarget.hold(kin)
        if self.full_gains:
            n = len(q_star)
            if self.kp.ndim == 3 and len(self.kp) != n:
                raise ValueError(f"{len(self.kp)} gain matrices for a batch of {n} simulations")
            kd = critical_damping_full(self.kp) if self.kd is None else self.kd
            self._gain_rows = (np.broadcast_to(self.kp, (n, 6, 6)), np.broadcast_to(kd, (n, 6, 6)))

    def torque(
        self, kin: BatchKinematics, qpos: np.ndarray, qvel: np.ndarray, ids: np.ndarray | None = None
    ) -> np.ndarray:
        ref = self._reference
        if self.full_gains and ref is not None:
            raise ValueError("with full gain matrices the Cartesian controller holds its pose only")
        kernel = _cartesian_kernel_full_gains(self.n_joints) if self.full_gains else None
        (kernel or _cartesian_kernel(self.n_joints, ref is not None))(
            self.rows(ids),
            kin.J_world_tcp,
            kin.twist,
            kin.Jdot_qdot,
            kin.M,
            kin.bias,
            kin.p_world_tcp,
            kin.R_world_tcp,
            self._target.p_world if ref is None else ref.p_world,
            self._target.R_world if ref is None else ref.R_world,
            qpos,
            qvel,
            self.q_star if ref is None else ref.q,
            *(self._gain_rows if self.full_gains else (self.kp, self.kd)),
            self.posture_kp,
            self.posture_kd,
            self.tau,
            NO_VECTORS if ref is None else ref.twist,
            NO_VECTORS if ref is None else ref.acc,
            NO_VECTORS if ref is None else ref.qd,
            NO_VECTORS if ref is None else ref.qdd,
        )
        return self.tau

    def compliance(self, M: np.ndarray, J_world_tcp: np.ndarray) -> np.ndarray:
        if self.full_gains:
            return self.pose_compliance(M, J_world_tcp)[:, :3, :3]
        J = J_world_tcp[:, :3, :]
        A = np.matmul(J, np.linalg.solve(M, J.transpose(0, 2, 1)))  # J M⁻¹ Jᵀ, position block
        return A / self.kp[:3, None]

    def wrench_compliance(self, M: np.ndarray, J_world_tcp: np.ndarray) -> np.ndarray:
        """The position rows of eq. 13 on the whole wrench, (K_Px⁻¹ J M⁻¹ Jᵀ)_{1:3, :}: the
        6-D task couples a tool torque into the position through Λ⁻¹."""
        if self.full_gains:
            return self.pose_compliance(M, J_world_tcp)[:, :3, :]
        J = J_world_tcp
        A = np.matmul(J[:, :3, :], np.linalg.solve(M, J.transpose(0, 2, 1)))  # (J M⁻¹ Jᵀ)_{1:3, :}
        return A / self.kp[:3, None]

    def pose_compliance(self, M: np.ndarray, J_world_tcp: np.ndarray) -> np.ndarray:
        """Eq. 13 on the whole pose and wrench, K_Px⁻¹ Λ⁻¹ = K_Px⁻¹ J M⁻¹ Jᵀ; its inverse, the
        tool's 6-D stiffness, is Λ K_Px (eq. 22's term for this arm). With one gain matrix per
        simulation, row i of ``M`` and ``J_world_tcp`` goes with gain matrix i."""
        J = J_world_tcp
        A = np.matmul(J, np.linalg.solve(M, J.transpose(0, 2, 1)))  # Λ⁻¹ = J M⁻¹ Jᵀ
        if self.full_gains:
            return np.linalg.solve(np.broadcast_to(self.kp, A.shape), A)
        return A / self.kp[:, None]

    def stiffness_parts(self, M: np.ndarray, J_world_tcp: np.ndarray, wrench: bool) -> np.ndarray | None:
        """Eq. 13 is diag(1/k) A, A = (J M⁻¹ Jᵀ)_{1:3, :}: part i is row i of A alone, for the
        three translational gains; the rotational ones move no tool point (zero parts). None
        with full gain matrices."""
        if self.full_gains:
            return None
        unit = type(self)(self.n_joints, kp=[1.0] * TASK_DIM)
        compliance = unit.wrench_compliance if wrench else unit.compliance
        return row_parts(compliance(M[None], J_world_tcp[None])[0])


def row_parts(A: np.ndarray) -> np.ndarray:
    """The parts G_i = e_i A_i, (6, 3, m), of a compliance diag(1/k_1..3) A (3, m) over six task
    gains, the rotational three with zero parts."""
    G = np.zeros((TASK_DIM, 3, A.shape[1]))
    G[np.arange(3), np.arange(3)] = A
    return G


@kernel_cache
def _cartesian_kernel(nv: int, tracking: bool, stamp: int):
    """The control law of :class:`CartesianComputedTorque` for an arm of ``nv`` joints.

    Per simulation: q̈_p = k_p (q* − q) − k_d q̇ (kept only with a null space); the task
    acceleration right-hand side b = ẍ_d − J̇q̇ − J q̈_p with ẍ_d = K_Px (x* ⊖ x) − K_Dx J q̇;
    X = M⁻¹ Jᵀ and Λ⁻¹ = J X by Cholesky; y = Λ b; τ = M q̈_p + Jᵀ y + h + g (since
    M q̈_d = M q̈_p + M M⁻¹ Jᵀ y). With ``tracking``, q̈_p = q̈* + k_p (q* − q) + k_d (q̇* − q̇)
    and ẍ_d = ẍ* + K_Px (x* ⊖ x) + K_Dx (ẋ* − J q̇), the reference's arrays read.
    """
    return _build_cartesian_kernel(nv, stamp, full_gains=False, tracking=tracking)


@kernel_cache
def _cartesian_kernel_full_gains(nv: int, stamp: int):
    """:func:`_cartesian_kernel` with full 6 × 6 matrices K_Px and K_Dx, one per simulation,
    holding its pose."""
    return _build_cartesian_kernel(nv, stamp, full_gains=True, tracking=False)


def _build_cartesian_kernel(nv: int, stamp: int, full_gains: bool, tracking: bool):
    """The kernel of :func:`_cartesian_kernel`; ``full_gains`` and ``tracking`` are constants
    of the compiled code, so the diagonal holding law compiles to exactly what it was."""
    null_space = nv > TASK_DIM

    @jit
    def kernel(
        ids, J, twist, jdq, M, bias, p, R, p_target, R_target, q, v, q_star, kp, kd, pkp, pkd, tau,
        twist_ref, acc_ref, qd_ref, qdd_ref,
    ):  # fmt: skip
        _ = stamp  # keys the disk cache to the inlined routines' sources
        L = np.empty((nv, nv))
        L_inv_diag = np.empty(nv)
        X = np.empty((nv, 6))
        A = np.empty((6, 6))
        A_inv_diag = np.empty(6)
        e = np.empty(6)
        y = np.empty(6)
        R_err = np.empty((3, 3))
        qdd = np.zeros(nv)
        for s in ids:
            pose_error(p_target[s], R_target[s], p[s], R[s], e, R_err)
            if null_space:
                for j in range(nv):
                    if tracking:
                        qdd[j] = (
                            qdd_ref[s, j]
                            + pkp[j] * (q_star[s, j] - q[s, j])
                            + pkd[j] * (qd_ref[s, j] - v[s, j])
                        )
                    else:
                        qdd[j] = pkp[j] * (q_star[s, j] - q[s, j]) - pkd[j] * v[s, j]
            for i in range(6):
                if full_gains:
                    acc = -jdq[s, i]
                    for k in range(6):
                        acc += kp[s, i, k] * e[k] - kd[s, i, k] * twist[s, k]
                elif tracking:
                    acc = acc_ref[s, i] + kp[i] * e[i] + kd[i] * (twist_ref[s, i] - twist[s, i]) - jdq[s, i]
                else:
                    acc = kp[i] * e[i] - kd[i] * twist[s, i] - jdq[s, i]
                if null_space:
                    for j in range(nv):
                        acc -= J[s, i, j] * qdd[j]
                y[i] = acc
            cholesky(M[s], L, L_inv_diag, nv)
            for i in range(nv):
                for c in range(6):
                    X[i, c] = J[s, c, i]
            cholesky_solve_columns(L, L_inv_diag, X, nv, 6)
            for a in range(6):
                for b in range(a + 1):
                    acc = 0.0
                    for k in range(nv):
                        acc += J[s, a, k] * X[k, b]
                    A[a, b] = acc
            cholesky(A, A, A_inv_diag, 6)  # in place: Λ⁻¹ = A Aᵀ
            cholesky_solve(A, A_inv_diag, y, 6)
            for j in range(nv):
                acc = bias[s, j]
                for i in range(6):
                    acc += J[s, i, j] * y[i]
                if null_space:
                    for k in range(nv):
                        acc += M[s, j, k] * qdd[k]
                tau[s, j] = acc

    return kernel
