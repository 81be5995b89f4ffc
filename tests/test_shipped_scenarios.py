"""Every scenario file shipped in ``scenarios/`` runs, shrunk, through ``run-campaign`` and
``campaign-report`` and writes what it promises; a new file is covered without editing this
test (the parametrisation is a glob)."""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any

import pandas as pd
import pytest

from harness.campaign import store
from harness.campaign.sweep import SWEEP_MANIFEST, SWEEP_TABLE
from harness.kinds.registry import load_campaign_scenario
from harness.scenario.arms import ArmsScenario
from harness.scenario.two_arms import TwoArmScenario
from tests import shipped_scenarios
from tests.shipped_scenarios import campaign_folders, promised_outputs, shipped, shrink


def test_every_shipped_file_is_covered_and_its_toml_survives_the_rewrite():
    """The glob finds every shipped scenario, and the TOML writer gives back what the file
    holds: a shrunk file differs from the original only where :func:`shrink` changes it."""
    files = shipped()
    assert {p.name for p in files} == {p.name for p in shipped_scenarios.SCENARIOS.glob("*.toml")}
    assert "paper-random.toml" in {p.name for p in files} and len(files) >= 12
    for path in files:
        data = tomllib.loads(path.read_text())
        assert tomllib.loads(shipped_scenarios.dumps(data)) == data, path.name


def _params() -> list[Any]:
    return [pytest.param(path, id=path.stem) for path in shipped()]


@pytest.mark.parametrize("path", _params())
def test_shipped_scenario_runs_shrunk_and_writes_what_it_promises(path: Path, tmp_path: Path):
    """The shrunk scenario parses as its kind, runs to completion (exit 0) with episodes
    simulated and kept (the statistics of kept episodes are computed), writes every output its
    file promises (each sweep point its own, the sweep its table; a two-arm campaign its
    kind's; an N-arm one its variants on each of its plants), and its report builds."""
    out = tmp_path / path.stem
    shrunk = load_campaign_scenario(_write(tmp_path, path))
    original = load_campaign_scenario(path)
    assert type(shrunk) is type(original)
    shipped_scenarios.run(path, out)
    folders = campaign_folders(out)
    if (out / SWEEP_MANIFEST).is_file():
        assert len(folders) == 1  # one point of the sweep
        assert (out / SWEEP_TABLE).is_file() and (out / "report" / "index.html").is_file()
        assert len(pd.read_parquet(out / SWEEP_TABLE)) >= 1
    for folder in folders:
        for name in promised_outputs(path):
            assert (folder / name).exists(), f"{path.name}: no {name} in {folder}"
        assert store.read_json(folder / store.MANIFEST)["complete"] is True
        assert (folder / "report" / "index.html").is_file()
        episodes = store.read_episodes_table(folder)
        simulated = episodes[episodes["status"] != "self_collision"]
        assert len(simulated) > 0, f"{path.name}: every configuration of the shrunk run self-collides"
        assert (episodes["status"] == "ok").any(), f"{path.name}: the shrunk run keeps no episode"
        if isinstance(original, ArmsScenario):
            manifest = store.read_json(folder / store.MANIFEST)
            assert manifest["scenario"]["kind"] == store.ARMS_KIND
            assert isinstance(shrunk, ArmsScenario)
            assert set(episodes["variant"]) == {v.label for v in shrunk.variants()}
            assert set(episodes["plant"]) == set(shrunk.plants)
        elif isinstance(original, TwoArmScenario):
            manifest = store.read_json(folder / store.MANIFEST)
            assert manifest["scenario"]["kind"] == store.TWO_ARM_KIND
            assert isinstance(shrunk, TwoArmScenario)
            assert set(episodes["variant"]) == {v.label for v in shrunk.variants()}
        else:
            assert set(episodes["controller"]) == {c.name for c in original.controllers}


def _write(tmp_path: Path, path: Path) -> Path:
    shrunk = tmp_path / f"shrunk-{path.name}"
    shrunk.write_text(shrink(path))
    return shrunk
