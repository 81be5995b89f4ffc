"""Small dense linear algebra over a whole batch, batch axis last.

NumPy's batched ``linalg.solve`` calls LAPACK once per 7x7 matrix, which costs microseconds
per simulation and step. Here the batch is the last, contiguous axis of every array
(``(rows, cols, n)``), so each scalar step of the textbook algorithm is one vectorised
operation over all ``n`` simulations. The mass matrix is not factorised again: MuJoCo's own
factor M = Lᵀ D L (``qLD``, ``qLDiagInv``), computed in every step, is reused.
"""

from __future__ import annotations

import mujoco
import numpy as np


class MassFactor:
    """MuJoCo's factor of the mass matrix, M = Lᵀ D L (L unit lower-triangular), batch-last.

    Args:
        model: the model, whose dofs form one chain (dense lower-triangular rows).
        n: number of simulations.
    """

    def __init__(self, model: mujoco.MjModel, n: int) -> None:
        nv = model.nv
        if not np.array_equal(model.M_rownnz, np.arange(1, nv + 1)):
            raise ValueError("MassFactor expects a serial chain: dense lower-triangular M")
        rows = np.repeat(np.arange(nv), model.M_rownnz)
        self._flat = rows * nv + model.M_colind  # (row, col) -> row * nv + col
        self.nv = nv
        self.L = np.zeros((nv, nv, n))  # strictly lower part used; diagonal holds D
        self.d_inv_sqrt = np.zeros((nv, n))

    def update(self, qLD: np.ndarray, qLDiagInv: np.ndarray) -> None:
        """Read the factor from the batch's ``qLD`` (n, nM) and ``qLDiagInv`` (n, nv)."""
        self.L.reshape(self.nv * self.nv, -1)[self._flat] = qLD.T
        np.sqrt(qLDiagInv.T, out=self.d_inv_sqrt)

    @classmethod
    def from_dense(cls, M: np.ndarray) -> MassFactor:
        """The factor of dense mass matrices M [kg·m²], (n, nv, nv), for mass matrices that
        do not come from MuJoCo (the predictions' Pinocchio kinematics).

        It is the factor MuJoCo computes, M = Lᵀ D L with L unit lower-triangular, laid out
        as :meth:`update` lays out MuJoCo's ``qLD``; :meth:`update_dense` refreshes it.
        """
        n, nv = M.shape[0], M.shape[1]
        factor = cls.__new__(cls)
        rows, cols = np.tril_indices(nv)  # a serial chain's dense lower-triangular layout
        factor._flat = rows * nv + cols
        factor.nv = nv
        factor.L = np.zeros((nv, nv, n))
        factor.d_inv_sqrt = np.zeros((nv, n))
        factor.update_dense(M)
        return factor

    def update_dense(self, M: np.ndarray) -> None:
        """Factor dense mass matrices M [kg·m²], (n, nv, nv): M = Lᵀ D L, from the last row up.

        Row i of L and D_i follow from the rows below it:
        D_i = M_ii - Σ_{k>i} L_ki² D_k and L_ij = (M_ij - Σ_{k>i} L_ki D_k L_kj) / D_i, j < i.
        A matrix that is not positive definite gives NaN or infinite entries.
        """
        A = M.transpose(1, 2, 0)  # batch last
        L = self.L
        L[:] = 0.0
        with np.errstate(invalid="ignore", divide="ignore"):
            for i in range(self.nv - 1, -1, -1):
                below = L[i + 1 :, : i + 1]  # L_kj for k > i, j <= i
                d_below = np.diagonal(L, axis1=0, axis2=1)[:, i + 1 :].T  # D_k, (nv - i - 1, n)
                weighted = below[:, i] * d_below  # L_ki D_k
                d_i = A[i, i] - (weighted * below[:, i]).sum(axis=0)
                L[i, :i] = (A[i, :i] - (weighted[:, None] * below[:, :i]).sum(axis=0)) / d_i
                L[i, i] = d_i
                self.d_inv_sqrt[i] = 1.0 / np.sqrt(d_i)

    def half_solve(self, X: np.ndarray) -> np.ndarray:
        """W = D^-½ L⁻ᵀ X for X (nv, k, n), so that Wᵀ W = Xᵀ M⁻¹ X (see :func:`gram`)."""
        X = X.copy()
        for i in range(self.nv - 1, 0, -1):
            X[:i] -= self.L[i, :i, None, :] * X[i][None]
        X *= self.d_inv_sqrt[:, None, :]
        return X


def gram(W: np.ndarray) -> np.ndarray:
    """Wᵀ W for W (m, k, n): (k, k, n)."""
    out = W[0, :, None, :] * W[0, None, :, :]
    for i in range(1, len(W)):
        out += W[i, :, None, :] * W[i, None, :, :]
    return out


def cholesky_solve(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Solve A y = b for symmetric positive-definite A (m, m, n) and b (m, n).

    A matrix that is not positive definite (a singular configuration) gives NaN in its
    column, which the simulation then reports as a diverged episode.
    """
    m = len(A)
    L = np.zeros_like(A)
    with np.errstate(invalid="ignore", divide="ignore"):
        for j in range(m):
            L[j, j] = np.sqrt(A[j, j] - (L[j, :j] ** 2).sum(axis=0))
            if j + 1 < m:
                L[j + 1 :, j] = (A[j + 1 :, j] - (L[j + 1 :, :j] * L[j, None, :j]).sum(axis=1)) / L[j, j]
        z = b.copy()
        for i in range(m):
            z[i] = (z[i] - (L[i, :i] * z[:i]).sum(axis=0)) / L[i, i]
        for i in range(m - 1, -1, -1):
            z[i] = (z[i] - (L[i + 1 :, i] * z[i + 1 :]).sum(axis=0)) / L[i, i]
    return z
