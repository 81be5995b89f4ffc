"""The Franka examples' joint impedance, τ = K (q* − q) − D q̇ + c(q, q̇) + g(q), as a plugin.

With gravity compensated at the measured q, the rest under a tool force f satisfies
K (q − q*) = J(q)ᵀ f exactly; ``gravity_at_target`` compensates g(q*) instead, which adds the
gravity stiffness ∂g/∂q to K. The harness computes its compliance from this torque.
"""

from __future__ import annotations

import numpy as np

from controllers import JOINT, Controller, Flag, Gain
from harness.robot.kinematics import BIAS, GRAVITY, BatchKinematics

# franka_ros / franka_ros2 joint-impedance examples: K [N·m/rad], D [N·m·s/rad].
FRANKA_STIFFNESS = (600.0, 600.0, 600.0, 600.0, 250.0, 150.0, 50.0)
FRANKA_DAMPING = (30.0, 30.0, 30.0, 30.0, 10.0, 10.0, 5.0)


class JointImpedance(Controller):
    """Joint springs and dampers about q*, gravity and Coriolis compensated (plain NumPy)."""

    gains = (
        Gain("stiffness", JOINT, "N·m/rad", FRANKA_STIFFNESS, positive=True, stiffness=True),
        Gain("damping", JOINT, "N·m·s/rad", FRANKA_DAMPING),
    )
    flags = (Flag("gravity_at_target", False, "compensate g(q*) instead of g(q)"),)
    needs = frozenset((BIAS, GRAVITY))  # h + g, and g alone
    stiffness: np.ndarray  # set by Controller from the declarations above
    damping: np.ndarray
    gravity_at_target: bool

    def reset(self, q_star: np.ndarray, kin: BatchKinematics) -> None:
        super().reset(q_star, kin)
        self.gravity_star = kin.gravity.copy()  # g(q*) [N·m], (n, nv)

    def torque(
        self, kin: BatchKinematics, qpos: np.ndarray, qvel: np.ndarray, ids: np.ndarray | None = None
    ) -> np.ndarray:
        rows = self.rows(ids)
        tau = self.stiffness * (self.q_star[rows] - qpos[rows]) - self.damping * qvel[rows]
        tau += kin.bias[rows]  # c(q, q̇) + g(q)
        if self.gravity_at_target:
            tau += self.gravity_star[rows] - kin.gravity[rows]
        self.tau[rows] = tau
        return self.tau
