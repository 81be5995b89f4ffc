"""Joints at their limits: stops that hold them, and the prediction that knows it (the
equilibrium with locked joints, and the compliance with the locked joints removed)."""

from __future__ import annotations

import numpy as np
import pytest

from controllers import CartesianComputedTorque, JointComputedTorque
from controllers.cartesian_qp import CartesianQP
from harness.prediction.dynamics import PinocchioDynamics
from harness.prediction.equilibrium import ClosedLoopStatics
from harness.prediction.exact import predict_exact
from harness.prediction.limits import (
    locked_compliance,
    locked_deviation,
    predict_with_limits,
    solve_limited_equilibrium,
    solve_locked_equilibrium,
)
from harness.prediction.newton import solve_newton
from harness.prediction.pinocchio_kinematics import PinocchioKinematics
from harness.simulation.episodes import simulate_episodes
from harness.simulation.lockstep import Status, Timeline

# Joint 4 (the elbow) 15 mrad below its upper limit: a downward push on the tool bends it
# up to the stop; the other forces leave it free.
Q = np.array([0.3, -0.4, 0.2, -0.085, 0.1, 1.6, 0.8])
FORCES = np.array([[0.0, 0.0, -20.0], [0.0, 0.0, 20.0], [20.0, 0.0, 0.0]])
TIMELINE = Timeline.from_seconds(0.001, 0.2, 2.0, 0.05, 100, 0.1, force_max=6.0)


@pytest.fixture(scope="module")
def kinematics(panda):
    return PinocchioKinematics(panda)


@pytest.mark.parametrize("name", ["joint_ct", "cartesian_ct", "cartesian_qp"])
def test_a_joint_pushed_against_its_stop_rests_where_the_locked_equilibrium_says(panda, kinematics, name):
    """With the plant's stops on, the push that would bend the elbow past its limit leaves it
    at the stop; the equilibrium with that joint locked, solved before any simulation, gives
    the settled configuration to 10⁻⁸ rad, and the stop's torque pushes down (λ < 0 at an
    upper limit). The free episodes are the unlocked equilibrium's. The QP's own position
    bound is part of its law: at the stop, which the joint passes by nanoradians, the bound asks
    for a small acceleration back (the margin over T dt) that the prediction, with the joint
    exactly at its limit, does not see; it moves the other joints by 10⁻⁷ rad."""
    controller = {
        "joint_ct": JointComputedTorque(7, 500.0),
        "cartesian_ct": CartesianComputedTorque(7, 500.0),
        "cartesian_qp": CartesianQP(7, 500.0, limits=panda.joint_limits(), dt=0.001),
    }[name]
    q = np.repeat(Q[None], len(FORCES), axis=0)
    result = simulate_episodes(
        panda.mujoco_model(0.001, stops=True),
        controller,
        q,
        FORCES,
        TIMELINE,
        settle_tol=1e-8,
        max_joint_speed=20.0,
        stops=True,
    )
    assert (result.status == Status.ok).all()
    predicted = solve_limited_equilibrium(controller, kinematics, q, FORCES)
    assert predicted.converged.all()
    np.testing.assert_array_equal(predicted.locked[:, 3], [1, 0, 0])
    assert (predicted.locked[:, [0, 1, 2, 4, 5, 6]] == 0).all()
    assert predicted.stop_torque[0, 3] < 0
    np.testing.assert_allclose(result.q_final[0, 3], panda.q_upper[3], atol=1e-6)  # held at the stop
    np.testing.assert_allclose(predicted.q, result.q_final, atol=1e-6 if name == "cartesian_qp" else 1e-8)


def test_the_locked_compliance_is_eq8_without_locks_and_the_locked_equilibrium_to_first_order(
    panda, kinematics
):
    """Without a locked joint, J (−K)⁻¹ Jᵀ at q* is eq. 8 for joint_ct (K = −M K_Pq there);
    with joint 4 locked, H_L f is the locked equilibrium's deviation under a small force to
    first order: the difference shrinks as the force's square."""
    controller = JointComputedTorque(7, 500.0)
    q = Q[None]
    free = np.zeros((1, 7), dtype=np.int8)
    H = locked_compliance(controller, kinematics, q, q, free)
    M, J = PinocchioDynamics(panda).mass_and_jacobian(q)
    np.testing.assert_allclose(H, controller.compliance(M, J), rtol=1e-5, atol=1e-9)
    locked = free.copy()
    locked[0, 3] = 1
    H_L = locked_compliance(controller, kinematics, q, q, locked)
    assert np.abs(H_L - H).max() > 1e-6  # locking the elbow changes the compliance
    # The locked equilibrium at q* itself (joint 4 held where it is) under two small forces.
    errors = []
    for size in (0.2, 0.1):
        f = np.array([[size, -size, size]])
        rest = _locked_at_q_star(controller, kinematics, q, f, joint=3)
        dev = _tool(kinematics, rest) - _tool(kinematics, q)
        errors.append(np.abs(dev - (H_L[0] @ f[0])).max())
    assert 3.0 < errors[0] / errors[1] < 5.0


def test_the_linear_form_carries_the_locked_joints_travel_to_first_order(panda, kinematics):
    """A joint driven δ away from q* and held there (a stop at q*_4 + δ) moves the other joints
    and the tool; with no force, H_L f + G_L δq_l is G_L δ, the locked equilibrium's deviation
    to first order in δ: the difference shrinks as δ's square. With δ = 0 it is H_L f."""
    controller = CartesianComputedTorque(7, 500.0)
    q_star = Q[None]
    locked = np.zeros((1, 7), dtype=np.int8)
    locked[0, 3] = 1
    f = np.array([[3.0, -2.0, 1.0]])
    np.testing.assert_allclose(
        locked_deviation(controller, kinematics, q_star, locked, q_star, f)[0],
        locked_compliance(controller, kinematics, q_star, q_star, locked)[0] @ f[0],
        rtol=1e-12,
        atol=1e-15,
    )
    errors = []
    for delta in (2e-3, 1e-3):
        rest = _locked_at_q_star(controller, kinematics, q_star, np.zeros((1, 3)), joint=3, offset=delta)
        dev = _tool(kinematics, rest) - _tool(kinematics, q_star)
        lock_at = q_star + delta * (locked != 0)
        linear = locked_deviation(controller, kinematics, q_star, locked, lock_at, 0 * f)
        assert np.linalg.norm(dev) > 1e-4 * delta  # the travel moves the tool
        errors.append(np.abs(dev - linear[0]).max())
    assert 3.0 < errors[0] / errors[1] < 5.0


def test_the_online_prediction_with_the_measured_lock_set_is_the_a_priori_one(panda, kinematics):
    """Solving the locked equilibrium from the simulated rest with the lock set it shows gives
    the rest the a-priori active set finds from q* alone; where the unconstrained rest is
    inside the range the limit-aware prediction is the exact one."""
    controller = JointComputedTorque(7, 500.0)
    q = np.repeat(Q[None], len(FORCES), axis=0)
    exact = predict_exact(controller, kinematics, q, FORCES, dt=0.001)
    apriori = predict_with_limits(controller, kinematics, q, FORCES, exact)
    np.testing.assert_array_equal(apriori.locked[:, 3], [1, 0, 0])
    np.testing.assert_array_equal(apriori.dev_world[1:], exact.dev_world[1:])
    start = apriori.q + 1e-3  # a rest near, not at, the a-priori one
    online, converged = solve_locked_equilibrium(controller, kinematics, q, FORCES, apriori.locked, start)
    assert converged.all()
    np.testing.assert_allclose(online, apriori.q, atol=1e-10)


def _locked_at_q_star(controller, kinematics, q, f, joint, offset=0.0):
    """The rest with ``joint`` fixed at its commanded value plus ``offset``: the robot's limit
    moved there."""
    problem = ClosedLoopStatics(controller, kinematics, q, f)
    held = np.zeros(q.shape[1], dtype=bool)
    held[joint] = True
    target = q.copy()
    target[:, joint] += offset

    def residual(rows, x):
        return np.where(held, x - target[rows], problem.residual(rows, x))

    def jacobian(rows, x):
        return np.where(held[None, :, None], np.eye(q.shape[1])[None], problem.stiffness(rows, x))

    result = solve_newton(residual, jacobian, q.copy(), tol=1e-12, step_tol=1e-14, max_iter=30)
    assert result.converged.all()
    return result.x


def _tool(kinematics, q):
    return kinematics.at_rest(q).p_world_tcp[0]
