"""Damped Newton iterations for a batch of square nonlinear systems F(x) = 0, one per row.

The rows iterate together, each with its own step length, and leave the iteration as soon as
they converge or fail: the residual and its Jacobian are only asked for the rows still
iterating. The problem is given as two functions of (rows, x), so the unknowns are whatever
the caller says they are (joint coordinates today; joint coordinates and constraint torques
once joints may lock at their limits).

Each iteration solves K Δ = -F(x) (K the Jacobian at x) and tries x + α Δ with α = 1, ½, ¼, …:
the first α whose residual has a smaller largest component is kept. A row converges when its
residual is within ``tol``, or when its Newton step is within ``step_tol``: x is then known to
that precision even where round-off keeps the residual above ``tol`` (a very stiff system's
residual, stiffness times round-off of x, can be). A row fails, and stops,
when its residual or Jacobian is not finite, its Jacobian is singular, no step length lowers
its residual, or ``max_iter`` iterations have not brought it to ``tol``. Failure is data in
the result, never an exception.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

Residual = Callable[[np.ndarray, np.ndarray], np.ndarray]
Jacobian = Callable[[np.ndarray, np.ndarray], np.ndarray]


@dataclass(frozen=True)
class NewtonResult:
    """Where each row's iteration stopped, (k, ...) each.

    Attributes:
        x: the last accepted iterate, (k, m).
        residual: largest absolute component of F at ``x`` [the residual's unit], (k,).
        iterations: Newton steps taken, (k,).
        converged: whether ``residual <= tol`` or the last Newton step was within ``step_tol``,
            (k,).
        failed: whether the row stopped before ``max_iter`` without converging (a residual or
            Jacobian not finite, a singular Jacobian, no step length lowering the residual),
            (k,). A row neither converged nor failed ran out of iterations.
    """

    x: np.ndarray
    residual: np.ndarray
    iterations: np.ndarray
    converged: np.ndarray
    failed: np.ndarray


def solve_newton(
    residual: Residual,
    jacobian: Jacobian,
    x0: np.ndarray,
    *,
    tol: float,
    step_tol: float = 0.0,
    max_iter: int = 30,
    max_halvings: int = 12,
) -> NewtonResult:
    """Solve F(x) = 0 row by row, from x0.

    Args:
        residual: F(rows, x) -> (len(rows), m): the residual of rows ``rows`` at x
            (len(rows), m).
        jacobian: K(rows, x) -> (len(rows), m, m): ∂F/∂x of rows ``rows`` at x.
        x0: the starting points, (k, m).
        tol: largest residual component of a converged row [the residual's unit].
        step_tol: largest component of a Newton step that counts as converged [x's unit].
        max_iter: Newton steps at most.
        max_halvings: step halvings at most within one step.
    """
    x = np.array(x0, dtype=float)
    k = len(x)
    every = np.arange(k)
    r = residual(every, x)
    norm = _max_abs(r)
    iterations = np.zeros(k, dtype=np.int32)
    failed = ~np.isfinite(norm)
    converged = norm <= tol
    for _ in range(max_iter):
        rows = np.flatnonzero(~failed & ~converged)
        if len(rows) == 0:
            break
        K = jacobian(rows, x[rows])
        step, solvable = _solve(K, -r[rows])
        failed[rows[~solvable]] = True
        rows, step = rows[solvable], step[solvable]
        tiny = np.abs(step).max(axis=1, initial=0.0) <= step_tol
        converged[rows[tiny]] = True
        rows, step = rows[~tiny], step[~tiny]
        iterations[rows] += 1
        alpha = 1.0
        pending = np.arange(len(rows))
        for _ in range(max_halvings + 1):
            trial = x[rows[pending]] + alpha * step[pending]
            trial_r = residual(rows[pending], trial)
            trial_norm = _max_abs(trial_r)
            better = trial_norm < norm[rows[pending]]
            kept = rows[pending[better]]
            x[kept] = trial[better]
            r[kept] = trial_r[better]
            norm[kept] = trial_norm[better]
            pending = pending[~better]
            if len(pending) == 0:
                break
            alpha *= 0.5
        failed[rows[pending]] = True
        converged |= norm <= tol
    return NewtonResult(
        x=x, residual=norm, iterations=iterations, converged=converged, failed=failed & ~converged
    )


def _max_abs(r: np.ndarray) -> np.ndarray:
    """Largest absolute component per row; NaN where a component is not finite."""
    with np.errstate(invalid="ignore"):
        out = np.abs(r).max(axis=1, initial=0.0)
    out[~np.isfinite(r).all(axis=1)] = np.nan
    return out


def _solve(K: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Solutions of K Δ = b per row, and whether each row could be solved (finite, not
    singular)."""
    solvable = np.isfinite(K).all(axis=(1, 2)) & np.isfinite(b).all(axis=1)
    step = np.zeros_like(b)
    try:
        step[solvable] = np.linalg.solve(K[solvable], b[solvable][:, :, None])[:, :, 0]
    except np.linalg.LinAlgError:  # one exactly singular matrix fails the whole batch
        for i in np.flatnonzero(solvable):
            try:
                step[i] = np.linalg.solve(K[i], b[i])
            except np.linalg.LinAlgError:
                solvable[i] = False
    solvable &= np.isfinite(step).all(axis=1)
    return step, solvable
