"""The exact a-priori prediction: the controlled robot's static equilibrium, solved with each
controller's own law on Pinocchio's kinematics, checked against physics and the simulation.

Every test states a property: the two kinematics sources agree; the analytic and numerical
derivatives agree; the first Newton step is the paper's linear prediction; the paper's laws
hold exactly at the solved rest; the simulation settles where the solver says; near
singularities, joint limits and beyond reach the solver reports what it found as data.
"""

from __future__ import annotations

import numpy as np
import pytest

from controllers import CartesianComputedTorque, Controller, JacobianTranspose, JointComputedTorque
from harness.prediction.equilibrium import RESIDUAL_TOL, ClosedLoopStatics, solve_equilibrium
from harness.prediction.exact import predict_exact
from harness.prediction.linear import predict_deviation
from harness.prediction.newton import solve_newton
from harness.prediction.pinocchio_kinematics import PinocchioKinematics
from harness.prediction.stability import linear_stability
from harness.robot.kinematics import kinematics_at
from harness.simulation.episodes import simulate_episodes
from harness.simulation.lockstep import Status, Timeline
from tests.conftest import random_configurations

READY = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])
CONFIGS = np.array([READY, [0.5, 0.2, -0.3, -1.8, 0.4, 2.0, -0.5], [-0.8, -0.3, 0.6, -2.2, -0.5, 1.4, 1.2]])
# Inside the joint range by 0.15 rad or more, its tool Jacobian's smallest singular value 1.5e-4.
NEAR_SINGULAR = np.array([1.941, -0.015, 0.967, -0.416, 1.435, 1.299, -0.805])
DT = 0.001  # [s]


def _controllers() -> list[Controller]:
    return [
        JointComputedTorque(7, [500.0] * 7),
        CartesianComputedTorque(7, [500.0] * 6, posture_kp=[100.0] * 7),
        JacobianTranspose(7, [2000.0] * 3 + [200.0] * 3),
    ]


@pytest.fixture(scope="module")
def kinematics(panda) -> PinocchioKinematics:
    return PinocchioKinematics(panda)


def _axis_forces(magnitude: float, configs: np.ndarray = CONFIGS) -> tuple[np.ndarray, np.ndarray]:
    """One episode per configuration and axis."""
    return np.repeat(configs, 3, axis=0), np.tile(np.eye(3) * magnitude, (len(configs), 1))


def _simulate(model, controller, q, force, force_s=2.0):
    timeline = Timeline.from_seconds(DT, 0.05, force_s, 0.02, 50, 0.1)
    return simulate_episodes(model, controller, q, force, timeline, settle_tol=1e-8, max_joint_speed=20.0)


def test_pinocchio_kinematics_are_the_simulators(mj_model, kinematics, rng):
    """At rest, the kinematics built from Pinocchio equal those read from MuJoCo (tool pose, J,
    M, gravity, bias), so each controller's own torque code gives the same torques on either,
    at configurations away from q*."""
    q_star = random_configurations(mj_model, rng, 4)
    q = q_star + rng.normal(scale=0.03, size=q_star.shape)
    mine, theirs = kinematics.at_rest(q), kinematics_at(mj_model, q)
    for name in ("p_world_tcp", "R_world_tcp", "J_world_tcp", "M", "gravity", "bias"):
        np.testing.assert_allclose(getattr(mine, name), getattr(theirs, name), atol=1e-11, err_msg=name)
    star_mine, star_theirs = kinematics.at_rest(q_star), kinematics_at(mj_model, q_star)
    for a, b in zip(_controllers(), _controllers(), strict=True):
        a.reset(q_star, star_mine)
        b.reset(q_star, star_theirs)
        zero = np.zeros_like(q)
        np.testing.assert_allclose(a.torque(mine, q, zero), b.torque(theirs, q, zero), atol=1e-8)


def test_a_configuration_that_is_not_finite_has_no_pose(mj_model, kinematics, rng):
    """A rest that was not found (NaN) gets NaN kinematics, never those of a default
    configuration: a deviation computed from it is NaN, not the tool's distance from the zero
    pose. The finite rows are unaffected."""
    q = random_configurations(mj_model, rng, 3)
    q[1] = np.nan
    kin = kinematics.at_rest(q)
    for name in ("p_world_tcp", "R_world_tcp", "J_world_tcp", "M", "gravity"):
        assert np.isnan(getattr(kin, name)[1]).all(), name
    theirs = kinematics_at(mj_model, q[[0, 2]])
    np.testing.assert_allclose(kin.p_world_tcp[[0, 2]], theirs.p_world_tcp, atol=1e-12)


def test_static_torque_derivative_holds_the_wrench_fixed_in_the_world(kinematics, rng, mj_model):
    """∂(g - Jᵀ w)/∂q from Pinocchio's analytic derivatives, corrected for a wrench fixed in
    the world (Pinocchio's own holds it fixed in the joint's frame), equals central differences."""
    q = random_configurations(mj_model, rng, 3)
    wrench = np.hstack((rng.normal(scale=20.0, size=(3, 3)), rng.normal(scale=2.0, size=(3, 3))))

    def static_torque(x: np.ndarray) -> np.ndarray:
        kin = kinematics.at_rest(x)
        return kin.gravity - np.matmul(kin.J_world_tcp.transpose(0, 2, 1), wrench[:, :, None])[:, :, 0]

    h = 1e-6
    numeric = np.stack(
        [(static_torque(q + h * e) - static_torque(q - h * e)) / (2 * h) for e in np.eye(7)], 2
    )
    np.testing.assert_allclose(kinematics.static_torque_derivative(q, wrench), numeric, atol=1e-7)


@pytest.mark.parametrize("controller", _controllers(), ids=lambda c: c.name)
def test_stiffness_is_the_derivative_of_the_residual(kinematics, controller):
    """K = ∂r/∂q (the controller's part by forward differences, the plant's analytic) equals
    central differences of the residual r(q) = τ_ctrl(q, 0) - g(q) + J(q)ᵀ f, away from q*."""
    q_star, force = _axis_forces(20.0)
    problem = ClosedLoopStatics(controller, kinematics, q_star, force)
    rows = np.arange(len(q_star))
    q = q_star + 0.02 * np.sin(np.arange(q_star.size)).reshape(q_star.shape)
    h = 1e-6
    numeric = np.stack(
        [
            (problem.residual(rows, q + h * e) - problem.residual(rows, q - h * e)) / (2 * h)
            for e in np.eye(7)
        ],
        2,
    )
    K = problem.stiffness(rows, q)
    np.testing.assert_allclose(K, numeric, rtol=1e-5, atol=1e-4 * np.abs(numeric).max())


@pytest.mark.parametrize("controller", _controllers()[:2], ids=lambda c: c.name)
def test_first_newton_step_is_the_linear_prediction(kinematics, pin_dynamics, controller):
    """The first Newton step from q*, δq₁ = -K(q*)⁻¹ J(q*)ᵀ f, is the paper's linear
    prediction to first order: J(q*) δq₁ and H(q*) f differ by a term of second order in the
    force, so halving the force divides their relative difference by about two."""
    relative = []
    for magnitude in (4.0, 2.0):
        q_star, force = _axis_forces(magnitude)
        problem = ClosedLoopStatics(controller, kinematics, q_star, force)
        rows = np.arange(len(q_star))
        step = np.linalg.solve(problem.stiffness(rows, q_star), -problem.residual(rows, q_star)[:, :, None])
        J = problem.kin_star.J_world_tcp[:, :3]
        first = np.matmul(J, step)[:, :, 0]
        linear = predict_deviation(controller, pin_dynamics, q_star, force)
        relative.append(np.linalg.norm(first - linear, axis=1) / np.linalg.norm(linear, axis=1))
    assert np.all(relative[0] < 0.1)
    assert 1.7 < np.median(relative[0] / relative[1]) < 2.3


def test_the_papers_laws_hold_exactly_at_the_solved_rest(kinematics, pin_dynamics, panda):
    """At the rest q̂ the solver finds, eq. 7 holds for joint_ct (q̂ - q* = K⁻¹M(q̂)⁻¹J(q̂)ᵀf),
    eq. 13 evaluated at q̂ gives the deviation for cartesian_ct, and jacobian_transpose's tool
    deviates by K_Px⁻¹ f without turning (eq. 18): all to round-off, at 20 N."""
    q_star, force = _axis_forces(20.0)
    joint, cartesian, transpose = _controllers()
    eq = solve_equilibrium(joint, kinematics, q_star, force)
    assert eq.converged.all() and (eq.residual <= RESIDUAL_TOL).all()
    M, J = pin_dynamics.mass_and_jacobian(eq.q)
    eq7 = np.linalg.solve(M, np.matmul(J[:, :3].transpose(0, 2, 1), force[:, :, None]))[:, :, 0] / 500.0
    np.testing.assert_allclose(eq.q - q_star, eq7, atol=1e-12)

    exact = predict_exact(cartesian, kinematics, q_star, force, dt=DT)
    assert exact.converged.all()
    np.testing.assert_allclose(
        exact.dev_world, predict_deviation(cartesian, pin_dynamics, exact.q, force), atol=1e-12
    )
    assert np.linalg.norm(exact.dev_world, axis=1).min() > 5e-3  # millimetres, far from trivial

    exact = predict_exact(transpose, kinematics, q_star, force, dt=DT)
    assert exact.converged.all()
    np.testing.assert_allclose(exact.dev_world, force / 2000.0, atol=1e-12)
    np.testing.assert_allclose(exact.rot_world, 0.0, atol=1e-12)


@pytest.mark.parametrize("controller", _controllers()[:2], ids=lambda c: c.name)
def test_the_simulation_comes_to_rest_where_the_solver_says(mj_model, kinematics, controller):
    """The robot simulated for 2 s under the force settles at q̂ to 1e-10 rad, its tool
    deviation and rotation are the predicted ones to 1e-10, and q̂ is within range and stable."""
    q_star, force = _axis_forces(-20.0)
    exact = predict_exact(controller, kinematics, q_star, force, dt=DT)
    result = _simulate(mj_model, controller, q_star, force)
    assert (result.status == Status.ok).all()
    np.testing.assert_allclose(exact.q, result.q_final, atol=1e-10)
    np.testing.assert_allclose(exact.dev_world, result.dev_sim, atol=1e-10)
    np.testing.assert_allclose(exact.rot_world, result.rot_sim, atol=1e-10)
    assert exact.stable.all() and not exact.joint_limit.any()


def test_jacobian_transpose_null_space_settles_slowly_onto_the_solved_rest(mj_model, kinematics):
    """jacobian_transpose's tool settles within 2 s but its null space (a 10 N·m/rad posture)
    takes longer: after 2 s the joints are still micro-radians from q̂, after 20 s within 1e-8
    rad, while the tool deviation agrees throughout."""
    controller = _controllers()[2]
    q_star, force = _axis_forces(20.0, CONFIGS[:1])
    exact = predict_exact(controller, kinematics, q_star, force, dt=DT)
    short, long = (_simulate(mj_model, controller, q_star, force, s) for s in (2.0, 20.0))
    assert (short.status == Status.ok).all() and (long.status == Status.ok).all()
    np.testing.assert_allclose(exact.dev_world, short.dev_sim, atol=1e-8)
    assert np.abs(exact.q - short.q_final).max() > 1e-7
    np.testing.assert_allclose(exact.q, long.q_final, atol=1e-8)


def test_near_a_singularity_the_solver_converges_or_says_predict_failed(mj_model, kinematics):
    """At a configuration whose tool Jacobian is nearly singular (σ_min 1.5e-4), joint_ct's
    law (no J⁻¹ in it) still gives an exact rest that the simulation reaches; the Cartesian
    laws give rests whose residual is truly below the tolerance, or ``converged`` False with NaN
    outputs; never an exception. A failing row leaves the others of its batch unchanged."""
    q_star = np.vstack((np.repeat(NEAR_SINGULAR[None], 6, axis=0), READY))
    force = np.vstack((np.eye(3) * 20.0, -np.eye(3) * 20.0, [[0.0, 0.0, 20.0]]))
    joint = _controllers()[0]
    exact = predict_exact(joint, kinematics, q_star, force, dt=DT)
    result = _simulate(mj_model, joint, q_star, force)
    assert exact.converged.all() and (result.status == Status.ok).all()
    np.testing.assert_allclose(exact.q, result.q_final, atol=1e-10)
    for controller in _controllers()[1:]:
        exact = predict_exact(controller, kinematics, q_star, force, dt=DT)
        alone = predict_exact(controller, kinematics, q_star[-1:], force[-1:], dt=DT)
        np.testing.assert_array_equal(exact.q[-1:], alone.q)
        assert exact.converged[-1]
        failed = ~exact.converged
        assert np.isnan(exact.q[failed]).all() and np.isnan(exact.dev_world[failed]).all()
        assert not exact.stable[failed].any() and not exact.joint_limit[failed].any()
        ok = np.flatnonzero(exact.converged)
        problem = ClosedLoopStatics(controller, kinematics, q_star[ok], force[ok])
        assert np.abs(problem.residual(np.arange(len(ok)), exact.q[ok])).max() <= RESIDUAL_TOL
    # jacobian_transpose finds no rest at this configuration: its null-space projector (J Jᵀ)⁻¹
    # blows up; the simulated tool never settles there either.
    assert not predict_exact(_controllers()[2], kinematics, q_star[:6], force[:6], dt=DT).converged.any()


def test_beyond_reach_is_predict_failed_not_an_exception(kinematics):
    """A force that would take the tool target far beyond the arm's reach (5 kN against a
    2000 N/m spring: 2.5 m) has no rest: the row is not converged, with its iterations
    counted, and the other row of the batch is solved as usual."""
    exact = predict_exact(
        _controllers()[2], kinematics, np.array([READY, READY]), np.array([[5000.0, 0, 0], [5, 0, 0]]), dt=DT
    )
    assert list(exact.converged) == [False, True]
    assert exact.iterations[0] > 0 and np.isnan(exact.residual[0]) and exact.residual[1] <= RESIDUAL_TOL


def test_a_rest_beyond_a_joint_limit_is_predicted(mj_model, kinematics):
    """Joint 4 of the Panda held 0.02 rad inside its upper limit: a downward force stretches
    the elbow past the limit, which gives a rest outside the range (``pred_joint_limit``), and the
    simulated episode ends ``joint_limit``; the opposite force keeps it inside, and the
    simulation ends ``ok``."""
    q_star = READY.copy()
    q_star[3] = -0.0698 - 0.02
    controller = _controllers()[0]
    q, force = np.repeat(q_star[None], 2, axis=0), np.array([[0, 0, -20.0], [0, 0, 20.0]])
    exact = predict_exact(controller, kinematics, q, force, dt=DT)
    result = _simulate(mj_model, controller, q, force)
    assert exact.converged.all()
    outside = exact.joint_limit
    assert outside.sum() == 1
    assert result.status[outside][0] == Status.joint_limit and result.status[~outside][0] == Status.ok


def test_sampled_stability_predicts_the_integration_blow_up(mj_model, kinematics):
    """joint_ct with kp = 4e7 1/s² (kd dt ≈ 13 ≫ 2): its rest is stable in continuous time but
    the loop sampled at 1 ms is not (``pred_stable`` False), and the simulation diverges; with
    kp = 500 1/s² both are stable and the simulation settles."""
    wild, tame = JointComputedTorque(7, [4e7] * 7), _controllers()[0]
    q, force = CONFIGS[:1], np.array([[20.0, 0.0, 0.0]])
    for controller, stable in ((wild, False), (tame, True)):
        eq = solve_equilibrium(controller, kinematics, q, force)
        assert eq.converged.all()
        assert linear_stability(eq.kin.M, eq.stiffness, eq.damping, None).stable.all()
        sampled = linear_stability(eq.kin.M, eq.stiffness, eq.damping, DT)
        assert sampled.stable[0] == stable
        status = _simulate(mj_model, controller, q, force, 1.0).status[0]
        assert status == (Status.ok if stable else Status.unstable)
    # Without force the rest is q* and every joint obeys ë = -kp e - kd ė, which semi-implicit
    # Euler at dt turns into z² - (2 - dt kd - dt² kp) z + (1 - dt kd) = 0: its slowest root
    # gives the time constant (0.051 s, where the continuous loop's is 1/√kp = 0.045 s).
    eq = solve_equilibrium(tame, kinematics, q, np.zeros((1, 3)))
    np.testing.assert_array_equal(eq.q, q)
    kp, kd = 500.0, 2 * np.sqrt(500.0)
    slowest = np.abs(np.roots([1.0, -(2 - DT * kd - DT**2 * kp), 1 - DT * kd])).max()
    sampled = linear_stability(eq.kin.M, eq.stiffness, eq.damping, DT)
    assert sampled.time_constant[0] == pytest.approx(-DT / np.log(slowest), rel=1e-3)
    continuous = linear_stability(eq.kin.M, eq.stiffness, eq.damping, None)
    assert continuous.time_constant[0] == pytest.approx(1 / np.sqrt(kp), rel=1e-3)


def test_an_unstable_rest_is_solved_again_along_the_branch_from_q_star(mj_model, kinematics):
    """Configuration 219 of the default campaign under cartesian_ct and 20 N downwards: the
    full Newton step lands near an unstable rest, 0.04 rad away from where the robot goes;
    the prediction then follows the branch of rests from q* as the force grows, which leads to
    the stable rest the simulation settles in."""
    q_star = np.array([[2.102137508492841, 0.6388053202834025, 0.49832467332289676, -2.32109486721912,
                        -1.4938274306607093, 3.5086238348281467, 0.6176168325807119]])  # fmt: skip
    force = np.array([[0.0, 0.0, -20.0]])
    controller = _controllers()[1]
    newton = solve_equilibrium(controller, kinematics, q_star, force)
    assert newton.converged.all()
    assert not linear_stability(newton.kin.M, newton.stiffness, newton.damping, DT).stable.any()
    exact = predict_exact(controller, kinematics, q_star, force, dt=DT)
    assert exact.converged.all() and exact.stable.all()
    result = _simulate(mj_model, controller, q_star, force)
    assert result.status[0] == Status.ok
    assert np.abs(newton.q - result.q_final).max() > 1e-2
    np.testing.assert_allclose(exact.q, result.q_final, atol=1e-8)


def test_newton_reports_failure_as_data():
    """A batch of scalar equations: x² = 4 converges to 2, x² = -1 (no root) and a zero
    Jacobian fail, each in its own row, and nothing raises."""
    targets = np.array([4.0, -1.0, 4.0])

    def residual(rows, x):
        return x**2 - targets[rows, None]

    def jacobian(rows, x):
        J = 2 * x[:, :, None]
        J[rows == 2] = 0.0
        return J

    result = solve_newton(residual, jacobian, np.ones((3, 1)), tol=1e-12)
    assert list(result.converged) == [True, False, False]
    assert result.x[0, 0] == pytest.approx(2.0, abs=1e-12)
    assert result.failed[1] and result.failed[2]


def test_exact_predictions_do_not_depend_on_the_chunk_size(kinematics, rng, mj_model):
    """Episodes are solved a chunk at a time to bound memory; the chunk size changes nothing,
    and a non-finite configuration is not attempted, in its row only."""
    controller = _controllers()[1]
    q = random_configurations(mj_model, rng, 7)
    q[3] = np.nan
    force = rng.normal(scale=10.0, size=(7, 3))
    whole = predict_exact(controller, kinematics, q, force, dt=DT)
    chunked = predict_exact(controller, kinematics, q, force, dt=DT, chunk=2)
    for name in ("q", "dev_world", "rot_world", "converged", "joint_limit", "stable", "attempted"):
        np.testing.assert_array_equal(getattr(whole, name), getattr(chunked, name), err_msg=name)
    assert not whole.attempted[3] and np.delete(whole.attempted, 3).all()
