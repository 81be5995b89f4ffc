"""Stability of the controlled robot at rest: the linearised closed loop at an equilibrium.

At a rest configuration q̂ of the plant M(q) q̈ + h(q, q̇) = τ_ctrl(q, q̇) + J(q)ᵀ w, small
deviations (δq, δq̇) obey

    M δq̈ = K δq + D δq̇,    K = ∂r/∂q,  D = ∂τ_ctrl/∂q̇  at (q̂, 0)

(r the static residual of :mod:`harness.prediction.equilibrium`; the Coriolis torques and
∂M/∂q q̈ vanish at rest). In continuous time the state matrix is

    A = [[0, I], [M⁻¹K, M⁻¹D]],

asymptotically stable when every eigenvalue has a negative real part. The simulation and a
real robot's controller run at a fixed step dt instead, the torque held over each step, and
MuJoCo integrates with semi-implicit Euler (q̇ₖ₊₁ = q̇ₖ + dt q̈ₖ, qₖ₊₁ = qₖ + dt q̇ₖ₊₁), so
the loop the simulation runs is the map

    Φ = [[I + dt² M⁻¹K, dt (I + dt M⁻¹D)], [dt M⁻¹K, I + dt M⁻¹D]],

asymptotically stable when every eigenvalue lies inside the unit circle. High gains that are
stable in continuous time can be unstable at dt (kd dt ≳ 2); as dt → 0 both criteria agree.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# A mode counts as asymptotically stable only with this margin: Re λ < −rtol · max |λ| in
# continuous time, |z| < 1 − rtol sampled (a time constant under 10⁶ steps). A marginal mode
# (no stiffness and no damping in some direction: a double eigenvalue at 0, or at 1 sampled) is
# computed at ±√ε ≈ 1e-8 of its place, with a sign that depends on the CPU's LAPACK kernel.
STABILITY_RTOL = 1e-6


@dataclass(frozen=True)
class Stability:
    """The linearised closed loop at rest, (k,) each.

    Attributes:
        stable: whether it is asymptotically stable; False where it could not be computed.
        time_constant: the time constant of its slowest mode [s]: -1/max Re λ in continuous
            time, -dt/ln max |z| when sampled; inf at or beyond the stability limit, NaN where
            it could not be computed.
    """

    stable: np.ndarray
    time_constant: np.ndarray


def state_matrix(M: np.ndarray, K: np.ndarray, D: np.ndarray, dt: float | None = None) -> np.ndarray:
    """The linearised closed loop's state matrix, (k, 2 nv, 2 nv).

    Args:
        M: mass matrices at rest [kg·m²], (k, nv, nv).
        K: ∂(τ_ctrl - g + Jᵀ w)/∂q [N·m/rad], (k, nv, nv).
        D: ∂τ_ctrl/∂q̇ [N·m·s/rad], (k, nv, nv).
        dt: the control and integration step [s]: Φ of the sampled loop; None: A, continuous.
    """
    k, nv = M.shape[:2]
    A21 = np.linalg.solve(M, K)
    A22 = np.linalg.solve(M, D)
    eye = np.broadcast_to(np.eye(nv), (k, nv, nv))
    if dt is None:
        top = np.concatenate((np.zeros_like(A21), eye), axis=2)
        return np.concatenate((top, np.concatenate((A21, A22), axis=2)), axis=1)
    velocity = np.concatenate((dt * A21, eye + dt * A22), axis=2)
    position = np.concatenate((eye + dt**2 * A21, dt * (eye + dt * A22)), axis=2)
    return np.concatenate((position, velocity), axis=1)


def linear_stability(M: np.ndarray, K: np.ndarray, D: np.ndarray, dt: float | None = None) -> Stability:
    """Whether the linearised closed loop is asymptotically stable, from the eigenvalues of its
    state matrix (see :func:`state_matrix` for the arguments); rows with non-finite inputs
    are not stable, with a NaN time constant."""
    k = len(M)
    stable = np.zeros(k, dtype=bool)
    time_constant = np.full(k, np.nan)
    rows = np.flatnonzero(np.isfinite(M).all(axis=(1, 2)) & np.isfinite(K).all(axis=(1, 2)))
    rows = rows[np.isfinite(D[rows]).all(axis=(1, 2))]
    if len(rows) == 0:
        return Stability(stable, time_constant)
    eigenvalues = np.linalg.eigvals(state_matrix(M[rows], K[rows], D[rows], dt))
    with np.errstate(divide="ignore"):
        if dt is None:
            slowest = eigenvalues.real.max(axis=1)
            decays = slowest < -STABILITY_RTOL * np.abs(eigenvalues).max(axis=1)
            stable[rows] = decays
            time_constant[rows] = np.where(decays, -1.0 / slowest, np.inf)
        else:
            radius = np.abs(eigenvalues).max(axis=1)
            decays = radius < 1.0 - STABILITY_RTOL
            stable[rows] = decays
            time_constant[rows] = np.where(decays, -dt / np.log(radius), np.inf)
    return Stability(stable, time_constant)
