"""Geoms drawn into a scene beside the model's own: arrows, frames, markers, paths, meshes.

Each function appends MuJoCo user geoms (``mjv_initGeom``, ``mjv_connector``) to an
``MjvScene`` after ``mjv_updateScene`` filled it, in world coordinates [m]. An arrow is a
cylinder shaft and a stepped cone head built from cylinders, whose sizes MuJoCo documents
(half-length in ``size[2]``), rather than MuJoCo's arrow geom, whose drawn length in the
classic renderer is not the ``size[2]`` that ``mjv_connector`` gives it.
"""

from __future__ import annotations

import itertools

import mujoco
import numpy as np

_CYLINDER = mujoco.mjtGeom.mjGEOM_CYLINDER
_AXIS_RGB = ((0.9, 0.15, 0.15), (0.15, 0.75, 0.2), (0.2, 0.35, 0.95))
_HEAD_STEPS = ((0.0, 2.4), (0.34, 1.7), (0.67, 0.9))  # (start along the head, radius / shaft's)


def _next(scene: mujoco.MjvScene) -> mujoco.MjvGeom | None:
    """A fresh user geom of the scene, or None when the scene is full (it is then not drawn)."""
    if scene.ngeom >= scene.maxgeom:
        return None
    geom = scene.geoms[scene.ngeom]
    scene.ngeom += 1
    return geom


def _init(geom: mujoco.MjvGeom, kind: int, rgba: tuple[float, ...]) -> None:
    mujoco.mjv_initGeom(
        geom, kind, np.zeros(3), np.zeros(3), np.eye(3).reshape(-1), np.asarray(rgba, dtype=np.float32)
    )
    geom.category = mujoco.mjtCatBit.mjCAT_DECOR


def add_segment(scene: mujoco.MjvScene, start: np.ndarray, end: np.ndarray, radius: float, rgba) -> None:
    """A cylinder of ``radius`` [m] from ``start`` to ``end`` [m]."""
    if not np.isfinite(start).all() or not np.isfinite(end).all() or np.linalg.norm(end - start) < 1e-9:
        return
    geom = _next(scene)
    if geom is not None:
        _init(geom, _CYLINDER, rgba)
        mujoco.mjv_connector(geom, _CYLINDER, radius, np.asarray(start, float), np.asarray(end, float))


def add_arrow(
    scene: mujoco.MjvScene, tail: np.ndarray, vector: np.ndarray, radius: float, rgba: tuple[float, ...]
) -> None:
    """An arrow from ``tail`` along ``vector`` (its length included) [m], shaft ``radius`` [m]."""
    length = float(np.linalg.norm(vector))
    if length < 1e-9 or not np.isfinite(vector).all():
        return
    u = vector / length
    head = min(0.3 * length, 8.0 * radius)
    shaft_end = tail + u * (length - head)
    add_segment(scene, tail, shaft_end, radius, rgba)
    for k, (start, scale) in enumerate(_HEAD_STEPS):
        stop = _HEAD_STEPS[k + 1][0] if k + 1 < len(_HEAD_STEPS) else 1.0
        add_segment(scene, shaft_end + u * head * start, shaft_end + u * head * stop, radius * scale, rgba)


def add_sphere(scene: mujoco.MjvScene, center: np.ndarray, radius: float, rgba: tuple[float, ...]) -> None:
    """A sphere marker."""
    if not np.isfinite(center).all():
        return
    geom = _next(scene)
    if geom is not None:
        _init(geom, mujoco.mjtGeom.mjGEOM_SPHERE, rgba)
        geom.size[:] = radius
        geom.pos[:] = center


def add_frame(
    scene: mujoco.MjvScene, origin: np.ndarray, R: np.ndarray, length: float, alpha: float = 1.0
) -> None:
    """A pose as three axes (x red, y green, z blue) of ``length`` [m] at ``origin``, columns
    of ``R`` the axes' directions in the world."""
    for k in range(3):
        add_segment(scene, origin, origin + R[:, k] * length, 0.06 * length, (*_AXIS_RGB[k], alpha))


def add_path(
    scene: mujoco.MjvScene, points: np.ndarray, radius: float, rgba: tuple[float, ...], max_segments: int = 80
) -> None:
    """A polyline through ``points`` [m] (k, 3), thinned to at most ``max_segments``."""
    points = points[np.isfinite(points).all(axis=1)]
    if len(points) < 2:
        return
    keep = np.unique(np.linspace(0, len(points) - 1, min(len(points), max_segments + 1)).round().astype(int))
    chosen = points[keep]
    for a, b in itertools.pairwise(chosen):
        add_segment(scene, a, b, radius, rgba)


def add_mesh(scene: mujoco.MjvScene, polygons: list[np.ndarray], rgba: tuple[float, ...]) -> None:
    """A polyhedron's faces, each a convex polygon (corners in cyclic order, 3) [m], as triangles.

    MuJoCo's triangle geom is the unit triangle (0,0,0), (1,0,0), (0,1,0) in its frame: its
    ``mat`` maps it onto each triangle (edges as the first two columns, the normal as the third).
    """
    for polygon in polygons:
        a = polygon[0]
        for b, c in itertools.pairwise(polygon[1:]):
            normal = np.cross(b - a, c - a)
            if np.linalg.norm(normal) < 1e-18:
                continue
            geom = _next(scene)
            if geom is None:
                return
            _init(geom, mujoco.mjtGeom.mjGEOM_TRIANGLE, rgba)
            geom.size[:] = 1.0
            geom.pos[:] = a
            geom.mat[:] = np.column_stack([b - a, c - a, normal / np.linalg.norm(normal)])
