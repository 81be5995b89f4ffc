"""The static deviation when joints end at their limits: the equilibrium with locked joints.

A force can push a joint against its limit, where a stop (``[plant] joint_limits = "stop"``)
or the controller (``cartesian_qp``'s position bounds) holds it. The robot then rests at

    r_f(q) = [τ_ctrl(q, 0) - g(q) + J(q)ᵀ w]_f = 0    on the free joints f,
    q_l = q_lim,l                                      on the locked joints l,            (1)

and the stop supplies the torque λ_l = -[τ_ctrl - g + Jᵀ w]_l that holds each locked joint:
λ ≤ 0 at an upper limit (the stop pushes the joint down), λ ≥ 0 at a lower one. Equation (1)
is the exact equilibrium of :mod:`harness.prediction.equilibrium` with the locked joints'
coordinates fixed and their constraint torques as extra unknowns; its Newton iteration solves
the square system F(q) = [r_f(q); q_l − q_lim,l] of Jacobian [K_f,:; I_l,:].

Which joints lock is found by an active set, from the unconstrained rest q̂ (nothing locked):
the joints q̂ puts beyond a limit lock at it; (1) is solved again; a locked joint whose stop
would have to pull (λ of the wrong sign) is released, a free one that passes its limit locks;
until the set holds.

The linear form (:func:`locked_compliance`), the paper's compliance with the locked joints
removed: linearising (1) at a configuration q with the lock set fixed, K_ff δq_f + J_p,fᵀ f = 0
(δq_l = 0; K = ∂r/∂q the closed loop's joint stiffness, the controller's own law
differentiated at q with no wrench), so that the tool moves by
δx = J_p,f δq_f = H_L f with

    H_L = J_p,f (−K_ff)⁻¹ J_p,fᵀ,

J_p,f the position rows of the tool Jacobian restricted to the free joints' columns. Without
locked joints it is the closed loop's tangent compliance: at q* with no force, J (−K)⁻¹ Jᵀ is
eq. 8 for ``joint_ct`` (K = −M K_Pq there) and eq. 13 and eq. 18 for the Cartesian laws; it is
exact to first order in the force, not beyond.
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass

import numpy as np

from controllers import Controller
from harness.prediction.equilibrium import ClosedLoopStatics, solve_equilibrium
from harness.prediction.newton import solve_newton
from harness.prediction.pinocchio_kinematics import PinocchioKinematics

LOCK_TOL = 1e-9  # [rad]: a joint this far beyond its limit, or no further, is at it
RESIDUAL_TOL = 1e-9  # [N·m], as the unlocked equilibrium's
STEP_TOL = 1e-12  # [rad]
MAX_ITER = 30


@dataclass(frozen=True)
class LimitedEquilibrium:
    """Rest configurations with joints at their limits, (k, ...) each.

    Attributes:
        q: the rest configuration [rad], (k, nv); NaN where not converged.
        converged: whether the equilibrium and its lock set were found, (k,).
        locked: +1 for a joint held at its upper limit, −1 at its lower one, 0 free, (k, nv).
        stop_torque: the torque λ each stop exerts on its joint [N·m], (k, nv); 0 on free
            joints, NaN where not converged.
        rounds: active-set rounds taken, (k,).
    """

    q: np.ndarray
    converged: np.ndarray
    locked: np.ndarray
    stop_torque: np.ndarray
    rounds: np.ndarray


def solve_limited_equilibrium(
    controller: Controller,
    kinematics: PinocchioKinematics,
    q_star: np.ndarray,
    wrench_world: np.ndarray,
    *,
    max_rounds: int | None = None,
) -> LimitedEquilibrium:
    """The rest configurations of a batch of episodes whose joints may stop at their limits.

    Args:
        controller: the control law with its gains (copied, never modified).
        kinematics: Pinocchio's kinematics of the robot (its limits are the robot's).
        q_star: commanded configurations [rad], (k, nv); within the limits.
        wrench_world: wrench applied to the robot at the tool point, world axes: (k, 6) force
            [N] then moment [N·m], or (k, 3) a force [N].
        max_rounds: active-set rounds at most (default: twice the joints, plus one).
    """
    robot = kinematics.robot
    k, nv = q_star.shape
    lower = np.where(robot.limited, robot.q_lower, -np.inf)
    upper = np.where(robot.limited, robot.q_upper, np.inf)
    free_rest = solve_equilibrium(controller, kinematics, q_star, wrench_world)
    problem = ClosedLoopStatics(controller, kinematics, q_star, wrench_world)
    q = free_rest.q.copy()
    converged = free_rest.converged.copy()
    locked = np.zeros((k, nv), dtype=np.int8)
    stop_torque = np.zeros((k, nv))
    rounds = np.zeros(k, dtype=np.int32)
    for _ in range(2 * nv + 1 if max_rounds is None else max_rounds):
        with np.errstate(invalid="ignore"):
            over = (q > upper + LOCK_TOL) & (locked == 0)
            under = (q < lower - LOCK_TOL) & (locked == 0)
        pulling = ((locked > 0) & (stop_torque > 0)) | ((locked < 0) & (stop_torque < 0))
        changing = converged & (over | under | pulling).any(axis=1)
        rows = np.flatnonzero(changing)
        if len(rows) == 0:
            break
        locked[rows] = np.where(over[rows], 1, np.where(under[rows], -1, locked[rows]))
        locked[rows] = np.where(pulling[rows], 0, locked[rows])
        rounds[rows] += 1
        start = np.clip(q[rows], lower, upper)
        result = _solve_locked(problem, rows, start, locked[rows], lower, upper)
        q[rows] = result[0]
        converged[rows] = result[1]
        stop_torque[rows] = result[2]
    else:  # the lock set never settled
        still = converged & (
            (q > upper + LOCK_TOL) | (q < lower - LOCK_TOL) | (locked * stop_torque > 0)
        ).any(axis=1)
        converged[still] = False
    q[~converged] = np.nan
    stop_torque[~converged] = np.nan
    return LimitedEquilibrium(q=q, converged=converged, locked=locked, stop_torque=stop_torque, rounds=rounds)


def _solve_locked(
    problem: ClosedLoopStatics,
    rows: np.ndarray,
    start: np.ndarray,
    locked: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Newton on (1) for rows ``rows`` with their lock sets: (q, converged, λ)."""
    at = np.where(locked > 0, upper, np.where(locked < 0, lower, 0.0))
    held = locked != 0

    def residual(local: np.ndarray, q: np.ndarray) -> np.ndarray:
        r = problem.residual(rows[local], q)
        return np.where(held[local], q - at[local], r)

    def jacobian(local: np.ndarray, q: np.ndarray) -> np.ndarray:
        K = problem.stiffness(rows[local], q)
        identity = np.broadcast_to(np.eye(q.shape[1]), K.shape)
        return np.where(held[local][:, :, None], identity, K)

    result = solve_newton(residual, jacobian, start, tol=RESIDUAL_TOL, step_tol=STEP_TOL, max_iter=MAX_ITER)
    q = result.x
    stop = np.zeros_like(q)
    done = np.flatnonzero(result.converged)
    if len(done):
        r = problem.residual(rows[done], q[done])
        stop[done] = np.where(held[done], -r, 0.0)
    return q, result.converged, stop


def locked_compliance(
    controller: Controller,
    kinematics: PinocchioKinematics,
    q_star: np.ndarray,
    q: np.ndarray,
    locked: np.ndarray,
) -> np.ndarray:
    """H_L [m/N], (k, 3, 3): the compliance at configurations q [rad] (k, nv) of the loop
    holding q* (k, nv), with the joints ``locked`` (k, nv, nonzero = locked) fixed.

    Rows with a non-finite configuration give NaN.
    """
    k = len(q)
    H = np.full((k, 3, 3), np.nan)
    rows = np.flatnonzero(np.isfinite(q).all(axis=1) & np.isfinite(q_star).all(axis=1))
    if len(rows) == 0:
        return H
    problem = ClosedLoopStatics(controller, kinematics, q_star[rows], np.zeros((len(rows), 3)))
    local = np.arange(len(rows))
    K = problem.stiffness(local, q[rows])
    problem.residual(local, q[rows])  # the kinematics at q
    J_p = problem.kin.J_world_tcp[:, :3, :]
    for i, row in enumerate(rows):
        free = locked[row] == 0
        Jf = J_p[i][:, free]
        with np.errstate(all="ignore"), contextlib.suppress(np.linalg.LinAlgError):
            H[row] = Jf @ np.linalg.solve(-K[i][np.ix_(free, free)], Jf.T)
    return H
