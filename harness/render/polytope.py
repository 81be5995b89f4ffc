"""``deviation-polytope --render FILE``: the arm at its configuration with each controller's
deviation polytope (eq. 19) drawn as a translucent mesh at the tool point, and the
admissible-force polytope (eq. 20) beside it when one was asked for (``--max-deviation``).

The deviation polytope is drawn in metres about the tool point, magnified by a stated factor
when it is smaller than :data:`VISIBLE_M`; the admissible forces, in newtons, are drawn beside
the tool at a stated scale (mm per N), green. One picture per controller, side by side.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from harness.render import backend, decor, overlay, scene_model, video
from harness.render import camera as cameras
from harness.render.film import nice
from harness.render.renderer import Renderer
from harness.robot.description import RobotDescription
from harness.robot.model import TCP_SITE

PANEL = (480, 360)  # [px]
DEVIATION_RGBA = (1.0, 0.5, 0.05, 0.35)
DEVIATION_EDGE_RGBA = (0.75, 0.3, 0.0, 1.0)
FORCE_RGBA = (0.1, 0.7, 0.25, 0.35)
FORCE_EDGE_RGBA = (0.0, 0.45, 0.1, 1.0)
FORCE_SIZE_M = 0.12  # [m] the drawn size of the admissible-force polytope
VISIBLE_M = 0.15  # [m] a deviation polytope smaller than this is drawn magnified
ELEVATION = -30.0  # [deg] looking down on the polytope, to see its three dimensions


def _draw_polytope(scene: mujoco.MjvScene, polygons: list[np.ndarray], face, edge, radius: float) -> None:
    decor.add_mesh(scene, polygons, face)
    for polygon in polygons:
        for a, b in zip(polygon, np.roll(polygon, -1, axis=0), strict=True):
            decor.add_segment(scene, a, b, radius, edge)


def _extent(points: np.ndarray) -> float:
    return float(np.max(np.linalg.norm(points, axis=1))) if len(points) else 0.0


def render_polytopes(
    description: RobotDescription, q: np.ndarray, panels: list[tuple[str, Any, Any]], path: Path
) -> None:
    """Write the picture of each controller's polytopes at joints ``q`` [rad].

    Args:
        description: the arm.
        q: its configuration [rad], (nv,).
        panels: per controller, its name, its deviation polytope [m] and its admissible-force
            polytope [N] or None (:class:`~harness.prediction.polytopes.Zonotopes` of one).
        path: the PNG to write.

    Raises:
        RendererUnavailableError: no renderer here.
        RenderInputError: ``path`` cannot be written.
    """
    reason = backend.unavailable_reason()
    if reason is not None:
        raise backend.RendererUnavailableError(reason)
    model = scene_model.arm_model(description)
    data = mujoco.MjData(model)
    data.qpos[:] = q
    mujoco.mj_kinematics(model, data)
    tool = data.site(TCP_SITE).xpos.copy()
    R_tool = data.site(TCP_SITE).xmat.reshape(3, 3).copy()
    corners = scene_model.geom_corners(model, data)
    scene_model.place_floor(model, float(corners[:, 2].min()))
    base = data.xpos[1].copy()
    images, captions = [], []
    with Renderer(model, *PANEL) as renderer:
        for name, polytope, admissible in panels:
            vertices = polytope.vertices(0)
            extent = _extent(vertices)
            k = 1.0 if extent >= VISIBLE_M or extent == 0 else nice(VISIBLE_M / extent)
            deviation = [tool + k * p for p in polytope.facets(0)]
            direction = polytope.max_direction()[0]
            azimuth = cameras.auto_direction(base, tool, direction)
            forward = cameras.forward(azimuth, ELEVATION)
            right = np.cross(forward, [0.0, 0.0, 1.0])
            right /= np.linalg.norm(right)
            points = [corners, tool + k * vertices]
            forces: list[np.ndarray] = []
            scale = 0.0
            if admissible is not None and admissible.full_dim[0]:
                force_vertices = admissible.vertices(0)
                scale = 1.0 / nice(_extent(force_vertices) / FORCE_SIZE_M)  # [m/N]
                beside = tool + right * (k * extent + FORCE_SIZE_M + 0.05)
                forces = [beside + scale * p for p in admissible.facets(0)]
                points.append(beside + scale * force_vertices)
            camera = cameras.fit_camera(
                np.concatenate(points), azimuth, ELEVATION, float(model.vis.global_.fovy), PANEL[0] / PANEL[1]
            )
            renderer.update(data, camera)
            px = 2 * camera.distance * np.tan(np.radians(model.vis.global_.fovy) / 2) / PANEL[1]
            decor.add_frame(renderer.scene, tool, R_tool, max(0.05, 12 * px), alpha=0.6)
            _draw_polytope(
                renderer.scene, deviation, DEVIATION_RGBA, DEVIATION_EDGE_RGBA, max(0.001, 0.5 * px)
            )
            if forces:
                _draw_polytope(renderer.scene, forces, FORCE_RGBA, FORCE_EDGE_RGBA, max(0.001, 0.5 * px))
            texts = {"top left": name, "top right": f"deviation ×{k:g}" if k != 1 else ""}
            if forces:
                texts["bottom left"] = f"forces (green): {scale * 1e3:g} mm per N"
            images.append(overlay.annotate(renderer.render(), texts))
            summary = polytope.max_deviation()
            captions.append(
                f"deviation polytope (orange)\nvolume {float(polytope.volume[0]):.3g} m³, "
                f"largest {float(summary[0][0]) * 1e3:.3g} mm"
            )
    video.write_png(path, overlay.strip(images, captions, caption_lines=2))
