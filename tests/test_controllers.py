"""Static deviation laws of the paper's three controllers, in simulation, against Pinocchio.

Each test simulates a few force-step episodes in lockstep and checks a physical property
of the static phase: no force gives no deviation; eq. 18, eq. 13 and eq. 7 hold at the
configuration where the robot settles; eq. 8's error is of second order in the force.
"""

from __future__ import annotations

import numpy as np
import pytest

from controllers import CartesianComputedTorque, JacobianTranspose, JointComputedTorque
from harness.prediction.linear import predict_deviation
from harness.simulation.episodes import simulate_episodes
from harness.simulation.lockstep import Status, Timeline
from tests.conftest import random_configurations

# Well-conditioned configurations: the usual "ready" pose and two others inside the limits.
READY = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])
CONFIGS = np.array([READY, [0.5, 0.2, -0.3, -1.8, 0.4, 2.0, -0.5], [-0.8, -0.3, 0.6, -2.2, -0.5, 1.4, 1.2]])
TIMELINE = Timeline.from_seconds(
    0.001, hold=0.05, force=2.0, release=0.05, record_rate_hz=50, settle_window=0.1
)


def _controllers():
    return [
        JointComputedTorque(7, [500.0] * 7),
        CartesianComputedTorque(7, [500.0] * 6, posture_kp=[100.0] * 7),
        JacobianTranspose(7, [2000.0] * 3 + [200.0] * 3),
    ]


def _simulate(model, controller, q, force, timeline=TIMELINE, settle_tol=1e-8):
    return simulate_episodes(
        model, controller, q, force, timeline, settle_tol=settle_tol, max_joint_speed=20.0
    )


def _axis_forces(magnitude):
    """One episode per configuration and axis: (configs x 3) rows."""
    q = np.repeat(CONFIGS, 3, axis=0)
    force = np.tile(np.eye(3) * magnitude, (len(CONFIGS), 1))
    return q, force


@pytest.mark.parametrize("controller", _controllers(), ids=lambda c: c.name)
def test_no_force_means_no_deviation(mj_model, controller):
    """Holding q* with no external force, the tool does not move (gravity is compensated
    exactly, the models being the same)."""
    timeline = Timeline.from_seconds(0.001, 0.05, 0.3, 0.05, 50, 0.1)
    q = CONFIGS
    result = _simulate(mj_model, controller, q, np.zeros((len(q), 3)), timeline)
    assert (result.status == Status.ok).all()
    assert np.abs(result.trace_dev).max() < 1e-12
    np.testing.assert_allclose(result.q_final, q, atol=1e-12)


def test_jacobian_transpose_static_deviation_is_inverse_stiffness_times_force(mj_model):
    """Eq. 18: once settled, the tool deviation is K_Px⁻¹ f, whatever the configuration."""
    controller = JacobianTranspose(7, [2000.0, 2000.0, 2000.0, 200.0, 200.0, 200.0])
    q, force = _axis_forces(20.0)
    result = _simulate(mj_model, controller, q, force)
    ok = result.status == Status.ok
    assert ok.sum() >= 6
    np.testing.assert_allclose(result.dev_sim[ok], force[ok] / 2000.0, atol=1e-8)


def test_cartesian_deviation_matches_eq13_at_the_final_configuration(mj_model, pin_dynamics):
    """Eq. 13 evaluated with Pinocchio at the configuration where the robot settled gives the
    simulated deviation to well under a micrometre; at q* (a priori) it does not."""
    controller = CartesianComputedTorque(7, [500.0] * 6, posture_kp=[100.0] * 7)
    q, force = _axis_forces(-20.0)
    result = _simulate(mj_model, controller, q, force)
    ok = result.status == Status.ok
    assert ok.sum() >= 6
    online = predict_deviation(controller, pin_dynamics, result.q_final[ok], force[ok])
    apriori = predict_deviation(controller, pin_dynamics, q[ok], force[ok])
    assert np.abs(online - result.dev_sim[ok]).max() < 1e-9
    assert np.abs(apriori - result.dev_sim[ok]).max() > 1e-5
    assert np.linalg.norm(result.dev_sim[ok], axis=1).min() > 5e-3  # a few mm to a few cm


def test_joint_ct_joint_deviation_is_eq7_and_eq8_error_is_second_order(mj_model, pin_dynamics):
    """Eq. 7 holds exactly in joint space at the final configuration: q - q* = K⁻¹M⁻¹Jᵀf.
    Eq. 8 maps it to the tool linearly; its error comes from the curvature of the forward
    kinematics, so halving the force divides it by about four."""
    controller = JointComputedTorque(7, [500.0] * 7)
    errors = []
    for magnitude in (20.0, 10.0):
        q, force = _axis_forces(magnitude)
        result = _simulate(mj_model, controller, q, force)
        assert (result.status == Status.ok).all()
        M, J = pin_dynamics.mass_and_jacobian(result.q_final)
        dq = np.linalg.solve(M, np.matmul(J[:, :3].transpose(0, 2, 1), force[:, :, None]))[:, :, 0] / 500.0
        np.testing.assert_allclose(result.q_final - q, dq, atol=1e-9)
        online = predict_deviation(controller, pin_dynamics, result.q_final, force)
        errors.append(np.linalg.norm(online - result.dev_sim, axis=1))
    ratio = np.median(errors[0] / errors[1])
    assert 3.0 < ratio < 5.0


@pytest.mark.parametrize("controller", _controllers()[:2], ids=lambda c: c.name)
def test_compliance_is_symmetric_positive_definite(mj_model, pin_dynamics, rng, controller):
    """Section III: away from singularities H is a symmetric positive-definite compliance."""
    q = random_configurations(mj_model, rng, 20)
    H = controller.compliance(*pin_dynamics.mass_and_jacobian(q))
    np.testing.assert_allclose(H, H.transpose(0, 2, 1), atol=1e-12)
    assert (np.linalg.eigvalsh(H) > 0).all()


def test_diverging_episode_is_recorded_and_the_others_run_on(mj_model):
    """An episode whose gains make explicit integration blow up is marked unstable, with no
    static data, and the simulation returns normally instead of raising."""
    timeline = Timeline.from_seconds(0.001, 0.05, 0.3, 0.05, 50, 0.1)
    wild = JointComputedTorque(7, [4e7] * 7)  # kd = 2√kp ≈ 1.3e4 1/s: kd·dt ≫ 2
    result = _simulate(mj_model, wild, CONFIGS[:1], np.array([[20.0, 0, 0]]), timeline, settle_tol=1e-3)
    assert result.status[0] == Status.unstable
    assert np.isnan(result.dev_sim[0]).all()


def test_same_inputs_give_bit_identical_episodes(mj_model):
    """Determinism: simulating the same episodes twice (the second time on the reused,
    reset batch) gives bit-identical traces and static results."""
    controller = CartesianComputedTorque(7, [500.0] * 6, posture_kp=[100.0] * 7)
    q, force = _axis_forces(20.0)
    timeline = Timeline.from_seconds(0.001, 0.05, 0.3, 0.05, 50, 0.1)
    first = _simulate(mj_model, controller, q, force, timeline, settle_tol=1.0)
    second = _simulate(mj_model, controller, q, force, timeline, settle_tol=1.0)
    for name in ("status", "q_final", "dev_sim", "trace_dev", "trace_q", "settle_spread"):
        np.testing.assert_array_equal(getattr(first, name), getattr(second, name), err_msg=name)


def test_predictions_do_not_depend_on_the_chunk_size(mj_model, pin_dynamics, rng):
    """Predictions are computed a chunk of configurations at a time to bound memory; the chunk
    size changes nothing, and a non-finite configuration gives NaN in its row only."""
    controller = CartesianComputedTorque(7, [500.0] * 6)
    q = random_configurations(mj_model, rng, 9)
    q[4] = np.nan
    force = rng.normal(size=(9, 3))
    whole = predict_deviation(controller, pin_dynamics, q, force)
    chunked = predict_deviation(controller, pin_dynamics, q, force, chunk=2)
    np.testing.assert_array_equal(whole, chunked)
    assert np.isnan(whole[4]).all() and np.isfinite(np.delete(whole, 4, axis=0)).all()
