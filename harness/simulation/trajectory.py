"""A smooth move of every episode from a start to its commanded configuration, as the moving
reference the controllers track (:class:`controllers.base.Reference`).

The move is a minimum-jerk (quintic) interpolation in joint space over a duration T, the same
for every episode of a batch so that they stay in lockstep:

    q*(t) = q₀ + (q₁ − q₀) s(τ),  τ = t / T,  s = 10 τ³ − 15 τ⁴ + 6 τ⁵,

with zero velocity and acceleration at both ends (the peak joint speed is 1.875 |q₁ − q₀| / T).
The task reference is the forward kinematics of the posture reference, computed with the
controller's model, so that the two never disagree: x*(t) = fk(q*(t)), ẋ* = J q̇*,
ẍ* = J q̈* + J̇ q̇*. After T the reference stays at q₁ with zero velocity and acceleration.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from controllers.base import Reference
from harness.robot.kinematics import BatchKinematics
from harness.robot.rigid_body import RigidBodyModel


def minimum_jerk(tau: float) -> tuple[float, float, float]:
    """s(τ), ds/dτ and d²s/dτ² of the quintic from 0 to 1, τ clipped to [0, 1]."""
    t = min(1.0, max(0.0, tau))
    s = t**3 * (10.0 - 15.0 * t + 6.0 * t * t)
    ds = 30.0 * t * t * (1.0 - t) ** 2
    dds = 60.0 * t * (1.0 - t) * (1.0 - 2.0 * t)
    return s, ds, dds


@dataclass
class JointMove:
    """The minimum-jerk move of a batch, and its reference.

    Attributes:
        start: configurations at t = 0 [rad], (n, nv).
        goal: configurations at t ≥ ``duration`` [rad], (n, nv).
        duration: T [s], > 0.
        model: the controller's model, for the task reference.
        reference: the arrays the controllers read, refreshed by :meth:`update`.
    """

    start: np.ndarray
    goal: np.ndarray
    duration: float
    model: RigidBodyModel
    reference: Reference
    _scratch: BatchKinematics = field(init=False, repr=False)
    _done: bool = field(init=False, default=False)

    def __post_init__(self) -> None:
        self._scratch = BatchKinematics.zeros(*self.goal.shape)

    @classmethod
    def between(
        cls, start: np.ndarray, goal: np.ndarray, duration: float, model: RigidBodyModel
    ) -> JointMove:
        """The move from ``start`` to ``goal`` (n, nv) [rad] over ``duration`` [s]."""
        n, nv = goal.shape
        move = cls(start.copy(), goal.copy(), duration, model, Reference.zeros(n, nv))
        move.update(0.0, np.arange(n))
        return move

    def update(self, t: float, ids: np.ndarray) -> None:
        """Refresh the reference at time ``t`` [s] from the start for the simulations ``ids``;
        after the move's end, only once."""
        if self._done:
            return
        s, ds, dds = minimum_jerk(t / self.duration)
        delta = self.goal[ids] - self.start[ids]
        ref = self.reference
        ref.q[ids] = self.start[ids] + delta * s
        ref.qd[ids] = delta * (ds / self.duration)
        ref.qdd[ids] = delta * (dds / self.duration**2)
        kin = self._scratch
        self.model.evaluate(ref.q, ref.qd, kin, ids)
        ref.p_world[ids] = kin.p_world_tcp[ids]
        ref.R_world[ids] = kin.R_world_tcp[ids]
        ref.twist[ids] = kin.twist[ids]
        ref.acc[ids] = np.matmul(kin.J_world_tcp[ids], ref.qdd[ids][:, :, None])[:, :, 0] + kin.Jdot_qdot[ids]
        if t >= self.duration:
            self._done = True
