"""The exact a-priori prediction of a force step: the rest pose the robot will reach, the
deviation of its tool, and whether that rest is within the joint range and stable.

Everything here is computed from the commanded configuration q*, the controller and the
force, with Pinocchio, before and without any simulation (see
:mod:`harness.prediction.equilibrium` and :mod:`harness.prediction.stability`).
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from controllers import Controller
from harness.prediction.equilibrium import Equilibrium, solve_equilibrium
from harness.prediction.pinocchio_kinematics import PinocchioKinematics
from harness.prediction.stability import linear_stability
from harness.robot.kinematics import rotation_log
from harness.robot.model import Robot


@dataclass(frozen=True)
class ExactPrediction:
    """The exact prediction of a batch of force-step episodes, (k, ...) each.

    Rows that were not predicted (a non-finite q* or force) or whose equilibrium did not
    converge have NaN configurations and deviations, and False flags.

    Attributes:
        q: the predicted rest configuration q̂ [rad], (k, nv).
        dev_world: tool-point deviation fk(q̂) - fk(q*), world frame [m], (k, 3).
        rot_world: tool orientation deviation log(R(q̂) R(q*)ᵀ), a rotation vector in the world
            frame [rad], (k, 3).
        attempted: whether the row was predicted (finite q* and force), (k,).
        converged: whether the equilibrium was found, (k,).
        residual: largest torque residual at q̂ [N·m], (k,); NaN where not converged.
        iterations: Newton steps taken, (k,).
        joint_limit: whether q̂ lies outside the joint range, (k,).
        stable: whether the linearised closed loop at q̂ is asymptotically stable, (k,).
        time_constant: its slowest mode's time constant [s], (k,).
    """

    q: np.ndarray
    dev_world: np.ndarray
    rot_world: np.ndarray
    attempted: np.ndarray
    converged: np.ndarray
    residual: np.ndarray
    iterations: np.ndarray
    joint_limit: np.ndarray
    stable: np.ndarray
    time_constant: np.ndarray


def predict_exact(
    controller: Controller,
    kinematics: PinocchioKinematics,
    q_star: np.ndarray,
    force_world: np.ndarray,
    *,
    dt: float | None,
    chunk: int = 1024,
) -> ExactPrediction:
    """Predict where each episode's robot comes to rest under its force, and its deviation.

    Args:
        controller: the control law with its gains (copied, never modified).
        kinematics: Pinocchio's kinematics of the robot.
        q_star: commanded configurations [rad], (k, nv).
        force_world: force applied to the robot at the tool point, world frame [N], (k, 3);
            or a wrench, force [N] then moment [N·m], (k, 6).
        dt: control step [s] of the loop whose stability is judged (see
            :func:`~harness.prediction.stability.state_matrix`); None for continuous time.
        chunk: episodes solved together, which bounds memory.

    Newton's method from q* may find a rest that is not stable (equation (1) has other
    solutions far from q*); those episodes are solved again by continuation along the branch
    of rests from q*, whose answer is kept when it is stable.
    """
    k, nv = q_star.shape
    out = _unsolved(k, nv)
    out.attempted[:] = np.isfinite(q_star).all(axis=1) & np.isfinite(force_world).all(axis=1)
    robot = kinematics.robot
    rows = np.flatnonzero(out.attempted)
    for start in range(0, len(rows), chunk):
        part = rows[start : start + chunk]
        _fill(
            out, part, solve_equilibrium(controller, kinematics, q_star[part], force_world[part]), robot, dt
        )
        # An unstable rest is not where the robot comes to rest: follow the branch from q*
        # instead, and keep what it finds when that is stable.
        retry = part[out.converged[part] & ~out.stable[part]]
        if len(retry) == 0:
            continue
        first_iterations = out.iterations[retry].copy()
        again = _unsolved(len(retry), nv)
        eq = solve_equilibrium(controller, kinematics, q_star[retry], force_world[retry], continuation=True)
        _fill(again, np.arange(len(retry)), eq, robot, dt)
        better = again.stable
        for name in (f.name for f in fields(ExactPrediction) if f.name != "attempted"):
            getattr(out, name)[retry[better]] = getattr(again, name)[better]
        out.iterations[retry] = first_iterations + again.iterations
    return out


def _unsolved(k: int, nv: int) -> ExactPrediction:
    """A prediction of k rows, none attempted yet."""
    return ExactPrediction(
        q=np.full((k, nv), np.nan),
        dev_world=np.full((k, 3), np.nan),
        rot_world=np.full((k, 3), np.nan),
        attempted=np.zeros(k, dtype=bool),
        converged=np.zeros(k, dtype=bool),
        residual=np.full(k, np.nan),
        iterations=np.zeros(k, dtype=np.int32),
        joint_limit=np.zeros(k, dtype=bool),
        stable=np.zeros(k, dtype=bool),
        time_constant=np.full(k, np.nan),
    )


def _fill(out: ExactPrediction, part: np.ndarray, eq: Equilibrium, robot: Robot, dt: float | None) -> None:
    """Write the equilibria ``eq`` of rows ``part`` into ``out``: the rest, the tool's
    deviation, whether the rest is outside the joint range, and its stability at ``dt``."""
    ok = eq.converged
    out.q[part] = eq.q
    out.converged[part] = ok
    out.residual[part] = eq.residual
    out.iterations[part] = eq.iterations
    out.dev_world[part] = eq.kin.p_world_tcp - eq.kin_star.p_world_tcp
    R_rel = np.matmul(eq.kin.R_world_tcp[ok], eq.kin_star.R_world_tcp[ok].transpose(0, 2, 1))
    out.rot_world[part[ok]] = rotation_log(R_rel)
    with np.errstate(invalid="ignore"):
        outside = ((eq.q < robot.q_lower) | (eq.q > robot.q_upper)) & robot.limited
    out.joint_limit[part] = outside.any(axis=1) & ok
    stability = linear_stability(eq.kin.M, eq.stiffness, eq.damping, dt)
    out.stable[part] = stability.stable & ok
    out.time_constant[part] = stability.time_constant
