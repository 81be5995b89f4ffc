"""The batch-last linear algebra gives what NumPy's dense solvers give, on MuJoCo's own factor
of the Panda's mass matrix."""

from __future__ import annotations

import mujoco
import mujoco.batch
import numpy as np

from harness.simulation.batch_linalg import MassFactor, cholesky_solve, gram
from tests.conftest import random_configurations


def _factor_and_mass(model, q):
    batch = mujoco.batch.Batch(model, len(q), 1, persistent=True)
    batch.bind("qpos")[:] = q
    batch.forward(stage=mujoco.mjtStage.mjSTAGE_VEL)
    factor = MassFactor(model, len(q))
    factor.update(batch.bind("qLD"), batch.bind("qLDiagInv"))
    M = np.zeros((len(q), 7, 7))
    data = mujoco.MjData(model)
    for i, qi in enumerate(q):
        data.qpos[:] = qi
        mujoco.mj_forward(model, data)
        mujoco.mj_fullM(model, data, M[i])
    return factor, M


def test_mass_factor_half_solve_gives_the_inverse_mass_matrix(mj_model, rng):
    """With MuJoCo's LᵀDL factor, W = D^-½ L⁻ᵀ X gives Wᵀ W = Xᵀ M⁻¹ X, M from mj_fullM."""
    q = random_configurations(mj_model, rng, 6, margin=0.0)
    factor, M = _factor_and_mass(mj_model, q)
    X = rng.normal(size=(len(q), 7, 6))
    W = factor.half_solve(X.transpose(1, 2, 0))
    XtMinvX = np.matmul(X.transpose(0, 2, 1), np.linalg.solve(M, X))
    np.testing.assert_allclose(gram(W).transpose(2, 0, 1), XtMinvX, rtol=1e-10, atol=1e-12)


def test_cholesky_solve_matches_numpy(rng):
    """Solutions of SPD systems agree with NumPy to round-off; a matrix that is not positive
    definite gives NaN instead of raising."""
    n = 50
    B = rng.normal(size=(n, 6, 6))
    A = np.matmul(B, B.transpose(0, 2, 1)) + 0.1 * np.eye(6)
    b = rng.normal(size=(n, 6))
    expected = np.linalg.solve(A, b[:, :, None])[:, :, 0]
    got = cholesky_solve(A.transpose(1, 2, 0), b.T).T
    np.testing.assert_allclose(got, expected, rtol=1e-8, atol=1e-10)
    singular = -np.eye(6)[:, :, None]
    assert np.isnan(cholesky_solve(singular, np.ones((6, 1)))).all()


def test_mass_factor_from_dense_is_mujocos_own_factor(mj_model, rng):
    """The factor M = Lᵀ D L built from dense mass matrices (as the predictions build it from
    Pinocchio's) is the one MuJoCo computes, entry for entry, and refreshing it with other
    matrices gives their factor."""
    q = random_configurations(mj_model, rng, 5, margin=0.0)
    mujoco_factor, M = _factor_and_mass(mj_model, q)
    dense = MassFactor.from_dense(M)
    tril = np.tril_indices(7)
    np.testing.assert_allclose(dense.L[tril], mujoco_factor.L[tril], rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(dense.d_inv_sqrt, mujoco_factor.d_inv_sqrt, rtol=1e-12)
    other, M_other = _factor_and_mass(mj_model, random_configurations(mj_model, rng, 5, margin=0.0))
    dense.update_dense(M_other)
    np.testing.assert_allclose(dense.L[tril], other.L[tril], rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(dense.d_inv_sqrt, other.d_inv_sqrt, rtol=1e-12)
