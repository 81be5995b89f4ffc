"""Recordings: generated ones read back in every format, their steps found and measured, the
predictions, the twin and the calibration (``harness.recording``)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from harness.campaign import store
from harness.cli import regression, report
from harness.cli.recording import calibrate_main, validate_main
from harness.recording import kind
from harness.recording.calibration import base_plant, calibrate
from harness.recording.config import load_recording_spec
from harness.recording.generator import RECORDING_TOML
from tests import recordings

HIDDEN = 0.8  # the generating friction scale, off the calibration's grid


@pytest.fixture(scope="module")
def generated(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """The tiny protocol generated under the ideal plant and at 0.8 times the published Coulomb
    torques."""
    root = tmp_path_factory.mktemp("recordings")
    return {"ideal": recordings.make(root, 0.0), "friction": recordings.make(root, HIDDEN), "root": root}


@pytest.fixture(scope="module")
def friction_plan(generated: dict[str, Path]) -> kind.RecordingPlan:
    return kind.plan(load_recording_spec(generated["friction"] / RECORDING_TOML))


def test_every_step_found_and_measured_as_simulated(generated: dict[str, Path]) -> None:
    """On both plants every force step is found, with no false step, at its onset (to the
    sensor's clock offset and sample period), and the deviation measured from noisy joints
    (plateau mean minus rest mean of the forward kinematics) equals the generating
    simulation's to the noise level: within four standard errors of the windows' means."""
    for name in ("ideal", "friction"):
        plan = kind.plan(load_recording_spec(generated[name] / RECORDING_TOML))
        truth = recordings.truth(generated[name])
        m = plan.measured
        assert len(m) == len(truth)
        assert np.all(m.status == "ok")
        assert np.abs(m.t_onset - truth["t_onset"].to_numpy()).max() < 0.01
        gap = np.linalg.norm(m.dev - recordings.stack(truth["dev_sim"]), axis=1)
        assert np.all(gap < 4.0 * m.dev_se), (gap, m.dev_se)
        assert m.dev_se.max() < 2e-6  # encoder noise 1e-5 rad: about a micrometre
        assert np.abs(m.force - recordings.stack(truth["force"])).max() < 0.05  # [N], bias removed
        assert list(plan.axis) == list(truth["axis"])
        assert list(plan.nominal_n) == list(truth["force_n"])


def test_every_format_gives_the_same_episodes(generated: dict[str, Path], tmp_path: Path) -> None:
    """A ROS 2 bag (sqlite3 and MCAP) and a ROS 1 bag of the same samples (the first step)
    give the Parquet recording's steps and deviations, to the stamps' nanosecond rounding (a
    window may gain or lose a sample: a hundredth of the noise); a single CSV samples
    table with the wrench resampled onto the joints' clock gives them to the interpolation
    error (the noise level)."""
    source = generated["friction"]
    joints, wrench = recordings.tables(source)
    end = 3.0  # [s]: the first step
    cropped = recordings.rewrite(
        source,
        tmp_path / "cropped",
        "parquet",
        joints=joints[joints["t"] < end],
        wrench=wrench[wrench["t"] < end],
    )
    reference = kind.plan(load_recording_spec(cropped / RECORDING_TOML)).measured
    assert len(reference) == 1
    for fmt, storage in (("ros2", "sqlite3"), ("ros2", "mcap"), ("ros1", "sqlite3")):
        out = recordings.rewrite(cropped, tmp_path / f"{fmt}-{storage}", fmt, storage=storage)
        m = kind.plan(load_recording_spec(out / RECORDING_TOML)).measured
        assert np.all(np.linalg.norm(m.dev - reference.dev, axis=1) < 0.05 * reference.dev_se)
        assert np.abs(m.force - reference.force).max() < 1e-3
        assert list(m.status) == list(reference.status)
    reference = kind.plan(load_recording_spec(source / RECORDING_TOML)).measured
    for column in ("fx", "fy", "fz", "tx", "ty", "tz"):
        joints[column] = np.interp(joints["t"], wrench["t"], wrench[column])
    folder = tmp_path / "csv"
    folder.mkdir()
    joints.to_csv(folder / "samples.csv", index=False)
    toml = (source / RECORDING_TOML).read_text()
    toml = toml.replace('[joints]\nfile = "joints.parquet"', '[recording]\nfile = "samples.csv"\n\n[joints]')
    (folder / RECORDING_TOML).write_text(toml.replace('file = "wrench.parquet"\n', ""))
    m = kind.plan(load_recording_spec(folder / RECORDING_TOML)).measured
    assert np.all(np.linalg.norm(m.dev - reference.dev, axis=1) < 4.0 * reference.dev_se)


def test_ideal_recording_is_predicted_as_a_campaign(generated: dict[str, Path], tmp_path: Path) -> None:
    """On the ideal plant eq. 13 online, the exact equilibrium and the twin under the ideal
    plant match the measured deviations (30 mm) to the force sensor's noise, H δf with δf a
    few hundredths of a newton: tens of micrometres. Under friction the prediction, which knows
    none, overestimates by millimetres, and the twin under the generating plant matches again."""
    out = tmp_path / "ideal"
    assert validate_main([str(generated["ideal"] / RECORDING_TOML), "--out", str(out)]) == 0
    ideal = store.read_episodes(out)
    assert np.abs(ideal["err_online"]).max() < 1e-4
    assert np.abs(ideal["err_exact"]).max() < 1e-4
    assert (ideal["pred_status"] == "ok").all()
    plant = tmp_path / "plant.toml"
    torques = "[0.2450, 0.1523, 0.1827, 0.3591, 0.2669, 0.1658, 0.2109]"
    plant.write_text(f'[plant]\nfriction = "coulomb"\ncoulomb_nm = {torques}\nfriction_scale = {HIDDEN}\n')
    rubbed = tmp_path / "friction"
    args = [str(generated["friction"] / RECORDING_TOML), "--out", str(rubbed), "--replay", str(plant)]
    assert validate_main(args) == 0
    friction = store.read_episodes(rubbed)
    assert (friction["err_online"] > 5e-4).mean() >= 0.5
    assert friction["twin_gap"].max() < 1e-4
    # The output is a campaign's: the episodes schema, Table I, the report, the regression gate.
    manifest = json.loads((rubbed / store.MANIFEST).read_text())
    assert manifest["kind"] == "recording" and manifest["complete"]
    campaign_columns = {
        "episode_id",
        "config_id",
        "controller",
        "axis",
        "force_n",
        "force",
        "status",
        "q_star",
        "q_final",
        "dev_sim",
        "dev_pred_online",
        "dev_pred_apriori",
        "err_online",
        "err_apriori",
        "settle_spread",
        "q_pred",
        "dev_pred_exact",
        "err_exact",
        "dev_pred_limits",
        "limit_active",
    }
    assert campaign_columns <= set(friction.columns)
    cells = pd.read_parquet(rubbed / store.TABLE1)
    assert len(cells) == 4 and (cells["n"] == 1).all()
    assert report.main([str(rubbed)]) == 0
    assert (rubbed / "report" / "index.html").read_text().count("<section") >= 5
    baseline = tmp_path / "baseline.json"
    assert regression.main([str(rubbed), "--baseline", str(baseline), "--update"]) == 0
    assert regression.main([str(rubbed), "--baseline", str(baseline)]) == 0


def test_calibration_recovers_the_hidden_friction(
    generated: dict[str, Path], capsys: pytest.CaptureFixture[str]
) -> None:
    """calibrate-plant, not told the generating friction scale (0.8), finds it within 10 % with
    an interval that holds it, explains the prediction's whole overestimation, and writes the
    fitted [plant] section; its --json keys are the contract's."""
    code = calibrate_main([str(generated["friction"] / RECORDING_TOML), "--json", "--no-per-joint"])
    result = json.loads(capsys.readouterr().out)
    assert code == 0
    assert {
        "friction_scale",
        "friction_scale_ci",
        "coulomb_nm",
        "residual_m",
        "overestimation_explained",
        "plant",
    } <= set(result)
    assert abs(result["friction_scale"] - HIDDEN) < 0.1 * HIDDEN
    lo, hi = result["friction_scale_ci"]
    assert lo <= HIDDEN <= hi
    assert result["residual_m"] < 1e-4 < result["residual_ideal_m"]
    assert 0.9 < result["overestimation_explained"] < 1.1
    assert result["plant"]["friction"] == "coulomb"
    assert result["coulomb_nm"] is None  # not asked for


def test_calibration_of_the_ideal_plant_finds_no_friction(generated: dict[str, Path]) -> None:
    """On the ideal plant the fitted scale is zero to a twentieth of the published torques, and
    there is no overestimation to explain."""
    plan = kind.plan(load_recording_spec(generated["ideal"] / RECORDING_TOML))
    base = base_plant(plan.spec.plant, "panda", 7, "test")
    result = calibrate(plan, base, per_joint=False, max_scale=1.0, scale_tol=0.01)
    assert result.friction_scale < 0.05
    assert result.overestimation_explained is None
