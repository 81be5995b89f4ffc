"""Bad input a new user wrote, and that used to get through (issue 18's list): each is now one
line naming the file and the key, exit status 2, before any output folder is made; or, where
the input is valid but unusual (an arm left with one joint), a campaign that runs and records.
Damaged or swapped shards are found and recomputed, in a campaign as in a sweep."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from harness.campaign import store
from harness.campaign.runner import run_campaign
from harness.campaign.sweep import run_sweep, sweep_table
from harness.cli.campaign import run_campaign_main
from harness.cli.polytope import main as polytope_main
from harness.errors import OutputError
from harness.robot.catalog import shipped_files
from harness.scenario.loader import load_scenario
from tests.conftest import write_scenario

# Two configurations, one controller, the shortest timeline that settles.
TINY = """
name = "tiny"
seed = 1

[sampling]
n_configs = 2

[timing]
hold = 0.05
force = 0.3
force_max = 3.0
release = 0.05

[forces]
magnitudes_n = [20.0]
axes = ["x"]

[criteria]
settle_window = 0.05
settle_tol = 1e-6

[controllers.joint_ct]
kp = 500.0
"""

PANDA_SIX_LOCKED = (
    "locked_joints = { panda_joint2 = 0.3, panda_joint3 = 0.0, panda_joint4 = -1.5, panda_joint5 = 0.0, "
    "panda_joint6 = 1.5, panda_joint7 = 0.7 }"
)
PANDA_ALL_LOCKED = PANDA_SIX_LOCKED.replace("{ ", "{ panda_joint1 = 0.0, ")


def _scenario(tmp_path: Path, extra: str, *, controller: str | None = None) -> Path:
    text = TINY + "\n" + extra + "\n"
    if controller is not None:
        text = text.replace("[controllers.joint_ct]", f"[controllers.{controller}]")
    return write_scenario(tmp_path, text)


REFUSED = {
    "a delay of a billion steps": (
        "[plant]\ncontrol_delay_steps = 1000000000",
        None,
        "plant.control_delay_steps",
        "must be <= 1000 (1 s at 1 kHz: a longer delay cannot be meant), got 1000000000",
    ),
    "a billion-step delay in a sweep's second point": (
        '[sweep]\n"plant.control_delay_steps" = [1, 1000000000]',
        None,
        'sweep."plant.control_delay_steps"[1]',
        "plant.control_delay_steps: must be <= 1000",
    ),
    "a billion physics substeps": (
        "[plant]\nphysics_substeps = 1000000000",
        None,
        "plant.physics_substeps",
        "must be <= 100 (10 µs steps at 1 kHz, 100 times the cost), got 1000000000",
    ),
    "a QP limit damper shorter than the control period": (
        "limit_damper = 0.0005",
        "cartesian_qp",
        "controllers.cartesian_qp.limit_damper",
        "limit_damper must be at least one control period (0.001 s), got 0.0005",
    ),
    "a joint locked outside its range": (
        "[robot]\nlocked_joints = { panda_joint1 = 100.0 }",
        None,
        "robot.locked_joints.panda_joint1",
        "joint 'panda_joint1' locked at 100 is outside its range [-2.8973, 2.8973]",
    ),
    "every joint locked": (
        f"[robot]\n{PANDA_ALL_LOCKED}",
        None,
        "robot.locked_joints",
        "at least one must move",
    ),
    "a trajectory start outside the joint limits": (
        "[trajectory]\nduration = 0.1\nstart = [0.0, 0.0, 0.0, -1.5, 0.0, 1.5, 9.0]",
        None,
        "trajectory.start",
        "is outside the joint limits: joint 7 = 9 is not in [-2.8973, 2.8973]",
    ),
    "two sweep points that are one plant": (
        '[sweep]\n"plant.control_delay_steps" = [0]\n"plant.torque_bias_nm" = [0.0]',
        None,
        'sweep."plant.torque_bias_nm"[0]',
        """resolves to the same plant as sweep."plant.control_delay_steps"[0] (the ideal plant)""",
    ),
}


@pytest.mark.parametrize("case", REFUSED, ids=list(REFUSED))
def test_bad_input_is_one_line_naming_file_and_key_before_any_output(tmp_path, capfd, case):
    """run-campaign refuses each with exit 2 and one line on stderr (the C++ libraries' own
    output included) that names the file and the key, and leaves no output folder."""
    extra, controller, key, message = REFUSED[case]
    if controller is not None:  # a gain of the controller's table
        path = _scenario(tmp_path, "", controller=controller)
        path.write_text(
            path.read_text().replace(f"[controllers.{controller}]", f"[controllers.{controller}]\n{extra}")
        )
    else:
        path = _scenario(tmp_path, extra)
    out = tmp_path / "out"
    assert run_campaign_main([str(path), "--out", str(out), "--workers", "1"]) == 2
    captured = capfd.readouterr()
    assert captured.out == ""
    assert captured.err.startswith(f"run-campaign: error: {path}: key '{key}': "), captured.err
    assert captured.err.count("\n") == 1 and message in captured.err, captured.err
    assert not out.exists()


def _user_robot(tmp_path: Path, urdf_text: str | None = None, srdf_text: str | None = None) -> Path:
    """A scenario with the user's own URDF (the Panda's, or ``urdf_text``) and SRDF."""
    urdf = tmp_path / "arm.urdf"
    urdf.write_text(urdf_text if urdf_text is not None else shipped_files("panda")[0].read_text())
    robot = ['urdf = "arm.urdf"', 'tcp_frame = "panda_hand_tcp"']
    robot.append("locked_joints = { panda_finger_joint1 = 0.0, panda_finger_joint2 = 0.0 }")
    if srdf_text is not None:
        (tmp_path / "arm.srdf").write_text(srdf_text)
        robot.append('srdf = "arm.srdf"')
    return _scenario(tmp_path, "[robot]\n" + "\n".join(robot))


@pytest.mark.parametrize(
    ("urdf", "srdf", "key", "message"),
    [
        ("not xml at all", None, "robot.urdf", "cannot be read as a URDF: it is not XML (syntax error"),
        ("<notrobot/>", None, "robot.urdf", "(urdfdom: Could not find the 'robot' element in the xml file)"),
        (
            None,
            "<robot><disable_collisions link1='a'",
            "robot.srdf",
            "cannot be read as an SRDF (unclosed token",
        ),
        (None, "<robot><disable_collisions link1='a'/></robot>", "robot.srdf", "needs link1 and link2"),
    ],
    ids=["URDF not XML", "XML not a URDF", "SRDF not XML", "SRDF tag without link2"],
)
def test_a_bad_urdf_or_srdf_is_one_line_and_leaves_no_output_folder(
    tmp_path, capfd, urdf, srdf, key, message
):
    """A URDF or SRDF that cannot be read: one line naming the scenario file and the robot key
    (urdfdom's own diagnostics, printed from C++ on file descriptor 2, folded into it), exit 2,
    and no output folder."""
    path = _user_robot(tmp_path, urdf, srdf)
    out = tmp_path / "out"
    assert run_campaign_main([str(path), "--out", str(out)]) == 2
    err = capfd.readouterr().err
    assert err.startswith(f"run-campaign: error: {path}: key '{key}': ") and err.count("\n") == 1, err
    assert message in err
    assert not out.exists()


def test_a_good_urdf_keeps_the_library_quiet(tmp_path, capfd):
    """Reading a valid URDF prints nothing of urdfdom's (what it prints would be passed on)."""
    path = _user_robot(tmp_path)
    assert load_scenario(path).robot.urdf is not None
    assert capfd.readouterr().err == ""


def test_an_arm_left_with_one_joint_runs_and_predicts(tmp_path, capsys):
    """Six of the Panda's seven joints locked (joint 1 free): Pinocchio's 6 × 1 Jacobian is a
    vector, which used to break the predictions; now the campaign runs and records every
    episode, and the joint computed torque's prediction of a one-joint arm, H = J kp⁻¹ M⁻¹ Jᵀ,
    matches the simulation as for seven joints. deviation-polytope takes the scenario too:
    the polytope of a one-joint arm is a segment (no volume)."""
    # Joint 1 at 0 and 1 rad: the tool, on a horizontal circle, moves along y, then partly.
    text = (
        TINY.replace("n_configs = 2", "configurations = [[0.0], [1.0]]")
        .replace('["x"]', '["y"]')
        .replace("settle_tol = 1e-6", "settle_tol = 1e-9")
    )
    path = write_scenario(tmp_path, text + f"\n[robot]\n{PANDA_SIX_LOCKED}\n")
    run_campaign(load_scenario(path), tmp_path / "out", workers=1)
    episodes = store.read_episodes(tmp_path / "out")
    assert len(episodes) == 2 and (episodes["status"] == "ok").all(), episodes["status"]
    dev = np.linalg.norm(np.stack(episodes["dev_sim"].to_numpy()), axis=1)
    assert (dev > 1e-3).all()  # measured 6.8 and 3.7 mm
    # The exact equilibrium is the simulated rest to the settling (measured 0.5 nm); the
    # online eq. 8 misses the circle's second-order term, about δq²/24 of the deviation
    # (measured 39 and 6 nm, 6e-6 and 2e-6 of it). Bounds: ten times those.
    assert (np.abs(episodes["err_exact"]) < 5e-9).all()
    assert (np.abs(episodes["err_online"]) < 4e-7).all()
    status = polytope_main(
        ["--scenario", str(path), "--controller", "joint_ct", "--q", "-0.5", "--force-box", "1,1,1", "--json"]
    )
    out, err = capsys.readouterr()
    assert status == 0, err
    assert '"volume": 0.0' in out


def test_a_shard_replaced_by_another_shards_file_is_recomputed(tmp_path):
    """A shard file overwritten by another shard's (same schema and row count, other
    episodes) is found by its episode ids and recomputed: the dataset then holds every
    episode once, as an uninterrupted run does."""
    path = _scenario(tmp_path, "")
    scenario = load_scenario(path)
    out = tmp_path / "out"
    run_campaign(scenario, out, workers=1, shard_configs=1)
    first, second = sorted((out / store.EPISODES).glob("*.parquet"))
    expected = store.read_episodes(out)
    for folder in (store.EPISODES, store.TRACES):
        shutil.copyfile(out / folder / first.name, out / folder / second.name)
    lines: list[str] = []
    run_campaign(scenario, out, workers=1, shard_configs=1, log=lines.append)
    assert any(second.stem in line and "holds episodes 0-0, not 1-1" in line for line in lines), lines
    episodes = store.read_episodes(out)
    assert episodes["episode_id"].tolist() == [0, 1]
    np.testing.assert_array_equal(np.stack(episodes["q_final"]), np.stack(expected["q_final"]))


SWEEP = '[sweep]\n"plant.torque_bias_nm" = [0.0, 0.5]'


def test_a_sweep_point_with_a_damaged_shard_is_rerun(tmp_path):
    """A finished sweep whose point has a truncated shard: the sweep table says which point
    cannot be read (an OutputError, never a pyarrow traceback), and running the sweep again
    recomputes that shard, as a campaign run again does, and writes the table."""
    scenario = load_scenario(_scenario(tmp_path, SWEEP))
    out = tmp_path / "sweep"
    run_sweep(scenario, out, run_point=run_campaign, workers=1)
    before = sweep_table(out, store.read_json(out / "sweep.json"))
    victim = next((out / "torque_bias_nm-0.5" / store.EPISODES).glob("*.parquet"))
    victim.write_bytes(victim.read_bytes()[: victim.stat().st_size // 2])
    with pytest.raises(OutputError, match=r"torque_bias_nm-0\.5: its episodes cannot be read"):
        sweep_table(out, store.read_json(out / "sweep.json"))
    lines: list[str] = []
    table = run_sweep(scenario, out, run_point=run_campaign, workers=1, log=lines.append)
    assert any("torque_bias_nm-0 already finished" in line for line in lines)
    assert any(victim.stem in line and "damaged" in line and "recomputing" in line for line in lines), lines
    assert table.equals(before)
