"""Scenarios are read strictly: every bad input stops with one message naming the file, the
key and what is allowed, before any simulation."""

from __future__ import annotations

import pytest

from harness.errors import ScenarioError
from harness.scenario.loader import load_scenario
from tests.conftest import SMALL_SCENARIO, write_scenario


def test_the_shipped_scenarios_load():
    """Both shipped scenarios load and have the same shape (forces, timing, controllers)."""
    paper = load_scenario("scenarios/paper-random.toml")
    smoke = load_scenario("scenarios/smoke.toml")
    assert paper.n_configs == 1000 and smoke.n_configs < paper.n_configs
    assert paper.forces == smoke.forces and paper.timing == smoke.timing
    assert paper.forces.steps() == [(a, m) for a in "xyz" for m in (20.0, -20.0)]
    assert [c.name for c in paper.controllers] == [
        "joint_ct",
        "cartesian_ct",
        "jacobian_transpose",
        "cartesian_qp",
    ]
    assert paper.controllers == smoke.controllers


def test_scalar_gains_are_repeated_and_defaults_resolved(tmp_path):
    """A scalar kp applies to every axis; unset damping is critical (2√kp) and listed in the
    resolved scenario."""
    scenario = load_scenario(write_scenario(tmp_path))
    gains = scenario.resolved()["controllers"]["cartesian_ct"]
    assert gains["kp"] == [500.0] * 6
    assert gains["kd"] == pytest.approx([2 * 500.0**0.5] * 6)
    assert gains["posture_kp"] == [100.0] * 7


def test_digest_changes_with_any_setting(tmp_path):
    """Two scenarios differing in one gain have different digests; the same file, the same."""
    a = load_scenario(write_scenario(tmp_path, name="a.toml"))
    b = load_scenario(
        write_scenario(tmp_path, SMALL_SCENARIO.replace("posture_kp = 100.0", "posture_kp = 50.0"), "b.toml")
    )
    assert a.digest() == load_scenario(tmp_path / "a.toml").digest()
    assert a.digest() != b.digest()


BAD = {
    "unknown top-level key": (("seed = 7", "seed = 7\ncolour = 'red'"), "colour", "allowed here"),
    "unknown timing key": (("dt = 0.001", "dt = 0.001\nstep = 2"), "timing.step", "allowed here"),
    "wrong type": (("n_configs = 3", "n_configs = 'three'"), "sampling.n_configs", "integer"),
    "negative gain": (("kp = 500.0", "kp = -500.0"), "controllers.cartesian_ct.kp", "> 0"),
    "wrong gain length": (("kp = 500.0", "kp = [1.0, 2.0]"), "controllers.cartesian_ct.kp", "list of 6"),
    "empty axes": (('axes = ["x", "z"]', "axes = []"), "forces.axes", "non-empty"),
    "unknown axis": (('axes = ["x", "z"]', 'axes = ["x", "w"]'), "forces.axes", "unknown axis"),
    "unknown controller": (
        ("[controllers.cartesian_ct]", "[controllers.impedance]"),
        "controllers.impedance",
        "available: cartesian_ct",
    ),
    "unknown gain": (
        ("posture_kp = 100.0", "posture_kp = 100.0\nki = 3.0"),
        "controllers.cartesian_ct.ki",
        "allowed here",
    ),
    "zero force": (
        ("magnitudes_n = [20.0, -20.0]", "magnitudes_n = [0.0]"),
        "forces.magnitudes_n",
        "non-zero",
    ),
    "boolean for a number": (("hold = 0.05", "hold = true"), "timing.hold", "number"),
    "missing seed": (("seed = 7", ""), "seed", "required"),
}


@pytest.mark.parametrize("case", BAD, ids=list(BAD))
def test_bad_scenarios_are_refused_with_file_and_key(tmp_path, case):
    (old, new), key, allowed = BAD[case]
    assert old in SMALL_SCENARIO
    path = write_scenario(tmp_path, SMALL_SCENARIO.replace(old, new, 1))
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    message = str(info.value)
    assert str(path) in message and f"'{key}'" in message and allowed in message


def test_unreadable_and_invalid_files_are_refused(tmp_path):
    """A missing file, a directory and invalid TOML each give a message naming the file."""
    for path, problem in [
        (tmp_path / "missing.toml", "no such file"),
        (tmp_path, "cannot be read"),
        (write_scenario(tmp_path, "name = [", "broken.toml"), "not valid TOML"),
    ]:
        with pytest.raises(ScenarioError, match=problem) as info:
            load_scenario(path)
        assert str(path) in str(info.value)


def _with_robot(robot_table: str, controllers: str = "[controllers.joint_ct]\nkp = 500.0\n") -> str:
    head = SMALL_SCENARIO.split("[controllers.")[0]
    return f"{head}\n[robot]\n{robot_table}\n{controllers}"


BAD_ROBOTS = {
    "unknown robot name": ('model = "ur10e"', "robot.model", "shipped: panda, ur5, xarm7, kinova"),
    "missing URDF": ('urdf = "no/such.urdf"\ntcp_frame = "tool0"', "robot.urdf", "no such file"),
    "tcp frame not in the model": ('model = "ur5"\ntcp_frame = "flange"', "robot.tcp_frame", "frames: "),
    "locked joint that does not exist": (
        'model = "ur5"\nlocked_joints = { wrist_4_joint = 0.0 }',
        "robot.locked_joints",
        "joints: shoulder_pan_joint",
    ),
    "model and urdf both": ('model = "ur5"\nurdf = "x.urdf"', "robot", "not both"),
    "base pose of 3 numbers": ("base_pose = [0.0, 0.0, 1.0]", "robot.base_pose", "6 numbers"),
}


@pytest.mark.parametrize("case", BAD_ROBOTS, ids=list(BAD_ROBOTS))
def test_bad_robot_sections_are_refused_with_file_and_key(tmp_path, case):
    table, key, allowed = BAD_ROBOTS[case]
    path = write_scenario(tmp_path, _with_robot(table))
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    message = str(info.value)
    assert str(path) in message and f"'{key}'" in message and allowed in message


def test_joint_gains_take_the_robots_length(tmp_path):
    """A 6-joint UR5 takes 6 joint gains: 7 are refused, naming the robot; 6 and a scalar load."""
    seven = "[controllers.joint_ct]\nkp = [500.0, 500.0, 500.0, 500.0, 500.0, 500.0, 500.0]\n"
    with pytest.raises(ScenarioError, match=r"list of 6 numbers.*ur5 has 6") as info:
        load_scenario(write_scenario(tmp_path, _with_robot('model = "ur5"', seven)))
    assert "'controllers.joint_ct.kp'" in str(info.value)
    six = load_scenario(
        write_scenario(tmp_path, _with_robot('model = "ur5"', seven.replace("500.0, ", "", 1)))
    )
    scalar = load_scenario(write_scenario(tmp_path, _with_robot('model = "ur5"')))
    assert six.controllers[0].build().resolved_gains()["kp"] == [500.0] * 6
    assert scalar.resolved()["controllers"] == six.resolved()["controllers"]
    assert scalar.resolved()["robot"]["model"] == "ur5"


def test_the_default_robot_leaves_the_digest_unchanged(tmp_path):
    """Naming the default Panda explicitly is the same scenario as saying nothing."""
    implicit = load_scenario(write_scenario(tmp_path, name="a.toml"))
    explicit = load_scenario(
        write_scenario(
            tmp_path, SMALL_SCENARIO.replace("[sampling]", '[robot]\nmodel = "panda"\n\n[sampling]'), "b.toml"
        )
    )
    assert "robot" not in implicit.resolved() and implicit.digest() == explicit.digest()


def _facts_limits(s) -> None:
    assert s.n_configs == 1000 and s.plant.joint_limits == "stop"
    assert [c.name for c in s.controllers] == [
        "joint_ct",
        "cartesian_ct",
        "jacobian_transpose",
        "cartesian_qp",
    ]


def _facts_linearity(s) -> None:
    assert s.n_configs == 200 and s.forces.magnitudes_n == (0.5, 1.0, 2.0, 5.0, 10.0, 20.0, 40.0, 80.0)
    assert [c.name for c in s.controllers] == ["joint_ct", "cartesian_ct", "jacobian_transpose"]


def _facts_table1_stiff(s) -> None:
    assert s.configurations is not None and len(s.configurations) == 4 and s.repetitions == 10
    assert s.trajectory is not None and s.trajectory.start == "mid_range"
    assert [c.name for c in s.controllers] == ["cartesian_ct"]
    assert dict(s.controllers[0].gains)["kp"] == (1233.0,) * 6
    assert s.sweep is not None
    assert [p.name for p in s.sweep.points] == ["friction-none", "friction-coulomb", "friction_scale-3"]


def _facts_two_arms_random(s) -> None:
    assert s.n_configs == 50 and not s.named and len(s.variants()) == 10
    assert s.controller == "cartesian_ct" and s.wrench[2] == pytest.approx(-2.0 * 9.81, rel=1e-3)


def _facts_arm(model: str, nv: int):
    def check(s) -> None:
        assert s.robot.model == model and s.n_configs == 200
        assert [c.name for c in s.controllers] == ["joint_ct", "cartesian_ct", "jacobian_transpose"]
        assert all(c.n_joints == nv for c in s.controllers)

    return check


SHIPPED_FACTS = {
    "limits": _facts_limits,
    "linearity": _facts_linearity,
    "paper-table1-stiff": _facts_table1_stiff,
    "two-arms-random": _facts_two_arms_random,
    "ur5-random": _facts_arm("ur5", 6),
    "xarm7-random": _facts_arm("xarm7", 7),
}


@pytest.mark.parametrize("name", SHIPPED_FACTS, ids=list(SHIPPED_FACTS))
def test_the_shipped_scenarios_no_other_test_reads_parse_as_their_comments_say(name):
    """Each of these shipped scenarios is read without error (robot built, configurations
    solved, every controller constructed) and holds what its file says: its size, robot,
    controllers, sweep points."""
    from harness.kinds.registry import load_campaign_scenario

    scenario = load_campaign_scenario(f"scenarios/{name}.toml")
    assert scenario.name == name
    SHIPPED_FACTS[name](scenario)
