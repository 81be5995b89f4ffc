"""Text written on pictures (time, phase, magnification, captions) and pictures put side by
side, with Pillow and matplotlib's bundled DejaVu Sans (offline, no system font needed)."""

from __future__ import annotations

import functools
from pathlib import Path

import matplotlib
import numpy as np
from PIL import Image, ImageDraw, ImageFont

_TEXT = (20, 20, 20)
_BOX = (255, 255, 255, 190)


@functools.cache
def font(size: int) -> ImageFont.FreeTypeFont:
    """DejaVu Sans at ``size`` pixels."""
    return ImageFont.truetype(
        str(Path(matplotlib.get_data_path()) / "fonts" / "ttf" / "DejaVuSans.ttf"), size
    )


def text_size(height: int) -> int:
    """The font size [px] of a picture ``height`` pixels high: legible at 120, not huge at 1080."""
    return max(8, min(20, round(height / 18)))


def annotate(image: np.ndarray, corners: dict[str, str]) -> np.ndarray:
    """``image`` with short texts in its corners (``top left``, ``top right``, ``bottom left``),
    each on a light box."""
    picture = Image.fromarray(image).convert("RGBA")
    layer = Image.new("RGBA", picture.size, (0, 0, 0, 0))
    draw = ImageDraw.Draw(layer)
    size = text_size(picture.height)
    face = font(size)
    pad = max(1, size // 5)
    for corner, text in corners.items():
        if not text:
            continue
        left, top, right, bottom = draw.multiline_textbbox((0, 0), text, font=face, spacing=1)
        w, h = right - left, bottom - top
        x = pad if "left" in corner else picture.width - w - 2 * pad
        y = pad if "top" in corner else picture.height - h - 2 * pad
        draw.rectangle((x - pad, y - pad, x + w + pad, y + h + pad + 1), fill=_BOX)
        draw.multiline_text((x - left, y - top), text, font=face, fill=(*_TEXT, 255), spacing=1)
    return np.asarray(Image.alpha_composite(picture, layer).convert("RGB"))


def strip(images: list[np.ndarray], captions: list[str], caption_lines: int = 3) -> np.ndarray:
    """Pictures of one size side by side, each with a caption of up to ``caption_lines``
    lines below it."""
    h, w = images[0].shape[:2]
    size = text_size(h)
    band = caption_lines * (size + 3) + 6
    out = Image.new("RGB", (w * len(images), h + band), (255, 255, 255))
    draw = ImageDraw.Draw(out)
    for k, (image, caption) in enumerate(zip(images, captions, strict=True)):
        out.paste(Image.fromarray(image), (k * w, 0))
        lines = caption.splitlines()[:caption_lines]
        draw.multiline_text((k * w + 4, h + 3), "\n".join(lines), font=font(size), fill=_TEXT, spacing=3)
    return np.asarray(out)
