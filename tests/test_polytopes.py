"""Deviation polytopes (eq. 19), admissible forces (eq. 20) and several arms (eq. 21), each
checked against an independent brute force: every box vertex mapped, then the convex hull of
the images (scipy's Qhull), and distances to the hull's triangles."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import ConvexHull

from harness.numerics.box import Box
from harness.prediction.compliance_polytopes import admissible_forces, combined_compliance, eroded_tolerance
from harness.prediction.polytopes import SingularComplianceError, zonotopes


def _random_boxes(rng: np.random.Generator, m: int) -> Box:
    return Box(rng.uniform(-3.0, -0.2, m), rng.uniform(0.2, 3.0, m))


def _triangle_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray) -> float:
    """Distance from p to triangle abc (Ericson, Real-Time Collision Detection, 5.1.5)."""
    ab, ac, ap = b - a, c - a, p - a
    d1, d2 = ab @ ap, ac @ ap
    if d1 <= 0 and d2 <= 0:
        return float(np.linalg.norm(p - a))
    bp = p - b
    d3, d4 = ab @ bp, ac @ bp
    if d3 >= 0 and d4 <= d3:
        return float(np.linalg.norm(p - b))
    vc = d1 * d4 - d3 * d2
    if vc <= 0 and d1 >= 0 and d3 <= 0:
        return float(np.linalg.norm(p - (a + d1 / (d1 - d3) * ab)))
    cp = p - c
    d5, d6 = ab @ cp, ac @ cp
    if d6 >= 0 and d5 <= d6:
        return float(np.linalg.norm(p - c))
    vb = d5 * d2 - d1 * d6
    if vb <= 0 and d2 >= 0 and d6 <= 0:
        return float(np.linalg.norm(p - (a + d2 / (d2 - d6) * ac)))
    va = d3 * d6 - d5 * d4
    if va <= 0 and (d4 - d3) >= 0 and (d5 - d6) >= 0:
        w = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        return float(np.linalg.norm(p - (b + w * (c - b))))
    denom = 1.0 / (va + vb + vc)
    return float(np.linalg.norm(p - (a + ab * vb * denom + ac * vc * denom)))


def _brute_signed_distance(hull: ConvexHull, p: np.ndarray) -> float:
    excess = hull.equations[:, :3] @ p + hull.equations[:, 3]
    if excess.max() <= 0:
        return float(excess.max())
    return min(_triangle_distance(p, *hull.points[s]) for s in hull.simplices)


def _unique_rows(a: np.ndarray, decimals: int = 9) -> np.ndarray:
    return np.unique(np.round(a, decimals) + 0.0, axis=0)


def _hull_facets(hull: ConvexHull) -> np.ndarray:
    """The hull's facets as unique (normal, offset) rows: Qhull splits each into triangles."""
    return _unique_rows(np.hstack([hull.equations[:, :3], -hull.equations[:, 3:]]), 7)


@pytest.mark.parametrize("m", [3, 6])
def test_polytopes_equal_the_hull_of_mapped_box_vertices(rng, m):
    """For random H (3 × 3 and 3 × 6) and boxes, the vertices, facets (unit rows, no duplicate),
    volume, support values and largest deviation equal those of the convex hull of all 2^m
    mapped box vertices."""
    H = rng.normal(size=(40, 3, m))
    box = _random_boxes(rng, m)
    P = zonotopes(H, box)
    assert P.general.all()
    directions = rng.normal(size=(10, 3))
    for i in range(len(H)):
        images = box.vertices() @ H[i].T
        hull = ConvexHull(images)
        np.testing.assert_array_equal(np.flatnonzero(P.is_vertex[i]), np.sort(hull.vertices))
        np.testing.assert_allclose(P.vertices(i), images[np.sort(hull.vertices)], rtol=0, atol=1e-12)
        A, b = P.halfspaces(i)
        np.testing.assert_allclose(np.linalg.norm(A, axis=1), 1.0, atol=1e-12)
        assert len(_unique_rows(A, 7)) == len(A)
        np.testing.assert_allclose(_unique_rows(np.hstack([A, b[:, None]]), 7), _hull_facets(hull), atol=2e-7)
        assert P.volume[i] == pytest.approx(hull.volume, rel=1e-10)
        np.testing.assert_allclose(
            P.support(np.broadcast_to(directions, (len(H), 10, 3)))[i],
            (directions @ images.T).max(axis=1),
            rtol=1e-12,
        )
        norm, vertex, index = P.max_deviation()
        norms = np.linalg.norm(images, axis=1)
        assert norm[i] == pytest.approx(norms.max(), rel=1e-13)
        np.testing.assert_allclose(vertex[i], images[index[i]])
        np.testing.assert_allclose(P.max_direction()[i], vertex[i] / norm[i])


@pytest.mark.parametrize("m", [3, 6])
def test_signed_distance_matches_the_hull(rng, m):
    """The signed distance of points inside and outside (negative inside) equals the brute
    force: minus the distance to the nearest hull plane inside, the distance to the nearest
    hull triangle outside."""
    H = rng.normal(size=(6, 3, m))
    box = _random_boxes(rng, m)
    P = zonotopes(H, box)
    points = rng.normal(size=(6, 40, 3)) * 3.0
    distance = P.signed_distance(points)
    assert (distance < 0).any() and (distance > 0).any()
    for i in range(len(H)):
        hull = ConvexHull(box.vertices() @ H[i].T)
        expected = [_brute_signed_distance(hull, p) for p in points[i]]
        np.testing.assert_allclose(distance[i], expected, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(P.signed_distance(points[:, 0]), distance[:, 0])


def test_vertices_are_on_the_boundary_and_contained_with_tolerance(rng):
    """A vertex has signed distance zero to round-off, so that it counts as inside with a 1 nm
    tolerance; a point 1 µm beyond the largest-deviation vertex does not."""
    H = rng.normal(size=(20, 3, 3)) * 1e-3
    P = zonotopes(H, Box.symmetric([20.0, 20.0, 20.0]))
    distance = P.signed_distance(P.vertex_points)
    assert np.abs(distance).max() < 1e-15
    assert P.contains(P.vertex_points, 1e-9).all()
    _, vertex, _ = P.max_deviation()
    beyond = vertex + 1e-6 * P.max_direction()
    assert not P.contains(beyond, 1e-9).any()


@pytest.mark.parametrize(
    "H",
    [
        np.hstack([np.diag([1 / 2000, 1 / 2000, 1 / 3000]), np.zeros((3, 3))]),  # zero generators
        np.array([[1, 0, 1, 0.3, 0, 0.2], [0, 1, 1, 0.5, 0, 0.1], [0, 0, 0, 0.7, 1, 0.3]]),  # coplanar
        np.array([[1.0, 2.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]]),  # parallel
    ],
    ids=["zero-generators", "coplanar-generators", "parallel-generators"],
)
def test_degenerate_generators_still_match_the_hull(rng, H):
    """Zero, coplanar or parallel generators (a torque column that moves nothing, structured
    maps): vertices counted once, facets merged, volume and distances still the hull's."""
    box = _random_boxes(rng, H.shape[1])
    P = zonotopes(H, box)
    images = box.vertices() @ H.T
    hull = ConvexHull(images)
    np.testing.assert_allclose(_unique_rows(P.vertices(0)), _unique_rows(images[hull.vertices]), atol=1e-12)
    assert P.is_vertex[0].sum() == len(_unique_rows(images[hull.vertices]))
    A, b = P.halfspaces(0)
    np.testing.assert_allclose(_unique_rows(np.hstack([A, b[:, None]]), 7), _hull_facets(hull), atol=2e-7)
    assert P.volume[0] == pytest.approx(hull.volume, rel=1e-10)
    points = rng.normal(size=(1, 25, 3)) * np.abs(images).max()
    expected = [_brute_signed_distance(hull, p) for p in points[0]]
    np.testing.assert_allclose(P.signed_distance(points)[0], expected, rtol=1e-7, atol=1e-12)


def test_a_singular_map_gives_a_flat_polytope(rng):
    """A rank-2 H gives a flat polytope: zero volume, the vertices of the planar hull, no
    H-representation, and distances that are never negative and match the planar brute
    force."""
    H = np.array([[1.0, 0.0, 1.0], [0.0, 1.0, 1.0], [0.0, 0.0, 0.0]])
    box = Box.symmetric([1.0, 2.0, 0.5])
    P = zonotopes(H, box)
    assert not P.full_dim[0] and P.volume[0] == 0.0
    planar = ConvexHull((box.vertices() @ H.T)[:, :2])
    np.testing.assert_allclose(
        _unique_rows(P.vertices(0)[:, :2]), _unique_rows(planar.points[planar.vertices]), atol=1e-12
    )
    with pytest.raises(ValueError, match="flat"):
        P.halfspaces(0)
    points = np.array([[[0.0, 0.0, 0.5], [0.0, 0.0, 0.0], [5.0, 0.0, 0.0]]])
    np.testing.assert_allclose(P.signed_distance(points)[0], [0.5, 0.0, 5.0 - 1.5], atol=1e-9)


def test_gauge_scales_the_polytope(rng):
    """The gauge of s·v is s for a boundary point v, so that scaling the polytope by the gauge
    is the smallest scaling that contains a point; the ray extent along u reaches the
    boundary."""
    H = rng.normal(size=(10, 3, 3))
    P = zonotopes(H, Box.symmetric([1.0, 2.0, 3.0]))
    vertices = P.vertex_points[:, :, :]
    np.testing.assert_allclose(P.gauge(vertices), 1.0, atol=1e-12)
    np.testing.assert_allclose(P.gauge(2.5 * vertices), 2.5, atol=1e-12)
    u = rng.normal(size=(10, 3))
    t = P.ray_extent(u)
    np.testing.assert_allclose(P.signed_distance(t[:, None] * u), 0.0, atol=1e-12)


def test_admissible_forces_map_onto_the_tolerance_corners(rng):
    """Eq. 20 against eq. 19: for square H, H maps the vertices of P_f onto the corners of the
    tolerance box, in its vertex order, and a force is in P_f exactly when its deviation H f
    is in the tolerance box."""
    H = rng.normal(size=(8, 3, 3)) * 1e-3 + np.eye(3) * 3e-3
    tolerance = Box(np.array([-2e-3, -1e-3, -3e-3]), np.array([2e-3, 4e-3, 1e-3]))
    P_f = admissible_forces(H, tolerance)
    np.testing.assert_allclose(
        np.einsum("kij,kvj->kvi", H, P_f.vertex_points),
        np.broadcast_to(tolerance.vertices(), (8, 8, 3)),
        atol=1e-15,
    )
    forces = rng.normal(size=(8, 200, 3)) * np.abs(P_f.vertex_points).max()
    deviation = np.einsum("kij,kpj->kpi", H, forces)
    in_tolerance = ((deviation >= tolerance.lo) & (deviation <= tolerance.hi)).all(axis=2)
    np.testing.assert_array_equal(P_f.signed_distance(forces) <= 0, in_tolerance)


def test_singular_compliance_is_named():
    """A singular H for eq. 20 raises an error naming its batch index."""
    H = np.stack([np.eye(3), np.diag([1.0, 1.0, 0.0])])
    with pytest.raises(SingularComplianceError, match="batch index 1") as info:
        admissible_forces(H, Box.symmetric([1.0, 1.0, 1.0]))
    assert info.value.indices.tolist() == [1]


def test_eroded_tolerance_leaves_room_for_every_torque(rng):
    """The tolerance eroded by a torque box holds exactly the deviations that stay in the
    tolerance whatever the torque: its corners plus the worst torque touch the tolerance."""
    H_tau = rng.normal(size=(3, 3)) * 1e-4
    torque = Box.symmetric([1.0, 1.0, 1.0])
    tolerance = Box.symmetric([2e-3, 2e-3, 2e-3])
    eroded = eroded_tolerance(tolerance, H_tau, torque)
    shifts = torque.vertices() @ H_tau.T
    worst = eroded.vertices()[:, None, :] + shifts[None]
    assert (worst <= tolerance.hi + 1e-18).all() and (worst >= tolerance.lo - 1e-18).all()
    np.testing.assert_allclose(worst.max(axis=(0, 1)), tolerance.hi, rtol=1e-12)
    with pytest.raises(ValueError, match="torque box alone"):
        eroded_tolerance(tolerance, H_tau * 100, torque)


def test_arms_holding_a_point_share_the_force(rng):
    """Eq. 21: with H = (K_1 + K_2)⁻¹, the common deviation ε = H f makes the arms' forces
    K_i ε add up to f; one arm alone gives back its own H."""
    A = rng.normal(size=(2, 5, 3, 3))
    H_arms = A @ A.transpose(0, 1, 3, 2) + np.eye(3)  # symmetric positive definite
    H = combined_compliance(H_arms)
    f = rng.normal(size=(5, 3))
    epsilon = np.einsum("kij,kj->ki", H, f)
    shares = np.einsum("rkij,rkj->rki", np.linalg.inv(H_arms), np.broadcast_to(epsilon, (2, 5, 3)))
    np.testing.assert_allclose(shares.sum(axis=0), f, atol=1e-12)
    np.testing.assert_allclose(combined_compliance(H_arms[:1]), H_arms[0], rtol=1e-12)


@pytest.mark.parametrize(
    ("lo", "hi", "message"),
    [
        ([0.0, -1.0], [0.0, 1.0], "lo < hi"),
        ([1.0], [1.0, 2.0], "different sizes"),
        ([np.inf], [1.0], "finite"),
    ],
)
def test_bad_boxes_are_refused(lo, hi, message):
    """A box with a zero or negative width, mismatched corners or infinite values is refused."""
    with pytest.raises(ValueError, match=message):
        Box(np.array(lo), np.array(hi))


def test_box_vertex_order():
    """Vertex v has coordinate k at hi when bit k of v is set: the order the campaign's vertex
    forces and ``vertices_apriori`` use."""
    vertices = Box.symmetric([1.0, 2.0, 3.0]).vertices()
    assert vertices[0].tolist() == [-1.0, -2.0, -3.0]
    assert vertices[1].tolist() == [1.0, -2.0, -3.0]
    assert vertices[6].tolist() == [-1.0, 2.0, 3.0]
    assert vertices[7].tolist() == [1.0, 2.0, 3.0]


@pytest.mark.filterwarnings("ignore::PendingDeprecationWarning")
def test_facets_match_pycapacity(rng):
    """The facets equal those of pycapacity's hyper_plane_shift_method (the paper's group's
    library), which builds the same H-representation one matrix at a time."""
    from pycapacity.algorithms import hyper_plane_shift_method

    for m in (3, 6):
        H = rng.normal(size=(5, 3, m))
        box = _random_boxes(rng, m)
        P = zonotopes(H, box)
        for i in range(len(H)):
            A_ref, b_ref = hyper_plane_shift_method(H[i], box.lo, box.hi)
            A, b = P.halfspaces(i)
            np.testing.assert_allclose(
                _unique_rows(np.hstack([A, b[:, None]]), 8),
                _unique_rows(np.hstack([A_ref, np.reshape(b_ref, (-1, 1))]), 8),
                atol=1e-8,
            )
