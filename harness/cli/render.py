"""``render-episode DIR EPISODE_ID``: a video (MP4 or GIF) or a PNG strip of one episode of a
finished campaign, replayed from its scenario and configuration."""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

import numpy as np

from harness.errors import HarnessError
from harness.kinds import registry
from harness.kinds.registry import kind_of_output
from harness.render.replay import Replay

PROG = "render-episode"
DEFAULT_FPS = 25.0
MIN_SIZE = 16


def parse_size(text: str, option: str = "--size") -> tuple[int, int]:
    """``WxH`` as (width, height) [px], both even (H.264) and within bounds.

    Raises:
        argparse.ArgumentTypeError: malformed, odd, or out of bounds.
    """
    from harness.render.renderer import MAX_SIZE

    match = re.fullmatch(r"\s*(\d+)\s*[xX×]\s*(\d+)\s*", text)
    if match is None:
        raise argparse.ArgumentTypeError(
            f"{option}: expected WIDTHxHEIGHT in pixels, e.g. 640x480, got {text!r}"
        )
    width, height = int(match.group(1)), int(match.group(2))
    if not (MIN_SIZE <= width <= MAX_SIZE[0] and MIN_SIZE <= height <= MAX_SIZE[1]):
        raise argparse.ArgumentTypeError(
            f"{option}: {width}x{height} is outside {MIN_SIZE}x{MIN_SIZE} to {MAX_SIZE[0]}x{MAX_SIZE[1]}"
        )
    if width % 2 or height % 2:
        raise argparse.ArgumentTypeError(
            f"{option}: width and height must be even (H.264), got {width}x{height}"
        )
    return width, height


def _fps(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"--fps: expected a number of frames per second, got {text!r}"
        ) from None
    if not 1 <= value <= 120:
        raise argparse.ArgumentTypeError(f"--fps: must be within 1 to 120, got {text}")
    return value


def _magnify(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--magnify: expected a factor, got {text!r}") from None
    if not 1 <= value <= 1e6:
        raise argparse.ArgumentTypeError(f"--magnify: must be within 1 to 1e6, got {text}")
    return value


def main(argv: list[str] | None = None) -> int:
    """Returns 0 once written, 2 on unusable input or when no renderer can run here."""
    parser = argparse.ArgumentParser(
        prog=PROG,
        description="Replay one episode of a finished campaign and write it as a video (MP4 or GIF) "
        "or, with --frames, a PNG strip of its instants: before the force, peak transient, static, "
        "after release. The force, the commanded and predicted poses and the tool path are drawn.",
    )
    parser.add_argument("dir", type=Path, help="a campaign's output directory")
    parser.add_argument("episode_id", type=int, help="the episode (the episodes table's episode_id)")
    parser.add_argument(
        "--out", type=Path, help="file to write, .mp4 or .gif (.png with --frames); default DIR/render/"
    )
    parser.add_argument("--fps", type=_fps, default=DEFAULT_FPS, help="video frames per second (default 25)")
    parser.add_argument(
        "--size", type=parse_size, default=(640, 480), help="WIDTHxHEIGHT [px] (default 640x480)"
    )
    parser.add_argument(
        "--camera", default="auto", help="auto (default), front, side, back, top, or a model camera"
    )
    parser.add_argument(
        "--frames", action="store_true", help="write a PNG strip of the chosen instants instead"
    )
    parser.add_argument(
        "--magnify", type=_magnify, help="magnify the deviation by this factor (default: automatic)"
    )
    parser.add_argument(
        "--scenario",
        type=Path,
        help="the scenario file the campaign ran (default: the manifest's scenario_file, else a shipped "
        "one; checked by digest)",
    )
    args = parser.parse_args(argv)
    try:
        message = render_episode(args)
    except HarnessError as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 2
    print(message)
    return 0


def render_episode(args: argparse.Namespace) -> str:
    """Replay, draw and write; the summary line to print."""
    from harness.render import backend, overlay, video
    from harness.render.film import EpisodeFilm, View
    from harness.render.kinds import replay_episodes
    from harness.render.renderer import Renderer
    from harness.render.replay import RenderInputError, open_campaign

    suffix = ".png" if args.frames else ".mp4"
    out = args.out or args.dir / "render" / f"episode-{args.episode_id}{suffix}"
    if args.frames and out.suffix.lower() != ".png":
        raise RenderInputError(f"--out: a strip (--frames) is a .png, not {out.name}")
    if not args.frames and out.suffix.lower() not in video.VIDEO_SUFFIXES:
        raise RenderInputError(
            f"--out: a video is .mp4 or .gif (or pass --frames for a .png), not {out.name}"
        )
    reason = backend.unavailable_reason()
    if reason is not None:
        raise backend.RendererUnavailableError(reason)
    kind = kind_of_output(args.dir)
    if kind.replay is None:
        known = ", ".join(k.name for k in registry.KINDS if k.replay is not None)
        raise RenderInputError(f"{args.dir}: a campaign of kind {kind.name!r} has no replay; known: {known}")
    source = open_campaign(args.dir, args.scenario, scenarios=kind.replay.scenarios)
    (replay,) = replay_episodes(source, [args.episode_id], kind.replay)
    width, height = args.size
    view = View(width=width, height=height, camera=args.camera, magnify=args.magnify)
    with Renderer(replay.model, width, height) as renderer:
        film = EpisodeFilm(replay, view, renderer)
        if args.frames:
            instants = replay.instants()
            images = [film.frame(renderer, i) for i in instants.values()]
            captions = [f"{name}\nt = {replay.times[i]:.3f} s" for name, i in instants.items()]
            video.write_png(out, overlay.strip(images, captions, caption_lines=2))
            written = f"{len(images)} pictures ({', '.join(instants)})"
        else:
            samples = film.frame_samples(args.fps)
            count = video.write_video(out, (film.frame(renderer, int(i)) for i in samples), args.fps)
            written = f"{count} frames at {args.fps:g} fps"
    return "\n".join([str(out), describe(replay, film.k) + f"; {written}"])


def describe(replay: Replay, k: float) -> str:
    """One line: what was replayed, whether it matches the campaign, the magnification."""
    agree = replay.status == replay.replayed_status
    status = f"status {replay.replayed_status}" + ("" if agree else f" (the campaign's: {replay.status})")
    text = f"episode {replay.episode_id} ({replay.title}, configuration {replay.config_id}): {status}"
    if replay.simulated:
        norm = float(np.linalg.norm(replay.dev_replayed))
        if np.isfinite(norm):
            text += (
                f"; static deviation {norm * 1e3:.3g} mm, replayed − stored {replay.replay_mismatch_m:.3g} m"
            )
        if replay.settling_cut_s > 0:
            text += f"; {replay.settling_cut_s:.2f} s of settling beyond timing.force not shown"
    else:
        text += "; self-colliding: q* shown, not simulated"
    return text + f"; deviation drawn ×{k:g}"


def entry() -> None:
    """The ``render-episode`` console script."""
    sys.exit(main())
