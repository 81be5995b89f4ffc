"""Joint stops in a campaign (``[plant] joint_limits = "stop"``): the episode a push ends with a
joint at its limit is kept, recorded as such, and predicted by the limit-aware predictions;
bad input about limits is refused with one message."""

from __future__ import annotations

import numpy as np
import pytest

from harness.analysis.report import load_campaign, render_report
from harness.campaign import store
from harness.campaign.runner import run_campaign
from harness.cli.campaign import run_campaign_main
from harness.errors import ScenarioError
from harness.scenario.loader import load_scenario
from tests.conftest import write_scenario

# One configuration, the elbow (joint 4) 15 mrad below its upper limit: the downward push bends
# it up to its stop, the upward one and the push along x leave every joint free.
LIMIT_SCENARIO = """
name = "elbow-stop"
seed = 3

[sampling]
configurations = [[0.3, -0.4, 0.2, -0.085, 0.1, 1.6, 0.8]]

[timing]
dt = 0.001
hold = 0.2
force = 2.0
force_max = 6.0
release = 0.05
record_rate_hz = 50.0

[forces]
magnitudes_n = [20.0, -20.0]
axes = ["x", "z"]

[criteria]
settle_tol = 1e-8

[plant]
joint_limits = "{joint_limits}"

[controllers.joint_ct]
kp = 500.0

[controllers.cartesian_qp]
kp = 500.0
"""


def _run(tmp_path, joint_limits: str):
    scenario = load_scenario(write_scenario(tmp_path, LIMIT_SCENARIO.format(joint_limits=joint_limits)))
    out = tmp_path / joint_limits
    summary = run_campaign(scenario, out, workers=1)
    return summary, store.read_episodes(out), out


def test_under_stops_the_pushed_elbow_rests_at_its_limit_and_the_limit_aware_prediction_knows(tmp_path):
    """Without stops the downward push drives the elbow out of its range and the episode is
    lost (``joint_limit``). With them it is kept: the elbow ends at its limit (the one joint
    ``limit_active``), the a-priori prediction locks the same joint, and the limit-aware
    predictions, a priori and online, match the simulated deviation to well under a
    micrometre, where the exact prediction that ignores the limit misses by much more (or finds
    no rest). The episodes with every joint free are the exact prediction's."""
    _, free_run, _ = _run(tmp_path, "off")
    pushed_down = (free_run["axis"] == "z") & (free_run["force_n"] < 0)
    assert (free_run.loc[pushed_down, "status"] == "joint_limit").all()

    summary, episodes, out = _run(tmp_path, "stop")
    assert (episodes["status"] == "ok").all()
    for controller, rows in episodes.groupby("controller"):
        down = rows[(rows["axis"] == "z") & (rows["force_n"] < 0)].iloc[0]
        np.testing.assert_array_equal(down["limit_active"], [False, False, False, True, False, False, False])
        np.testing.assert_array_equal(down["pred_limit_active"], down["limit_active"])
        assert abs(down["err_limits"]) < 1e-7, controller
        assert abs(down["err_limits_online"]) < 1e-7, controller
        assert np.linalg.norm(np.asarray(down["dev_pred_limits"]) - np.asarray(down["dev_sim"])) < 1e-7
        # Ignoring the limit, the exact prediction misses by far (or, for the QP, whose law
        # saturates past the limit, finds no rest at all).
        assert not np.linalg.norm(np.asarray(down["dev_pred_exact"]) - np.asarray(down["dev_sim"])) <= 1e-4
        others = rows.drop(index=down.name)
        assert not np.stack(others["limit_active"].to_numpy()).any()
        np.testing.assert_array_equal(
            np.stack(others["dev_pred_limits"].to_numpy()), np.stack(others["dev_pred_exact"].to_numpy())
        )
        limits = summary["controllers"][controller]["limits"]
        assert limits["with_active_limit"] == 1 and limits["lock_set_predicted"] == 1.0
        assert abs(limits["limited"]["limits"]["median"]) < 1e-7
    index = render_report(load_campaign(out), tmp_path / "report")
    assert 'id="limits"' in index.read_text()


@pytest.mark.parametrize(
    ("section", "message"),
    [
        (
            '[plant]\njoint_limits = "hard"\n',
            "'plant.joint_limits': unknown value 'hard'; allowed: off, stop",
        ),
        ("[controllers.cartesian_qp]\nkp = 500.0\nomega_reg = -1e-9\n", "controllers.cartesian_qp.omega_reg"),
    ],
    ids=["joint_limits", "omega_reg"],
)
def test_bad_limit_input_is_refused_with_one_clear_message(tmp_path, capsys, section, message):
    """An unknown ``joint_limits`` value and a negative ω_reg stop run-campaign before anything
    runs, with exit status 2 and one line naming the key; no traceback, no output folder."""
    text = LIMIT_SCENARIO.format(joint_limits="off").replace('[plant]\njoint_limits = "off"\n', "")
    text = text.replace("[controllers.cartesian_qp]\nkp = 500.0\n", "") + section
    path = write_scenario(tmp_path, text)
    with pytest.raises(ScenarioError, match=message.split(":")[0].strip("'")):
        load_scenario(path)
    assert run_campaign_main([str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0] and "Traceback" not in err[0]
    assert not (tmp_path / "out").exists()
