"""Gains for a deviation tolerance: the smallest gains whose whole polytope fits, checked by
optimality conditions and an independent solver, and in simulation. Also the wrench
compliances (3 × 6) the torque boxes use, against MuJoCo's own mapping of a tool wrench."""

from __future__ import annotations

import dataclasses
from typing import Any

import mujoco
import numpy as np
import pytest
from scipy.optimize import LinearConstraint, minimize, nnls

from controllers import CONTROLLERS, CartesianComputedTorque, JacobianTranspose, JointComputedTorque
from harness.numerics.box import Box
from harness.prediction.gains import GainsError, _vertex_constraints, gains_for_tolerance
from harness.robot.model import TCP_SITE
from harness.simulation.episodes import simulate_episodes
from harness.simulation.lockstep import Status, Timeline
from tests.conftest import random_configurations

FIG1_Q = np.array([1.91, 1.08, -0.13, -1.18, 0.03, 2.19, 1.87])
FORCE_BOX = Box.symmetric([20.0, 20.0, 20.0])  # [N]
WRENCH_BOX = Box.symmetric([20.0, 20.0, 20.0, 1.0, 1.0, 1.0])  # [N, N·m]
TOLERANCE = Box.symmetric([2e-3, 2e-3, 2e-3])  # [m]
DEFAULT_GAINS: dict[str, dict[str, Any]] = {
    "joint_ct": {"kp": 500.0},
    "cartesian_ct": {"kp": [500.0] * 3 + [10000.0] * 3, "posture_kp": 100.0},
    "jacobian_transpose": {"kp": [2000.0] * 3 + [200.0] * 3},
}


@pytest.fixture(scope="module")
def fig1_dynamics(pin_dynamics):
    M, J = pin_dynamics.mass_and_jacobian(FIG1_Q[None])
    return M[0], J[0]


def _tolerance_gains(name, gains, dynamics, box, tolerance, **options):
    """gains_for_tolerance for the built-in ``name`` on the Panda at FIG1_Q."""
    return gains_for_tolerance(
        lambda values: CONTROLLERS[name](7, **values), gains, dynamics, FIG1_Q, box, tolerance, **options
    )


def test_wrench_compliance_extends_the_force_compliance(pin_dynamics, mj_model, rng):
    """The 3 × 6 compliance's force columns are today's 3 × 3 one, and its torque columns map a
    tool torque the way MuJoCo's mj_applyFT turns it into joint torques (world axes, at the tool
    point): joint_ct J_p K⁻¹ M⁻¹ τ_q, cartesian_ct K_p⁻¹ J_p M⁻¹ τ_q, jacobian_transpose none."""
    q = random_configurations(mj_model, rng, 5)
    M, J = pin_dynamics.mass_and_jacobian(q)
    data = mujoco.MjData(mj_model)
    site = mj_model.site(TCP_SITE)
    for controller in (
        JointComputedTorque(7, rng.uniform(100, 900, 7)),
        CartesianComputedTorque(7, rng.uniform(100, 900, 6)),
        JacobianTranspose(7, rng.uniform(500, 3000, 6)),
    ):
        H6 = controller.wrench_compliance(M, J)
        np.testing.assert_array_equal(H6[:, :, :3], controller.compliance(M, J))
        for i in range(len(q)):
            torque = rng.normal(size=3)
            data.qpos[:] = q[i]
            mujoco.mj_forward(mj_model, data)
            tau_q = np.zeros(mj_model.nv)
            mujoco.mj_applyFT(
                mj_model, data, np.zeros(3), torque, data.site_xpos[site.id], site.bodyid[0], tau_q
            )
            joint_accel = np.linalg.solve(M[i], tau_q)
            if isinstance(controller, JointComputedTorque):
                expected = J[i, :3] @ (joint_accel / controller.kp)
            elif isinstance(controller, CartesianComputedTorque):
                expected = (J[i, :3] @ joint_accel) / controller.kp[:3]
            else:
                expected = np.zeros(3)
            np.testing.assert_allclose(H6[i, :, 3:] @ torque, expected, atol=1e-12)


@pytest.mark.parametrize("name", ["cartesian_ct", "jacobian_transpose"])
@pytest.mark.parametrize("box", [FORCE_BOX, WRENCH_BOX], ids=["force", "wrench"])
def test_cartesian_gains_touch_the_tolerance_on_every_axis(fig1_dynamics, pin_dynamics, name, box):
    """Closed form per axis: with the computed gains the polytope is inside the tolerance and
    reaches it on x, y and z; 0.1 % less on any axis and it pokes out. The rotational gains
    keep their values."""
    M, J = fig1_dynamics
    result = _tolerance_gains(name, DEFAULT_GAINS[name], pin_dynamics, box, TOLERANCE)
    reach = np.abs(result.polytope.vertex_points[0]).max(axis=0)
    np.testing.assert_allclose(reach, TOLERANCE.hi, rtol=1e-12)
    np.testing.assert_array_equal(result.kp[3:], CONTROLLERS[name](7, **DEFAULT_GAINS[name]).kp[3:])  # type: ignore[attr-defined]
    for axis in range(3):
        softer = result.kp.copy()
        softer[axis] *= 0.999
        controller = CONTROLLERS[name](7, **{**DEFAULT_GAINS[name], "kp": softer})
        H = (
            controller.wrench_compliance(M[None], J[None])
            if box.dim == 6
            else controller.compliance(M[None], J[None])
        )
        assert H is not None
        assert np.abs(box.vertices() @ H[0].T).max(axis=0)[axis] > TOLERANCE.hi[axis]


@pytest.mark.filterwarnings("ignore:Singular Jacobian matrix:UserWarning")
@pytest.mark.parametrize("box", [FORCE_BOX, WRENCH_BOX], ids=["force", "wrench"])
def test_joint_gains_are_the_minimum(fig1_dynamics, pin_dynamics, box):
    """joint_ct: the gains keep every vertex inside the tolerance, touch it, satisfy the KKT
    conditions of min Σ kp (the gradient is a non-negative combination of the active
    constraints), and for a force box equal an independent interior-point solve; joint 7, which
    turns about the tool axis, keeps its gain."""
    M, J = fig1_dynamics
    result = _tolerance_gains("joint_ct", {"kp": 500.0}, pin_dynamics, box, TOLERANCE)
    assert result.held == (6,) and result.kp[6] == 500.0
    reach = np.abs(result.polytope.vertex_points[0]).max(axis=0)
    assert (reach <= TOLERANCE.hi * (1 + 1e-12)).all()
    assert reach.max() == pytest.approx(TOLERANCE.hi.max(), rel=1e-12)
    G = JointComputedTorque(7, 1.0).stiffness_parts(M, J, box.dim == 6)[:6]
    x = 1.0 / result.kp[:6]
    C, d = _vertex_constraints(np.einsum("jim,vm->jvi", G, box.vertices()), TOLERANCE)
    active = C @ x / d > 1 - 1e-7
    _, residual = nnls(C[active].T, 1.0 / x**2)
    assert residual < 1e-6 * np.linalg.norm(1.0 / x**2)
    if box.dim == 6:
        return  # the KKT conditions suffice (a convex problem); the reference solve takes a minute
    scale = x.mean()
    reference = minimize(
        lambda z: np.sum(1.0 / (z * scale)),
        x / scale * 0.9,
        jac=lambda z: -1.0 / (z**2 * scale),
        method="trust-constr",
        constraints=[LinearConstraint(C * scale, -np.inf, d)],
        options={"gtol": 1e-12, "xtol": 1e-13, "maxiter": 3000},
    )
    assert result.kp[:6].sum() == pytest.approx(np.sum(1.0 / (reference.x * scale)), rel=1e-7)


def test_margin_scales_the_gains(pin_dynamics):
    """A margin m fits the polytope scaled by 1 + m: every computed gain grows by 1 + m."""
    for name, gains in DEFAULT_GAINS.items():
        plain = _tolerance_gains(name, gains, pin_dynamics, FORCE_BOX, TOLERANCE)
        wide = _tolerance_gains(name, gains, pin_dynamics, FORCE_BOX, TOLERANCE, margin=0.25)
        free = np.setdiff1d(np.arange(len(plain.kp)), plain.held)
        np.testing.assert_allclose(wide.kp[free], 1.25 * plain.kp[free], rtol=1e-7)


def test_bad_tolerance_requests_are_refused(pin_dynamics):
    """A tolerance without zero inside, a negative margin or a controller without a stiffness
    gain is refused with a GainsError."""
    gains = {"kp": 500.0}
    with pytest.raises(GainsError, match="strictly inside"):
        _tolerance_gains("joint_ct", gains, pin_dynamics, FORCE_BOX, Box(np.zeros(3), np.full(3, 1e-3)))
    with pytest.raises(GainsError, match="margin"):
        _tolerance_gains("joint_ct", gains, pin_dynamics, FORCE_BOX, TOLERANCE, margin=-0.1)

    class Unstiff(JointComputedTorque):
        gains = tuple(dataclasses.replace(g, stiffness=False) for g in JointComputedTorque.gains)

    with pytest.raises(GainsError, match="no stiffness gain"):
        gains_for_tolerance(lambda g: Unstiff(7, **g), gains, pin_dynamics, FIG1_Q, FORCE_BOX, TOLERANCE)


# Upper bounds on what the test measures, per controller: the change of H over the deviation
# as a fraction of the tolerance, and the online prediction's error H(q_final) f - dev_sim.
# joint_ct's minimum-sum gains leave joints soft (joint 7 keeps 500 1/s² and turns by about
# 0.17 rad, which changes M), so its H changes by about a third of the tolerance and eq. 8's
# second-order term is about a tenth of the deviation; the Cartesian laws stay within 6 %.
SIMULATION_BOUNDS = {
    "joint_ct": {"change": 0.5, "online_error_m": 5e-4},
    "cartesian_ct": {"change": 0.1, "online_error_m": 1e-8},
    "jacobian_transpose": {"change": 0.1, "online_error_m": 1e-8},
}


def test_gains_hold_the_simulated_robot_within_the_tolerance(pin_dynamics, mj_model):
    """With the gains for ±2 mm under ±20 N at the first Fig. 1 configuration, MuJoCo's settled
    deviations under the box's 8 vertex forces stay inside the tolerance to within the change
    of H over the deviation, which is measured ((H(q_final) - H(q*)) f) and printed. For
    cartesian_ct and jacobian_transpose the simulated deviation is H(q_final) f to the
    nanometre (eq. 13 and 18 hold at the settled configuration), so what pokes out of the
    tolerance is exactly that change; for joint_ct eq. 8's second-order term adds to it.
    cartesian_ct runs with rotational gains of 10⁴ 1/s²: with the default 500 against
    translational gains near 10⁴, this configuration's episodes diverge or do not settle."""
    forces = FORCE_BOX.vertices()
    timeline = Timeline.from_seconds(
        0.001, hold=0.05, force=1.5, release=0.05, record_rate_hz=50, settle_window=0.1
    )
    for name, gains in DEFAULT_GAINS.items():
        result = _tolerance_gains(name, gains, pin_dynamics, FORCE_BOX, TOLERANCE)
        controller = CONTROLLERS[name](7, **result.gains)
        sim = simulate_episodes(
            mj_model,
            controller,
            np.tile(FIG1_Q, (8, 1)),
            forces,
            timeline,
            settle_tol=1e-8,
            max_joint_speed=20.0,
        )
        assert (sim.status == Status.ok).all(), f"{name}: {sim.status}"
        apriori = result.polytope.vertex_points[0]
        Mf, Jf = pin_dynamics.mass_and_jacobian(sim.q_final)
        H = controller.compliance(Mf, Jf)
        assert H is not None
        online = np.einsum("kij,kj->ki", H, forces)
        change = np.abs(online - apriori)
        online_error = np.abs(sim.dev_sim - online)
        excess = np.maximum(np.abs(sim.dev_sim) - TOLERANCE.hi, 0.0)
        print(
            f"{name}: kp {np.round(result.kp, 1).tolist()}, worst |dev| "
            f"{np.abs(sim.dev_sim).max() * 1e3:.4f} mm, beyond the tolerance by {excess.max() * 1e6:.2f} µm, "
            f"change of H {change.max() * 1e6:.2f} µm, online error {online_error.max() * 1e9:.3g} nm"
        )
        bounds = SIMULATION_BOUNDS[name]
        assert online_error.max() < bounds["online_error_m"]
        assert change.max() < bounds["change"] * TOLERANCE.hi.max()
        assert (excess <= change + online_error + 1e-12).all()
