"""Inverse kinematics of one arm's tool pose, with Pinocchio: where a closed chain puts each arm.

Newton's method on the tool pose error e = (p* − p; log(R* Rᵀ)) in world axes (the same error
the Cartesian controllers servo), with a small damping (Levenberg-Marquardt) for the steps far
from the solution, and a pull towards a preferred configuration in the null space of the task,
so that a redundant arm's solution is the one nearest that configuration: each step is

    δq = Jᵀ (J Jᵀ + λ² I)⁻¹ e + (I − J⁺ J) k (q_pref − q).

The pull shrinks the null-space distance to ``q_pref`` by the factor (1 − k) per step without
moving the tool to first order, so both converge; the result is deterministic: the same target
and starting point give the same configuration on every machine.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio

from harness.robot.model import Robot

DAMPING = 1e-6  # λ [m or rad]: regularises steps near singular configurations
NULL_SPACE_GAIN = 0.5  # k: share of the distance to the preferred configuration removed per step
TOLERANCE = 1e-12  # [m and rad]: the largest pose error and null-space step at convergence
MAX_STEP = 0.5  # [rad]: longest joint step, so that far targets are approached, not jumped to


@dataclass(frozen=True)
class IKSolution:
    """Where IK ended.

    Attributes:
        q: the configuration [rad], (nv,).
        error: the norm of the remaining pose error (position [m] and rotation [rad] as one
            vector).
        converged: whether the error fell below the tolerance.
        iterations: Newton steps taken.
    """

    q: np.ndarray
    error: float
    converged: bool
    iterations: int


def solve_ik(
    robot: Robot,
    T_world_target: pinocchio.SE3,
    q_start: np.ndarray,
    q_preferred: np.ndarray | None = None,
    *,
    max_iterations: int = 500,
) -> IKSolution:
    """A configuration that puts ``robot``'s tool frame at ``T_world_target``.

    Args:
        robot: the arm.
        T_world_target: the tool pose wanted.
        q_start: where the iterations start [rad], (nv,).
        q_preferred: the configuration the null-space pull tends to [rad], (nv,);
            ``q_start`` when None.
        max_iterations: Newton steps at most.
    """
    model, data = robot.pin_model, robot.pin_model.createData()
    frame = robot.tcp_frame_id
    q = np.array(q_start, dtype=float)
    preferred = q.copy() if q_preferred is None else np.asarray(q_preferred, dtype=float)
    nv = len(q)
    error = np.inf
    for iteration in range(1, max_iterations + 1):
        qp = robot.pin_configuration(q)
        pinocchio.framesForwardKinematics(model, data, qp)
        T = data.oMf[frame]
        e = np.concatenate(
            (
                T_world_target.translation - T.translation,
                pinocchio.log3(T_world_target.rotation @ T.rotation.T),
            )
        )
        J = pinocchio.computeFrameJacobian(model, data, qp, frame, pinocchio.LOCAL_WORLD_ALIGNED)
        JJt = J @ J.T
        task = J.T @ np.linalg.solve(JJt + DAMPING**2 * np.eye(6), e)
        null = np.eye(nv) - J.T @ np.linalg.solve(JJt, J)
        pull = null @ (NULL_SPACE_GAIN * (preferred - q))
        error = float(np.linalg.norm(e))
        if error < TOLERANCE and np.linalg.norm(pull) < TOLERANCE:
            return IKSolution(q=q, error=error, converged=True, iterations=iteration)
        step = task + pull
        longest = np.abs(step).max()
        if longest > MAX_STEP:
            step *= MAX_STEP / longest
        q = q + step
    return IKSolution(q=q, error=error, converged=False, iterations=max_iterations)
