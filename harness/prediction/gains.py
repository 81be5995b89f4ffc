"""Gains for a deviation tolerance: the smallest diagonal stiffness gains whose whole deviation
polytope (eq. 19) stays inside a tolerance box, at one configuration.

The paper asks "can we adapt the control gains to compensate for this deviation?"; for a
linear prediction ε̂ = H f and a box of loads this has an exact answer. The polytope is inside
the tolerance box ``[ε_lo, ε_hi]`` if and only if the images of the load box's vertices are
(a polytope is the hull of its vertices, the tolerance box is convex), that is, for every
load vertex v and axis i, ``ε_lo,i ≤ (H v)_i ≤ ε_hi,i``.

- ``cartesian_ct`` (eq. 13) and ``jacobian_transpose`` (eq. 18): row i of H is a row A_i
  that does not depend on the gains, divided by the translational gain k_i
  (A = J_p M⁻¹ Jᵀ, resp. [I 0]). So each axis has its own closed form:
  ``k_i = max(max_v A_i v / ε_hi,i, min_v A_i v / ε_lo,i)``, the support values of A_i over the
  load box; the rotational gains keep their values.
- ``joint_ct`` (eq. 8): H = Σ_j x_j G_j with x_j = 1/k_j and G_j = J_p,:j (M⁻¹ Jᵀ)_j,: (rank
  one), so the constraints are linear in x, and minimising Σ_j k_j = Σ_j 1/x_j is a smooth
  convex problem over the joints' gains (SLSQP, then scaled onto the constraints so that
  the polytope is inside to round-off). A joint that cannot move the tool point (its
  position-Jacobian column is zero, as the Panda's joint 7, which turns about the tool axis)
  is not constrained by a position tolerance at all: it keeps the gain it had.

These gains are the exact minimum for the linear polytope at that configuration: the robot
deviates by the change of H over the deviation on top. ``margin`` asks for the polytope
scaled by (1 + margin) to fit instead, i.e. the tolerance divided by (1 + margin); the
campaign's ``summary.json`` records the scale that its simulated deviations needed
(``margin_apriori_scale``).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from controllers import CONTROLLERS, CartesianComputedTorque, JacobianTranspose, JointComputedTorque
from controllers.base import TASK_DIM, gain_length, gain_vector
from harness.errors import HarnessError
from harness.prediction.polytopes import Box, Zonotopes, zonotopes

# A joint whose position-Jacobian column is this small relative to the largest cannot move
# the tool point.
NO_INFLUENCE_RTOL = 1e-9


class GainsError(HarnessError):
    """No gains meet the request: a tolerance that does not hold zero deviation strictly inside,
    a controller without a solver, or a solver that failed (the message says which)."""


@dataclass(frozen=True)
class ToleranceGains:
    """The smallest gains for a tolerance, and what they give.

    Attributes:
        controller: the controller's name.
        kp: the stiffness gains a scenario takes for it (n for ``joint_ct``, 6 for the
            others: x, y, z, then rotation) [1/s² or N/m, N·m/rad].
        gains: every gain the controller is built with, ``kp`` replaced by these.
        held: joints or task axes whose gain was kept, unconstrained by the tolerance.
        polytope: the deviation polytope with these gains (a batch of one) [m].
        tolerance: the tolerance box the polytope was fitted to, margin included [m].
    """

    controller: str
    kp: np.ndarray
    gains: dict[str, Any]
    held: tuple[int, ...]
    polytope: Zonotopes
    tolerance: Box


def _vertex_constraints(images: np.ndarray, tolerance: Box) -> tuple[np.ndarray, np.ndarray]:
    """Rows C x ≤ d of lo ≤ Σ_j x_j images_j ≤ hi, images (n, V, 3) -> C (2·V·3, n), d."""
    per_axis = images.transpose(1, 2, 0).reshape(-1, images.shape[0])  # (V·3, n)
    hi = np.tile(tolerance.hi, images.shape[1])
    lo = np.tile(tolerance.lo, images.shape[1])
    return np.vstack([per_axis, -per_axis]), np.concatenate([hi, -lo])


def _check_tolerance(tolerance: Box) -> None:
    if tolerance.dim != 3:
        raise GainsError(f"a tolerance box has 3 axes (x, y, z), got {tolerance.dim}")
    if not ((tolerance.lo < 0).all() and (tolerance.hi > 0).all()):
        raise GainsError("the tolerance box must hold zero deviation strictly inside (lo < 0 < hi)")


def row_scaled_gains(A: np.ndarray, load_box: Box, tolerance: Box) -> np.ndarray:
    """Closed form for H = diag(1/k) A: the smallest k (3,) with the polytope in the tolerance.

    Args:
        A: the compliance at unit gains, (3, m).
        load_box: the loads' box.
        tolerance: the deviation box [m], holding zero strictly inside.

    Returns:
        k_i = max(max_v A_i v / ε_hi,i, min_v A_i v / ε_lo,i), NaN for a zero row (any gain
        meets the tolerance).
    """
    _check_tolerance(tolerance)
    images = load_box.vertices() @ A.T  # (V, 3)
    upper = images.max(axis=0) / tolerance.hi
    lower = images.min(axis=0) / tolerance.lo
    k = np.maximum(upper, lower)
    return np.where(k > 0, k, np.nan)


def joint_gains(
    G: np.ndarray, load_box: Box, tolerance: Box, *, min_gain: float = 0.0
) -> tuple[np.ndarray, np.ndarray]:
    """The smallest Σ_j k_j with Σ_j G_j v / k_j in the tolerance for every load vertex v.

    Args:
        G: the compliance's rank-one parts, (n, 3, m): H = Σ_j G_j / k_j.
        load_box: the loads' box.
        tolerance: the deviation box [m], holding zero strictly inside.
        min_gain: a floor on every gain [1/s²] (0: none).

    Returns:
        (k (n,) with NaN where a joint has no influence, the mask of those joints).

    Raises:
        GainsError: the solver failed.
    """
    from scipy.optimize import minimize

    _check_tolerance(tolerance)
    n = len(G)
    influence = np.linalg.norm(G.reshape(n, -1), axis=1)
    free = influence > NO_INFLUENCE_RTOL * influence.max()
    images = np.einsum("jim,vm->jvi", G[free], load_box.vertices())  # (n_free, V, 3)
    C, d = _vertex_constraints(images, tolerance)
    # Start from the largest common x = 1/k that meets every row, and solve in z = x / t.
    common = C.sum(axis=1)
    t = float(np.min(d[common > 0] / common[common > 0]))
    Ct = C * t
    upper = np.inf if min_gain <= 0 else 1.0 / (min_gain * t)

    def objective(z: np.ndarray) -> float:
        return float(np.sum(1.0 / z))

    def gradient(z: np.ndarray) -> np.ndarray:
        return -1.0 / z**2

    result = minimize(
        objective,
        np.full(int(free.sum()), 1.0 if np.isinf(upper) else min(1.0, upper)),
        jac=gradient,
        method="SLSQP",
        bounds=[(1e-9, None if np.isinf(upper) else upper)] * int(free.sum()),
        constraints=[{"type": "ineq", "fun": lambda z: d - Ct @ z, "jac": lambda z: -Ct}],
        options={"ftol": 1e-15, "maxiter": 1000},
    )
    if not result.success and not np.isfinite(result.x).all():
        raise GainsError(f"the joint-gain solver failed: {result.message}")
    z = np.asarray(result.x, dtype=float)
    # Onto the constraints: the rows are homogeneous in z, so scaling by the worst ratio makes
    # the polytope touch the tolerance and stay inside it to round-off.
    load = Ct @ z
    z = z * np.min(d[load > 0] / load[load > 0])
    k = np.full(n, np.nan)
    k[free] = 1.0 / (z * t)
    if min_gain > 0:
        k[free] = np.maximum(k[free], min_gain)
    return k, ~free


def joint_ct_parts(M: np.ndarray, J_world_tcp: np.ndarray, wrench: bool) -> np.ndarray:
    """G_j = J_p,:j (M⁻¹ Jᵀ)_j,:, (nv, 3, m): the joint_ct compliance is Σ_j G_j / k_j.

    Args:
        M: joint-space inertia [kg·m²], (nv, nv).
        J_world_tcp: world-aligned tool Jacobian, (6, nv).
        wrench: m = 6 (force and torque) instead of 3 (force).
    """
    J_load = J_world_tcp if wrench else J_world_tcp[:3]
    MinvJt = np.linalg.solve(M, J_load.T)  # (nv, m)
    return np.einsum("ij,jm->jim", J_world_tcp[:3], MinvJt)


def gains_for_tolerance(
    name: str,
    n_joints: int,
    gains: Mapping[str, Any],
    M: np.ndarray,
    J_world_tcp: np.ndarray,
    load_box: Box,
    tolerance: Box,
    *,
    margin: float = 0.0,
    min_gain: float = 0.0,
) -> ToleranceGains:
    """The smallest stiffness gains of a controller keeping its deviation polytope inside
    ``tolerance`` at one configuration.

    Args:
        name: the controller (``joint_ct``, ``cartesian_ct`` or ``jacobian_transpose``).
        n_joints: the robot's joints.
        gains: the controller's gains as a scenario sets them (``kp`` required; the others,
            rotation and posture, and the damping rule, are kept); the held gains come from
            its ``kp``.
        M: joint-space inertia at the configuration [kg·m²], (nv, nv).
        J_world_tcp: world-aligned tool Jacobian there, linear rows first, (6, nv).
        load_box: the loads' box: forces [N] (m = 3) or forces then torques [N; N·m] (m = 6).
        tolerance: the deviation box [m], holding zero strictly inside.
        margin: fit the polytope scaled by (1 + margin) (≥ 0) [dimensionless].
        min_gain: a floor on the computed gains (0: none) [the gain's unit].

    Raises:
        GainsError: a tolerance without zero strictly inside, a negative margin, or a
            controller without a solver.
    """
    if margin < 0:
        raise GainsError(f"the margin must be >= 0, got {margin}")
    _check_tolerance(tolerance)
    if load_box.dim not in (3, TASK_DIM):
        raise GainsError(f"the load box has 3 (force) or 6 (wrench) axes, got {load_box.dim}")
    if name not in CONTROLLERS:
        raise GainsError(f"unknown controller {name!r}; available: {', '.join(CONTROLLERS)}")
    wrench = load_box.dim == TASK_DIM
    fitted = Box(tolerance.lo / (1.0 + margin), tolerance.hi / (1.0 + margin))
    given = CONTROLLERS[name](n_joints, **gains)
    kp = gain_vector(gains["kp"], gain_length(type(given).gains["kp"], n_joints), "kp")
    if isinstance(given, JointComputedTorque):
        G = joint_ct_parts(M, J_world_tcp, wrench)
        k, held = joint_gains(G, load_box, fitted, min_gain=min_gain)
    elif isinstance(given, CartesianComputedTorque | JacobianTranspose):
        unit = type(given)(n_joints, kp=[1.0] * TASK_DIM)
        compliance = unit.wrench_compliance if wrench else unit.compliance
        A = compliance(M[None], J_world_tcp[None])[0]
        k3 = row_scaled_gains(A, load_box, fitted)
        if min_gain > 0:
            k3 = np.maximum(k3, min_gain)
        k = np.concatenate([k3, np.full(TASK_DIM - 3, np.nan)])
        held = np.isnan(k)
    else:
        raise GainsError(f"no gains-for-tolerance solver for controller {name!r}")
    kp = np.where(held, kp, k)
    tuned_gains = {**gains, "kp": tuple(float(v) for v in kp)}
    tuned = CONTROLLERS[name](n_joints, **tuned_gains)
    compliance = tuned.wrench_compliance if wrench else tuned.compliance
    H = compliance(M[None], J_world_tcp[None])
    return ToleranceGains(
        controller=name,
        kp=kp,
        gains=tuned_gains,
        held=tuple(int(i) for i in np.flatnonzero(held)),
        polytope=zonotopes(H, load_box),
        tolerance=fitted,
    )
