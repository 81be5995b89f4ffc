"""The report's robots: per controller, a strip of pictures of the episodes behind its
statistics, each replayed from the campaign (:mod:`harness.render`).

The strip shows, in order, the kept episode whose static error is the (lower) median of the
controller's kept episodes, the kept episode of the largest absolute error, and one episode of
each exclusion reason (the first of that status, by episode id), each at its static state (a
failed episode at its last recorded state, a self-colliding one at q*). Each picture is
captioned with its configuration, episode, status and errors; ``campaign-report --videos`` adds
a video of each, linked from its caption. Without a renderer, or without the scenario file the
campaign ran, the section says why and the rest of the report is built as before. Nothing here
writes outside the report's folder.
"""

from __future__ import annotations

import html
import re
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd

from harness.analysis.figures import si_length
from harness.campaign import statistics, store
from harness.campaign.sweep import point_scenario
from harness.scenario.loader import parse_scenario, read_toml
from harness.scenario.two_arms_parser import parse_two_arm_scenario

if TYPE_CHECKING:
    from harness.render.kinds import Replayer
    from harness.render.replay import CampaignSource, Replay

PANEL = (352, 264)  # [px] each picture of a strip
VIDEO_FPS = 25.0
VIDEOS = "videos"
_ERROR_NAMES = {
    "err_online": "online",
    "err_apriori": "a priori",
    "err_exact": "exact",
    "err_6d": "6-D online",
    "err_6d_apriori": "6-D a priori",
    "err_eq22": "eq. 22",
}


@dataclass(frozen=True)
class Pick:
    """An episode chosen for a strip: its role (``median error``, ``worst kept``,
    ``excluded: REASON``) and id."""

    role: str
    episode_id: int


def choose_episodes(episodes: pd.DataFrame, controller: str, error: str) -> list[Pick]:
    """The episodes of one controller's strip (see the module's docstring).

    Args:
        episodes: the campaign's episodes, with ``controller``, ``config_id``, ``status`` and
            ``error``.
        controller: whose.
        error: the error column that ranks the kept episodes [m].
    """
    kept = statistics.kept_episodes(episodes) & (episodes["controller"] == controller)
    ranked = episodes.loc[kept & np.isfinite(episodes[error])].sort_values("episode_id")
    picks = []
    if len(ranked):
        values = ranked[error].to_numpy()
        # The lower median: an episode of the sample, whatever its size's parity.
        median = ranked.iloc[int(np.argsort(values, kind="stable")[(len(values) - 1) // 2])]
        worst = ranked.iloc[int(np.argmax(np.abs(values)))]
        picks.append(Pick("median error", int(median["episode_id"])))
        if int(worst["episode_id"]) != picks[0].episode_id:
            picks.append(Pick("worst kept", int(worst["episode_id"])))
    failed = episodes[(episodes["controller"] == controller) & (episodes["status"] != "ok")]
    for status, rows in failed.sort_values("episode_id").groupby("status", sort=False):
        picks.append(Pick(f"excluded: {status}", int(rows["episode_id"].iloc[0])))
    return picks


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "-", text).strip("-")


def _errors_text(errors: dict[str, float], sep: str = ", ") -> str:
    return sep.join(
        f"{_ERROR_NAMES.get(name, name)} {si_length(value)}"
        for name, value in errors.items()
        if np.isfinite(value)
    )


class OneArmReplay:
    """One arm's :class:`~harness.render.kinds.Replayer`: its scenario files (a sweep's points
    included) and :func:`harness.render.replay_arm.replay`, the render package imported only
    when a picture is made (a campaign never loads it, nor OpenGL)."""

    def scenarios(self, path: Path, name: str | None) -> list[Any]:
        document = read_toml(path)
        if name is not None and document.get("name") != name and "sweep" not in document:
            return []  # another campaign's file, not even parsed
        scenario = parse_scenario(path, document)
        points = () if scenario.sweep is None else scenario.sweep.points
        return [scenario, *(point_scenario(scenario, point) for point in points)]

    def replay(self, source: CampaignSource, rows: pd.DataFrame) -> list[Replay]:
        from harness.render import replay_arm

        return replay_arm.replay(source, rows)


class TwoArmReplay:
    """Two arms' :class:`~harness.render.kinds.Replayer`: the ``[two_arms]`` scenario files and
    :func:`harness.render.replay_two_arms.replay`, imported as :class:`OneArmReplay`'s."""

    def scenarios(self, path: Path, name: str | None) -> list[Any]:
        document = read_toml(path)
        if name is not None and document.get("name") != name:
            return []  # another campaign's file: not parsed (it solves its configurations)
        return [parse_two_arm_scenario(path, document)]

    def replay(self, source: CampaignSource, rows: pd.DataFrame) -> list[Replay]:
        from harness.render import replay_two_arms

        return replay_two_arms.replay(source, rows)


ONE_ARM_REPLAY = OneArmReplay()
TWO_ARM_REPLAY = TwoArmReplay()


def _note(text: str) -> str:
    return (
        '<section id="robots"><h2>The robots behind the statistics</h2>'
        f'<p class="warn">No pictures: {html.escape(text)}. The rest of the report does not need them.</p>'
        "</section>"
    )


def robots_section(
    out_dir: Path,
    controllers: list[str],
    report_dir: Path,
    *,
    videos: bool = False,
    scenario_path: Path | None = None,
    error: str = "err_online",
    replayer: Replayer,
) -> str:
    """The section's HTML (``replayer``: the campaign's kind's, :mod:`harness.render.kinds`); its
    strips (``robots-CONTROLLER.png``) and, with ``videos``, the
    episodes' videos (``videos/episode-ID.mp4``) written into ``report_dir``."""
    from harness.render import backend

    start = time.perf_counter()
    reason = backend.unavailable_reason()
    if reason is not None:
        return _note(reason)
    from harness.errors import HarnessError
    from harness.render import overlay, video
    from harness.render.film import EpisodeFilm, View
    from harness.render.kinds import replay_episodes
    from harness.render.renderer import Renderer
    from harness.render.replay import open_campaign

    try:
        source = open_campaign(out_dir, scenario_path, scenarios=replayer.scenarios)
        columns = ["episode_id", "config_id", "controller", "status", error]
        episodes = pd.read_parquet(out_dir / store.EPISODES, columns=columns)
        picks = {c: choose_episodes(episodes, c, error) for c in controllers}
        ids = [p.episode_id for chosen in picks.values() for p in chosen]
        replays = {r.episode_id: r for r in replay_episodes(source, ids, replayer)} if ids else {}
    except HarnessError as exc:
        return _note(str(exc))
    figures, made = [], 0
    renderer = None
    try:
        for controller, chosen in picks.items():
            if not chosen:
                continue
            if renderer is None:
                renderer = Renderer(replays[chosen[0].episode_id].model, *PANEL)
            images, captions, items = [], [], []
            for pick in chosen:
                replay = replays[pick.episode_id]
                film = EpisodeFilm(replay, View(*PANEL), renderer)
                instants = replay.instants()
                shown = next(instants[k] for k in ("static", "last state", "commanded") if k in instants)
                images.append(film.frame(renderer, shown))
                first = dict(list((k, v) for k, v in replay.errors.items() if np.isfinite(v))[:1])
                captions.append(
                    f"{pick.role}\nconfig {replay.config_id} · ep. {replay.episode_id} · {replay.status}\n"
                    + (f"error {_errors_text(first)}" if first else "")
                )
                link = ""
                if videos:
                    name = f"{VIDEOS}/episode-{replay.episode_id}.mp4"
                    frames = (film.frame(renderer, int(i)) for i in film.frame_samples(VIDEO_FPS))
                    video.write_video(report_dir / name, frames, VIDEO_FPS)
                    link = f' <a href="{name}">video</a>'
                items.append(_item(pick, replay, film) + link)
                made += 1
            name = f"robots-{_slug(controller)}.png"
            video.write_png(report_dir / name, overlay.strip(images, captions))
            figures.append(
                f'<figure><img src="{name}" alt="{html.escape(controller)}: its episodes">'
                f"<figcaption><code>{html.escape(controller)}</code>, left to right:<ol>"
                + "".join(f"<li>{item}</li>" for item in items)
                + "</ol></figcaption></figure>"
            )
    except HarnessError as exc:
        return _note(str(exc))
    finally:
        if renderer is not None:
            renderer.close()
    elapsed = time.perf_counter() - start
    return (
        '<section id="robots"><h2>The robots behind the statistics</h2>'
        "<p>Per controller, the kept episode of median static error, the kept episode of the largest "
        "error, and one episode of each exclusion reason, each replayed from the scenario and its "
        "configuration (the replay's static deviation is checked against the campaign's) and shown at "
        "its static state: a failed episode at its last recorded state, a self-colliding one at q* with "
        "the touching links in red. Drawn: the force at the tool point (red arrow, scale in the "
        "caption), the commanded pose and the predicted static pose (ghost frames, the predicted one "
        "with an orange ball), the tool path since the onset (blue); a deviation too small to see is "
        "magnified by the factor written on the picture.</p>"
        + "".join(figures)
        + f'<p class="note">{made} episodes replayed and drawn in {elapsed:.1f} s'
        + (f", with their videos at {VIDEO_FPS:g} fps" if videos else "")
        + f" (scenario <code>{html.escape(str(source.scenario_path))}</code>).</p></section>"
    )


def _item(pick: Pick, replay, film) -> str:
    """One episode's caption line in the page."""
    parts = [
        f"<b>{html.escape(pick.role)}</b>: configuration {replay.config_id}, episode {replay.episode_id}, "
        f"<code>{html.escape(replay.status)}</code>"
    ]
    force = float(np.linalg.norm(replay.force))
    if replay.simulated:
        parts.append(
            f"force {force:.3g} N along [{', '.join(f'{v / force:+.2f}' for v in replay.force)}] "
            f"(arrow {film.arrow_scale * 100:g} cm/N)"
        )
        deviation = float(np.linalg.norm(replay.dev_replayed))
        if np.isfinite(deviation):
            parts.append(
                f"|ε_s| {si_length(deviation)} (replayed − stored: {replay.replay_mismatch_m:.2g} m)"
            )
        if replay.status != replay.replayed_status:
            parts.append(f"the replay ended <code>{html.escape(replay.replayed_status)}</code>")
        if replay.settling_cut_s > 0:
            parts.append(f"{replay.settling_cut_s:.2f} s of settling beyond the fixed force phase not shown")
    errors = _errors_text(replay.errors)
    if errors:
        parts.append("errors " + errors)
    if film.k != 1:
        parts.append(f"deviation drawn ×{film.k:g}")
    return "; ".join(parts)
