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

The linear form, the paper's compliance with the locked joints removed. Linearising (1) at a
configuration q, with K = ∂r/∂q the closed loop's joint stiffness there (the controller's own
law differentiated at q, holding q*, with no wrench) and the lock set fixed, the rest
q* + δq under a force f at the tool point solves

    K_ff δq_f + K_fl δq_l + J_p,fᵀ f = 0,    δq_l = q_lim,l − q*_l,

(J_p,f the position rows of the tool Jacobian restricted to the free joints' columns), so that
the tool moves by δx = J_p,f δq_f + J_p,l δq_l:

    δx = H_L f + G_L δq_l,    H_L = J_p,f (−K_ff)⁻¹ J_p,fᵀ,    G_L = J_p,l + J_p,f (−K_ff)⁻¹ K_fl.

H_L (:func:`locked_compliance`) is the compliance of the robot once its joints are held: how
far a further force moves the tool; G_L δq_l the tool's motion while the locked joints travelled
to their stops, and the other joints with them. Without a locked joint, δx = H f, H the closed
loop's tangent compliance J (−K)⁻¹ Jᵀ: at q* it is eq. 8 for ``joint_ct`` (K = −M K_Pq there),
eq. 13 and eq. 18 for the Cartesian laws. :func:`locked_deviation` evaluates it at q*, where
it is exact to first order in the force and in the locked joints' travel: the paper's a-priori
formula with the limits in it.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from controllers import Controller
from harness.prediction.equilibrium import ClosedLoopStatics, solve_equilibrium
from harness.prediction.exact import ExactPrediction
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
    free_rest: np.ndarray | None = None,
    max_rounds: int | None = None,
) -> LimitedEquilibrium:
    """The rest configurations of a batch of episodes whose joints may stop at their limits.

    Args:
        controller: the control law with its gains (copied, never modified).
        kinematics: Pinocchio's kinematics of the robot (its limits are the robot's).
        q_star: commanded configurations [rad], (k, nv); within the limits.
        wrench_world: wrench applied to the robot at the tool point, world axes: (k, 6) force
            [N] then moment [N·m], or (k, 3) a force [N].
        free_rest: the unconstrained rest q̂ [rad], (k, nv), NaN where there is none, when
            already solved (:func:`~harness.prediction.exact.predict_exact`).
        max_rounds: active-set rounds at most (default: twice the joints, plus one).
    """
    robot = kinematics.robot
    k, nv = q_star.shape
    lower = np.where(robot.limited, robot.q_lower, -np.inf)
    upper = np.where(robot.limited, robot.q_upper, np.inf)
    if free_rest is None:
        free_rest = solve_equilibrium(controller, kinematics, q_star, wrench_world).q
    problem = ClosedLoopStatics(controller, kinematics, q_star, wrench_world)
    q = free_rest.copy()
    converged = np.isfinite(q).all(axis=1)
    # Where the unconstrained rest was not found (it may lie far past a limit, where a law
    # with limits of its own, cartesian_qp's, saturates), start from the linear rest instead.
    seeded = ~converged
    q[seeded] = _linear_rest(problem, np.flatnonzero(seeded), q_star[seeded])
    seeded &= np.isfinite(q).all(axis=1)
    locked = np.zeros((k, nv), dtype=np.int8)
    stop_torque = np.zeros((k, nv))
    rounds = np.zeros(k, dtype=np.int32)
    for _ in range(2 * nv + 1 if max_rounds is None else max_rounds):
        with np.errstate(invalid="ignore"):
            over = (q > upper + LOCK_TOL) & (locked == 0)
            under = (q < lower - LOCK_TOL) & (locked == 0)
        pulling = ((locked > 0) & (stop_torque > 0)) | ((locked < 0) & (stop_torque < 0))
        changing = (converged & (over | under | pulling).any(axis=1)) | seeded
        seeded[:] = False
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


def solve_locked_equilibrium(
    controller: Controller,
    kinematics: PinocchioKinematics,
    q_star: np.ndarray,
    wrench_world: np.ndarray,
    locked: np.ndarray,
    start: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """The rests of (1) with a given lock set ``locked`` (+1 at the upper limit, −1 at the
    lower one, 0 free, (k, nv)), by Newton from configurations ``start`` [rad] (k, nv): the
    rest [rad] (k, nv), NaN where not converged, and whether it converged (k,)."""
    robot = kinematics.robot
    lower = np.where(robot.limited, robot.q_lower, -np.inf)
    upper = np.where(robot.limited, robot.q_upper, np.inf)
    q = np.full_like(start, np.nan)
    converged = np.zeros(len(start), dtype=bool)
    rows = np.flatnonzero(np.isfinite(start).all(axis=1) & np.isfinite(wrench_world).all(axis=1))
    if len(rows):
        problem = ClosedLoopStatics(controller, kinematics, q_star[rows], wrench_world[rows])
        local = np.arange(len(rows))
        rest, ok, _ = _solve_locked(
            problem, local, np.clip(start[rows], lower, upper), locked[rows], lower, upper
        )
        q[rows[ok]] = rest[ok]
        converged[rows] = ok
    return q, converged


def _linear_rest(problem: ClosedLoopStatics, rows: np.ndarray, q_star: np.ndarray) -> np.ndarray:
    """q* + (−K)⁻¹ J(q*)ᵀ w of rows ``rows`` [rad]: the rest to first order; NaN if K is
    singular."""
    out = np.full_like(q_star, np.nan)
    if len(rows) == 0:
        return out
    K = problem.stiffness(rows, q_star)
    load = problem.residual(rows, q_star)  # τ_ctrl(q*) − g(q*) = 0: the wrench's torque Jᵀ w
    with np.errstate(all="ignore"):
        for i in range(len(rows)):
            with contextlib.suppress(np.linalg.LinAlgError):
                out[i] = q_star[i] + np.linalg.solve(-K[i], load[i])
    return out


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


@dataclass(frozen=True)
class LimitAwarePrediction:
    """The a-priori prediction of episodes whose joints may stop at their limits, (k, ...) each.

    Attributes:
        q: the rest configuration [rad], (k, nv); NaN where there is none.
        dev_world: tool-point deviation fk(q) - fk(q*), world frame [m], (k, 3).
        locked: +1 for a joint held at its upper limit, −1 at its lower one, 0 free, (k, nv).
    """

    q: np.ndarray
    dev_world: np.ndarray
    locked: np.ndarray


def predict_with_limits(
    controller: Controller,
    kinematics: PinocchioKinematics,
    q_star: np.ndarray,
    force_world: np.ndarray,
    exact: ExactPrediction,
) -> LimitAwarePrediction:
    """The exact prediction ``exact`` of these episodes, with the rests it puts beyond a joint
    limit, or could not find, replaced by the equilibrium with joints locked at their limits
    (forces [N], (k, 3))."""
    q = exact.q.copy()
    dev = exact.dev_world.copy()
    locked = np.zeros(q.shape, dtype=np.int8)
    rows = np.flatnonzero(exact.attempted & (exact.joint_limit | ~exact.converged))
    if len(rows):
        limited = solve_limited_equilibrium(
            controller, kinematics, q_star[rows], force_world[rows], free_rest=exact.q[rows]
        )
        q[rows] = limited.q
        locked[rows] = limited.locked
        dev[rows] = kinematics.at_rest(limited.q).p_world_tcp - kinematics.at_rest(q_star[rows]).p_world_tcp
    return LimitAwarePrediction(q=q, dev_world=dev, locked=locked)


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
    H = np.full((len(q), 3, 3), np.nan)
    for row, K, J_p in _loop_matrices(controller, kinematics, q_star, q):
        free = locked[row] == 0
        Jf = J_p[:, free]
        with np.errstate(all="ignore"), contextlib.suppress(np.linalg.LinAlgError):
            H[row] = Jf @ np.linalg.solve(-K[np.ix_(free, free)], Jf.T)
    return H


def locked_deviation(
    controller: Controller,
    kinematics: PinocchioKinematics,
    q_star: np.ndarray,
    locked: np.ndarray,
    lock_at: np.ndarray,
    force_world: np.ndarray,
) -> np.ndarray:
    """δx = H_L f + G_L δq_l [m], (k, 3), at q* [rad] (k, nv): the linear deviation of the
    tool under forces f [N] (k, 3) with the joints ``locked`` (k, nv, nonzero = locked) held at
    their values in ``lock_at`` [rad] (k, nv; their limits), δq_l = lock_at_l − q*_l.

    Rows with a non-finite configuration or force give NaN.
    """
    dev = np.full((len(q_star), 3), np.nan)
    for row, K, J_p in _loop_matrices(controller, kinematics, q_star, q_star):
        free = locked[row] == 0
        travel = np.where(free, 0.0, lock_at[row] - q_star[row])
        # K_ff δq_f = −(J_p,fᵀ f + K_fl δq_l): the locked columns of K carry the travel.
        rhs = -(J_p[:, free].T @ force_world[row] + K[free] @ travel)
        step = travel.copy()
        with np.errstate(all="ignore"), contextlib.suppress(np.linalg.LinAlgError):
            step[free] = np.linalg.solve(K[np.ix_(free, free)], rhs)
            dev[row] = J_p @ step
    return dev


def _loop_matrices(
    controller: Controller, kinematics: PinocchioKinematics, q_star: np.ndarray, q: np.ndarray
) -> Iterator[tuple[int, np.ndarray, np.ndarray]]:
    """(row, K [N·m/rad] (nv, nv), J_p [m/rad] (3, nv)) at q of each row with a finite q and q*:
    the loop's joint stiffness holding q* with no wrench, and the tool's position Jacobian."""
    rows = np.flatnonzero(np.isfinite(q).all(axis=1) & np.isfinite(q_star).all(axis=1))
    if len(rows) == 0:
        return
    problem = ClosedLoopStatics(controller, kinematics, q_star[rows], np.zeros((len(rows), 3)))
    local = np.arange(len(rows))
    K = problem.stiffness(local, q[rows])
    problem.residual(local, q[rows])  # the kinematics at q
    J_p = problem.kin.J_world_tcp[:, :3, :]
    for i, row in enumerate(rows):
        yield int(row), K[i], J_p[i]
