"""Gains for a deviation tolerance: the smallest stiffness gains whose whole deviation polytope
(eq. 19) stays inside a tolerance box, at one configuration.

The paper asks "can we adapt the control gains to compensate for this deviation?"; for a
linear prediction ε̂ = H f and a box of loads this has an exact answer. The polytope is inside
the tolerance box ``[ε_lo, ε_hi]`` if and only if the images of the load box's vertices are
(a polytope is the hull of its vertices, the tolerance box is convex), that is, for every
load vertex v and axis i, ``ε_lo,i ≤ (H v)_i ≤ ε_hi,i``.

The gains tuned are those a controller declares as stiffnesses (:attr:`controllers.Gain.stiffness`),
all their values together, k; the others keep theirs. How H depends on k decides the method:

- H = Σ_j G_j / k_j with each part in one row of its own (``cartesian_ct``, eq. 13, and
  ``jacobian_transpose``, eq. 18: row i of H is a row A_i that does not depend on the gains,
  divided by the translational gain k_i; their ``stiffness_parts``): each axis has its own
  closed form, ``k_i = max(max_v A_i v / ε_hi,i, min_v A_i v / ε_lo,i)``, the support values of
  A_i over the load box; the rotational gains, which move no tool point, keep their values.
- H = Σ_j G_j / k_j otherwise (``joint_ct``, eq. 8: G_j = J_p,:j (M⁻¹ Jᵀ)_j,:, of rank one):
  the constraints are linear in x = 1/k, and minimising Σ_j k_j = Σ_j 1/x_j is a smooth convex
  problem (SLSQP, then scaled onto the constraints so that the polytope is inside to
  round-off).
- Any other controller (no ``stiffness_parts``: a plugin, whose H may come from its control law,
  :mod:`harness.prediction.compliance`): min Σ_j k_j over log k by SLSQP, the vertex images and
  their derivatives evaluated on the controller's own compliance, then the gains scaled by a
  common factor until the polytope touches the tolerance from inside.

A gain that cannot move the tool point (a zero part; or, numerically, a polytope that does not
change with it, as the Panda's joint 7 that turns about the tool axis) is not constrained by a
position tolerance at all: it keeps the value it had.

These gains are the minimum for the linear polytope at that configuration: the robot deviates
by the change of H over the deviation on top. ``margin`` asks for the polytope scaled by
(1 + margin) to fit instead, i.e. the tolerance divided by (1 + margin); the campaign's
``summary.json`` records the scale that its simulated deviations needed
(``margin_apriori_scale``).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from controllers import Controller
from controllers.base import TASK_DIM
from harness.errors import HarnessError
from harness.numerics.box import Box
from harness.prediction.compliance import FORCE, WRENCH, compliance
from harness.prediction.dynamics import PinocchioDynamics
from harness.prediction.polytopes import Zonotopes, zonotopes

# A joint whose position-Jacobian column is this small relative to the largest cannot move
# the tool point.
NO_INFLUENCE_RTOL = 1e-9
# Numerically: a gain whose 0.1 % change moves the vertex images by less than this fraction of
# what the most influential gain's moves them has no influence (a compliance computed from the
# law is exact to ~1e-9 relative, so noise stays far below).
NO_INFLUENCE_NUMERICAL = 1e-6
LOG_STEP = 1e-6  # forward-difference step of the vertex images in log k
SEARCH_ITER = 300  # SLSQP iterations at most
SCALE_ITER = 60  # common-factor rescalings at most, onto the tolerance


class GainsError(HarnessError):
    """No gains meet the request: a tolerance that does not hold zero deviation strictly inside,
    a controller without stiffness gains, or a solver that failed (the message says which)."""


@dataclass(frozen=True)
class ToleranceGains:
    """The smallest gains for a tolerance, and what they give.

    Attributes:
        names: the stiffness gains tuned, in declaration order (``kp`` for the built-ins).
        kp: their values, one after the other, as a scenario takes them (n for ``joint_ct``, 6
            for the Cartesian laws: x, y, z, then rotation) [their units].
        gains: every gain the controller is built with, the stiffness gains replaced by these.
        held: indices into ``kp`` of the values kept, unconstrained by the tolerance.
        polytope: the deviation polytope with these gains (a batch of one) [m].
        tolerance: the tolerance box the polytope was fitted to, margin included [m].
    """

    names: tuple[str, ...]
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


def separable_rows(G: np.ndarray) -> np.ndarray | None:
    """For parts G (n, 3, m) each confined to one row of its own: that row of each part, −1 for
    a zero part, (n,); None when some part spans several rows or two share one."""
    support = np.abs(G).sum(axis=2) > 0  # (n, 3)
    if (support.sum(axis=1) > 1).any() or (support.sum(axis=0) > 1).any():
        return None
    return np.where(support.any(axis=1), support.argmax(axis=1), -1)


def _images_ratio(H: np.ndarray, vertices: np.ndarray, tolerance: Box) -> np.ndarray:
    """(H v)_i / ε_hi,i where positive, (H v)_i / ε_lo,i where negative, per vertex and axis:
    the polytope is inside the tolerance when every ratio is at most 1."""
    images = vertices @ H.T  # (V, 3)
    return np.where(images > 0, images / tolerance.hi, images / tolerance.lo)


def search_gains(
    H_of: Callable[[np.ndarray], np.ndarray],
    k0: np.ndarray,
    load_box: Box,
    tolerance: Box,
    *,
    min_gain: float = 0.0,
) -> tuple[np.ndarray, np.ndarray]:
    """The smallest Σ k with the polytope of H(k) in the tolerance, by a generic optimisation.

    Args:
        H_of: the compliance (3, m) for stiffness values k (n,).
        k0: the values to start from (the controller's own), > 0, (n,).
        load_box: the loads' box.
        tolerance: the deviation box [m], holding zero strictly inside.
        min_gain: a floor on every gain (0: none).

    Returns:
        (k (n,), the mask of the values held at ``k0``: those that do not move the polytope).

    Raises:
        GainsError: no gain moves the polytope, or the search failed.
    """
    from scipy.optimize import minimize

    _check_tolerance(tolerance)
    vertices = load_box.vertices()
    n = len(k0)

    def ratio(k: np.ndarray) -> np.ndarray:
        return _images_ratio(H_of(k), vertices, tolerance).reshape(-1)

    base = ratio(k0)
    influence = np.zeros(n)
    for j in range(n):
        bumped = k0.copy()
        bumped[j] *= 1.001
        influence[j] = np.abs(ratio(bumped) - base).max()
    if not (influence > 0).any():
        raise GainsError("no stiffness gain moves the deviation polytope here")
    free = influence > NO_INFLUENCE_NUMERICAL * influence.max()
    k = k0.astype(float).copy()

    def with_free(y: np.ndarray) -> np.ndarray:
        out = k.copy()
        out[free] = np.exp(y)
        return out

    k = _scale_onto(ratio, k, free, min_gain)
    y0 = np.log(k[free])
    cache: dict[bytes, np.ndarray] = {}

    def constraints(y: np.ndarray) -> np.ndarray:
        key = y.tobytes()
        if key not in cache:
            cache.clear()
            cache[key] = 1.0 - ratio(with_free(y))
        return cache[key]

    def constraints_jac(y: np.ndarray) -> np.ndarray:
        c = constraints(y)
        columns = []
        for j in range(len(y)):
            bumped = y.copy()
            bumped[j] += LOG_STEP
            columns.append((1.0 - ratio(with_free(bumped)) - c) / LOG_STEP)
        return np.stack(columns, axis=1)

    scale = float(np.exp(y0).sum())
    lower = None if min_gain <= 0 else float(np.log(min_gain))
    result = minimize(
        lambda y: float(np.exp(y).sum() / scale),
        y0,
        jac=lambda y: np.exp(y) / scale,
        method="SLSQP",
        bounds=[(lower, None)] * len(y0),
        constraints=[{"type": "ineq", "fun": constraints, "jac": constraints_jac}],
        options={"ftol": 1e-12, "maxiter": SEARCH_ITER},
    )
    if not np.isfinite(result.x).all():
        raise GainsError(f"the gain search failed: {result.message}")
    return _scale_onto(ratio, with_free(np.asarray(result.x, dtype=float)), free, min_gain), ~free


def _scale_onto(
    ratio: Callable[[np.ndarray], np.ndarray], k: np.ndarray, free: np.ndarray, min_gain: float
) -> np.ndarray:
    """The free values of k times a common factor, so that the largest vertex ratio is 1 from
    below (the polytope inside the tolerance, touching it); a compliance exactly inverse in the
    gains needs one step, one with a gain-independent part (gravity) a few."""
    k = k.copy()
    for _ in range(SCALE_ITER):
        worst = float(ratio(k).max())
        if 1.0 - 1e-12 <= worst <= 1.0:
            break
        factor = worst * (1.0 + 1e-13) if worst > 1.0 else worst
        k[free] = np.maximum(k[free] * factor, min_gain)
    else:
        if float(ratio(k).max()) > 1.0:
            raise GainsError("the gains could not be scaled onto the tolerance")
    return k


def gains_for_tolerance(
    make: Callable[[Mapping[str, Any]], Controller],
    gains: Mapping[str, Any],
    dynamics: PinocchioDynamics,
    q: np.ndarray,
    load_box: Box,
    tolerance: Box,
    *,
    margin: float = 0.0,
    min_gain: float = 0.0,
) -> ToleranceGains:
    """The smallest stiffness gains of a controller keeping its deviation polytope inside
    ``tolerance`` at one configuration.

    Args:
        make: the controller with given gains (a scenario's table, as :meth:`ControllerSpec.build`
            takes them: values as tuples).
        gains: the controller's gains as the scenario sets them (the others, and the damping
            rule, are kept); the held values come from the controller these give.
        dynamics: Pinocchio's model of the robot.
        q: the configuration [rad], (nv,).
        load_box: the loads' box: forces [N] (m = 3) or forces then torques [N; N·m] (m = 6).
        tolerance: the deviation box [m], holding zero strictly inside.
        margin: fit the polytope scaled by (1 + margin) (≥ 0) [dimensionless].
        min_gain: a floor on the computed gains (0: none) [the gain's unit].

    Raises:
        GainsError: a tolerance without zero strictly inside, a negative margin, a controller
            without stiffness gains, or a search that failed.
    """
    if margin < 0:
        raise GainsError(f"the margin must be >= 0, got {margin}")
    _check_tolerance(tolerance)
    if load_box.dim not in (3, TASK_DIM):
        raise GainsError(f"the load box has 3 (force) or 6 (wrench) axes, got {load_box.dim}")
    wrench = load_box.dim == TASK_DIM
    load = WRENCH if wrench else FORCE
    fitted = Box(tolerance.lo / (1.0 + margin), tolerance.hi / (1.0 + margin))
    given = make(gains)
    stiffness = type(given).stiffness_gains()
    if not stiffness:
        raise GainsError(f"{type(given).__name__} declares no stiffness gain to tune")
    sizes = [np.size(getattr(given, g.name)) for g in stiffness]
    kp = np.concatenate([np.ravel(getattr(given, g.name)).astype(float) for g in stiffness])
    q = np.asarray(q, dtype=float)

    def gains_with(k: np.ndarray) -> dict[str, Any]:
        values = np.split(k, np.cumsum(sizes)[:-1])
        return {
            **gains,
            **{g.name: tuple(float(v) for v in part) for g, part in zip(stiffness, values, strict=True)},
        }

    M, J = dynamics.mass_and_jacobian(q[None])
    parts = given.stiffness_parts(M[0], J[0], wrench)
    rows = None if parts is None else separable_rows(parts)
    if parts is not None and rows is not None:
        A = np.zeros((3, parts.shape[2]))
        used = rows >= 0
        A[rows[used]] = parts[used, rows[used]]
        per_row = row_scaled_gains(A, load_box, fitted)
        if min_gain > 0:
            per_row = np.maximum(per_row, min_gain)
        k = np.where(used, per_row[np.maximum(rows, 0)], np.nan)
        held = np.isnan(k)
    elif parts is not None:
        k, held = joint_gains(parts, load_box, fitted, min_gain=min_gain)
    else:

        def H_of(values: np.ndarray) -> np.ndarray:
            return compliance(make(gains_with(values)), dynamics, q[None], load)[0]

        k, held = search_gains(H_of, kp, load_box, fitted, min_gain=min_gain)
    kp = np.where(held, kp, k)
    tuned_gains = gains_with(kp)
    H = compliance(make(tuned_gains), dynamics, q[None], load)
    return ToleranceGains(
        names=tuple(g.name for g in stiffness),
        kp=kp,
        gains=tuned_gains,
        held=tuple(int(i) for i in np.flatnonzero(held)),
        polytope=zonotopes(H, load_box),
        tolerance=fitted,
    )
