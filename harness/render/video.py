"""Writing frames: an MP4 (H.264 through imageio-ffmpeg's bundled ffmpeg), an animated GIF
(Pillow), or PNG pictures; every file written to a temporary name, then renamed."""

from __future__ import annotations

import os
import tempfile
from collections.abc import Iterable
from pathlib import Path

import numpy as np
from PIL import Image

from harness.render.replay import RenderInputError

VIDEO_SUFFIXES = (".mp4", ".gif")


def _temporary(path: Path) -> Path:
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=path.suffix, dir=path.parent)
    except OSError as exc:
        raise RenderInputError(f"cannot write {path}: {exc.strerror or exc}") from None
    os.close(fd)
    return Path(tmp)


def write_video(path: Path, frames: Iterable[np.ndarray], fps: float) -> int:
    """Write frames (height, width, 3) uint8 of one size as ``path``'s format (.mp4 or .gif);
    return how many.

    Raises:
        RenderInputError: another suffix, no ``imageio-ffmpeg`` for an MP4, or ``path``
            cannot be written.
    """
    if path.suffix.lower() not in VIDEO_SUFFIXES:
        raise RenderInputError(f"{path}: a video is .mp4 or .gif, not {path.suffix or 'no suffix'!r}")
    tmp = _temporary(path)
    try:
        count = (
            _write_mp4(tmp, frames, fps) if path.suffix.lower() == ".mp4" else _write_gif(tmp, frames, fps)
        )
        os.replace(tmp, path)
    except OSError as exc:
        raise RenderInputError(f"cannot write {path}: {exc.strerror or exc}") from None
    finally:
        tmp.unlink(missing_ok=True)
    return count


def _write_mp4(path: Path, frames: Iterable[np.ndarray], fps: float) -> int:
    try:
        import imageio_ffmpeg
    except ImportError:
        raise RenderInputError(
            "an MP4 needs imageio-ffmpeg: pip install -e '.[render]', or write a .gif"
        ) from None
    writer = None
    count = 0
    try:
        for frame in frames:
            if writer is None:
                h, w = frame.shape[:2]
                # H.264 in yuv420p wants even sizes; no rescaling to blocks of 16.
                writer = imageio_ffmpeg.write_frames(
                    str(path), (w, h), fps=fps, codec="libx264", macro_block_size=2, ffmpeg_log_level="error"
                )
                writer.send(None)
            writer.send(np.ascontiguousarray(frame))
            count += 1
    finally:
        if writer is not None:
            writer.close()
    return count


def _write_gif(path: Path, frames: Iterable[np.ndarray], fps: float) -> int:
    pictures = [Image.fromarray(frame) for frame in frames]
    if pictures:
        # GIF delays are in hundredths of a second: 1/fps rounded to 10 ms.
        pictures[0].save(
            path, format="GIF", save_all=True, append_images=pictures[1:], duration=1000.0 / fps, loop=0
        )
    return len(pictures)


def write_png(path: Path, image: np.ndarray) -> None:
    """Write one picture as a PNG.

    Raises:
        RenderInputError: ``path`` cannot be written.
    """
    tmp = _temporary(path)
    try:
        Image.fromarray(image).save(tmp, format="PNG")
        os.replace(tmp, path)
    except OSError as exc:
        raise RenderInputError(f"cannot write {path}: {exc.strerror or exc}") from None
    finally:
        tmp.unlink(missing_ok=True)


def count_frames(path: Path) -> int:
    """How many frames a video written here holds, read back (MP4 by ffmpeg, GIF by Pillow)."""
    if path.suffix.lower() == ".mp4":
        import imageio_ffmpeg

        return int(imageio_ffmpeg.count_frames_and_secs(str(path))[0])
    with Image.open(path) as image:
        return int(getattr(image, "n_frames", 1))
