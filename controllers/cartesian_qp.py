"""The paper's real controller: task-space inverse dynamics as a QP with joint limits (eq. 25).

Each control step solves, per simulation, for the joint acceleration u = q̈ = M⁻¹ (τ − h − g)
(the torque is then τ = M u + h + g):

    minimise  ‖ẍ_d − J̇q̇ − J u‖²  +  ω_reg ‖τ − τ_reg‖²_{M⁻¹}
    subject to  a_lo ≤ u ≤ a_hi,   −τ_max ≤ M u + h + g ≤ τ_max,

with ẍ_d = K_Px (x* ⊖ x) − K_Dx J q̇ (eq. 9) and τ_reg = h + g + M q̈_p − k_d q̇, where
q̈_p = k_p (q* − q) − k_d,p q̇ is ``cartesian_ct``'s null-space posture (zero without posture
gains, and for an arm of six joints or fewer). In u the regularisation reads
ω_reg (u − u_reg)ᵀ M (u − u_reg), u_reg = q̈_p − M⁻¹ k_d q̇, and the Hessian JᵀJ + ω_reg M is
positive definite for any ω_reg > 0.

Choices against eq. 25 as printed:

- The regularisation is weighted by M⁻¹ (the dynamically consistent metric) rather than the
  identity, so that without an active constraint, as ω_reg → 0, the torque tends to exactly
  ``cartesian_ct``'s, M q̈_p + Jᵀ Λ (ẍ_d − J̇q̇ − J q̈_p) + h + g, whose eq. 13 the harness
  validates; with the identity it would tend to the smallest torque meeting the task, whose
  null space drifts otherwise.
- Eq. 25 writes ‖τ − g − k_d q̇‖², which pulls the torque towards g + k_d q̇ and injects energy
  for k_d > 0; it is read here as the damping torque −k_d q̇ (``reg_kd`` ≥ 0).

Constraints, as linear inequalities on u (so on τ):

- velocity limits, exactly over one control period: (−v_max − q̇)/dt ≤ u ≤ (v_max − q̇)/dt;
- position limits by a velocity damper of time constant T (``limit_damper``, default 0.05 s):
  the next step's velocity may not exceed the margin over T, q̇ + dt u ≤ (q_max − q) / T, i.e.
  u ≤ ((q_max − q) / T − q̇) / dt, and likewise below (continuous joints have none). The
  margin then shrinks by at most dt / T per step, so that with MuJoCo's semi-implicit Euler
  step (q ← q + dt q̇_next) a joint reaches its limit without ever passing it (a braking-horizon
  bound q + T q̇ + ½ T² u ≤ q_max would overshoot by 4 % of the approach: it makes the joint a
  spring-damper of damping ratio 1/√2). A force the controller does not know can still press a
  joint past its limit: the plant's stops (``[plant] joint_limits = "stop"``) hold it then;
- torque limits, the URDF's effort limits (87 N·m on the Panda's joints 1-4, 12 N·m on 5-7).

The QP is solved by :func:`harness.numerics.small_qp.solve_qp` (dual active set, warm
started from the previous step's active set) inside one compiled loop over the simulations:
most steps, with no limit near, cost one Cholesky factor. ``benchmarks/qp_cost.py`` compares it
with proxsuite. A QP without solution (limits that contradict each other) marks the simulation
in :attr:`failed`; its torque is then the unconstrained one clipped to the torque limits.

The static compliance is eq. 13's, as for ``cartesian_ct``, when no constraint is active.
"""

from __future__ import annotations

import dataclasses
from typing import ClassVar

import numpy as np

from controllers.base import JOINT, SCALAR, Gain, Reference
from controllers.cartesian_ct import CartesianComputedTorque
from harness.numerics.small_linalg import (
    cholesky,
    cholesky_solve,
    cholesky_solve_columns,
    jit,
    kernel_cache,
    pose_error,
)
from harness.numerics.small_qp import QP_OPTIMAL, solve_qp
from harness.robot.description import JointLimits
from harness.robot.kinematics import BIAS, JDOT_QDOT, MASS_MATRIX, TWIST, BatchKinematics
from harness.robot.kinematics import pose_error as pose_error_numpy

QP_TOLERANCE = 1e-9  # [rad/s² or N·m] largest constraint violation the solver accepts
QP_MAX_ITER = 100


class CartesianQP(CartesianComputedTorque):
    """Task-space inverse dynamics as a QP with joint position, velocity and torque limits.

    It shares ``cartesian_ct``'s gains, posture and compliance (eq. 13, exact when no
    constraint is active); only the control law differs.

    Args:
        n_joints: the robot's joints.
        kp: pose stiffness K_Px [1/s²], (6,) or a scalar.
        kd: pose damping K_Dx [1/s], (6,) or a scalar; critical when None.
        posture_kp: null-space posture stiffness [1/s²], (n_joints,) or a scalar; 0 for none.
        posture_kd: posture damping [1/s]; critical when None.
        omega_reg: regularisation weight ω_reg [1/kg: the task's (m/s²)² per M-weighted
            (kg·m²)·(rad/s²)²], > 0; small, so as not to affect the task.
        reg_kd: regularisation damping k_d [N·m·s/rad], (n_joints,) or a scalar.
        limit_damper: time constant T of the position limits' velocity damper [s], ≥ dt.
        limits: the joints' limits (required to compute torques).
        dt: the control period [s] (likewise).
    """

    name = "cartesian_qp"
    needs = frozenset((TWIST, JDOT_QDOT, MASS_MATRIX, BIAS))
    gains: ClassVar[tuple[Gain, ...]] = (
        # cartesian_ct's, diagonal only: the QP's kernel takes no full gain matrix
        *(dataclasses.replace(g, matrix=False) for g in CartesianComputedTorque.gains),
        Gain("omega_reg", SCALAR, "1/kg", 1e-9, positive=True),
        Gain("reg_kd", JOINT, "N·m·s/rad", 0.0),
        Gain("limit_damper", SCALAR, "s", 0.05, positive=True),
    )
    takes_limits = True
    tracks = False  # its QP holds the pose of reset(); moves are cartesian_ct's
    reduces_to = "cartesian_ct"  # without an active constraint, but for its regularisation's bias
    omega_reg: float
    reg_kd: np.ndarray
    limit_damper: float

    def __init__(
        self,
        n_joints: int,
        *gains: object,
        limits: JointLimits | None = None,
        dt: float | None = None,
        **named: object,
    ) -> None:
        super().__init__(n_joints, *gains, **named)
        if dt is not None and self.limit_damper < dt:
            raise ValueError(
                f"limit_damper must be at least one control period ({dt} s), got {self.limit_damper}"
            )
        self.limits = limits
        self.dt = dt
        self._active = np.zeros((0, n_joints), dtype=np.int64)
        self._n_active = np.zeros((0, 1), dtype=np.int64)
        self.iterations = np.zeros(0, dtype=np.int64)

    def resolved_gains(self) -> dict[str, object]:
        return super().resolved_gains() | {
            "limits": None if self.limits is None else self.limits.resolved(),
        }

    def track(self, reference: Reference | None) -> None:
        if reference is not None:
            raise ValueError("cartesian_qp holds its pose and does not track a moving reference")

    def reset(self, q_star: np.ndarray, kin: BatchKinematics) -> None:
        if self.limits is None or self.dt is None:
            raise ValueError(
                "cartesian_qp needs the robot's joint limits and the control period (limits, dt)"
            )
        super().reset(q_star, kin)
        self._active = np.zeros((len(q_star), self.n_joints), dtype=np.int64)
        self._n_active = np.zeros((len(q_star), 1), dtype=np.int64)
        self.iterations = np.zeros(len(q_star), dtype=np.int64)

    def torque(
        self, kin: BatchKinematics, qpos: np.ndarray, qvel: np.ndarray, ids: np.ndarray | None = None
    ) -> np.ndarray:
        limits = self.limits
        assert limits is not None and self.dt is not None  # checked at reset
        _qp_kernel(self.n_joints)(
            self.rows(ids),
            kin.J_world_tcp,
            kin.twist,
            kin.Jdot_qdot,
            kin.M,
            kin.bias,
            kin.p_world_tcp,
            kin.R_world_tcp,
            self._target.p_world,
            self._target.R_world,
            qpos,
            qvel,
            self.q_star,
            self.kp,
            self.kd,
            self.posture_kp if self.has_null_space else np.zeros(self.n_joints),
            self.posture_kd if self.has_null_space else np.zeros(self.n_joints),
            self.omega_reg,
            self.reg_kd,
            np.asarray(limits.q_lower),
            np.asarray(limits.q_upper),
            np.asarray(limits.velocity),
            np.asarray(limits.effort),
            self.limit_damper,
            self.dt,
            self._active,
            self._n_active,
            self.iterations,
            self.failed,
            self.tau,
        )
        return self.tau


@kernel_cache
def _qp_kernel(nv: int, stamp: int):
    """The QP of :class:`CartesianQP`, set up and solved per simulation, for ``nv`` joints.

    The unconstrained minimum comes first, in the well-conditioned form
    u = u_reg + M⁻¹Jᵀ (J M⁻¹ Jᵀ + ω_reg I)⁻¹ (ẍ_d − J̇q̇ − J u_reg) (the normal equations'
    Hessian JᵀJ + ω_reg M has a condition number of order 1/ω_reg). When it meets every
    constraint, as it does far from the limits, it is the QP's solution; otherwise the active-set
    solver takes over from the previous step's active set.
    """
    m = 4 * nv  # acceleration bounds below and above, torque bounds below and above

    @jit
    def kernel(
        ids, J, twist, jdq, M, bias, p, R, p_target, R_target, q, v, q_star, kp, kd, pkp, pkd, omega,
        reg_kd, q_lower, q_upper, v_max, tau_max, damper, dt, active, n_active, iterations, failed, tau,
    ):  # fmt: skip
        _ = stamp  # keys the disk cache to the inlined routines' sources
        L = np.empty((nv, nv))
        L_inv_diag = np.empty(nv)
        X = np.empty((nv, 6))
        A = np.empty((6, 6))
        A_inv_diag = np.empty(6)
        H = np.empty((nv, nv))
        g = np.empty(nv)
        C = np.zeros((m, nv))
        d = np.empty(m)
        u = np.empty(nv)
        u_reg = np.empty(nv)
        multipliers = np.empty(nv)
        scratch = np.empty((5 * nv + 2, nv))
        e = np.empty(6)
        y = np.empty(6)
        R_err = np.empty((3, 3))
        for i in range(nv):  # the acceleration rows: ±e_i
            C[i, i] = 1.0
            C[nv + i, i] = -1.0
        for s in ids:
            pose_error(p_target[s], R_target[s], p[s], R[s], e, R_err)
            cholesky(M[s], L, L_inv_diag, nv)
            # u_reg = q̈_p − M⁻¹ k_d q̇
            for j in range(nv):
                u_reg[j] = reg_kd[j] * v[s, j]
            cholesky_solve(L, L_inv_diag, u_reg, nv)
            for j in range(nv):
                u_reg[j] = pkp[j] * (q_star[s, j] - q[s, j]) - pkd[j] * v[s, j] - u_reg[j]
            # y = (J M⁻¹ Jᵀ + ω I)⁻¹ (ẍ_d − J̇q̇ − J u_reg), u = u_reg + M⁻¹ Jᵀ y
            for i in range(6):
                acc = kp[i] * e[i] - kd[i] * twist[s, i] - jdq[s, i]
                for j in range(nv):
                    acc -= J[s, i, j] * u_reg[j]
                y[i] = acc
            for i in range(nv):
                for c in range(6):
                    X[i, c] = J[s, c, i]
            cholesky_solve_columns(L, L_inv_diag, X, nv, 6)
            for a in range(6):
                for b in range(a + 1):
                    acc = omega if a == b else 0.0
                    for k in range(nv):
                        acc += J[s, a, k] * X[k, b]
                    A[a, b] = acc
            cholesky(A, A, A_inv_diag, 6)
            cholesky_solve(A, A_inv_diag, y, 6)
            for j in range(nv):
                acc = u_reg[j]
                for c in range(6):
                    acc += X[j, c] * y[c]
                u[j] = acc
            # The constraints C u ≥ d.
            for i in range(nv):
                a_lo = (-v_max[i] - v[s, i]) / dt
                a_hi = (v_max[i] - v[s, i]) / dt
                if np.isfinite(q_upper[i]):
                    a_hi = min(a_hi, ((q_upper[i] - q[s, i]) / damper - v[s, i]) / dt)
                if np.isfinite(q_lower[i]):
                    a_lo = max(a_lo, ((q_lower[i] - q[s, i]) / damper - v[s, i]) / dt)
                d[i] = a_lo
                d[nv + i] = -a_hi
                # M u ≥ −τ_max − (h + g), −M u ≥ −(τ_max − (h + g)): C's rows M and −M, written
                # into C only for the solver (below), read from M for the check
                d[2 * nv + i] = -tau_max[i] - bias[s, i]
                d[3 * nv + i] = -(tau_max[i] - bias[s, i])
            # C u − d ≥ −tol, row by row, each row's sum in the order of C's columns
            feasible = True
            for r in range(2 * nv):
                acc = -d[r]
                for j in range(nv):
                    acc += C[r, j] * u[j]
                if acc < -QP_TOLERANCE:
                    feasible = False
                    break
            for i in range(nv):
                if not feasible:
                    break
                above, below = -d[2 * nv + i], -d[3 * nv + i]
                for j in range(nv):
                    above += M[s, i, j] * u[j]
                    below += -M[s, i, j] * u[j]
                if above < -QP_TOLERANCE or below < -QP_TOLERANCE:
                    feasible = False
            status = QP_OPTIMAL
            if feasible:
                n_active[s, 0] = 0
            else:
                # H = JᵀJ + ω M, g = −(Jᵀ (ẍ_d − J̇q̇) + ω M u_reg)
                for i in range(6):
                    y[i] = kp[i] * e[i] - kd[i] * twist[s, i] - jdq[s, i]
                for i in range(nv):
                    acc = 0.0
                    for k in range(6):
                        acc += J[s, k, i] * y[k]
                    for k in range(nv):
                        acc += omega * M[s, i, k] * u_reg[k]
                    g[i] = -acc
                    for j in range(i + 1):
                        acc = omega * M[s, i, j]
                        for k in range(6):
                            acc += J[s, k, i] * J[s, k, j]
                        H[i, j] = acc
                        H[j, i] = acc
                for i in range(nv):
                    for j in range(nv):
                        C[2 * nv + i, j] = M[s, i, j]
                        C[3 * nv + i, j] = -M[s, i, j]
                unconstrained = u.copy()
                status, count = solve_qp(
                    H, g, C, d, u, active[s], n_active[s], multipliers, scratch, QP_TOLERANCE, QP_MAX_ITER
                )
                iterations[s] += count
                if status != QP_OPTIMAL:
                    failed[s] = True
                    u[:] = unconstrained
            for i in range(nv):
                acc = bias[s, i]
                for j in range(nv):
                    acc += M[s, i, j] * u[j]
                if status != QP_OPTIMAL:
                    acc = min(tau_max[i], max(-tau_max[i], acc))
                tau[s, i] = acc

    return kernel


def qp_problem(
    controller: CartesianQP, kin: BatchKinematics, qpos: np.ndarray, qvel: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The QP of every simulation, in NumPy: min ½ uᵀHu + gᵀu s.t. C u ≥ d (u = q̈).

    The same problem the compiled kernel sets up, written out independently of it, to check
    its solutions and to time other solvers on it (``benchmarks/qp_cost.py``).

    Returns:
        H (n, nv, nv), g (n, nv), C (n, 4 nv, nv), d (n, 4 nv).
    """
    assert controller.limits is not None and controller.dt is not None
    limits, dt, T = controller.limits, controller.dt, controller.limit_damper
    n, nv = qpos.shape
    J, M = kin.J_world_tcp, kin.M
    target = controller.target
    e = pose_error_numpy(target.p_world, target.R_world, kin.p_world_tcp, kin.R_world_tcp)
    b = controller.kp * e - controller.kd * kin.twist - kin.Jdot_qdot
    posture = controller.has_null_space
    qdd_p = (
        (controller.posture_kp * (controller.q_star - qpos) - controller.posture_kd * qvel)
        if posture
        else 0.0 * qpos
    )
    u_reg = qdd_p - np.linalg.solve(M, (controller.reg_kd * qvel)[:, :, None])[:, :, 0]
    Jt = J.transpose(0, 2, 1)
    H = np.matmul(Jt, J) + controller.omega_reg * M
    g = -(
        np.matmul(Jt, b[:, :, None])[:, :, 0]
        + controller.omega_reg * np.matmul(M, u_reg[:, :, None])[:, :, 0]
    )
    v_max, tau_max = np.asarray(limits.velocity), np.asarray(limits.effort)
    lo, hi = np.asarray(limits.q_lower), np.asarray(limits.q_upper)
    with np.errstate(invalid="ignore"):
        a_lo = np.maximum(
            (-v_max - qvel) / dt, np.where(np.isfinite(lo), ((lo - qpos) / T - qvel) / dt, -np.inf)
        )
        a_hi = np.minimum(
            (v_max - qvel) / dt, np.where(np.isfinite(hi), ((hi - qpos) / T - qvel) / dt, np.inf)
        )
    eye = np.broadcast_to(np.eye(nv), (n, nv, nv))
    C = np.concatenate([eye, -eye, M, -M], axis=1)
    d = np.concatenate([a_lo, -a_hi, -tau_max - kin.bias, -(tau_max - kin.bias)], axis=1)
    return H, g, C, d
