"""What the deviation polytopes give beyond eq. 19: the stiffness K = H⁻¹, eq. 20's
admissible forces for a tolerance box, the tolerance a torque box erodes, and eq. 21's
compliance of several arms holding one point."""

from __future__ import annotations

import numpy as np

from harness.numerics.box import Box
from harness.prediction.polytopes import SINGULAR_COND, SingularComplianceError, Zonotopes, zonotopes


def _check_invertible(H: np.ndarray) -> None:
    cond = np.linalg.cond(H)
    bad = np.flatnonzero(~(cond < SINGULAR_COND))
    if len(bad):
        raise SingularComplianceError(bad, cond[bad])


def stiffness(H: np.ndarray) -> np.ndarray:
    """K = H⁻¹ of square compliances (k, 3, 3) [N/m].

    Raises:
        SingularComplianceError: some H is singular (condition number above
            :data:`SINGULAR_COND`); it names their batch indices.
    """
    H = np.asarray(H, dtype=float)
    _check_invertible(H)
    return np.linalg.inv(H)


def admissible_forces(H: np.ndarray, tolerance: Box) -> Zonotopes:
    """Eq. 20: the forces whose static deviation stays in a tolerance box,
    ``P_f = {f : H f ∈ [ε_lo, ε_hi]} = {K ε : ε ∈ [ε_lo, ε_hi]}``, ``K = H⁻¹``.

    The vertices of P_f are K times the tolerance box's vertices, in its vertex order: H maps
    them onto the corners of the tolerance box.

    Args:
        H: square compliances, (k, 3, 3) [m/N].
        tolerance: the deviation box [m].

    Raises:
        SingularComplianceError: some H is singular.
    """
    return zonotopes(stiffness(H), tolerance)


def eroded_tolerance(tolerance: Box, H_torque: np.ndarray, torque_box: Box) -> Box:
    """The deviations ε such that ε + H_τ τ stays in ``tolerance`` for every τ in
    ``torque_box``: the tolerance box shrunk, axis by axis, by the torques' worst
    contribution (a Pontryagin difference of a box by a zonotope is a box).

    Args:
        tolerance: the deviation box [m].
        H_torque: the compliance's torque columns, (3, 3) [m/(N·m)].
        torque_box: the torques' box [N·m].

    Raises:
        ValueError: the torques alone can leave the tolerance on some axis.
    """
    contribution = zonotopes(H_torque, torque_box)
    eye = np.eye(3)
    upper = contribution.support(eye[None])[0]  # max over τ of (H_τ τ)_i
    lower = -contribution.support(-eye[None])[0]
    lo, hi = tolerance.lo - lower, tolerance.hi - upper
    if not (lo < hi).all():
        axes = [a for a, ok in zip("xyz", lo < hi, strict=True) if not ok]
        raise ValueError(
            f"the torque box alone can move the tool out of the tolerance along {', '.join(axes)}"
        )
    return Box(lo, hi)


def combined_compliance(H_arms: np.ndarray) -> np.ndarray:
    """Eq. 21: the compliance (Σ_i K_i)⁻¹ of several arms holding one point, K_i = H_i⁻¹.

    Args:
        H_arms: each arm's point compliance, (r, k, 3, 3) [m/N].

    Returns:
        The compliance of the point they hold together, (k, 3, 3) [m/N].

    Raises:
        SingularComplianceError: an arm's H or the summed stiffness is singular.
    """
    H_arms = np.asarray(H_arms, dtype=float)
    K = sum((stiffness(H) for H in H_arms), start=np.zeros(H_arms.shape[1:]))
    return stiffness(K)
