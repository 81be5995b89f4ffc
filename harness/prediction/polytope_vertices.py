"""Which box vertices map onto a polytope's vertices (:func:`vertex_mask`): from the active
facets' corners in general position, else from a convex hull in the polytope's affine span;
duplicates dropped (:mod:`harness.prediction.polytopes`)."""

from __future__ import annotations

import numpy as np


def vertex_mask(
    vertex_points: np.ndarray,
    sign: np.ndarray,
    facet_pair: np.ndarray,
    facet_valid: np.ndarray,
    general: np.ndarray,
    full_dim: np.ndarray,
    normals: np.ndarray,
    offsets: np.ndarray,
) -> np.ndarray:
    """Which box-vertex images are vertices, (k, 2^m).

    General position: the four corners of every facet parallelogram, their bits those of
    sign(n·g_l) (a zero generator's bit left at 0, so that coinciding images count once).
    Otherwise, full-dimensional: an image on facets whose normals span R³ (three independent
    supporting planes meet in one point of P); flat: the vertices of the convex hull in the
    polytope's affine span.
    """
    k, V, _ = vertex_points.shape
    m = sign.shape[2]
    mask = np.zeros((k, V), dtype=bool)
    weights = 1 << np.arange(m)
    base = ((sign > 0) * weights).sum(axis=2)  # (k, F): bits of the other generators
    rows, cols = np.nonzero(facet_valid & general[:, None])
    for s_i in (0, 1):
        for s_j in (0, 1):
            corner = base + s_i * weights[facet_pair[:, 0]] + s_j * weights[facet_pair[:, 1]]
            mask[rows, corner[rows, cols]] = True
    for i in np.flatnonzero(~general):
        mask[i] = _vertex_mask_one(vertex_points[i], normals[i], offsets[i], facet_valid[i], full_dim[i])
    return mask


def _first_of_duplicates(points: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """True where a masked point repeats an earlier masked one (to clear), (V,)."""
    scale = max(float(np.abs(points).max()), 1e-300)
    out = np.zeros(len(points), dtype=bool)
    seen: list[np.ndarray] = []
    for v in np.flatnonzero(mask):
        if any(np.linalg.norm(points[v] - s) <= 1e-9 * scale for s in seen):
            out[v] = True
        else:
            seen.append(points[v])
    return out


def _vertex_mask_one(
    points: np.ndarray, normals: np.ndarray, offsets: np.ndarray, valid: np.ndarray, full_dim: bool
) -> np.ndarray:
    scale = max(float(np.abs(points).max()), 1e-300)
    if full_dim:
        A, b = normals[valid], offsets[valid]
        active = (b[None, :] - points @ A.T) <= 1e-9 * scale
        mask = np.array([np.linalg.matrix_rank(A[row], tol=1e-9) == 3 for row in active])
    else:
        mask = _hull_vertices_in_span(points, scale)
    return mask & ~_first_of_duplicates(points, mask)


def _hull_vertices_in_span(points: np.ndarray, scale: float) -> np.ndarray:
    """Vertices of the convex hull of points lying in an affine subspace of dimension < 3."""
    centred = points - points.mean(axis=0)
    _, s, Vt = np.linalg.svd(centred, full_matrices=False)
    dim = int((s > 1e-9 * scale).sum())
    mask = np.zeros(len(points), dtype=bool)
    if dim == 0:
        mask[0] = True
        return mask
    coords = centred @ Vt[:dim].T
    if dim == 1:
        mask[np.argmin(coords[:, 0])] = True
        mask[np.argmax(coords[:, 0])] = True
        return mask
    from scipy.spatial import ConvexHull

    mask[ConvexHull(coords).vertices] = True
    return mask
