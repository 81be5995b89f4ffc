"""A six-joint arm (the UR5) under the Cartesian controllers: the 6-D task leaves no null
space, so the posture task has nothing to act on, and the static laws still hold."""

from __future__ import annotations

import numpy as np
import pytest

from controllers import CartesianComputedTorque, JacobianTranspose
from harness.prediction.dynamics import PinocchioDynamics
from harness.prediction.linear import predict_deviation
from harness.robot.description import RobotDescription
from harness.robot.kinematics import kinematics_at, pose_error
from harness.robot.model import load_robot
from harness.simulation.episodes import simulate_episodes
from harness.simulation.lockstep import Status, Timeline

# Elbow bent, wrist away from its singularity (wrist 2 far from 0 and ±π).
UR5_CONFIGS = np.array([[0.3, -1.2, 1.6, -1.9, -1.4, 0.5], [-0.6, -1.8, 1.2, -0.9, 1.3, -0.4]])


@pytest.fixture(scope="module")
def ur5():
    return load_robot(RobotDescription.shipped("ur5"))


def test_cartesian_ct_is_plain_task_space_inverse_dynamics(ur5, rng):
    """With a square, invertible J the law is τ = M J⁻¹ (ẍ_d − J̇q̇) + h + g, whatever the
    posture gains: they are ignored."""
    model = ur5.mujoco_model(0.001)
    q_star = UR5_CONFIGS
    kin_star = kinematics_at(model, q_star, np.zeros_like(q_star))
    q = q_star + rng.normal(scale=0.02, size=q_star.shape)
    v = rng.normal(scale=0.1, size=q_star.shape)
    kin = kinematics_at(model, q, v)
    torques = []
    for posture_kp in (100.0, 0.0, 5000.0):
        controller = CartesianComputedTorque(6, 500.0, posture_kp=posture_kp)
        assert not controller.has_null_space
        controller.reset(q_star, kin_star)
        torques.append(controller.torque(kin, q, v))
    np.testing.assert_array_equal(torques[0], torques[1])
    np.testing.assert_array_equal(torques[0], torques[2])
    e = pose_error(kin_star.p_world_tcp, kin_star.R_world_tcp, kin.p_world_tcp, kin.R_world_tcp)
    xdd = 500.0 * e - 2 * np.sqrt(500.0) * kin.twist - kin.Jdot_qdot
    qdd = np.linalg.solve(kin.J_world_tcp, xdd[:, :, None])
    expected = np.matmul(kin.M, qdd)[:, :, 0] + kin.bias
    np.testing.assert_allclose(torques[0], expected, rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize(
    "controller",
    [CartesianComputedTorque(6, 500.0), JacobianTranspose(6, [2000.0] * 3 + [200.0] * 3)],
    ids=lambda c: c.name,
)
def test_static_deviation_matches_the_prediction_at_the_settled_configuration(ur5, controller):
    """Eq. 13 (cartesian_ct) and eq. 18 (jacobian_transpose) hold at the settled configuration
    of a six-joint arm to well under a nanometre."""
    timeline = Timeline.from_seconds(
        0.001, hold=0.05, force=2.0, release=0.05, record_rate_hz=50, settle_window=0.1
    )
    q = np.repeat(UR5_CONFIGS, 3, axis=0)
    force = np.tile(np.eye(3) * 20.0, (len(UR5_CONFIGS), 1))
    result = simulate_episodes(
        ur5.mujoco_model(0.001), controller, q, force, timeline, settle_tol=1e-8, max_joint_speed=20.0
    )
    assert (result.status == Status.ok).all()
    online = predict_deviation(controller, PinocchioDynamics(ur5), result.q_final, force)
    assert np.abs(online - result.dev_sim).max() < 1e-9
    assert np.linalg.norm(result.dev_sim, axis=1).min() > 1e-3  # millimetres, not round-off
