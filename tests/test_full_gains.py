"""A full 6 × 6 K_Px for the Cartesian computed torque, as a compensating arm's gains are.

The law and eq. 13 are the same with a matrix gain: a diagonal matrix is the six gains, a full
one (real positive eigenvalues, not symmetric) still gives ε̂ = K_Px⁻¹ J M⁻¹ Jᵀ f at the settled
configuration, and its critical damping 2 K_Px^½ damps every mode critically.
"""

from __future__ import annotations

import mujoco.batch
import numpy as np
import pytest

from controllers import CartesianComputedTorque
from controllers.base import critical_damping_full
from harness.prediction.linear import predict_deviation
from harness.robot.kinematics import KinematicsReader
from harness.robot.model import TCP_SITE
from harness.simulation.episodes import simulate_episodes
from harness.simulation.lockstep import Status, Timeline
from tests.conftest import random_configurations

READY = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])


def _full_gain(rng: np.random.Generator) -> np.ndarray:
    """A non-symmetric K_Px with real positive eigenvalues: similar to a symmetric positive one."""
    A = rng.normal(size=(3, 3))
    S = A @ A.T * 80 + 300 * np.eye(3)
    T = np.eye(3) + 0.3 * rng.normal(size=(3, 3))
    K = np.diag([500.0] * 6)
    K[:3, :3] = T @ S @ np.linalg.inv(T)
    return K


def test_a_diagonal_matrix_gain_is_the_six_gains(mj_model, rng):
    """K_Px = diag(kp) as a matrix gives the torques of the six gains, to round-off."""
    q = random_configurations(mj_model, rng, 6)
    v = rng.normal(size=q.shape) * 0.3
    batch = mujoco.batch.Batch(mj_model, len(q), 1, persistent=True)
    reader = KinematicsReader(mj_model, batch, TCP_SITE)
    batch.bind("qpos")[:] = q
    batch.forward(stage=mujoco.mjtStage.mjSTAGE_VEL)
    kin = reader.update()
    kp = np.array([500.0, 400.0, 300.0, 200.0, 150.0, 100.0])
    vector, matrix = CartesianComputedTorque(7, kp), CartesianComputedTorque(7, np.diag(kp))
    target = q + 0.05
    for c in (vector, matrix):
        c.reset(target, kin)
    assert matrix.kd is not None and vector.kd is not None
    np.testing.assert_allclose(matrix.kd, np.diag(vector.kd), rtol=1e-14)
    tau_vector = vector.torque(kin, q, v).copy()
    np.testing.assert_allclose(matrix.torque(kin, q, v), tau_vector, rtol=1e-12, atol=1e-9)


def test_eq13_holds_with_a_full_gain(mj_model, pin_dynamics, rng):
    """With a full, non-symmetric K_Px, the static deviation under a tool force is
    K_Px⁻¹ J M⁻¹ Jᵀ f at the configuration where the robot settles, to nanometres."""
    K = _full_gain(rng)
    controller = CartesianComputedTorque(7, K)
    q = np.array([READY] * 3)
    force = 20.0 * np.eye(3)
    timeline = Timeline.from_seconds(0.001, 0.05, 1.0, 0.05, 50, 0.1, force_max=5.0)
    result = simulate_episodes(
        mj_model, controller, q, force, timeline, settle_tol=1e-9, max_joint_speed=20.0
    )
    assert (result.status == Status.ok).all()
    predicted = predict_deviation(controller, pin_dynamics, result.q_final, force)
    np.testing.assert_allclose(predicted, result.dev_sim, atol=1e-9)


def test_critical_damping_of_a_full_gain_damps_every_mode_critically(rng):
    """D = 2 K^½ commutes with K and D² = 4 K, so on each eigenvector of K the task error obeys
    ë + 2√λ ė + λ e = 0; a diagonal K gives 2√k exactly; one per simulation works alike."""
    K = np.stack([_full_gain(rng) for _ in range(4)])
    D = critical_damping_full(K)
    np.testing.assert_allclose(D @ D, 4 * K, rtol=1e-9, atol=1e-6)
    np.testing.assert_allclose(D @ K, K @ D, rtol=1e-9, atol=1e-4)
    kp = np.array([500.0, 400.0, 300.0, 200.0, 150.0, 100.0])
    np.testing.assert_array_equal(critical_damping_full(np.diag(kp)), np.diag(2 * np.sqrt(kp)))


def test_gains_without_a_critical_damping_are_refused():
    """A K_Px with complex or negative eigenvalues has no real critical damping: refused with a
    message saying so, and per-simulation gains must match the batch."""
    rotation = np.eye(6) * 500
    rotation[0, 1], rotation[1, 0] = 400, -400  # eigenvalues 500 ± 400 i
    with pytest.raises(ValueError, match="real positive eigenvalues"):
        CartesianComputedTorque(7, rotation)
    negative = np.diag([500.0, -10.0, 500.0, 500.0, 500.0, 500.0])
    with pytest.raises(ValueError, match="real positive eigenvalues"):
        CartesianComputedTorque(7, negative)
    with pytest.raises(ValueError, match="6 × 6"):
        CartesianComputedTorque(7, np.eye(5))
