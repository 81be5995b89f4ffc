"""The compiled small linear algebra of the control laws gives what NumPy gives."""

from __future__ import annotations

import numpy as np

from harness.numerics.small_linalg import cholesky, cholesky_solve, cholesky_solve_columns, jit, pose_error
from harness.robot.kinematics import pose_error as pose_error_numpy


@jit
def _solve_all(A, b, B):
    m = A.shape[1]
    L = np.empty((m, m))
    inv_diag = np.empty(m)
    for s in range(len(A)):
        cholesky(A[s], L, inv_diag, m)
        cholesky_solve(L, inv_diag, b[s], m)
        cholesky_solve_columns(L, inv_diag, B[s], m, B.shape[2])


@jit
def _pose_errors(p_t, R_t, p, R, out):
    R_err = np.empty((3, 3))
    for s in range(len(p)):
        pose_error(p_t[s], R_t[s], p[s], R[s], out[s], R_err)


def test_cholesky_solves_match_numpy(rng):
    """Solutions of symmetric positive-definite 7 × 7 systems, one and six right-hand sides,
    agree with NumPy's LAPACK solve to round-off; a matrix that is not positive definite gives
    NaN instead of raising."""
    B = rng.normal(size=(40, 7, 7))
    A = np.matmul(B, B.transpose(0, 2, 1)) + 0.1 * np.eye(7)
    b, X = rng.normal(size=(40, 7)), rng.normal(size=(40, 7, 6))
    expected_b = np.linalg.solve(A, b[:, :, None])[:, :, 0]
    expected_X = np.linalg.solve(A, X)
    _solve_all(A, b, X)
    np.testing.assert_allclose(b, expected_b, rtol=1e-9, atol=1e-11)
    np.testing.assert_allclose(X, expected_X, rtol=1e-9, atol=1e-11)
    singular = -np.eye(7)[None].copy()
    ones = np.ones((1, 7))
    _solve_all(singular, ones, np.ones((1, 7, 1)))
    assert np.isnan(ones).all()


def test_pose_error_matches_the_numpy_one(rng):
    """x* ⊖ x of the compiled kernels equals the NumPy definition, rotations of all sizes
    below π included."""
    n = 60
    p_t, p = rng.normal(size=(n, 3)), rng.normal(size=(n, 3))
    R_t = np.linalg.qr(rng.normal(size=(n, 3, 3)))[0]
    R_t *= np.linalg.det(R_t)[:, None, None]
    axes = rng.normal(size=(n, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    angles = np.concatenate([np.full(20, 1e-8), rng.uniform(1e-4, 1.0, 20), rng.uniform(1.0, 3.0, 20)])
    K = np.zeros((n, 3, 3))
    K[:, 0, 1], K[:, 0, 2], K[:, 1, 2] = -axes[:, 2], axes[:, 1], -axes[:, 0]
    K -= K.transpose(0, 2, 1)
    turn = np.eye(3) + np.sin(angles)[:, None, None] * K + (1 - np.cos(angles))[:, None, None] * (K @ K)
    R = np.matmul(turn.transpose(0, 2, 1), R_t)  # R* Rᵀ = turn
    got = np.empty((n, 6))
    _pose_errors(p_t, R_t, p, R, got)
    np.testing.assert_allclose(got, pose_error_numpy(p_t, R_t, p, R), atol=1e-12)
    np.testing.assert_allclose(got[:, 3:], axes * angles[:, None], atol=1e-9)
