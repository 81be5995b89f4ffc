"""Deviation and admissible-force polytopes (paper section III-A, eq. 19-21), exact and batched.

The static deviation is linear in the load, ε̂ = H f (eq. 8, 13, 18), so a box of loads
``lo ≤ x ≤ hi`` (forces [N], or forces then torques [N; N·m]) maps onto a zonotope of
deviations (eq. 19):

    P = {H x : lo ≤ x ≤ hi} = c + Σ_j [-g_j, g_j],   c = H (lo + hi)/2,   g_j = H_:j (hi_j - lo_j)/2.

Everything here is exact, by the hyperplane-shifting construction of the zonotope's facets
(Gouttefarde and Krut 2010, the method of ``pycapacity.algorithms.hyper_plane_shift_method``),
and vectorised over a batch of maps ``H`` (k, 3, m):

- every pair of generators (g_i, g_j) gives a facet normal n = g_i × g_j / ‖g_i × g_j‖; the
  facet's plane is shifted to the support value b = n·c + Σ_l |n·g_l|, on both sides (±n):
  this is the H-representation ``A y ≤ b`` (unit rows, duplicates removed);
- in general position (no three generators coplanar, the case of every robot configuration
  met in practice, and detected) the facet with normal n is the parallelogram
  c_f ± g_i ± g_j, c_f = c + Σ_{l ≠ i, j} sign(n·g_l) g_l; its four corners are images of box
  vertices, and together they are the polytope's vertices;
- the volume is 8 Σ_{i<j<l} |det(g_i, g_j, g_l)| (for m = 3: |det H| Π(hi - lo));
- the support value along u is u·c + Σ_j |u·g_j|, the largest deviation norm is reached at a
  vertex (the norm is convex), and the signed distance of a point is minus its distance to
  the nearest facet plane inside, its Euclidean distance to the nearest facet parallelogram
  outside.

A polytope not in general position (three coplanar generators, or a singular H, which makes it
flat) keeps its exact H-representation, volume, support and vertices (from the active facets,
or a convex hull in its affine span); its outside distances are then the exact
bounded-variable least squares min_{lo ≤ x ≤ hi} ‖H x - y‖ (scipy), one point at a time.

Eq. 20 (:func:`harness.prediction.compliance_polytopes.admissible_forces`) is the same
construction with the stiffness K = H⁻¹ and the tolerance box; eq. 21
(:func:`harness.prediction.compliance_polytopes.combined_compliance`) gives the compliance of
several arms holding one point. The boxes are :class:`harness.numerics.box.Box`.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from harness.errors import HarnessError
from harness.numerics.box import Box
from harness.prediction.polytope_vertices import vertex_mask

# Relative tolerances: a generator shorter than this fraction of the longest is zero; a pair
# whose cross product is this small relative to the two lengths is parallel; a generator
# whose direction is this close to a facet's plane lies in it.
ZERO_RTOL = 1e-12
PARALLEL_RTOL = 1e-10
COPLANAR_RTOL = 1e-9
# Two unit normals closer than this (1 - cosine) are the same facet.
DUPLICATE_TOL = 1e-12
# A matrix whose condition number exceeds this is singular for eq. 20 and 21.
SINGULAR_COND = 1e12


class SingularComplianceError(HarnessError):
    """A compliance H that cannot be inverted into a stiffness (eq. 20, 21).

    Attributes:
        indices: the positions of the singular matrices in the batch.
        cond: their condition numbers.
    """

    def __init__(self, indices: np.ndarray, cond: np.ndarray) -> None:
        self.indices = indices
        self.cond = cond
        shown = ", ".join(f"{i} (cond {c:.3g})" for i, c in zip(indices[:5], cond[:5], strict=False))
        more = f" and {len(indices) - 5} more" if len(indices) > 5 else ""
        super().__init__(f"singular compliance H at batch index {shown}{more}: H⁻¹ does not exist")


def _pairs(m: int) -> np.ndarray:
    return np.array(list(itertools.combinations(range(m), 2)), dtype=int).reshape(-1, 2)


def _triples(m: int) -> np.ndarray:
    return np.array(list(itertools.combinations(range(m), 3)), dtype=int).reshape(-1, 3)


@dataclass(frozen=True)
class Zonotopes:
    """The images ``{H x : x ∈ box}`` of one box under a batch of linear maps (eq. 19).

    Build with :func:`zonotopes`. Arrays are read-only; ``k`` is the batch size, ``m`` the
    box's dimension, ``F = m (m - 1)`` the candidate facets (two per pair of generators).

    Attributes:
        H: the maps, (k, 3, m) [output unit per input unit, e.g. m/N].
        box: the box of inputs.
        center: c = H (lo + hi)/2, (k, 3).
        generators: g_j = H_:j (hi_j - lo_j)/2, (k, m, 3): P = c + Σ_j [-g_j, g_j].
        vertex_points: images of the box's vertices, in the box's vertex order, (k, 2^m, 3).
        is_vertex: whether each image is a vertex of its polytope; of images that coincide
            (zero generators) one only, (k, 2^m).
        normals: candidate facet normals, unit, outward, (k, F, 3): pair p gives facet p
            (+n) and facet p + F/2 (-n).
        offsets: support values b along them, (k, F).
        facet_valid: facets of the H-representation: from a non-parallel pair, not a
            duplicate of an earlier facet, (k, F).
        facet_center: centre c_f of each facet parallelogram, (k, F, 3) (general position).
        facet_pair: the two generators spanning each facet, (F, 2).
        volume: the volume, (k,) [output unit³].
        full_dim: whether the polytope has a non-empty interior (rank H = 3), (k,).
        general: whether it is full-dimensional with no three coplanar generators (so its
            facets are the parallelograms above), (k,).
    """

    H: np.ndarray
    box: Box
    center: np.ndarray
    generators: np.ndarray
    vertex_points: np.ndarray
    is_vertex: np.ndarray
    normals: np.ndarray
    offsets: np.ndarray
    facet_valid: np.ndarray
    facet_center: np.ndarray
    facet_pair: np.ndarray
    volume: np.ndarray
    full_dim: np.ndarray
    general: np.ndarray

    def __len__(self) -> int:
        return len(self.H)

    # -- per-polytope views -------------------------------------------------------------

    def halfspaces(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        """H-representation ``A y ≤ b`` of polytope ``i``: unit rows (F_i, 3), offsets (F_i,).

        Raises:
            ValueError: the polytope is flat (its H-representation would need equalities).
        """
        if not self.full_dim[i]:
            raise ValueError(f"polytope {i} is flat (singular H): it has no H-representation A y ≤ b alone")
        keep = self.facet_valid[i]
        return self.normals[i, keep].copy(), self.offsets[i, keep].copy()

    def vertices(self, i: int) -> np.ndarray:
        """The vertices of polytope ``i``, (V_i, 3), in the box's vertex order."""
        return self.vertex_points[i, self.is_vertex[i]].copy()

    def facets(self, i: int) -> list[np.ndarray]:
        """The facets of polytope ``i`` as polygons, each (corners, 3) in cyclic order, for
        drawing: parallelograms in general position, else the faces of a convex hull."""
        if self.general[i]:
            out = []
            for f in np.flatnonzero(self.facet_valid[i]):
                a, b = self.generators[i, self.facet_pair[f]]
                c = self.facet_center[i, f]
                out.append(np.array([c + a + b, c + a - b, c - a - b, c - a + b]))
            return out
        if not self.full_dim[i]:
            return []
        from scipy.spatial import ConvexHull

        points = self.vertices(i)
        hull = ConvexHull(points)
        return [points[simplex] for simplex in hull.simplices]

    # -- batched queries ----------------------------------------------------------------

    def support(self, u: np.ndarray) -> np.ndarray:
        """Support values h(u) = max_{y ∈ P} u·y = u·c + Σ_j |u·g_j|.

        Args:
            u: directions, (3,), (k, 3) or (k, p, 3); not necessarily unit.

        Returns:
            (k,) or (k, p): the support value of each polytope along each direction.
        """
        u = np.asarray(u, dtype=float)
        if u.ndim == 1:
            u = np.broadcast_to(u, (len(self), 3))
        squeeze = u.ndim == 2
        u = u[:, None, :] if squeeze else u
        h = np.einsum("kpi,ki->kp", u, self.center) + np.abs(
            np.einsum("kpi,kji->kpj", u, self.generators)
        ).sum(axis=2)
        return h[:, 0] if squeeze else h

    def max_deviation(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The largest norm over each polytope, reached at a vertex.

        Returns:
            (norm (k,), the vertex reaching it (k, 3), its index in the box's vertex order
            (k,)): the largest deviation, where it is, and which input vertex causes it.
        """
        norms = np.linalg.norm(self.vertex_points, axis=2)
        index = np.argmax(norms, axis=1)
        rows = np.arange(len(self))
        return norms[rows, index], self.vertex_points[rows, index], index

    def max_direction(self) -> np.ndarray:
        """The unit vector towards the largest deviation, (k, 3); zero for a zero polytope."""
        norm, vertex, _ = self.max_deviation()
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(norm[:, None] > 0, vertex / norm[:, None], 0.0)

    def signed_distance(self, y: np.ndarray) -> np.ndarray:
        """Signed Euclidean distance of points to their polytope, negative inside [same unit].

        Args:
            y: points, (k, 3) (one per polytope) or (k, p, 3).

        Returns:
            (k,) or (k, p): minus the distance to the boundary inside, the distance to the
            polytope outside (zero on the boundary). A flat polytope has no inside: its
            values are the distances, never negative.
        """
        y = np.asarray(y, dtype=float)
        squeeze = y.ndim == 2
        y = y[:, None, :] if squeeze else y
        out = np.full(y.shape[:2], np.nan)
        general = np.flatnonzero(self.general)
        if len(general):
            out[general] = self._signed_distance_general(general, y[general])
        for i in np.flatnonzero(~self.general):
            out[i] = self._signed_distance_exact(int(i), y[i])
        return out[:, 0] if squeeze else out

    def contains(self, y: np.ndarray, tol: float) -> np.ndarray:
        """Whether points are inside, a signed distance of at most ``tol`` counting as inside."""
        return self.signed_distance(y) <= tol

    def gauge(self, y: np.ndarray) -> np.ndarray:
        """Gauge γ(y) = min{s ≥ 0 : y ∈ s P} = max_f (n_f·y) / b_f, for polytopes that hold the
        origin inside (b > 0): γ ≤ 1 inside, and y is in the polytope scaled by γ about the
        origin. NaN where a polytope does not hold the origin inside.

        Args:
            y: points, (k, 3) or (k, p, 3).

        Returns:
            (k,) or (k, p) [dimensionless].
        """
        y = np.asarray(y, dtype=float)
        squeeze = y.ndim == 2
        y = y[:, None, :] if squeeze else y
        ratio = (
            np.einsum("kpi,kfi->kpf", y, self.normals)
            / np.where(self.facet_valid, self.offsets, 1.0)[:, None, :]
        )
        ratio = np.where(self.facet_valid[:, None, :], ratio, -np.inf)
        g = ratio.max(axis=2)
        holds_origin = self.full_dim & np.where(self.facet_valid, self.offsets > 0, True).all(axis=1)
        g = np.where(holds_origin[:, None], np.maximum(g, 0.0), np.nan)
        return g[:, 0] if squeeze else g

    def ray_extent(self, u: np.ndarray) -> np.ndarray:
        """The largest t ≥ 0 with t u in the polytope: 1 / γ(u), (k,) for u (3,) or (k, 3)."""
        u = np.broadcast_to(np.asarray(u, dtype=float), (len(self), 3))
        with np.errstate(divide="ignore"):
            return 1.0 / self.gauge(u)

    # -- distances ----------------------------------------------------------------------

    def _signed_distance_general(self, rows: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Signed distances for polytopes in general position, (len(rows), p)."""
        A, b, valid = self.normals[rows], self.offsets[rows], self.facet_valid[rows]
        excess = np.einsum("kpi,kfi->kpf", y, A) - b[:, None, :]
        excess = np.where(valid[:, None, :], excess, -np.inf)
        inside_value = excess.max(axis=2)  # -(distance to the nearest facet plane) when <= 0
        g = self.generators[rows]
        u = g[:, self.facet_pair[:, 0]]  # (k, F, 3)
        w = g[:, self.facet_pair[:, 1]]
        d = y[:, :, None, :] - self.facet_center[rows][:, None, :, :]  # (k, p, F, 3)
        dist = _parallelogram_distance(d, u[:, None], w[:, None])
        dist = np.where(valid[:, None, :], dist, np.inf).min(axis=2)
        return np.where(inside_value <= 0.0, inside_value, dist)

    def _signed_distance_exact(self, i: int, y: np.ndarray) -> np.ndarray:
        """Signed distances to polytope ``i`` by bounded-variable least squares, (p,)."""
        from scipy.optimize import lsq_linear

        G = self.generators[i].T  # (3, m): P = c + G t, |t| <= 1
        out = np.empty(len(y))
        for j, point in enumerate(y):
            target = point - self.center[i]
            fit = lsq_linear(G, target, bounds=(-1.0, 1.0), method="bvls", tol=1e-15)
            out[j] = np.linalg.norm(G @ fit.x - target)
        if self.full_dim[i]:
            A, b = self.halfspaces(i)
            excess = (y @ A.T - b).max(axis=1)
            out = np.where(excess <= 0.0, excess, out)
        return out


def _parallelogram_distance(d: np.ndarray, u: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Distance from points d to parallelograms {a u + b w : |a|, |b| ≤ 1} (broadcast, (..., 3)).

    The box-constrained least squares in (a, b) is convex: its minimum is the unconstrained
    one when that lies in the square, else on one of the four edges, where it is a clamp.
    """
    uu = (u * u).sum(-1)
    ww = (w * w).sum(-1)
    uw = (u * w).sum(-1)
    du = (d * u).sum(-1)
    dw = (d * w).sum(-1)
    det = uu * ww - uw * uw
    with np.errstate(divide="ignore", invalid="ignore"):
        a0 = (ww * du - uw * dw) / det
        b0 = (uu * dw - uw * du) / det
    inside = (np.abs(a0) <= 1.0) & (np.abs(b0) <= 1.0) & (det > 0)

    def residual(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        return np.linalg.norm(d - a[..., None] * u - b[..., None] * w, axis=-1)

    best = np.where(inside, residual(np.where(inside, a0, 0.0), np.where(inside, b0, 0.0)), np.inf)
    with np.errstate(divide="ignore", invalid="ignore"):  # the invalid facets' zero edges
        for edge in (-1.0, 1.0):
            b = np.clip((dw - edge * uw) / ww, -1.0, 1.0)  # a = edge
            best = np.minimum(best, residual(np.full_like(b, edge), b))
            a = np.clip((du - edge * uw) / uu, -1.0, 1.0)  # b = edge
            best = np.minimum(best, residual(a, np.full_like(a, edge)))
    return best


def zonotopes(H: np.ndarray, box: Box) -> Zonotopes:
    """The polytopes ``{H x : x ∈ box}`` of a batch of maps (eq. 19), exactly.

    Args:
        H: linear maps, (k, 3, m) or (3, m), e.g. compliances [m/N] (m = 3) or [m/N, m/(N·m)]
            (m = 6, a wrench box).
        box: the inputs' box, of dimension m.

    Returns:
        The batch of polytopes (see :class:`Zonotopes`).

    Raises:
        ValueError: H is not (k, 3, m) with m the box's dimension (m ≥ 2), or not finite.
    """
    H = np.asarray(H, dtype=float)
    if H.ndim == 2:
        H = H[None]
    if H.ndim != 3 or H.shape[1] != 3 or H.shape[2] != box.dim or box.dim < 2:
        raise ValueError(f"H must be (k, 3, {box.dim}) for a box of dimension {box.dim}, got {H.shape}")
    if not np.isfinite(H).all():
        raise ValueError("H must be finite")
    k, m = len(H), box.dim
    center = H @ box.center
    g = (H * box.half_widths).transpose(0, 2, 1)  # (k, m, 3)
    norms = np.linalg.norm(g, axis=2)
    nonzero = norms > ZERO_RTOL * norms.max(axis=1, keepdims=True)

    vertex_points = np.einsum("kim,vm->kvi", H, box.vertices())

    pairs = _pairs(m)
    P = len(pairs)
    cross = np.cross(g[:, pairs[:, 0]], g[:, pairs[:, 1]])  # (k, P, 3)
    cross_norm = np.linalg.norm(cross, axis=2)
    scale = norms[:, pairs[:, 0]] * norms[:, pairs[:, 1]]
    pair_ok = nonzero[:, pairs[:, 0]] & nonzero[:, pairs[:, 1]] & (cross_norm > PARALLEL_RTOL * scale)
    with np.errstate(invalid="ignore", divide="ignore"):
        n = np.where(pair_ok[:, :, None], cross / cross_norm[:, :, None], 0.0)
    normals = np.concatenate([n, -n], axis=1)  # (k, F, 3)
    ok = np.concatenate([pair_ok, pair_ok], axis=1)
    proj = np.einsum("kfi,kji->kfj", normals, g)  # n_f · g_j, (k, F, m)
    offsets = np.einsum("kfi,ki->kf", normals, center) + np.abs(proj).sum(axis=2)

    # Duplicates: a facet whose normal repeats an earlier pair-valid facet's.
    F = 2 * P
    dots = np.einsum("kfi,kgi->kfg", normals, normals)
    earlier = np.tri(F, k=-1, dtype=bool)  # [f, g] true for g < f
    duplicate = ((dots > 1.0 - DUPLICATE_TOL) & earlier & ok[:, None, :]).any(axis=2)
    facet_valid = ok & ~duplicate

    # General position: every other non-zero generator strictly off each facet's plane.
    in_pair = np.zeros((F, m), dtype=bool)
    facet_pair = np.concatenate([pairs, pairs], axis=0)
    in_pair[np.arange(F), facet_pair[:, 0]] = True
    in_pair[np.arange(F), facet_pair[:, 1]] = True
    off_plane = np.abs(proj) > COPLANAR_RTOL * norms[:, None, :]
    coplanar = (~off_plane & nonzero[:, None, :] & ~in_pair[None]).any(axis=2)

    triples = _triples(m)
    if len(triples):
        dets = np.linalg.det(
            np.stack([g[:, triples[:, 0]], g[:, triples[:, 1]], g[:, triples[:, 2]]], axis=3)
        )
        volume = 8.0 * np.abs(dets).sum(axis=1)
    else:
        volume = np.zeros(k)
    # The rank at the module's own tolerance, not LAPACK's round-off one: an H that is exactly
    # rank-deficient (locked joints, a short arm) has round-off singular values near ε, whose
    # comparison with numpy's default 3ε threshold would differ from one CPU to another.
    rank = (
        np.linalg.matrix_rank(H, tol=COPLANAR_RTOL * np.linalg.norm(H, 2, axis=(1, 2)))
        if k
        else np.zeros(0, dtype=int)
    )
    full_dim = rank == 3
    general = full_dim & ~(coplanar & ok).any(axis=1)
    # A pair of parallel generators (both non-zero) leaves the facets of general position.
    parallel = nonzero[:, pairs[:, 0]] & nonzero[:, pairs[:, 1]] & ~pair_ok
    general &= ~parallel.any(axis=1)

    sign = np.sign(proj) * (~in_pair[None]) * nonzero[:, None, :]  # (k, F, m)
    facet_center = center[:, None, :] + np.einsum("kfj,kji->kfi", sign, g)

    is_vertex = vertex_mask(vertex_points, sign, facet_pair, facet_valid, general, full_dim, normals, offsets)
    arrays = (center, g, vertex_points, is_vertex, normals, offsets, facet_valid, facet_center, volume)
    for a in (*arrays, full_dim, general, H, facet_pair):
        a.setflags(write=False)
    return Zonotopes(
        H=H,
        box=box,
        center=center,
        generators=g,
        vertex_points=vertex_points,
        is_vertex=is_vertex,
        normals=normals,
        offsets=offsets,
        facet_valid=facet_valid,
        facet_center=facet_center,
        facet_pair=facet_pair,
        volume=volume,
        full_dim=full_dim,
        general=general,
    )


@dataclass(frozen=True)
class PolytopeSummary:
    """The figures a user asks of one deviation polytope.

    Attributes:
        vertices: its vertices [m], (V, 3), in the box's vertex order.
        vertex_inputs: the box vertices they are images of, (V, m).
        volume: its volume [m³].
        max_deviation: the largest deviation norm [m].
        max_direction: the unit vector towards it, (3,).
        max_vertex: the vertex reaching it [m], (3,).
    """

    vertices: np.ndarray
    vertex_inputs: np.ndarray
    volume: float
    max_deviation: float
    max_direction: np.ndarray
    max_vertex: np.ndarray

    @classmethod
    def of(cls, polytopes: Zonotopes, i: int = 0) -> PolytopeSummary:
        """The summary of polytope ``i`` of a batch."""
        norm, vertex, _ = polytopes.max_deviation()
        return cls(
            vertices=polytopes.vertices(i),
            vertex_inputs=polytopes.box.vertices()[polytopes.is_vertex[i]],
            volume=float(polytopes.volume[i]),
            max_deviation=float(norm[i]),
            max_direction=polytopes.max_direction()[i],
            max_vertex=vertex[i].copy(),
        )

    @property
    def n_vertices(self) -> int:
        """Its number of vertices."""
        return len(self.vertices)
