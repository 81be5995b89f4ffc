"""``python -m harness.cli SCENARIO ...`` is ``run-campaign SCENARIO ...``."""

from harness.cli.campaign import run_campaign_entry

run_campaign_entry()
