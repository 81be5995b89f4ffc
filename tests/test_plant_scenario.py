"""The [plant], [trajectory], explicit configurations and [sweep] of a scenario: read strictly,
left out of older scenarios' digests, and run end to end (sub-campaigns, Table I, reports)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from harness.campaign import store
from harness.campaign.runner import run_campaign
from harness.campaign.sweep import SWEEP_MANIFEST, SWEEP_TABLE, point_scenario, run_sweep
from harness.campaign.table1 import TABLE1_COLUMNS, paper_table1
from harness.cli import report
from harness.cli.campaign import run_campaign_main
from harness.errors import OutputError, ScenarioError
from harness.paper import PAPER_OVERALL
from harness.robot.iso_cube import Cube, ToolDownIK
from harness.scenario.loader import load_scenario
from tests.conftest import SMALL_SCENARIO, write_scenario

BAD = {
    "negative friction": ("[plant]\nfriction = 'coulomb'\ncoulomb_nm = -0.1", "plant.coulomb_nm", ">= 0"),
    "negative noise": ("[plant]\ntorque_noise_nm = [0, 0, 0, -1, 0, 0, 0]", "plant.torque_noise_nm", ">= 0"),
    "unknown friction model": (
        "[plant]\nfriction = 'lugre'",
        "plant.friction",
        "allowed: none, coulomb, gaz2019",
    ),
    "unknown plant key": ("[plant]\nstiction = 1.0", "plant.stiction", "allowed here"),
    "joint list of the wrong length": ("[plant]\narmature = [0.1, 0.1]", "plant.armature", "list of 7"),
    "zero substeps": ("[plant]\nphysics_substeps = 0", "plant.physics_substeps", ">= 1"),
    "sweep over an unknown key": (
        '[sweep]\n"plant.colour" = [1, 2]',
        'sweep."plant.colour"',
        "sweepable: plant.",
    ),
    "sweep over a non-plant key": ('[sweep]\n"timing.dt" = [0.001]', 'sweep."timing.dt"', "sweepable"),
    "empty sweep list": ('[sweep]\n"plant.friction_scale" = []', 'sweep."plant.friction_scale"', "non-empty"),
    "empty sweep": ("[sweep]", "sweep", "dotted plant keys"),
    "bad sweep value": (
        '[sweep]\n"plant.friction_scale" = [1.0, -2.0]',
        'sweep."plant.friction_scale"[1]',
        "plant.friction_scale: must be >= 0",
    ),
    "trajectory without a duration": ("[trajectory]\nstart = 'mid_range'", "trajectory.duration", "required"),
}


def _with(section: str) -> str:
    return SMALL_SCENARIO + "\n" + section + "\n"


@pytest.mark.parametrize("case", list(BAD), ids=list(BAD))
def test_bad_plant_and_sweep_sections_are_refused_with_file_and_key(tmp_path, case):
    section, key, allowed = BAD[case]
    path = write_scenario(tmp_path, _with(section))
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    message = str(info.value)
    assert str(path) in message and f"'{key}'" in message and allowed in message


def test_bad_input_exits_2_with_one_line(tmp_path, capsys):
    """run-campaign on a scenario with a negative friction stops before any simulation: one
    line naming the file and the key, exit status 2, no traceback."""
    path = write_scenario(tmp_path, _with("[plant]\nfriction = 'coulomb'\ncoulomb_nm = -0.1"))
    assert run_campaign_main([str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(path) in err[0] and "plant.coulomb_nm" in err[0]
    assert not (tmp_path / "out" / store.MANIFEST).exists()


def test_the_sigmoid_model_is_the_pandas_only(tmp_path):
    """Gaz et al.'s friction is identified on the Panda: another robot is refused."""
    head = SMALL_SCENARIO.split("[controllers.")[0]
    text = (
        f"{head}\n[robot]\nmodel = 'ur5'\n[controllers.joint_ct]\nkp = 500.0\n[plant]\nfriction = 'gaz2019'\n"
    )
    with pytest.raises(ScenarioError, match=r"plant\.friction.*Panda"):
        load_scenario(write_scenario(tmp_path, text))


def test_sections_at_their_defaults_leave_the_digest_unchanged(tmp_path):
    """A [plant] written out at its defaults is the ideal plant and the same scenario as none."""
    plain = load_scenario(write_scenario(tmp_path, name="a.toml"))
    written = load_scenario(
        write_scenario(
            tmp_path, _with("[plant]\nfriction = 'none'\nphysics_substeps = 1\narmature = 0.0"), "b.toml"
        )
    )
    assert "plant" not in plain.resolved() and plain.digest() == written.digest()
    assert written.plant.is_ideal(7)


def test_the_shipped_scenarios_have_the_protocols_shape():
    """paper-table1: the paper's 4 configurations x 5 forces x 3 axes x 10 repetitions = 600
    cartesian_ct episodes with a move from mid-range, over the ideal, Coulomb, sigmoid, scaled
    and noisy plants; sensitivity: 100 configurations, +-20 N on x, y, z, the three controllers,
    one sweep key per imperfection."""
    table1 = load_scenario("scenarios/paper-table1.toml")
    assert table1.n_configs * len(table1.forces.steps()) == 600
    assert table1.repetitions == 10 and len(table1.configurations or ()) == 4
    assert [c.name for c in table1.controllers] == ["cartesian_ct"]
    assert table1.trajectory is not None and table1.trajectory.start == "mid_range"
    assert table1.sweep is not None
    names = [p.name for p in table1.sweep.points]
    assert {"friction-none", "friction-coulomb", "friction-gaz2019"} <= set(names)
    sensitivity = load_scenario("scenarios/sensitivity.toml")
    assert sensitivity.n_configs == 100 and sensitivity.forces.steps() == [
        (a, m) for a in "xyz" for m in (20.0, -20.0)
    ]
    assert len(sensitivity.controllers) == 3 and sensitivity.plant.is_ideal(7)
    assert sensitivity.sweep is not None
    keys = {key for p in sensitivity.sweep.points for key in p.keys}
    for effect in ("friction_scale", "armature", "payload_kg", "torque_noise_nm", "control_delay_steps"):
        assert f"plant.{effect}" in keys
    assert "plant.physics_substeps" in keys


PROTOCOL = """
name = "protocol"
seed = 3

[sampling]
configurations = [[0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]]
repetitions = 2

[trajectory]
duration = 0.4

[timing]
hold = 0.5
force = 1.0
force_max = 3.0
release = 0.05
record_rate_hz = 50.0

[forces]
magnitudes_n = [10.0, -10.0]
axes = ["x"]

[criteria]
settle_tol = 1e-5

[controllers.cartesian_ct]
kp = 500.0

[plant]
friction = "coulomb"
coulomb_nm = 0.3

[sweep]
"plant.friction" = ["none", "coulomb"]
"plant.torque_noise_nm" = [0.01]
"""


@pytest.fixture(scope="module")
def sweep_dir(tmp_path_factory):
    root = tmp_path_factory.mktemp("sweep")
    scenario = load_scenario(write_scenario(root, PROTOCOL))
    run_sweep(scenario, root / "out", run_point=run_campaign, workers=1)
    return root


def test_a_sweep_runs_each_point_as_a_campaign(sweep_dir):
    """Each point is a complete campaign in its own folder, its plant the base one with the
    point's key changed; sweep.parquet has a row per point and controller."""
    out = sweep_dir / "out"
    scenario = load_scenario(sweep_dir / "scenario.toml")
    table = pd.read_parquet(out / SWEEP_TABLE)
    assert list(table["point"]) == ["friction-none", "friction-coulomb", "torque_noise_nm-0.01"]
    assert scenario.sweep is not None
    for point in scenario.sweep.points:
        manifest = store.read_json(out / point.name / store.MANIFEST)
        assert (
            manifest["complete"] and manifest["scenario_digest"] == point_scenario(scenario, point).digest()
        )
    assert store.read_json(out / SWEEP_MANIFEST)["complete"]
    # Dry friction shrinks the deviation: the prediction overestimates it.
    median = table.set_index("point")["median"]
    assert abs(median["friction-none"]) < 1e-6 < median["friction-coulomb"]


def test_a_finished_sweep_resumes_and_refuses_another(sweep_dir):
    """Running the same sweep again finds every point finished; another sweep in the same
    folder is refused."""
    out = sweep_dir / "out"
    scenario = load_scenario(sweep_dir / "scenario.toml")
    lines: list[str] = []
    run_sweep(scenario, out, run_point=run_campaign, workers=1, log=lines.append)
    assert sum("already finished" in line for line in lines) == 3
    other = load_scenario(write_scenario(sweep_dir, PROTOCOL.replace("[0.01]", "[0.02]"), "other.toml"))
    with pytest.raises(OutputError, match="another sweep"):
        run_sweep(other, out, run_point=run_campaign, workers=1)


def test_table1_has_the_papers_columns_and_repetitions(sweep_dir):
    """table1.parquet: one row per configuration, axis and force, the contracted columns, over
    the repetitions; without noise the repetitions are identical, with noise they differ."""
    out = sweep_dir / "out"
    quiet = pd.read_parquet(out / "friction-coulomb" / store.TABLE1)
    noisy = pd.read_parquet(out / "torque_noise_nm-0.01" / store.TABLE1)
    assert set(TABLE1_COLUMNS) <= set(quiet.columns) and len(quiet) == 2
    assert list(quiet["config"]) == [1, 1] and list(quiet["force_n"]) == [10.0, -10.0]
    assert (
        (quiet["n"] == 2).all() and (quiet["dev_norm_std"] == 0).all() and (noisy["dev_norm_std"] > 0).all()
    )
    np.testing.assert_allclose(quiet["err"], quiet["pred_norm"] - quiet["dev_norm_mean"])
    summary = store.read_json(out / "friction-coulomb" / store.SUMMARY)
    figures = summary["table1"]["controllers"]["cartesian_ct"]
    assert figures["cells"] == 2 and figures["overestimated"] == 1.0
    assert summary["table1"]["paper"] == PAPER_OVERALL


def test_the_reports_of_a_sweep_and_of_a_table1_campaign_render(sweep_dir):
    """campaign-report on the sweep's folder draws a figure per swept key; on a point, the
    campaign's report has the Table I section beside the paper's."""
    out = sweep_dir / "out"
    assert report.main([str(out)]) == 0
    page = (out / "report" / "index.html").read_text()
    assert "plant.friction" in page and "Table I overall figures" in page
    assert (out / "report" / "sweep-0.png").stat().st_size > 0
    assert report.main([str(out / "friction-coulomb")]) == 0
    page = (out / "friction-coulomb" / "report" / "index.html").read_text()
    assert 'id="table1"' in page and "paper (real Panda)" in page


def test_the_papers_table1_reproduces_its_overall_figures():
    """The paper's overall norm error (2.35 ± 1.67 mm), expected deviation (12.21 ± 6.97 mm) and
    95 % overestimated are its Table I's cells' mean ± standard deviation and share."""
    paper = paper_table1()
    assert len(paper) == 60
    assert paper["err"].mean() == pytest.approx(2.35e-3, abs=0.01e-3)
    assert paper["err"].std(ddof=0) == pytest.approx(1.67e-3, abs=0.01e-3)
    assert paper["pred_norm"].mean() == pytest.approx(12.21e-3, abs=0.01e-3)
    assert paper["pred_norm"].std(ddof=0) == pytest.approx(6.97e-3, abs=0.01e-3)
    assert (paper["err"] > 0).mean() == pytest.approx(0.95)


def test_iso_cube_test_points_and_tool_down_inverse_kinematics(panda):
    """The ISO 9283 test points lie at 10 % of the plane's diagonals from its corners, and the
    inverse kinematics puts the tool point on one with the tool pointing down, inside the
    joint limits less the margin."""
    cube = Cube(np.array([0.45, 0.0, 0.25]), 0.4)
    corners, points = cube.plane_corners(), cube.test_points()
    opposite = corners[[2, 3, 0, 1]]
    np.testing.assert_allclose(points, corners + 0.1 * (opposite - corners))
    ik = ToolDownIK(panda, margin=0.1)
    q = ik.solve(points[2])
    assert q is not None and (q >= ik.lower).all() and (q <= ik.upper).all()
    p, R = ik.pose(q)
    np.testing.assert_allclose(p, points[2], atol=1e-9)
    np.testing.assert_allclose(R[:, 2], [0.0, 0.0, -1.0], atol=1e-9)
