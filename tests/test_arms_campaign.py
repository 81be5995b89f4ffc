"""The N-arm experiment kind ``arms``: its scenario's checks, a short three-arm campaign and a
short two-arm campaign under friction beside the ideal plant, run through ``run_campaign``."""

from __future__ import annotations

import copy
import tomllib
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from harness.analysis.report.arms import render_arms_report, summary_table
from harness.campaign import store
from harness.cli.regression import main as check_regression_main
from harness.cli.report import main as campaign_report_main
from harness.errors import ScenarioError
from harness.kinds.registry import load_campaign_scenario, run_campaign
from harness.scenario.arms import ArmsScenario
from tests.shipped_scenarios import SCENARIOS, dumps

THREE_ARMS = tomllib.loads((SCENARIOS / "three-arms.toml").read_text())
FRICTION = tomllib.loads((SCENARIOS / "two-arms-friction.toml").read_text())
# Long enough for the hook to come to rest to 10 nm under the plate's weight, then the load.
SHORT = {"dt": 0.001, "hold": 1.0, "force": 1.0, "force_max": 6.0, "release": 0.02, "record_rate_hz": 50.0}


def _write(tmp_path: Path, data: dict[str, Any], name: str = "arms.toml") -> Path:
    path = tmp_path / name
    path.write_text(dumps(data))
    return path


def _short_three_arms() -> dict[str, Any]:
    data = copy.deepcopy(THREE_ARMS)
    data.pop("random")
    data["gains"]["tuples"] = [[500, 500, 500], [250, 500, 500]]
    data["compensation"] |= {"variants": ["adjoint"], "splits": ["stiffness"], "at": ["loaded"]}
    data["timing"] = dict(SHORT)
    return data


@pytest.mark.parametrize(
    ("change", "key"),
    [
        (lambda d: d["arms"][1].update(gripper=1), "arms[1].gripper"),
        (lambda d: d["arms"][2]["robot"].update(model="nao"), "arms[2].robot.model"),
        (lambda d: d["arms"][0].update(grasp=[0.0, 0.0]), "arms[0].grasp"),
        (lambda d: d["arms"][0]["controller"].update(kd=3.0), "arms[0].controller.kd"),
        (lambda d: d["gains"].update(tuples=[[500, 500]]), "gains.tuples"),
        (lambda d: d["compensation"].update(arm=4), "compensation.arm"),
        (lambda d: d["compensation"].update(splits=["thirds"]), "compensation.splits"),
        (lambda d: d["compensation"].update(reference=[400, 500, 500]), "compensation.reference"),
        (lambda d: d.update(plant={"joint_noise_rad": 1e-5}), "plant.joint_noise_rad"),
        (lambda d: d.update(beside_ideal=True), "beside_ideal"),
        (
            lambda d: d["configurations"][0].update(object_pose=[3.0, 0.0, 0.45, 0.0, 0.0, 0.0]),
            "configurations[0].object_pose",
        ),
        (lambda d: d.update(arms=d["arms"][:1]), "arms"),
        (lambda d: d.update(limit_margin=-0.1), "limit_margin"),
        (lambda d: d.update(object={"size_m": [0.3, -0.1, 0.06]}), "object.size_m"),
        (lambda d: d["compensation"].pop("to"), "compensation.to"),
        (lambda d: d["gains"].update(tuples=[[500] * 3, [500] * 3]), "gains.tuples"),
    ],
)
def test_a_bad_key_is_refused_in_one_line_naming_it(tmp_path: Path, change, key: str):
    """Each malformed or impossible setting (an unknown key in one arm, an unknown robot, a
    pose of the wrong length, a damping the critical one fixes, a gain tuple for too few
    arms, a losing arm that does not exist, an unknown split, a 'loaded' reference that is
    not run, a plant the closed chain has not got, an ideal plant beside an ideal one, a pose
    no arm reaches, a single arm) is one ScenarioError line naming the file and the key."""
    data = _short_three_arms()
    change(data)
    path = _write(tmp_path, data)
    with pytest.raises(ScenarioError) as info:
        load_campaign_scenario(path)
    message = str(info.value)
    assert "\n" not in message and str(path) in message and key in message, message


def test_three_arms_share_one_load_and_the_adjoint_compensation_restores_the_deviation(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
):
    """Three Pandas 120° apart in the symmetric configuration: at equal gains each arm carries a
    third of the load (the welds' forces, the joint torques and the prediction agree) and the
    three shares add up to it; the online 6-D prediction (eq. 21 with r = 3) is within 1 µm of
    the simulated hook; arm 1's drop to 250 made up by arms 2 and 3 in the adjoint form brings
    the deviation back within 1 %; the welds' give moves the hook by < 1 % of its deviation. A
    rerun on the same folder keeps every shard; ``campaign-report`` writes its page and
    ``check-regression`` says in one line that it has no figures for the kind (exit 2)."""
    scenario = load_campaign_scenario(_write(tmp_path, _short_three_arms()))
    assert isinstance(scenario, ArmsScenario) and scenario.n_arms == 3
    out = tmp_path / "out"
    summary = run_campaign(scenario, out)
    episodes = store.read_episodes_table(out)
    assert store.read_json(out / store.MANIFEST)["scenario"]["kind"] == store.ARMS_KIND
    assert (episodes["status"] == "ok").all() and len(episodes) == 3
    for column in ("kp_3", "q_final_3", "dev_sim_tcp_3", "load_share_weld_3", "load_share_pred_3"):
        assert column in episodes
    reference = episodes[episodes["variant"] == "500/500/500"].iloc[0]
    load = np.asarray(reference["wrench"])[:3]
    shares = np.array([reference[f"load_share_weld_{i}"] for i in (1, 2, 3)])
    np.testing.assert_allclose(shares.sum(axis=0), load, atol=1e-3)
    np.testing.assert_allclose(shares[:, 2], load[2] / 3, rtol=1e-3)
    for source in ("load_share_sim", "load_share_pred"):
        np.testing.assert_allclose([reference[f"{source}_{i}"] for i in (1, 2, 3)], shares, atol=1e-3)
    targets = summary["plants"]["scenario"]["targets"]
    assert all(t["pass"] for t in targets.values()), targets
    assert targets["online_6d_median"]["value"] < 1e-6
    page = render_arms_report(out, out / "report").read_text()
    assert "pass" in page and "FAIL" not in page
    assert "online_6d_median" in summary_table(summary)
    assert campaign_report_main([str(out)]) == 0
    assert check_regression_main([str(out)]) == 2
    assert "no baseline figures for kind arms" in capsys.readouterr().err
    messages: list[str] = []
    run_campaign(scenario, out, log=messages.append)
    assert any("1 of 1 shards already done" in m for m in messages), messages


def test_friction_changes_what_the_joint_torques_say_of_the_load_share_but_not_the_ideal_plant(
    tmp_path: Path,
):
    """The paper's two arms at 500/500 in the quasi-neutral configuration, every episode on the
    Coulomb plant and beside it on the ideal one: on the ideal plant each arm's share from its
    joint torques equals the weld's force on it (to 1 mN); under friction the joints' friction
    holds part of the load, so the torques miss the weld's share by more than 10 mN, while the
    welds' shares still add up to the load on both plants."""
    data = copy.deepcopy(FRICTION)
    data["configurations"] = data["configurations"][:1]
    data["gains"]["tuples"] = [[500, 500]]
    data.pop("compensation")
    data["timing"] = dict(SHORT)
    scenario = load_campaign_scenario(_write(tmp_path, data))
    assert isinstance(scenario, ArmsScenario) and scenario.plants == ("ideal", "scenario")
    out = tmp_path / "out"
    summary = run_campaign(scenario, out)
    episodes = store.read_episodes_table(out).set_index("plant")
    assert list(episodes.index) == ["ideal", "scenario"] and (episodes["status"] == "ok").all()
    assert set(summary["plants"]) == {"ideal", "scenario"}
    gaps = {}
    for plant, row in episodes.iterrows():
        weld = np.array([row["load_share_weld_1"], row["load_share_weld_2"]])
        torques = np.array([row["load_share_sim_1"], row["load_share_sim_2"]])
        np.testing.assert_allclose(weld.sum(axis=0), np.asarray(row["wrench"])[:3], atol=2e-3)
        gaps[plant] = np.abs(torques - weld).max()
    assert gaps["ideal"] < 1e-3 < 1e-2 < gaps["scenario"], gaps


def test_arms_with_different_controllers_are_predicted_each_by_its_own_compliance(tmp_path: Path):
    """Two Pandas, arm 1 under the Cartesian computed torque and arm 2 under the Jacobian
    transpose (kp in N/m), two gain tuples in one campaign (a batch per tuple): the online 6-D
    prediction, each arm's stiffness from its own law, is within 2 µm of the simulated hook
    (deviations of millimetres), and arm 1's predicted share of the load is the weld's to 5 mN."""
    data = copy.deepcopy(FRICTION)
    data["configurations"] = data["configurations"][:1]
    data["gains"]["tuples"] = [[500, 2000], [500, 1000]]
    for key in ("compensation", "plant", "beside_ideal"):
        data.pop(key)
    data["arms"][1]["controller"] = {"name": "jacobian_transpose"}
    data["timing"] = dict(SHORT)
    scenario = load_campaign_scenario(_write(tmp_path, data))
    run_campaign(scenario, tmp_path / "out")
    episodes = store.read_episodes_table(tmp_path / "out")
    assert list(episodes["controller"].unique()) == ["cartesian_ct/jacobian_transpose"]
    assert (episodes["status"] == "ok").all() and episodes["max_pole_real"].isna().all()
    deviation = np.linalg.norm(np.stack(episodes["dev_sim"].to_numpy()), axis=1)
    assert (deviation > 1e-3).all() and (episodes["err_6d_vector"] < 2e-6).all()
    weld = np.stack(episodes["load_share_weld_1"].to_numpy())
    np.testing.assert_allclose(np.stack(episodes["load_share_pred_1"].to_numpy()), weld, atol=5e-3)
