"""A whole campaign on a tiny scenario: its files, their determinism, and bad input."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from harness.campaign import statistics, store
from harness.campaign.runner import run_campaign
from harness.cli.campaign import run_campaign_main
from harness.scenario.loader import load_scenario
from tests.conftest import SMALL_SCENARIO, assert_same_dataset, read_dataset, write_scenario


@pytest.fixture(scope="module")
def tiny_campaign(tmp_path_factory) -> tuple[Path, Path]:
    """The tiny scenario run once, on one worker, one configuration per shard."""
    root = tmp_path_factory.mktemp("tiny")
    scenario_path = write_scenario(root)
    out = root / "out"
    run_campaign(load_scenario(scenario_path), out, workers=1, shard_configs=1)
    return scenario_path, out


def test_campaign_writes_every_table(tiny_campaign):
    """One configs row per sample, one episode row per controller x config x force step,
    traces for the simulated episodes, a profile and a summary per controller and axis."""
    scenario_path, out = tiny_campaign
    scenario = load_scenario(scenario_path)
    data = read_dataset(out)
    n_episodes = scenario.n_configs * len(scenario.forces.steps()) * len(scenario.controllers)
    assert len(data["configs"]) == scenario.n_configs
    assert len(data["episodes"]) == n_episodes
    assert data["episodes"]["episode_id"].is_unique
    required = {
        "episode_id",
        "config_id",
        "controller",
        "axis",
        "force_n",
        "status",
        "q_star",
        "q_final",
        "dev_sim",
        "dev_pred_online",
        "dev_pred_apriori",
        "err_online",
        "err_apriori",
    }
    assert required <= set(data["episodes"].columns)
    assert data["traces"]["err"].dtype == np.float32
    assert set(data["profile"]["controller"]) <= {c.name for c in scenario.controllers}
    manifest = store.read_json(out / store.MANIFEST)
    assert manifest["complete"] and manifest["scenario_digest"] == scenario.digest()
    assert manifest["seed"] == scenario.seed and manifest["versions"]["mujoco"]
    summary = store.read_json(out / store.SUMMARY)
    assert set(summary["controllers"]) == {c.name for c in scenario.controllers}


def test_static_online_error_is_tiny_for_cartesian_and_jacobian_transpose(tiny_campaign):
    """Every settled cartesian_ct and jacobian_transpose episode of the (short, loosely
    settled) tiny campaign has an online static error below a micrometre."""
    _, out = tiny_campaign
    episodes = store.read_episodes(out)
    ok = episodes[episodes["status"] == "ok"]
    assert len(ok) > 0
    assert ok["err_online"].abs().max() < 1e-6


def test_same_seed_gives_identical_files_whatever_the_sharding(tiny_campaign, tmp_path):
    """Run again with other shards and two worker processes: every table holds the same rows
    and values, and the same seed samples the same configurations."""
    scenario_path, out = tiny_campaign
    again = tmp_path / "again"
    run_campaign(load_scenario(scenario_path), again, workers=2, shard_configs=2)
    assert_same_dataset(out, again)


def test_divergent_simulations_are_recorded_not_fatal(tmp_path):
    """Gains that make the integration blow up give 'unstable' episodes and a finished
    campaign with a summary."""
    text = SMALL_SCENARIO.split("[controllers.cartesian_ct]")[0] + "[controllers.joint_ct]\nkp = 4e7\n"
    out = tmp_path / "out"
    run_campaign(load_scenario(write_scenario(tmp_path, text)), out, workers=1)
    episodes = store.read_episodes(out)
    assert (episodes["status"] == "unstable").all()
    assert store.read_json(out / store.SUMMARY)["controllers"]["joint_ct"]["kept_configs"] == 0


def test_bad_scenario_gives_a_message_and_no_traceback(tmp_path, capsys):
    """run-campaign on an invalid scenario exits 2 with one line naming file and key."""
    path = write_scenario(tmp_path, SMALL_SCENARIO.replace("kp = 500.0", "kp = -1.0"))
    assert run_campaign_main([str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "controllers.cartesian_ct.kp" in err and str(path) in err
    assert not (tmp_path / "out").exists()


def test_unwritable_output_directory_is_reported(tmp_path):
    """An output path under a regular file is refused with a clear message, in a real
    subprocess, with no traceback."""
    blocker = tmp_path / "file"
    blocker.write_text("")
    result = subprocess.run(
        [sys.executable, "-m", "harness.cli", str(write_scenario(tmp_path)), "--out", str(blocker / "out")],
        capture_output=True,
        text=True,
        check=False,
    )
    assert result.returncode == 2
    assert "cannot write to the output directory" in result.stderr
    assert "Traceback" not in result.stderr


def test_profile_is_the_same_whatever_the_block_size(tiny_campaign):
    """The error profile, read from the traces a block of sample times at a time to bound
    memory, does not depend on the block size."""
    _, out = tiny_campaign
    episodes = store.read_episodes(out)
    ids = statistics.profile_episode_ids(episodes)
    whole = statistics.error_profile(episodes, store.trace_error_blocks(out, ids))
    blocked = statistics.error_profile(episodes, store.trace_error_blocks(out, ids, max_values=len(ids) * 7))
    assert len(whole) > 0
    pd.testing.assert_frame_equal(whole, blocked, check_exact=True)
    pd.testing.assert_frame_equal(whole, pd.read_parquet(out / store.PROFILE), check_exact=True)
