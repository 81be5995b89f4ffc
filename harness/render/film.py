"""An episode's pictures: the replayed robot with the force, the poses and the path drawn.

What each frame shows:

- the arm(s) at the sample's configuration; after the force onset, their joint displacement
  from the onset is multiplied by the **magnification** k, stated on the picture (``deviation
  ×k``), when the deviation is too small to see (below :data:`VISIBLE_M`); k is 1, 2 or 5 times
  a power of ten. The drawn tool then moves k times as far, to first order;
- the **force arrow** at the drawn tool point (the hook, for an object two arms hold), along the
  force, :data:`ARROW_M` long for the episode's force (its scale, in m/N, in the caption),
  grey before the onset (the force to come), red while it acts, light grey after the release;
- the **commanded pose** (the tool frame at q*) and the **predicted static pose** (the tool
  frame moved by k times the prediction) as ghost frames, x red, y green, z blue; the
  predicted one carries an orange ball;
- the **tool path** since the onset, k times magnified about the onset's position, in blue;
- the links of a self-collision in red.

The samples are the episode's fixed timeline (:class:`~harness.render.replay.Replay`): a
frame at or after the static state says how long settling went on that the timeline leaves
out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from harness.render import camera as cameras
from harness.render import decor, overlay, scene_model
from harness.render.renderer import Renderer
from harness.render.replay import Replay

VISIBLE_M = 0.05  # [m] a deviation smaller than this is drawn magnified
ARROW_M = 0.2  # [m] the force arrow's length, whatever the force
MAX_MAGNIFICATION = 1e6
PHASE_RGBA = {
    "hold": (0.5, 0.5, 0.5, 0.45),
    "force": (0.85, 0.08, 0.08, 1.0),
    "static": (0.85, 0.08, 0.08, 1.0),
    "end of force": (0.85, 0.08, 0.08, 1.0),  # a not_settled episode's release, still moving
    "release": (0.62, 0.62, 0.62, 0.45),
}
PATH_RGBA = (0.1, 0.42, 0.92, 1.0)
PREDICTED_RGBA = (1.0, 0.55, 0.0, 0.9)
COLLISION_RGBA = (0.95, 0.25, 0.25, 1.0)


def nice(x: float) -> float:
    """The smallest of 1, 2, 5 times a power of ten that is at least ``x`` > 0."""
    exponent = math.floor(math.log10(x))
    for step in (1.0, 2.0, 5.0, 10.0):
        if step * 10.0**exponent >= x * (1 - 1e-12):
            return step * 10.0**exponent
    return 10.0 ** (exponent + 1)


def magnification(replay: Replay) -> float:
    """The factor that makes the episode's deviation visible: 1 when its largest deviation
    during the force reaches :data:`VISIBLE_M`, else a 1-2-5 number up to
    :data:`MAX_MAGNIFICATION`; 1 when there is no deviation to see."""
    if not replay.simulated:
        return 1.0
    during = replay.point[replay.onset : replay.static + 1] - replay.point[replay.onset]
    sizes = np.linalg.norm(during, axis=1)
    size = float(np.nanmax(sizes)) if np.isfinite(sizes).any() else 0.0
    if not size > 0 or size >= VISIBLE_M:
        return 1.0
    return min(nice(VISIBLE_M / size), MAX_MAGNIFICATION)


def _format_factor(k: float) -> str:
    return f"{k:g}" if k < 1e5 else f"{k:.0e}".replace("e+0", "e")


@dataclass(frozen=True)
class View:
    """How pictures are made.

    Attributes:
        width, height: picture size [px].
        camera: ``auto``, a named view of :data:`harness.render.camera.VIEWS`, or the model's
            camera name.
        decorations: draw the arrow, the poses and the path.
        force_arrow: draw the force arrow (with ``decorations``).
        text: write the time, the phase, the magnification and the episode on the picture.
        magnify: the magnification, or None for :func:`magnification`'s.
    """

    width: int = 640
    height: int = 480
    camera: str = "auto"
    decorations: bool = True
    force_arrow: bool = True
    text: bool = True
    magnify: float | None = None


class EpisodeFilm:
    """The pictures of one replayed episode, under one fixed camera."""

    def __init__(self, replay: Replay, view: View, renderer: Renderer | None = None) -> None:
        self.replay, self.view = replay, view
        self._renderer = renderer
        self.k = view.magnify if view.magnify is not None else magnification(replay)
        self.data = mujoco.MjData(replay.model)
        r = replay
        self._ref = r.joints[r.onset] if r.simulated and np.isfinite(r.joints[r.onset]).all() else r.q_star
        self._ref_point = r.point[r.onset] if r.simulated else r.point[0]
        force_n = float(np.linalg.norm(r.force))
        self.arrow_scale = nice(ARROW_M / force_n) if force_n > 0 else 0.0  # [m/N]
        r.pose(self.data, r.q_star)
        site = self.data.site(r.point_site)
        self.commanded = (site.xpos.copy(), site.xmat.reshape(3, 3).copy())
        self.camera = self._camera()
        self.meters_per_pixel = (
            2 * self.camera.distance * math.tan(math.radians(self._fovy) / 2) / view.height
        )

    @property
    def _fovy(self) -> float:
        return float(self.replay.model.vis.global_.fovy)

    # -- what is shown at a sample ------------------------------------------------------

    def joints(self, i: int) -> np.ndarray:
        """The drawn joints at sample ``i``: magnified after the onset; the last recorded ones
        after a failure."""
        r = self.replay
        q = r.joints[min(i, r.last)]
        if i < r.onset or not r.simulated:
            return q
        return self._ref + self.k * (q - self._ref)

    def shown_point(self, i: int | slice) -> np.ndarray:
        """The watched point as drawn (magnified about the onset's) [m]."""
        return self._ref_point + self.k * (self.replay.point[i] - self._ref_point)

    def phase(self, i: int) -> str:
        """``hold``, ``force``, ``static`` (the released state; ``end of force`` for an episode
        still moving then, ``not_settled``) or ``release`` at sample ``i``."""
        r = self.replay
        if not r.simulated:
            return "commanded"
        if i < r.onset:
            return "hold"
        if i < r.static:
            return "force"
        if i > r.static:
            return "release"
        return "end of force" if r.replayed_status == "not_settled" else "static"

    def predicted_point(self) -> np.ndarray:
        """The predicted static point, drawn [m]."""
        return self._ref_point + self.k * self.replay.dev_pred

    # -- the camera ---------------------------------------------------------------------

    def _samples(self) -> list[int]:
        r = self.replay
        chosen = {0, r.onset, r.last, *r.instants().values()}
        return sorted(i for i in chosen if 0 <= i < len(r.joints))

    def _camera(self) -> mujoco.MjvCamera:
        r, model, view = self.replay, self.replay.model, self.view
        corners, tips = [], []
        for i in self._samples():
            r.pose(self.data, self.joints(i))
            corners.append(scene_model.geom_corners(model, self.data))
            tips.append(self.data.site(r.point_site).xpos + r.force * self.arrow_scale)
        points = np.concatenate(corners)
        scene_model.place_floor(model, float(points[:, 2].min()))
        extra = [np.array(tips), self.commanded[0][None], self.predicted_point()[None]]
        if r.simulated:
            extra.append(self.shown_point(slice(r.onset, r.last + 1)))
        points = np.concatenate([points, *extra])
        if view.camera not in ("auto", *cameras.VIEWS):
            return cameras.model_camera(model, view.camera)
        aspect = view.width / view.height
        if view.camera != "auto":
            azimuth, elevation = cameras.VIEWS[view.camera]
            return cameras.fit_camera(points, azimuth, elevation, self._fovy, aspect)
        seen = self.k * (r.point[min(r.static, r.last)] - self._ref_point) if r.simulated else r.force
        if not np.isfinite(seen).all() or np.linalg.norm(seen) == 0:
            seen = r.force
        azimuth = cameras.auto_direction(r.base, self._ref_point, seen, r.force, r.across)
        # The same line of sight from the other side, for when the arm hides the tool.
        candidates = [
            cameras.fit_camera(points, a, cameras.ELEVATION, self._fovy, aspect)
            for a in (azimuth, azimuth + 180)
        ]
        if self._renderer is None:
            return candidates[0]
        first = self._tool_visibility(candidates[0])
        if first >= 0.9:
            return candidates[0]
        return candidates[1] if self._tool_visibility(candidates[1]) > first else candidates[0]

    def _tool_visibility(self, camera: mujoco.MjvCamera) -> float:
        """The share of the pixels around the drawn tool point (5 × 5) that show the tool's own
        body, the floor or nothing, rather than another part, at the shown static state."""
        r, renderer = self.replay, self._renderer
        assert renderer is not None
        i = min(r.static, r.last) if r.simulated else 0
        r.pose(self.data, self.joints(i))
        renderer.update(self.data, camera)
        types, ids = renderer.render_segmentation()
        column, row = cameras.project(
            renderer.scene, self.data.site(r.point_site).xpos, renderer.width, renderer.height
        )[0]
        if not np.isfinite([column, row]).all():
            return 0.0
        c0, r0 = round(float(column)), round(float(row))
        patch = (slice(max(0, r0 - 2), max(0, r0 + 3)), slice(max(0, c0 - 2), max(0, c0 + 3)))
        t, g = types[patch].ravel(), ids[patch].ravel()
        if not len(t):
            return 0.0
        tool_body = r.model.site_bodyid[r.model.site(r.point_site).id]
        body = np.where(t == mujoco.mjtObj.mjOBJ_GEOM, r.model.geom_bodyid[np.maximum(g, 0)], -1)
        return float(np.mean((t != mujoco.mjtObj.mjOBJ_GEOM) | (body == tool_body) | (body == 0)))

    # -- drawing ------------------------------------------------------------------------

    def draw(self, renderer: Renderer, i: int) -> None:
        """Fill the renderer's scene for sample ``i`` (model geoms and drawn ones)."""
        r = self.replay
        r.pose(self.data, self.joints(i))
        renderer.update(self.data, self.camera)
        scene = renderer.scene
        if r.highlight:
            for g in range(scene.ngeom):
                geom = scene.geoms[g]
                if geom.objtype == mujoco.mjtObj.mjOBJ_GEOM and geom.objid in r.highlight:
                    geom.rgba[:] = COLLISION_RGBA
        if not self.view.decorations:
            return
        px = self.meters_per_pixel
        length = max(0.06, 14 * px)
        decor.add_frame(scene, *self.commanded, length, alpha=0.55)
        predicted = self.predicted_point()
        if np.isfinite(predicted).all() and r.simulated:
            decor.add_frame(scene, predicted, self.commanded[1], length, alpha=0.55)
            decor.add_sphere(scene, predicted, max(0.008, 2.5 * px), PREDICTED_RGBA)
        if r.simulated and i > r.onset:
            decor.add_path(
                scene, self.shown_point(slice(r.onset, min(i, r.last) + 1)), max(0.003, 1.0 * px), PATH_RGBA
            )
        if r.simulated and self.arrow_scale > 0 and self.view.force_arrow:
            tool = self.data.site(r.point_site).xpos.copy()
            decor.add_arrow(
                scene, tool, r.force * self.arrow_scale, max(0.007, 1.8 * px), PHASE_RGBA[self.phase(i)]
            )

    def frame(self, renderer: Renderer, i: int) -> np.ndarray:
        """The picture at sample ``i``, (height, width, 3) uint8."""
        self.draw(renderer, i)
        image = renderer.render()
        if not self.view.text:
            return image
        return overlay.annotate(image, self.texts(i))

    def texts(self, i: int) -> dict[str, str]:
        """What is written on the picture at sample ``i``."""
        r = self.replay
        if not r.simulated:
            top = "q* (self-colliding)"
        else:
            top = f"t = {r.times[min(i, len(r.times) - 1)]:.3f} s · {self.phase(i)}"
            if i >= r.static and r.settling_cut_s > 0:
                top += f"\n+{r.settling_cut_s:.2f} s settling not shown"
        return {
            "top left": top,
            "top right": f"deviation ×{_format_factor(self.k)}" if self.k != 1 else "",
            "bottom left": f"{r.title} · ep. {r.episode_id} · {r.status}",
        }

    def frame_samples(self, fps: float) -> np.ndarray:
        """The samples of a video at ``fps`` frames per second: every 1/fps s of the timeline."""
        return frame_samples(len(self.replay.joints), self.replay.dt, fps)


def frame_samples(n_samples: int, dt: float, fps: float) -> np.ndarray:
    """Samples every 1/``fps`` s [s] of a timeline of ``n_samples`` samples ``dt`` [s] apart:
    ⌊(n_samples − 1) dt fps⌋ + 1 frames, the first at sample 0."""
    n_frames = math.floor((n_samples - 1) * dt * fps + 1e-9) + 1
    return np.minimum(np.round(np.arange(n_frames) / (fps * dt)).astype(int), n_samples - 1)
