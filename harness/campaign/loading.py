"""A campaign's scenario file of any kind: one arm (:mod:`harness.campaign.scenario`), two
arms holding a load (a ``[two_arms]`` table, :mod:`harness.campaign.two_arm_scenario`), or N arms
(``[[arms]]`` tables, :mod:`harness.campaign.arms_scenario`)."""

from __future__ import annotations

from pathlib import Path

from harness.campaign.arms_scenario import ArmsScenario, parse_arms_scenario
from harness.campaign.scenario import TWO_ARMS, Scenario, parse_scenario, read_toml
from harness.campaign.two_arm_scenario import TwoArmScenario, parse_two_arm_scenario


def load_campaign_scenario(path: str | Path) -> Scenario | TwoArmScenario | ArmsScenario:
    """Read and validate a scenario file of any kind: one arm, two arms holding a load (a
    ``[two_arms]`` table), or N arms (``[[arms]]`` tables).

    Raises:
        ScenarioError: as :func:`harness.campaign.scenario.load_scenario`, for either kind.
    """
    path = Path(path)
    data = read_toml(path)
    if TWO_ARMS in data:
        return parse_two_arm_scenario(path, data)
    if "arms" in data:
        return parse_arms_scenario(path, data)
    return parse_scenario(path, data)
