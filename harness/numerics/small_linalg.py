"""Small dense linear algebra for the per-simulation kernels, compiled with Numba.

The control laws solve a handful of 6 × 6 and n × n systems per simulation and step. NumPy's
batched solvers call LAPACK once per tiny matrix, and even batched-vectorised NumPy pays for a
dozen array passes per step; these routines instead run inside one compiled loop over the
simulations. Each takes its sizes as arguments and is inlined into the kernel that calls it, so
that the kernels, compiled once per number of joints (see :func:`kernel_cache`), see the sizes
as constants and the compiler unrolls the loops.

Conventions: matrices are C-ordered 2-D views of one simulation's data; ``L`` holds a lower
Cholesky factor (A = L Lᵀ) in its lower triangle and ``inv_diag`` the reciprocals of its
diagonal, so that the solves multiply instead of divide. A matrix that is not positive definite
yields NaN, which the simulation then reports as a diverged episode.
"""

from __future__ import annotations

import functools
import hashlib
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar, cast

import numba
import numpy as np

_Function = TypeVar("_Function", bound=Callable[..., Any])


def jit(function: _Function) -> _Function:
    """Compile a kernel, cached on disk (fastmath off: results must not depend on the
    compiler's reassociation of sums)."""
    return cast(_Function, numba.njit(cache=True, error_model="numpy")(function))


def inline(function: _Function) -> _Function:
    """Compile a routine that is inlined into the kernels that call it."""
    return cast(_Function, numba.njit(cache=True, error_model="numpy", inline="always")(function))


@inline
def cholesky(A: np.ndarray, L: np.ndarray, inv_diag: np.ndarray, m: int) -> None:
    """L Lᵀ = A for the leading m × m block of a symmetric positive-definite A (lower part read)."""
    for i in range(m):
        for j in range(i + 1):
            acc = A[i, j]
            for k in range(j):
                acc -= L[i, k] * L[j, k]
            if i == j:
                L[i, i] = np.sqrt(acc)
                inv_diag[i] = 1.0 / L[i, i]
            else:
                L[i, j] = acc * inv_diag[j]


@inline
def cholesky_solve(L: np.ndarray, inv_diag: np.ndarray, b: np.ndarray, m: int) -> None:
    """b ← A⁻¹ b in place, for A = L Lᵀ (m × m), b (m,)."""
    for i in range(m):
        acc = b[i]
        for k in range(i):
            acc -= L[i, k] * b[k]
        b[i] = acc * inv_diag[i]
    for i in range(m - 1, -1, -1):
        acc = b[i]
        for k in range(i + 1, m):
            acc -= L[k, i] * b[k]
        b[i] = acc * inv_diag[i]


@inline
def cholesky_solve_columns(L: np.ndarray, inv_diag: np.ndarray, B: np.ndarray, m: int, k: int) -> None:
    """B ← A⁻¹ B in place, for A = L Lᵀ (m × m), B (m, k)."""
    for c in range(k):
        for i in range(m):
            acc = B[i, c]
            for j in range(i):
                acc -= L[i, j] * B[j, c]
            B[i, c] = acc * inv_diag[i]
        for i in range(m - 1, -1, -1):
            acc = B[i, c]
            for j in range(i + 1, m):
                acc -= L[j, i] * B[j, c]
            B[i, c] = acc * inv_diag[i]


@inline
def rotation_log(R: np.ndarray, out: np.ndarray) -> None:
    """Rotation vector of a rotation matrix R (3 × 3) into out (3,) [rad].

    Accurate for angles well below π, which is all a servo error ever reaches here.
    """
    cos_angle = min(1.0, max(-1.0, 0.5 * (R[0, 0] + R[1, 1] + R[2, 2] - 1.0)))
    angle = np.arccos(cos_angle)
    scale = 0.5 * (1.0 + angle * angle / 6.0) if angle < 1e-6 else 0.5 * angle / np.sin(angle)
    out[0] = (R[2, 1] - R[1, 2]) * scale
    out[1] = (R[0, 2] - R[2, 0]) * scale
    out[2] = (R[1, 0] - R[0, 1]) * scale


@inline
def pose_error(
    p_target: np.ndarray, R_target: np.ndarray, p: np.ndarray, R: np.ndarray, e: np.ndarray, R_err: np.ndarray
) -> None:
    """The paper's x* ⊖ x in the world frame into e (6,): (p* − p; log(R* Rᵀ)) [m; rad].

    ``R_err`` (3 × 3) is scratch space.
    """
    for i in range(3):
        e[i] = p_target[i] - p[i]
        for j in range(3):
            R_err[i, j] = R_target[i, 0] * R[j, 0] + R_target[i, 1] * R[j, 1] + R_target[i, 2] * R[j, 2]
    rotation_log(R_err, e[3:])


# Numba's disk cache keys a kernel to its own file's time stamp, not to those of the routines
# it inlines from here and from small_qp.py: a kernel compiled before an edit of them would be
# loaded after it. Their sources' digest is therefore handed to every kernel as a closure
# constant, which Numba does key its cache to.
_ROUTINES = ("small_linalg.py", "small_qp.py")
ROUTINES_STAMP = int.from_bytes(
    hashlib.sha256(b"".join((Path(__file__).with_name(name)).read_bytes() for name in _ROUTINES)).digest()[
        :7
    ],
    "little",
)


def kernel_cache(build: Callable[..., Any]) -> Callable[..., Any]:
    """A factory of compiled kernels, one per number of joints (and flags), built on first use.

    ``build(nv, *flags, stamp)`` returns a kernel whose loops run over the constant ``nv``,
    specialised for ``flags``, and which refers to ``stamp`` (:data:`ROUTINES_STAMP`); Numba
    caches it on disk keyed by all of them, so a worker process loads it instead of compiling
    it, and an edit of the routines here recompiles it.
    """

    @functools.cache
    def kernel(nv: int, *flags: Any) -> Any:
        return build(nv, *flags, ROUTINES_STAMP)

    return kernel
