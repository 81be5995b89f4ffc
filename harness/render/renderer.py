"""An off-screen MuJoCo renderer: a scene, its drawing context, RGB and segmentation frames.

It is ``mujoco.Renderer``'s loop (``mjv_updateScene``, ``mjr_render``, ``mjr_readPixels``) on
a context of the backend :mod:`harness.render.backend` chose, so that the backend does not
depend on what mujoco picked when it was imported. Between :meth:`Renderer.update` and
:meth:`Renderer.render` the caller adds its own geoms to :attr:`Renderer.scene`
(:mod:`harness.render.decor`).
"""

from __future__ import annotations

from typing import Any

import mujoco
import numpy as np

from harness.render import backend

MAX_GEOMS = 4000  # the model's geoms and the drawn ones (arrows, frames, paths, polytopes)
MAX_SIZE = (3840, 2160)  # [px] the largest frame asked for


class Renderer:
    """Renders one model off screen at ``width`` × ``height`` pixels.

    Raises:
        RendererUnavailableError: no OpenGL context, or MuJoCo cannot make its render context.
    """

    def __init__(self, model: mujoco.MjModel, width: int, height: int) -> None:
        self.model, self.width, self.height = model, width, height
        self._context: Any = None
        self._mjr: Any = None
        # MuJoCo's off-screen buffer is sized by the model when the render context is made.
        model.vis.global_.offwidth = max(int(model.vis.global_.offwidth), width)
        model.vis.global_.offheight = max(int(model.vis.global_.offheight), height)
        self._context = backend.open_context(width, height)
        try:
            self.scene = mujoco.MjvScene(model, maxgeom=MAX_GEOMS)
            self._mjr = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_100)
            mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._mjr)
        except mujoco.FatalError as exc:
            self.close()
            raise backend.failure(exc) from None
        self.option = mujoco.MjvOption()
        self._rect = mujoco.MjrRect(0, 0, width, height)
        self._rgb = np.empty((height, width, 3), dtype=np.uint8)

    def update(self, data: mujoco.MjData, camera: mujoco.MjvCamera) -> None:
        """Fill the scene with the model's geoms at ``data``'s state, seen from ``camera``."""
        mujoco.mjv_updateScene(
            self.model, data, self.option, None, camera, mujoco.mjtCatBit.mjCAT_ALL, self.scene
        )

    def render(self) -> np.ndarray:
        """The scene as an RGB image, (height, width, 3) uint8, row 0 at the top."""
        self._context.make_current()
        mujoco.mjr_render(self._rect, self.scene, self._mjr)
        mujoco.mjr_readPixels(self._rgb, None, self._rect, self._mjr)
        return np.flipud(self._rgb).copy()

    def render_segmentation(self) -> tuple[np.ndarray, np.ndarray]:
        """Which object each pixel shows: its MuJoCo object type and id, (height, width) each,
        -1 where nothing is (the background)."""
        flags = self.scene.flags
        flags[mujoco.mjtRndFlag.mjRND_SEGMENT] = flags[mujoco.mjtRndFlag.mjRND_IDCOLOR] = 1
        try:
            image = self.render().astype(np.int64)
        finally:
            flags[mujoco.mjtRndFlag.mjRND_SEGMENT] = flags[mujoco.mjtRndFlag.mjRND_IDCOLOR] = 0
        # MuJoCo writes geom index + 1 as the colour (r + 256 g + 65536 b); 0 is the background.
        index = image[..., 0] + image[..., 1] * 256 + image[..., 2] * 65536 - 1
        geoms = self.scene.geoms
        types = np.array([geoms[i].objtype for i in range(self.scene.ngeom)] + [-1])
        ids = np.array([geoms[i].objid for i in range(self.scene.ngeom)] + [-1])
        index = np.where((index >= 0) & (index < self.scene.ngeom), index, self.scene.ngeom)
        return types[index], ids[index]

    def close(self) -> None:
        """Free the render context and the OpenGL context."""
        if self._mjr is not None:
            self._context.make_current()
            self._mjr.free()
            self._mjr = None
        if self._context is not None:
            self._context.free()
            self._context = None

    def __enter__(self) -> Renderer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
