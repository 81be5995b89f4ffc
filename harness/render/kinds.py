"""How a campaign's episodes are replayed: each experiment kind that has pictures carries a
:class:`Replayer` (:attr:`harness.kinds.base.ExperimentKind.replay`; one arm's and two arms'
are :data:`harness.analysis.report.robot_sections.ONE_ARM_REPLAY` and ``TWO_ARM_REPLAY``),
which its caller passes here and to :func:`harness.render.replay.open_campaign`: the renderer
itself tests no kind.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Protocol

import pandas as pd

from harness.render.replay import CampaignSource, Replay, read_episodes


class Replayer(Protocol):
    """A kind's replay: its scenario files read, its episodes simulated again."""

    def scenarios(self, path: Path, name: str | None) -> list[Any]:
        """The scenarios of the file ``path`` that may be campaign ``name``'s (a sweep's points
        included; None: whatever its name); an empty list for a file of another campaign.

        Raises:
            ScenarioError: the file cannot be read as this kind's scenario.
        """
        ...

    def replay(self, source: CampaignSource, rows: pd.DataFrame) -> list[Replay]:
        """The replays of these episode rows, in their order."""
        ...


def replay_episodes(source: CampaignSource, episode_ids: list[int], replayer: Replayer) -> list[Replay]:
    """Replay these episodes of the campaign, in the order asked, with its kind's ``replayer``.

    Raises:
        RenderInputError: an id is not in the campaign.
    """
    return replayer.replay(source, read_episodes(source.out_dir, episode_ids))
