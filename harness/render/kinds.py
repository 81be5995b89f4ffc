"""How a campaign's episodes are replayed: each experiment kind's replay is a
:data:`Replayer` (one arm: :func:`harness.render.replay_arm.replay`, two arms holding a load:
:func:`harness.render.replay_two_arms.replay`), which the kind carries
(:attr:`harness.kinds.base.ExperimentKind.replay`) and its caller passes here: the renderer
itself tests no kind.
"""

from __future__ import annotations

from collections.abc import Callable

import pandas as pd

from harness.render.replay import CampaignSource, Replay, read_episodes

# A kind's replay: the campaign and its episode rows -> their replays, in the rows' order.
Replayer = Callable[[CampaignSource, pd.DataFrame], list[Replay]]


def replay_episodes(source: CampaignSource, episode_ids: list[int], replay: Replayer) -> list[Replay]:
    """Replay these episodes of the campaign, in the order asked, with its kind's ``replay``.

    Raises:
        RenderInputError: an id is not in the campaign.
    """
    return replay(source, read_episodes(source.out_dir, episode_ids))
