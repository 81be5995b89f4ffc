"""How each kind of campaign replays its episodes: one function per kind, in one table.

The campaign's kind is its manifest's ``scenario.kind`` (one arm when absent). Each entry
takes the campaign and its episode rows and returns their :class:`~harness.render.replay.Replay`:
one arm (:mod:`harness.render.replay_arm`), two arms holding a load
(:mod:`harness.render.replay_two_arms`). A measured recording's twin is one more entry: a
function that simulates the twin from its recording's manifest and returns its replays; nothing
else in the package changes.
"""

from __future__ import annotations

from collections.abc import Callable

import pandas as pd

from harness.campaign import store
from harness.render import replay_arm, replay_two_arms
from harness.render.replay import SINGLE_ARM_KIND, CampaignSource, RenderInputError, Replay, read_episodes

REPLAYS: dict[str, Callable[[CampaignSource, pd.DataFrame], list[Replay]]] = {
    SINGLE_ARM_KIND: replay_arm.replay,
    store.TWO_ARM_KIND: replay_two_arms.replay,
}


def replay_episodes(source: CampaignSource, episode_ids: list[int]) -> list[Replay]:
    """Replay these episodes of the campaign, in the order asked.

    Raises:
        RenderInputError: an id is not in the campaign, or the campaign's kind has no replay.
    """
    if source.kind not in REPLAYS:
        raise RenderInputError(
            f"{source.out_dir}: a campaign of kind {source.kind!r} has no replay; known: {', '.join(REPLAYS)}"
        )
    return REPLAYS[source.kind](source, read_episodes(source.out_dir, episode_ids))
