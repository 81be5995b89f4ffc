"""The compliance computed from a controller's law (implicit differentiation of its static
equilibrium, ``harness.prediction.compliance``) against the built-ins' formulas (eq. 8, 13,
18), and eq. 8 as the exact first-order term of the rest."""

from __future__ import annotations

import numpy as np
import pytest

from controllers import (
    CartesianComputedTorque,
    CartesianQP,
    Controller,
    JacobianTranspose,
    JointComputedTorque,
)
from harness.prediction.compliance import FORCE, POSE, WRENCH, compliance, numerical_compliance
from harness.prediction.exact import predict_exact
from tests.conftest import random_configurations


def _builtins(rng: np.random.Generator, panda) -> dict[str, Controller]:
    """The four built-ins with random gains of the usual sizes (cartesian_ct twice: diagonal,
    and a full K_Px with real positive eigenvalues)."""
    S = np.eye(6) + 0.2 * rng.normal(size=(6, 6))
    full = S @ np.diag(rng.uniform(300, 900, 6)) @ np.linalg.inv(S)
    return {
        "joint_ct": JointComputedTorque(7, rng.uniform(100, 900, 7)),
        "cartesian_ct": CartesianComputedTorque(
            7, rng.uniform(100, 900, 6), posture_kp=rng.uniform(20, 200, 7)
        ),
        "cartesian_ct_full": CartesianComputedTorque(7, full, posture_kp=100.0),
        "jacobian_transpose": JacobianTranspose(
            7, [10000.0] * 3 + [200.0] * 3, posture_kp=[50.0] * 4 + [5.0, 5.0, 1.0], posture_kd=1.0
        ),
        "cartesian_qp": CartesianQP(
            7, rng.uniform(100, 900, 6), posture_kp=100.0, limits=panda.joint_limits(), dt=0.001
        ),
    }


@pytest.mark.parametrize(
    "name", ["joint_ct", "cartesian_ct", "cartesian_ct_full", "jacobian_transpose", "cartesian_qp"]
)
def test_formula_and_law_agree_for_every_builtin(name, panda, pin_dynamics, mj_model, rng):
    """At random configurations the built-in's formula and the compliance its law implies
    agree to 1e-6 relative (worst entry over the largest), for a force, a wrench and the pose.
    The QP's law differs from eq. 13 only by its ω_reg = 1e-9 regularisation (~1e-9)."""
    controller = _builtins(rng, panda)[name]
    q = random_configurations(mj_model, rng, 12)
    M, J = pin_dynamics.mass_and_jacobian(q)
    computed = numerical_compliance(controller, pin_dynamics.kinematics, q)
    formula = controller.pose_compliance(M, J)
    assert formula is not None
    scale = np.abs(formula).max(axis=(1, 2))
    error = np.abs(computed - formula).max(axis=(1, 2)) / scale
    print(f"{name}: largest relative difference {error.max():.2e}")
    assert error.max() < 1e-6
    np.testing.assert_array_equal(compliance(controller, pin_dynamics, q, POSE), formula)
    np.testing.assert_array_equal(compliance(controller, pin_dynamics, q, FORCE), controller.compliance(M, J))
    np.testing.assert_array_equal(
        compliance(controller, pin_dynamics, q, WRENCH), controller.wrench_compliance(M, J)
    )


def test_eq8_is_the_exact_first_order_term_of_the_rest(panda, pin_dynamics, mj_model, rng):
    """joint_ct's eq. 8, J K⁻¹ M⁻¹ Jᵀ, is a linearisation of the forward kinematics, and it is
    the exact one: the compliance the law implies is eq. 8 to 1e-9, and the exact rest's
    deviation departs from H f at second order in the force (from 4 N to 2 N to 1 N, each
    halving of the force quarters the gap, to 2 %), while H f itself is linear."""
    controller = JointComputedTorque(7, 500.0)
    q = random_configurations(mj_model, rng, 4)
    M, J = pin_dynamics.mass_and_jacobian(q)
    H = controller.compliance(M, J)
    computed = numerical_compliance(controller, pin_dynamics.kinematics, q)[:, :3, :3]
    assert np.abs(computed - H).max() / np.abs(H).max() < 1e-9
    direction = rng.normal(size=(len(q), 3))
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    gaps = []
    for magnitude in (4.0, 2.0, 1.0):
        f = magnitude * direction
        exact = predict_exact(controller, pin_dynamics.kinematics, q, f, dt=None)
        assert exact.converged.all()
        gaps.append(np.linalg.norm(exact.dev_world - np.einsum("kij,kj->ki", H, f), axis=1))
    gaps_array = np.array(gaps)
    np.testing.assert_allclose(gaps_array[0] / gaps_array[1], 4.0, rtol=0.02)
    np.testing.assert_allclose(gaps_array[1] / gaps_array[2], 4.0, rtol=0.02)


def test_a_controller_without_formula_gets_the_computed_compliance(panda, pin_dynamics, mj_model, rng):
    """The same law with its formulas hidden: ``compliance`` falls back to the one computed
    from the law, which is the formula to 1e-9."""

    class Formulaless(JointComputedTorque):
        compliance = wrench_compliance = pose_compliance = Controller.compliance  # type: ignore[assignment]

    q = random_configurations(mj_model, rng, 3)
    with_formula = JointComputedTorque(7, 300.0)
    without = Formulaless(7, 300.0)
    assert with_formula.has_compliance_formula() and not without.has_compliance_formula()
    for load in (FORCE, WRENCH, POSE):
        expected = compliance(with_formula, pin_dynamics, q, load)
        got = compliance(without, pin_dynamics, q, load)
        assert got.shape == expected.shape
        assert np.abs(got - expected).max() / np.abs(expected).max() < 1e-9
