"""Cameras that frame what matters, and the projection of world points to pixels.

The automatic camera (``auto``) looks across the deviation and the force: its view direction is
horizontal-ish (20° down) and as perpendicular to both as can be, on the side of the tool, so
that the tool's motion and the force lie in the picture's plane; when both are vertical it looks
from a three-quarter view of the arm (for two arms, from the side of the line joining their
bases).
Its distance and aim are then fitted so that every point given (the geoms' bounding-box corners
over the shown frames, the drawn arrows and markers) lies inside the picture. Named views
(``front``, ``side``, ``back``, ``top``) are fitted the same way from a fixed direction; a name
of the model's own cameras uses that camera as it is.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from harness.errors import HarnessError

ELEVATION = -20.0  # [deg] of the automatic camera, looking down
VIEWS = {"front": (180.0, -15.0), "side": (90.0, -15.0), "back": (0.0, -15.0), "top": (90.0, -89.0)}
MARGIN = 1.08  # the framed points fill the picture up to this margin


class CameraError(HarnessError):
    """An unknown camera name; the message lists the ones available."""


def camera_names(model: mujoco.MjModel) -> list[str]:
    """The cameras ``--camera`` takes for this model: ``auto``, the named views, the model's."""
    return ["auto", *VIEWS, *(model.camera(i).name for i in range(model.ncam))]


def forward(azimuth: float, elevation: float) -> np.ndarray:
    """MuJoCo's free-camera view direction for an azimuth and elevation [deg], (3,)."""
    a, e = math.radians(azimuth), math.radians(elevation)
    return np.array([math.cos(e) * math.cos(a), math.cos(e) * math.sin(a), math.sin(e)])


def auto_direction(
    base: np.ndarray,
    tool: np.ndarray,
    deviation: np.ndarray,
    force: np.ndarray | None = None,
    across: np.ndarray | None = None,
) -> float:
    """The automatic camera's azimuth [deg]: the horizontal view direction that sees the
    deviation and the force least foreshortened, from the tool's side of the base; when both
    are vertical, across ``across`` when given (the line between two arms' bases), else a
    three-quarter view of the arm.

    The view direction v minimises Σ (u·v)² over the unit deviation and force u (their
    horizontal parts weighed by how horizontal they are): the eigenvector of the smallest
    eigenvalue of Σ u_h u_hᵀ.

    Args:
        base: where the arm stands (or the midpoint of two arms' bases) [m], (3,).
        tool: the tool point [m], (3,).
        deviation: the deviation to see (any scale), (3,).
        force: the force to see, or None.
        across: a horizontal direction to see side-on, or None.
    """
    outward = (tool - base)[:2]
    if np.linalg.norm(outward) < 1e-6:
        outward = np.array([1.0, 0.0])
    outward /= np.linalg.norm(outward)
    scatter = np.zeros((2, 2))
    for u in (deviation, force):
        if u is not None and np.isfinite(u).all() and np.linalg.norm(u) > 0:
            h = np.asarray(u, dtype=float)[:2] / np.linalg.norm(u)
            scatter += np.outer(h, h)
    if np.trace(scatter) < 0.1 and across is not None:
        h = np.asarray(across, dtype=float)[:2]
        scatter = np.outer(h, h) / max(h @ h, 1e-12)
    if np.trace(scatter) < 0.1:
        # Mostly vertical: from 40° beside the outward direction, looking back at the arm.
        angle = math.atan2(outward[1], outward[0]) + math.radians(40.0)
        view = -np.array([math.cos(angle), math.sin(angle)])
    else:
        view = np.linalg.eigh(scatter)[1][:, 0]
        # Of the two directions, the one that looks at the tool from outside.
        view = view if view @ outward < 0 else -view
    return math.degrees(math.atan2(view[1], view[0]))


def fit_camera(
    points: np.ndarray, azimuth: float, elevation: float, fovy: float, aspect: float
) -> mujoco.MjvCamera:
    """A free camera along (azimuth, elevation) [deg] whose picture holds every point.

    Args:
        points: world points to keep in view [m], (k, 3).
        azimuth, elevation: view direction [deg].
        fovy: vertical field of view [deg].
        aspect: width over height of the picture.
    """
    points = points[np.isfinite(points).all(axis=1)]
    f = forward(azimuth, elevation)
    right = np.cross(f, [0.0, 0.0, 1.0])
    right = right / np.linalg.norm(right) if np.linalg.norm(right) > 1e-9 else np.array([0.0, -1.0, 0.0])
    up = np.cross(right, f)
    ty = math.tan(math.radians(fovy) / 2)
    tx = ty * aspect
    lookat = 0.5 * (points.min(axis=0) + points.max(axis=0))
    distance = 1.0
    for _ in range(3):  # fit the distance, then centre the projected extent, twice
        rel = points - lookat
        r, u, d = rel @ right, rel @ up, rel @ f
        distance = max(float(np.max(np.abs(u) / ty - d)), float(np.max(np.abs(r) / tx - d)), 0.05) * MARGIN
        depth = distance + d
        x, y = r / depth, u / depth
        lookat = (
            lookat + right * 0.5 * (x.max() + x.min()) * distance + up * 0.5 * (y.max() + y.min()) * distance
        )
    camera = mujoco.MjvCamera()
    camera.type = mujoco.mjtCamera.mjCAMERA_FREE
    camera.lookat[:] = lookat
    camera.distance = distance
    camera.azimuth = azimuth
    camera.elevation = elevation
    return camera


def model_camera(model: mujoco.MjModel, name: str) -> mujoco.MjvCamera:
    """The model's own camera ``name``, fixed.

    Raises:
        CameraError: the model has no such camera; the message lists those available.
    """
    if name not in camera_names(model)[1 + len(VIEWS) :]:
        raise CameraError(f"--camera: unknown camera {name!r}; available: {', '.join(camera_names(model))}")
    camera = mujoco.MjvCamera()
    camera.type = mujoco.mjtCamera.mjCAMERA_FIXED
    camera.fixedcamid = model.camera(name).id
    return camera


def project(scene: mujoco.MjvScene, points: np.ndarray, width: int, height: int) -> np.ndarray:
    """Pixel coordinates (column, row from the top-left corner) of world points [m] (k, 3) in
    the last picture of ``scene``, (k, 2); what lies behind the camera is NaN.

    MuJoCo renders a mono picture from the mean of its two eye cameras, through the frustum of
    the vertical field of view, the picture's aspect widening it horizontally.
    """
    eye = mujoco.mjv_averageCamera(scene.camera[0], scene.camera[1])
    f = np.asarray(eye.forward, dtype=float)
    up = np.asarray(eye.up, dtype=float)
    right = np.cross(f, up)
    rel = np.atleast_2d(points) - np.asarray(eye.pos, dtype=float)
    depth = rel @ f
    near, top, bottom = eye.frustum_near, eye.frustum_top, eye.frustum_bottom
    half_width = 0.5 * (top - bottom) * width / height
    with np.errstate(divide="ignore", invalid="ignore"):
        x = np.where(depth > 0, (rel @ right) * near / depth, np.nan)
        y = np.where(depth > 0, (rel @ up) * near / depth, np.nan)
    column = (x - (eye.frustum_center - half_width)) / (2 * half_width) * width
    row = (top - y) / (top - bottom) * height
    return np.stack([column, row], axis=1)
