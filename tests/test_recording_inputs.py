"""Recordings that cannot be used, and the segmentation's statuses, on synthetic recordings
(no simulation): a robot at rest pushed twice by 20 N, its joints and wrench written as Parquet
tables or ROS bags, then spoiled one way at a time. Each bad recording gets one line naming the
file and the topic or column, exit status 2, and is left unchanged."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from harness.cli.recording import validate_main
from harness.recording import kind
from harness.recording.config import Segmentation, load_recording_spec
from harness.recording.schema import JOINTS, WRENCH
from harness.recording.segmentation import find_steps
from harness.recording.writers import RecordingWriter
from tests.recordings import JOINT_NAMES, digests

Q_REST = np.array([0.255442, 0.217475, 0.0, -1.575907, 0.0, 1.793382, 0.785398])
TOML = """
name = "synthetic"
[robot]
model = "panda"
[controllers.cartesian_ct]
kp = 500.0
{recording}
[joints]
{joints}
[wrench]
{wrench}
frame = "{frame}"
parent = "panda_link8"
{extra}
"""


def synthetic(seconds: float = 6.0) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Joints at 1 kHz (joint 1 turned by 1 mrad while pushed) and a wrench at 400 Hz pushed
    by 20 N along the sensor's x over [1.5, 2.7) s and [4.0, 5.2) s, with noise and a bias."""
    rng = np.random.default_rng(1)
    t = np.arange(0.0, seconds, 0.001)
    pushed = ((t >= 1.5) & (t < 2.7)) | ((t >= 4.0) & (t < 5.2))
    q = np.tile(Q_REST, (len(t), 1)) + rng.normal(0.0, 1e-5, (len(t), 7))
    q[pushed, 0] += 1e-3
    joints = pd.DataFrame({"t": t, **{f"q.{name}": q[:, i] for i, name in enumerate(JOINT_NAMES)}})
    tw = np.arange(0.0021, seconds, 0.0025)
    on = ((tw >= 1.5) & (tw < 2.7)) | ((tw >= 4.0) & (tw < 5.2))
    w = rng.normal(0.0, 0.1, (len(tw), 6)) + np.array([1.0, -0.5, 2.0, 0.01, 0.02, -0.03])
    w[on, 0] += 20.0
    wrench = pd.DataFrame(
        {"t": tw, **{c: w[:, i] for i, c in enumerate(("fx", "fy", "fz", "tx", "ty", "tz"))}}
    )
    return joints, wrench


def write(
    folder: Path,
    joints: pd.DataFrame,
    wrench: pd.DataFrame,
    fmt: str = "parquet",
    *,
    names: tuple[str, ...] = JOINT_NAMES,
    bag_frame: str = "ft",
    frame: str = "ft",
    topic: str = "/ft_sensor/wrench",
    extra: str = "",
) -> Path:
    """A recording of these tables in ``fmt``; its TOML."""
    folder.mkdir(parents=True)
    if fmt == "parquet":
        joints.to_parquet(folder / "joints.parquet")
        wrench.to_parquet(folder / "wrench.parquet")
        recording, j, w = "", 'file = "joints.parquet"', 'file = "wrench.parquet"'
    else:
        writer = RecordingWriter(folder, fmt, names, bag_frame)
        writer.write(JOINTS, joints["t"].to_numpy(), joints.drop(columns="t").to_numpy())
        writer.write(WRENCH, wrench["t"].to_numpy(), wrench.drop(columns="t").to_numpy())
        writer.close()
        recording = f'[recording]\nbag = "{writer.bag_path.name}"'
        j, w = 'topic = "/joint_states"', f'topic = "{topic}"'
    toml = folder / "RECORDING.toml"
    toml.write_text(TOML.format(recording=recording, joints=j, wrench=w, frame=frame, extra=extra))
    return toml


def spoil(case: str) -> tuple[pd.DataFrame, pd.DataFrame, dict]:
    joints, wrench = synthetic()
    options: dict = {}
    if case == "missing column":
        wrench = wrench.drop(columns="fz")
    elif case == "unsorted timestamps":
        joints.iloc[[100, 101]] = joints.iloc[[101, 100]].to_numpy()
    elif case == "duplicated timestamps":
        wrench.loc[50, "t"] = wrench.loc[49, "t"]
    elif case == "NaN samples":
        joints.loc[2000, "q.panda_joint4"] = np.nan
    elif case == "joint columns":
        joints = joints.rename(columns={f"q.{n}": f"q.joint_a{i}" for i, n in enumerate(JOINT_NAMES)})
    elif case == "no step":
        wrench[["fx", "fy", "fz"]] = wrench[["fx", "fy", "fz"]].to_numpy() * 0.0 + 1.0
    elif case == "gap":
        joints = joints[(joints["t"] < 3.0) | (joints["t"] > 3.8)]
    elif case == "missing topic":
        options = {"fmt": "ros2", "topic": "/netft/wrench"}
    elif case == "joint names":
        options = {"fmt": "ros2", "names": tuple(f"joint_a{i}" for i in range(1, 8))}
    elif case == "wrench frame":
        options = {"fmt": "ros1", "bag_frame": "tool0"}
    return joints, wrench, options


# (case, what the line must name)
CASES = [
    ("missing column", ("wrench.parquet", "'fz'")),
    ("missing topic", ("bag", "/netft/wrench")),
    ("unsorted timestamps", ("joints.parquet", "unsorted")),
    ("duplicated timestamps", ("wrench.parquet", "duplicated")),
    ("NaN samples", ("joints.parquet", "NaN")),
    ("joint columns", ("joints.parquet", "q.panda_joint1", "do not match")),
    ("joint names", ("/joint_states", "do not match", "panda_joint1")),
    ("wrench frame", ("/ft_sensor/wrench", "'tool0'", "unknown frame")),
    ("no step", ("wrench.parquet", "no force step")),
    ("gap", ("joints.parquet", "gap")),
]


@pytest.mark.parametrize(("case", "names"), CASES, ids=[c for c, _ in CASES])
def test_bad_recording_one_line_exit_2_unchanged(
    case: str, names: tuple[str, ...], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A recording that cannot be used is refused with one line naming the file and the topic
    or column, exit status 2, before any output; its files are not modified."""
    joints, wrench, options = spoil(case)
    toml = write(tmp_path / "rec", joints, wrench, **options)
    before = digests(tmp_path / "rec")
    code = validate_main([str(toml), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert len(err) == 2 and err[0].startswith("recording ")  # the start line, then the error
    line = err[1]
    assert line.startswith("validate-recording: error: ")
    for name in names:
        assert name in line, line
    assert digests(tmp_path / "rec") == before
    assert not (tmp_path / "out" / "episodes").exists()


def test_unknown_frame_in_the_toml(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A wrench frame that is neither the robot's nor placed by wrench.parent is refused
    naming the TOML file and the key."""
    joints, wrench = synthetic()
    toml = write(tmp_path / "rec", joints, wrench, frame="nowhere")
    toml.write_text(toml.read_text().replace('parent = "panda_link8"\n', ""))
    assert validate_main([str(toml)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "RECORDING.toml: key 'wrench.frame'" in err[0] and "'nowhere'" in err[0]


def test_a_good_synthetic_recording_is_left_unchanged(tmp_path: Path) -> None:
    """The synthetic recording's two steps are found, both ok, the joint turn they caused
    measured to the noise (1 mrad of joint 1 at the tool), and its files left unchanged."""
    joints, wrench = synthetic()
    toml = write(tmp_path / "rec", joints, wrench)
    before = digests(tmp_path / "rec")
    plan = kind.plan(load_recording_spec(toml))
    assert list(plan.measured.status) == ["ok", "ok"]
    assert np.allclose(plan.measured.t_onset, [1.5, 4.0], atol=0.005)
    reach = np.linalg.norm(plan.measured.dev, axis=1)
    assert np.allclose(reach, reach[0], rtol=1e-2) and 1e-4 < reach[0] < 1e-3
    assert digests(tmp_path / "rec") == before


@pytest.mark.parametrize(
    ("extra", "spoil_joints", "expected"),
    [
        ("range = [15.0, 100.0, 100.0, 10.0, 10.0, 10.0]", False, ["saturated", "saturated"]),
        ("", True, ["not_settled", "ok"]),
        ("[segmentation]\nrest_s = 1.5", False, ["too_short", "too_short"]),
    ],
    ids=["saturated", "not_settled", "too_short"],
)
def test_statuses(extra: str, spoil_joints: bool, expected: list[str], tmp_path: Path) -> None:
    """A step whose force reaches the sensor's range is ``saturated``; one whose tool still
    moves over its plateau (joint 1 drifting by 0.5 mrad/s) is ``not_settled``; one whose rest
    window does not fit before it (the first, from the recording's start; the second, from the
    first step's release) is ``too_short``."""
    joints, wrench = synthetic()
    if spoil_joints:
        moving = (joints["t"] >= 1.5) & (joints["t"] < 2.7)
        joints.loc[moving, "q.panda_joint1"] += 5e-4 * (joints.loc[moving, "t"] - 1.5)
    toml = write(tmp_path / "rec", joints, wrench, extra=extra)
    assert list(kind.plan(load_recording_spec(toml)).measured.status) == expected


def test_segmentation_hysteresis_and_minimum_duration() -> None:
    """Noise around one threshold does not split a step (hysteresis), a bump shorter than
    min_step_s is no step, and a push still going at the end has no release, so is no step."""
    t = np.arange(0.0, 10.0, 0.001)
    f = np.zeros((len(t), 3))
    f[(t >= 2.0) & (t < 4.0), 0] = 6.0 + 1.5 * np.sin(2 * np.pi * 50 * t[(t >= 2.0) & (t < 4.0)])  # 4.5-7.5 N
    f[(t >= 5.0) & (t < 5.1), 1] = 30.0  # a 0.1 s knock
    f[t >= 9.5, 2] = 20.0  # still pushing at the end
    steps = find_steps(t, f, Segmentation(on_n=5.0, off_n=2.0, min_step_s=0.3), "test")
    assert len(steps) == 1
    assert abs(steps[0].t_onset - 2.0) < 0.002 and abs(steps[0].t_release - 4.0) < 0.002
    assert not steps[0].too_short


def test_external_pose_gives_the_forward_kinematics_deviation(tmp_path: Path) -> None:
    """With an external tool pose that is the forward kinematics of the recorded joints (at the
    same times), the deviation is measured from the pose and equals the joints' one."""
    from harness.recording.measurement import ToolKinematics
    from harness.robot.model import load_robot

    joints, wrench = synthetic()
    q = joints[[f"q.{n}" for n in JOINT_NAMES]].to_numpy()
    p, R, _ = ToolKinematics(load_robot(), "panda_link8", (0.0,) * 6).poses(q)
    quat = np.array([pinocchio_quaternion(r) for r in R])
    pose = pd.DataFrame({"t": joints["t"], "x": p[:, 0], "y": p[:, 1], "z": p[:, 2]})
    for i, c in enumerate(("qx", "qy", "qz", "qw")):
        pose[c] = quat[:, i]
    toml = write(tmp_path / "rec", joints, wrench)
    pose.to_parquet(tmp_path / "rec" / "pose.parquet")
    from_joints = kind.plan(load_recording_spec(toml)).measured
    toml.write_text(toml.read_text() + '\n[pose]\nfile = "pose.parquet"\n')
    from_pose = kind.plan(load_recording_spec(toml)).measured
    assert np.abs(from_pose.dev - from_joints.dev).max() < 1e-12
    assert np.abs(from_pose.rot - from_joints.rot).max() < 1e-9


def pinocchio_quaternion(R: np.ndarray) -> np.ndarray:
    """(x, y, z, w) of a rotation matrix."""
    import pinocchio

    return pinocchio.Quaternion(R).coeffs()


def test_another_campaign_is_not_overwritten(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """validate-recording refuses an output directory that holds a campaign (its episodes
    would be lost), naming it, exit status 2."""
    joints, wrench = synthetic()
    toml = write(tmp_path / "rec", joints, wrench)
    out = tmp_path / "campaign"
    (out / "episodes").mkdir(parents=True)
    (out / "episodes" / "shard.parquet").write_bytes(b"data")
    (out / "manifest.json").write_text('{"scenario": {"name": "smoke"}}')
    assert validate_main([str(toml), "--out", str(out)]) == 2
    assert "holds a campaign ('smoke')" in capsys.readouterr().err
    assert (out / "episodes" / "shard.parquet").read_bytes() == b"data"


def test_a_table_with_its_own_column_names(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A table whose columns are named otherwise is read through ``columns`` (the time, then
    the values in the schema's order) and measures as the schema's names do; a list of the
    wrong length is refused naming the key."""
    joints, wrench = synthetic()
    reference = kind.plan(load_recording_spec(write(tmp_path / "ref", joints, wrench))).measured
    renamed = {c: c.replace("q.panda_joint", "position_") for c in joints.columns}
    toml = write(tmp_path / "rec", joints.rename(columns=renamed | {"t": "stamp"}), wrench)
    names = ["stamp", *(f"position_{i}" for i in range(1, 8))]
    text = toml.read_text().replace('file = "joints.parquet"', f'file = "joints.parquet"\ncolumns = {names}')
    toml.write_text(text.replace("'", '"'))
    assert np.array_equal(kind.plan(load_recording_spec(toml)).measured.dev, reference.dev)
    toml.write_text(toml.read_text().replace('"position_7"]', "]"))
    assert validate_main([str(toml)]) == 2
    assert "key 'joints.columns'" in capsys.readouterr().err
