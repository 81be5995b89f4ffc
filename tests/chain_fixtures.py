"""What the N-arm tests share: today's two-arm scene as an N-arm scene, and the three Pandas."""

from __future__ import annotations

import numpy as np

from harness.robot.description import RobotDescription
from harness.robot.scene import SceneArm, SceneDescription, SharedObject, WeldParameters, ring_of_arms
from harness.robot.two_arms import TwoArmDescription

# The three-arm scene of docs/n-arms.md (and benchmarks/three_arms.py).
PLATE = SharedObject(mass_kg=0.5, size_m=(0.34, 0.34, 0.06), hook_m=(0.0, 0.0, -0.05))
THREE_PANDAS = ring_of_arms(
    [RobotDescription.shipped("panda")] * 3, PLATE, base_radius_m=0.725, grasp_radius_m=0.15
)
LOAD = np.array([0.0, 0.0, -2.0 * 9.81, 0.0, 0.0, 0.0])  # [N; N·m]: the paper's 2 kg


def scene_of(description: TwoArmDescription) -> SceneDescription:
    """The N-arm description of a two-arm scene: the same arms, base poses, grasps, object and
    welds."""
    g = description.interface
    return SceneDescription(
        arms=(
            SceneArm(description.arm_description(0), g.tcp_1),
            SceneArm(description.arm_description(1), g.tcp_2),
        ),
        shared_object=SharedObject(g.mass_kg, g.size_m, g.hook_m),
        weld=WeldParameters(description.weld.solref, description.weld.solimp),
    )


def neutral(robot) -> np.ndarray:
    """The middle of a robot's joint ranges (the paper's q0) [rad]."""
    return np.where(robot.limited, 0.5 * (robot.q_lower + robot.q_upper), 0.0)
