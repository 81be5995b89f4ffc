"""Which OpenGL backend renders, and one line that says why none can.

MuJoCo renders off screen through an OpenGL context of the backend named by ``MUJOCO_GL``:
``egl`` (headless, Mesa's libEGL), ``osmesa`` (headless, software) or ``glfw`` (a display). The
harness asks for ``egl`` when the user has not chosen, by setting ``MUJOCO_GL`` before it
creates a context, and creates the context of the chosen backend itself: mujoco picks its own
default when it is imported, which the rest of the harness does long before a picture is asked
for. A backend that cannot start (no library, no display, a conflicting ``PYOPENGL_PLATFORM``)
or ``MUJOCO_GL`` set to ``off`` raise :class:`RendererUnavailableError`, one line naming the backend
and the reason.
"""

from __future__ import annotations

import functools
import gc
import os
import sys
from typing import Any

from harness.errors import HarnessError

DEFAULT_BACKEND = "egl"
# MuJoCo's own words for "no rendering".
DISABLED = ("disable", "disabled", "off", "false", "0")
_HINTS = {
    "egl": "headless rendering needs Mesa's EGL (Debian: apt-get install libegl1)",
    "osmesa": "it needs the OSMesa library (Debian: apt-get install libosmesa6), or try MUJOCO_GL=egl",
    "glfw": "it needs a display; headless, set MUJOCO_GL=egl",
}


class RendererUnavailableError(HarnessError):
    """No OpenGL renderer can run in this process; the message says why, in one line."""


def backend() -> str:
    """The backend in force: ``MUJOCO_GL`` as the user set it, else ``egl`` (written to the
    environment, so that what this process starts agrees)."""
    value = os.environ.get("MUJOCO_GL")
    if value is None:
        os.environ["MUJOCO_GL"] = value = DEFAULT_BACKEND
    return value.strip().lower()


def _context_class(name: str) -> Any:
    if name in DISABLED:
        raise RendererUnavailableError(f"rendering is switched off (MUJOCO_GL={name})")
    try:
        if name == "egl":
            from mujoco.egl import GLContext
        elif name == "osmesa":
            from mujoco.osmesa import GLContext  # type: ignore[no-redef]
        elif name in ("glfw", "", "on", "true", "1", "enable", "enabled"):
            from mujoco.glfw import GLContext  # type: ignore[no-redef]
        else:
            raise RendererUnavailableError(
                f"MUJOCO_GL={name!r} is not a backend here; use egl, osmesa or glfw"
            )
    except ImportError as exc:
        raise RendererUnavailableError(
            f"no OpenGL renderer (MUJOCO_GL={name}): {_one_line(exc)}; {_HINTS.get(name, '')}".rstrip("; ")
        ) from None
    return GLContext


def _one_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[0] if text else ''}".rstrip(":. ")


def open_context(width: int, height: int) -> Any:
    """A current OpenGL context of the backend in force, of ``width`` × ``height`` pixels.

    Raises:
        RendererUnavailableError: the backend is switched off, unknown, or cannot start.
    """
    name = backend()
    cls = _context_class(name)
    problem = None
    # A context whose constructor failed complains again when it is collected (its __del__
    # frees what was never made): that second message is the same failure, not shown.
    hook, sys.unraisablehook = sys.unraisablehook, lambda unraisable: None
    try:
        context = cls(width, height)
        context.make_current()
    # Each backend fails its own way (ImportError, OSError, RuntimeError, PyOpenGL's and
    # glfw's errors, mujoco.FatalError): all of them mean "no renderer in this process".
    except Exception as exc:
        problem = _one_line(exc)
    finally:
        if problem is not None:
            gc.collect()
        sys.unraisablehook = hook
    if problem is not None:
        raise RendererUnavailableError(
            f"no OpenGL renderer (MUJOCO_GL={name}): {problem}; {_HINTS.get(name, '')}".rstrip("; ")
        )
    return context


def failure(exc: BaseException) -> RendererUnavailableError:
    """A renderer that started but cannot draw (MuJoCo's render context failed), as one line."""
    return RendererUnavailableError(f"OpenGL renderer failed (MUJOCO_GL={backend()}): {_one_line(exc)}")


@functools.cache
def unavailable_reason() -> str | None:
    """Why no renderer can run here (one line), or None when one can: a tiny context is made
    once per process and kept."""
    try:
        _PROBE.append(open_context(16, 16))
    except RendererUnavailableError as exc:
        return str(exc)
    return None


_PROBE: list[Any] = []  # the probe's context, kept alive: freeing EGL contexts at exit is noisy
