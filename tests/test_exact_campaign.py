"""The exact prediction in a campaign: independent of the simulation, in agreement with it
where the robot settled, and a status of its own where it could not be found."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from harness.campaign import statistics, store
from harness.campaign.runner import run_campaign
from harness.scenario.loader import load_scenario
from tests.conftest import SMALL_SCENARIO, write_scenario

PREDICTED = ["q_pred", "dev_pred_exact", "rot_pred_exact", "pred_status", "pred_joint_limit", "pred_stable"]


def _run(root: Path, text: str, name: str) -> pd.DataFrame:
    out = root / name
    run_campaign(load_scenario(write_scenario(root, text, f"{name}.toml")), out, workers=1)
    return store.read_episodes(out)


@pytest.fixture(scope="module")
def two_durations(tmp_path_factory) -> tuple[pd.DataFrame, pd.DataFrame]:
    """The tiny scenario with a force phase of 2 s, and of 0.2 s (too short to settle)."""
    root = tmp_path_factory.mktemp("durations")
    fixed = "force = 1.0\nforce_max = 1.0"  # the tiny scenario's fixed step
    long = _run(root, SMALL_SCENARIO.replace(fixed, "force = 2.0\nforce_max = 2.0"), "long")
    short = _run(root, SMALL_SCENARIO.replace(fixed, "force = 0.2\nforce_max = 0.2"), "short")
    return long, short


def test_the_exact_prediction_does_not_depend_on_the_simulation(two_durations):
    """The same episodes simulated for 2 s and for 0.2 s of force end differently (the short
    ones have not settled), yet every exact-prediction column is identical, bit for bit."""
    long, short = two_durations
    assert (short["status"] == "not_settled").sum() > (long["status"] == "not_settled").sum()
    assert not np.array_equal(np.stack(long["q_final"]), np.stack(short["q_final"]))
    for column in PREDICTED:
        pd.testing.assert_series_equal(long[column], short[column], check_exact=True, obj=column)


def test_the_exact_prediction_agrees_with_the_settled_simulation(two_durations):
    """Over the ``ok`` episodes of the 2 s campaign the exact a-priori error is within the
    scenario's settling tolerance (1 µm: what "at rest" means there) for both controllers;
    cartesian_ct, which settles fastest, is within 10 nm in the median and its q_pred matches
    q_final to 1e-8 rad (median), and the summary reports the same agreement."""
    long, _ = two_durations
    ok = long[(long["status"] == "ok") & (long["pred_status"] == "ok")]
    assert set(ok["controller"]) == {"cartesian_ct", "jacobian_transpose"}
    assert ok["err_exact"].abs().max() < 1e-6
    rows = ok[ok["controller"] == "cartesian_ct"]
    assert rows["err_exact"].abs().median() < 1e-8
    gap = np.abs(np.stack(rows["q_pred"]) - np.stack(rows["q_final"])).max(axis=1)
    assert np.median(gap) < 1e-8
    summary = statistics.summarize(long, 3)
    assert summary["controllers"]["cartesian_ct"]["exact_prediction"]["q_agreement_rad"] == np.median(gap)
    assert summary["controllers"]["cartesian_ct"]["axes"]["x"]["exact"]["n"] > 0


def test_no_rest_within_reach_is_predict_failed_and_the_campaign_finishes(tmp_path):
    """A 5 kN force against jacobian_transpose's 2000 N/m spring would put the tool 2.5 m
    away, beyond the arm's reach: every episode is ``predict_failed``, with no configuration
    and null flags, the campaign writes its summary, which counts them."""
    text = SMALL_SCENARIO.split("[controllers.cartesian_ct]")[0].replace("[20.0, -20.0]", "[5000.0]")
    text += "[controllers.jacobian_transpose]\nkp = [2000.0, 2000.0, 2000.0, 200.0, 200.0, 200.0]\n"
    episodes = _run(tmp_path, text, "reach")
    assert (episodes["pred_status"] == "predict_failed").all()
    assert np.isnan(np.stack(episodes["q_pred"])).all()
    assert episodes["pred_joint_limit"].isna().all() and episodes["pred_stable"].isna().all()
    summary = store.read_json(tmp_path / "reach" / store.SUMMARY)
    assert summary["controllers"]["jacobian_transpose"]["exact_prediction"]["predict_failed"] == len(episodes)
