"""The paper's QP controller (eq. 25): its solver is exact, it reduces to cartesian_ct when no
limit is near, and it keeps the joints within their position, velocity and torque limits."""

from __future__ import annotations

import mujoco
import mujoco.batch
import numpy as np
import proxsuite
import pytest

from controllers import CartesianComputedTorque, CartesianQP
from harness.numerics.small_linalg import jit
from harness.numerics.small_qp import QP_INFEASIBLE, QP_OPTIMAL, solve_qp
from harness.robot.description import JointLimits
from harness.robot.kinematics import KinematicsReader, kinematics_at
from harness.robot.model import TCP_SITE
from harness.simulation.episodes import simulate_episodes
from harness.simulation.lockstep import Status, Timeline
from tests.conftest import random_configurations


@jit
def _solve_all(H, g, C, d, X, status, active, n_active):
    n = H.shape[1]
    scratch = np.empty((5 * n + 2, n))
    multipliers = np.empty(n)
    for s in range(len(H)):
        status[s], _ = solve_qp(
            H[s], g[s], C[s], d[s], X[s], active[s], n_active[s], multipliers, scratch, 1e-11, 200
        )


def _random_qps(rng, k, n=7, m=28):
    B = rng.normal(size=(k, n, n))
    H = np.matmul(B, B.transpose(0, 2, 1)) + 0.1 * np.eye(n)
    return H, rng.normal(size=(k, n)) * 3, rng.normal(size=(k, m, n)), rng.normal(size=(k, m)) - 2.0


def test_active_set_solver_meets_the_kkt_conditions_and_agrees_with_proxsuite(rng):
    """On random strictly convex QPs with 28 inequalities, every one is solved; the solution is
    feasible, its gradient is a non-negative combination of the active constraints' normals
    (KKT), and it is proxsuite's; solving again from the previous active set (warm start) gives
    the same.

    Tolerances: about ten times the largest errors measured on these 300 QPs (12/2026), for
    solutions of size up to 4: feasibility −3e-14, KKT residual 9e-14, active rows 6e-14, warm
    start 3e-14 (the solver's round-off); against proxsuite 1.4e-10 (proxsuite's own accuracy at
    eps_abs 1e-11). The smallest multiplier, 3.3e-3, is far from zero: no degenerate vertex."""
    k = 300
    H, g, C, d = _random_qps(rng, k)
    X = np.zeros((k, 7))
    status = np.zeros(k, dtype=np.int64)
    active, n_active = np.zeros((k, 7), dtype=np.int64), np.zeros((k, 1), dtype=np.int64)
    _solve_all(H, g, C, d, X, status, active, n_active)
    assert (status == QP_OPTIMAL).all()
    for s in range(k):
        x, rows = X[s], active[s, : n_active[s, 0]]
        assert (C[s] @ x - d[s]).min() > -1e-12
        gradient = H[s] @ x + g[s]
        multipliers = np.linalg.lstsq(C[s, rows].T, gradient, rcond=None)[0]
        np.testing.assert_allclose(C[s, rows].T @ multipliers, gradient, rtol=0, atol=1e-12)
        assert (multipliers > 0).all()
        np.testing.assert_allclose(C[s, rows] @ x, d[s, rows], rtol=0, atol=1e-12)
        qp = proxsuite.proxqp.dense.QP(7, 0, C.shape[1])
        qp.settings.eps_abs = 1e-11
        qp.settings.eps_rel = 0.0
        qp.init(H[s], g[s], None, None, C[s], d[s], np.full(C.shape[1], 1e20))
        qp.solve()
        np.testing.assert_allclose(X[s], qp.results.x, rtol=0, atol=2e-9)
    warm = np.zeros_like(X)
    _solve_all(H, g, C, d, warm, status, active, n_active)
    np.testing.assert_allclose(warm, X, rtol=0, atol=1e-12)


def test_contradictory_constraints_are_reported_infeasible():
    """x ≥ 1 and x ≤ −1 on the same variable: no point, reported as such."""
    H = np.eye(2)[None].copy()
    C = np.array([[[1.0, 0.0], [-1.0, 0.0]]])
    d = np.array([[1.0, 1.0]])
    status = np.zeros(1, dtype=np.int64)
    _solve_all(
        H,
        np.zeros((1, 2)),
        C,
        d,
        np.zeros((1, 2)),
        status,
        np.zeros((1, 2), np.int64),
        np.zeros((1, 1), np.int64),
    )
    assert status[0] == QP_INFEASIBLE


def test_without_an_active_limit_the_qp_gives_cartesian_ct_torques(mj_model, panda, rng):
    """Far from every limit and with ω_reg → 0, the QP's torque is cartesian_ct's (the
    regularisation is weighted by M⁻¹, so the null-space posture is the same), to 10⁻⁶ N·m."""
    q_star = random_configurations(mj_model, rng, 12, margin=0.6)
    q = q_star + rng.normal(scale=0.01, size=q_star.shape)
    v = rng.normal(scale=0.05, size=q_star.shape)
    kin_star = kinematics_at(mj_model, q_star, np.zeros_like(q_star))
    kin = kinematics_at(mj_model, q, v)
    reference = CartesianComputedTorque(7, 500.0, posture_kp=100.0)
    qp = CartesianQP(7, 500.0, posture_kp=100.0, omega_reg=1e-10, limits=panda.joint_limits(), dt=0.001)
    for controller in (reference, qp):
        controller.reset(q_star, kin_star)
    expected = reference.torque(kin, q, v).copy()
    got = qp.torque(kin, q, v)
    assert not qp.failed.any() and (qp._n_active == 0).all()
    np.testing.assert_allclose(got, expected, atol=1e-6)


def _drive(model, controller, q0, q_target, steps):
    """Hold the tool pose of q_target from q0 (no external force): the states and torques."""
    batch = mujoco.batch.Batch(model, len(q0), 1, persistent=True)
    reader = KinematicsReader(model, batch, TCP_SITE, controller.needs)
    qpos, qvel, qfrc = batch.bind("qpos"), batch.bind("qvel"), batch.bind("qfrc_applied")
    qpos[:] = q_target
    batch.forward(stage=mujoco.mjtStage.mjSTAGE_VEL)
    controller.reset(q_target, reader.update())
    qpos[:] = q0
    qvel[:] = 0.0
    batch.forward(stage=mujoco.mjtStage.mjSTAGE_VEL)
    qs, vs, taus = [], [], []
    for _ in range(steps):
        tau = controller.torque(reader.update(), qpos, qvel).copy()
        qfrc[:] = tau
        batch.step(stage=mujoco.mjtStage.mjSTAGE_VEL)
        qs.append(qpos.copy())
        vs.append(qvel.copy())
        taus.append(tau)
    return np.array(qs), np.array(vs), np.array(taus)


def test_a_target_beyond_a_joint_limit_is_followed_up_to_the_limit_and_no_further(mj_model, panda, rng):
    """Commanded towards a pose that needs joint 4 past its upper limit (the plant's limits are
    off), the QP brings the joint to its limit and holds it there: no position, velocity or
    torque limit is exceeded by more than the solver's tolerance at any step."""
    limits = panda.joint_limits()
    q0 = np.tile([0.0, -0.4, 0.0, -0.5, 0.0, 1.6, 0.8], (3, 1))
    q0[:, 3] = limits.q_upper[3] - np.array([0.05, 0.15, 0.3])
    target = q0.copy()
    target[:, 3] = limits.q_upper[3] + 0.3
    controller = CartesianQP(7, 500.0, posture_kp=100.0, limits=limits, dt=0.001)
    q, v, tau = _drive(mj_model, controller, q0, target, 1500)
    assert not controller.failed.any()
    tol = 1e-6
    assert (q <= np.asarray(limits.q_upper) + tol).all() and (q >= np.asarray(limits.q_lower) - tol).all()
    assert (np.abs(v) <= np.asarray(limits.velocity) + tol).all()
    assert (np.abs(tau) <= np.asarray(limits.effort) + tol).all()
    # It did go as far as the limit allows: within a millimetre-radian of it at the end.
    assert np.abs(q[-1, :, 3] - limits.q_upper[3]).max() < 1e-3


def test_a_qp_without_solution_is_recorded_as_qp_failed_not_raised(mj_model, panda):
    """With torque limits far below gravity (1 mN·m), the arm falls until its velocity limits
    cannot be met: the episode ends as qp_failed, with no static data, and the others run on."""
    weak = JointLimits(
        panda.joint_limits().q_lower, panda.joint_limits().q_upper, panda.joint_limits().velocity, (1e-3,) * 7
    )
    timeline = Timeline.from_seconds(0.001, 0.05, 0.5, 0.05, 50, 0.1)
    q = np.array([[0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]] * 2)
    failing = CartesianQP(7, 500.0, limits=weak, dt=0.001)
    result = simulate_episodes(
        mj_model, failing, q, np.zeros((2, 3)), timeline, settle_tol=1e-6, max_joint_speed=20.0
    )
    assert (result.status == Status.qp_failed).all()
    assert np.isnan(result.dev_sim).all()


@pytest.mark.parametrize("omega", [0.0, -1e-3])
def test_omega_reg_must_be_positive(panda, omega):
    with pytest.raises(ValueError, match="omega_reg"):
        CartesianQP(7, 500.0, omega_reg=omega, limits=panda.joint_limits(), dt=0.001)


def test_with_active_limits_the_kernel_solves_the_qp_proxsuite_solves(mj_model, panda, rng):
    """Near joint 4's upper limit and moving towards it, with a target beyond it, the velocity
    damper binds: the compiled kernel's torque is M u + h + g for the u that proxsuite finds on
    the same QP, written out independently in NumPy (``qp_problem``)."""
    from controllers.cartesian_qp import qp_problem

    limits = panda.joint_limits()
    q = np.tile([0.0, -0.4, 0.0, -0.5, 0.0, 1.6, 0.8], (6, 1))
    q[:, 3] = limits.q_upper[3] - rng.uniform(0.001, 0.02, 6)
    v = rng.normal(scale=0.05, size=q.shape)
    v[:, 3] = rng.uniform(0.2, 0.6, 6)  # towards the limit
    target = q.copy()
    target[:, 3] = limits.q_upper[3] + 0.3
    controller = CartesianQP(7, 500.0, posture_kp=100.0, limits=limits, dt=0.001)
    controller.reset(target, kinematics_at(mj_model, target, np.zeros_like(q)))
    kin = kinematics_at(mj_model, q, v)
    tau = controller.torque(kin, q, v).copy()
    assert not controller.failed.any() and (controller._n_active[:, 0] > 0).all()
    H, g, C, d = qp_problem(controller, kin, q, v)
    for s in range(len(q)):
        qp = proxsuite.proxqp.dense.QP(7, 0, C.shape[1])
        qp.settings.eps_abs = 1e-10
        qp.settings.eps_rel = 0.0
        qp.init(H[s], g[s], None, None, C[s], d[s], np.full(C.shape[1], 1e20))
        qp.solve()
        np.testing.assert_allclose(tau[s], kin.M[s] @ qp.results.x + kin.bias[s], rtol=1e-6, atol=1e-6)
