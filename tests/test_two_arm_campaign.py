"""A two-arm campaign end to end on a tiny scenario: its files, resuming, the report, the
benchmark, and every bad scenario refused with one line naming the file and the key."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest

from harness.campaign import store
from harness.campaign.two_arm_shard import TwoArmShardTask
from harness.cli.campaign import run_campaign_main
from harness.cli.regression import main as regression_main
from harness.cli.report import main as report_main
from harness.errors import ScenarioError
from harness.kinds.registry import load_campaign_scenario, run_campaign
from harness.scenario.loader import load_scenario
from harness.scenario.two_arms import TwoArmScenario
from tests.conftest import rewrite_column, write_scenario

ROOT = Path(__file__).resolve().parent.parent

TINY = """
name = "tiny-two-arms"
seed = 3

[two_arms]
base_pose_1 = [-0.725, 0.0, 0.0, 0.0, 0.0, 0.0]
base_pose_2 = [0.725, 0.0, 0.0, 0.0, 0.0, 3.141592653589793]

[interface]
mass_kg = 0.5
size_m = [0.3, 0.06, 0.06]

[[configurations]]
name = "quasi-neutral"
interface_pose = [0.0, 0.0, 0.45, 0.0, 0.0, 0.0]

[random]
n_configs = 1
center_pose = [0.0, 0.0, 0.45, 0.0, 0.0, 0.0]
half_ranges = [0.05, 0.05, 0.05, 0.1, 0.1, 0.1]

[load]
mass_kg = 2.0

[controller]
name = "cartesian_ct"
posture_kp = 100.0

[gains]
pairs = [[500, 500], [250, 500]]

[compensation]
reference = [500, 500]
arm_1_to = 250
variants = ["paper", "adjoint"]
at = ["loaded"]

[timing]
hold = 1.0
force = 0.5
force_max = 3.0
release = 0.05
record_rate_hz = 20.0
"""

CONTRACT = {
    "config_id",
    "kp_1",
    "kp_2",
    "compensation",
    "status",
    "q_star_1",
    "q_star_2",
    "q_final_1",
    "q_final_2",
    "dev_sim",
    "dev_sim_tcp_mean",
    "dev_pred_eq22",
    "err_eq22",
    "dev_pred_6d",
    "err_6d",
    "load_share_sim_1",
    "load_share_pred_1",
    "weld_residual_m",
}


@pytest.fixture(scope="module")
def campaign(tmp_path_factory) -> tuple[Path, Path]:
    """The tiny two-arm scenario run once, one configuration per shard."""
    root = tmp_path_factory.mktemp("two-arms")
    path = write_scenario(root, TINY)
    out = root / "out"
    scenario = load_campaign_scenario(path)
    run_campaign(scenario, out, workers=1, shard_configs=1)
    return path, out


def test_two_arm_campaign_writes_the_dataset(campaign):
    """One episode row per configuration and variant with every column of the contract, the
    traces in the single-arm layout, one configs row per configuration, and a summary that says
    it is a two-arm campaign; every episode settles, the online 6-D prediction is within a
    micrometre and the welds give by nanometres."""
    path, out = campaign
    scenario = load_campaign_scenario(path)
    assert isinstance(scenario, TwoArmScenario)
    episodes = store.read_episodes_table(out)
    variants = [v.label for v in scenario.variants()]
    assert variants == ["500/500", "250/500", "250/500+paper@loaded", "250/500+adjoint@loaded"]
    assert len(episodes) == 2 * len(variants) and episodes["episode_id"].is_unique
    assert set(episodes.columns) >= CONTRACT
    assert set(episodes["compensation"]) == {"none", "paper", "adjoint"}
    for column in ("q_star_1", "q_star_2", "q_final_1", "q_final_2"):
        assert store.column_matrix(episodes, column).shape == (len(episodes), 7)
    for column in ("dev_sim", "dev_sim_tcp_mean", "dev_pred_eq22", "dev_pred_6d", "load_share_sim_1"):
        assert store.column_matrix(episodes, column).shape == (len(episodes), 3)
    assert (episodes["status"] == "ok").all(), episodes["status"].tolist()
    assert (episodes["err_6d_vector"] < 1e-6).all()
    assert (episodes["weld_residual_m"] < 1e-7).all()
    # Arm 2's compensated gains are full matrices; the others kp times the identity.
    K2 = store.column_matrix(episodes, "kp_matrix_2").reshape(-1, 6, 6)
    compensated = (episodes["compensation"] != "none").to_numpy()
    assert all(np.count_nonzero(K - np.diag(np.diag(K))) > 0 for K in K2[compensated])
    np.testing.assert_array_equal(
        K2[~compensated], episodes.loc[~compensated, "kp_2"].to_numpy()[:, None, None] * np.eye(6)
    )
    traces = store.read_traces(out)
    assert set(traces.columns) == {
        "episode_id",
        "t",
        *(f"dev_{k}_{a}" for k in ("sim", "pred") for a in "xyz"),
        "err",
    }
    assert traces["episode_id"].nunique() == len(episodes)
    configs = store.read_json(out / store.SUMMARY)
    assert configs["kind"] == "two_arms" and set(configs["variants"]) == set(variants)
    assert "250/500+adjoint@loaded" in configs["compensation"]["variants"]
    import pandas as pd

    table = pd.read_parquet(out / store.CONFIGS)
    assert table["name"].tolist() == ["quasi-neutral", "random-0000"]
    assert table["kind"].tolist() == ["named", "random"]


def test_adjoint_compensation_restores_the_reference_deviation(campaign):
    """Arm 1 at 250 instead of 500 deviates the hook by tens of percent more; with arm 2's gains
    by eq. 23 on the 6-D stiffnesses at the hook, evaluated where the reference pair carries
    the load, the deviation comes back within 1 % of the reference's."""
    _, out = campaign
    episodes = store.read_episodes_table(out).set_index(["config_id", "variant"])
    for config in (0, 1):
        reference = np.asarray(episodes.loc[(config, "500/500"), "dev_sim"])
        lost = np.asarray(episodes.loc[(config, "250/500"), "dev_sim"])
        restored = np.asarray(episodes.loc[(config, "250/500+adjoint@loaded"), "dev_sim"])
        assert np.linalg.norm(lost - reference) > 0.2 * np.linalg.norm(reference)
        assert np.linalg.norm(restored - reference) < 0.01 * np.linalg.norm(reference)


def test_two_arm_campaign_resumes_to_the_same_dataset(campaign, tmp_path):
    """A run that lost a shard recomputes it alone and ends with the same files."""
    path, out = campaign
    copy = tmp_path / "copy"
    subprocess.run(["cp", "-r", str(out), str(copy)], check=True)
    shards = sorted((copy / store.EPISODES).glob("*.parquet"))
    shards[-1].unlink()
    lines: list[str] = []
    run_campaign(load_campaign_scenario(path), copy, workers=1, shard_configs=1, log=lines.append)
    assert any("resuming: 1 of 2 shards" in line for line in lines)
    assert_same_dataset_two_arms(out, copy)


def assert_same_dataset_two_arms(a: Path, b: Path) -> None:
    """The two campaigns' episodes and traces hold the same rows and values."""
    import pandas as pd

    pd.testing.assert_frame_equal(
        store.read_episodes_table(a), store.read_episodes_table(b), check_exact=True
    )
    pd.testing.assert_frame_equal(store.read_traces(a), store.read_traces(b), check_exact=True)


def test_a_two_arm_dataset_off_its_schema_is_refused_in_one_line(campaign, tmp_path, capsys):
    """A two-arm campaign whose configs lack arm 2's ``q_star_2``, or whose episodes hold
    ``kp_1`` as int64, is refused by campaign-report and check-regression: exit 2, one line
    naming the file and the column."""
    _, out = campaign
    for dataset, column, dtype in ((store.CONFIGS, "q_star_2", None), (store.EPISODES, "kp_1", pa.int64())):
        copy = tmp_path / f"copy-{column}"
        shutil.copytree(out, copy, ignore=shutil.ignore_patterns("report"))
        path = copy / dataset if dataset == store.CONFIGS else sorted((copy / dataset).glob("*.parquet"))[0]
        rewrite_column(path, column, dtype)
        for command, main in (("campaign-report", report_main), ("check-regression", regression_main)):
            capsys.readouterr()
            assert main([str(copy)]) == 2
            err = capsys.readouterr().err
            assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
            assert err.startswith(f"{command}: error: {path}: ") and f"'{column}'" in err


def test_campaign_report_recognises_a_two_arm_campaign(campaign, capsys):
    """campaign-report writes the two-arm page: its sections (errors, the Fig. 5 analogue, the
    compensation, the load split, the welds) and its figures, beside the paper's figures."""
    _, out = campaign
    assert report_main([str(out)]) == 0
    index = out / "report" / "index.html"
    assert capsys.readouterr().out.strip() == str(index)

    class Page(HTMLParser):
        def __init__(self) -> None:
            super().__init__()
            self.sections: list[str] = []
            self.images: list[str] = []

        def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
            a = dict(attrs)
            if tag == "section" and a.get("id"):
                self.sections.append(str(a["id"]))
            if tag == "img" and a.get("src"):
                self.images.append(str(a["src"]))

    page = Page()
    text = index.read_text()
    page.feed(text)
    assert page.sections == ["scenario", "errors", "fig5", "compensation", "shares", "welds", "robots"]
    assert all((out / "report" / image).stat().st_size > 10_000 for image in page.images)
    assert "120 µm ± 220 µm" in text and "340 µm ± 30 µm" in text


def _refused(tmp_path: Path, text: str, capsys) -> str:
    path = write_scenario(tmp_path, text)
    assert run_campaign_main([str(path), "--out", str(tmp_path / "out"), "--workers", "1"]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "Traceback" not in err and str(path) in err
    return err


def test_an_unreachable_interface_pose_is_refused(tmp_path, capsys):
    """An interface pose out of the arms' reach stops before any simulation, naming the key and
    the arm that cannot reach it."""
    err = _refused(
        tmp_path,
        TINY.replace(
            "[0.0, 0.0, 0.45, 0.0, 0.0, 0.0]\n\n[random]", "[0.0, 0.0, 1.5, 0.0, 0.0, 0.0]\n\n[random]"
        ),
        capsys,
    )
    assert "configurations[0].interface_pose" in err and "cannot reach" in err


def test_an_arm_arm_collision_is_refused(tmp_path, capsys):
    """An interface too short for two hands: the arms would touch each other, refused with the
    parts in contact."""
    short = TINY.replace(
        "size_m = [0.3, 0.06, 0.06]",
        "size_m = [0.06, 0.06, 0.06]\ntcp_1 = [-0.03, 0.0, 0.0, 3.141592653589793, 0.0, 0.0]\n"
        "tcp_2 = [0.03, 0.0, 0.0, 3.141592653589793, 0.0, 3.141592653589793]",
    )
    err = _refused(tmp_path, short, capsys)
    assert (
        "configurations[0].interface_pose" in err and "collision" in err and "arm1/" in err and "arm2/" in err
    )


@pytest.mark.parametrize(
    ("old", "new", "key", "says"),
    [
        ("mass_kg = 0.5", "mass_kg = 0.5\ncolour = 1", "interface.colour", "allowed here"),
        ("pairs = [[500, 500], [250, 500]]", "pairs = [[500, 500], [250]]", "gains.pairs", "[arm 1, arm 2]"),
        (
            "reference = [500, 500]",
            "reference = [750, 750]",
            "compensation.reference",
            "must be one of gains.pairs",
        ),
        ('name = "cartesian_ct"\nposture_kp = 100.0', 'name = "joint_ct"', "compensation", "cartesian_ct"),
        ("mass_kg = 2.0", "mass_kg = 2.0\nwrench = [0, 0, -1, 0, 0, 0]", "load", "either mass_kg"),
        ('at = ["loaded"]', 'at = ["later"]', "compensation.at", "q_star"),
        ("hold = 1.0", "hold = 1.0\nkd = 3", "timing.kd", "allowed here"),
        ("size_m = [0.3, 0.06, 0.06]", "size_m = [0.3, 0.0, 0.06]", "interface.size_m", "3 lengths > 0 [m]"),
        ("mass_kg = 0.5", "mass_kg = 0.5\nhook_m = [0, 0]", "interface.hook_m", "a list of 3 numbers"),
        ("center_pose = [0.0, 0.0, 0.45, 0.0, 0.0, 0.0]\n", "", "random.center_pose", "is required"),
        ("n_configs = 1", "n_configs = 2\nmax_tries = 1", "random.max_tries", "must be >= 2"),
        ("[load]", "[weld]\nsolimp = [0.9, 0.9]\n\n[load]", "weld.solimp", "a list of 5 numbers"),
        (
            "pairs = [[500, 500], [250, 500]]",
            "pairs = [[500, 500], [500, 500]]",
            "gains.pairs",
            "repeat a pair",
        ),
        ("reference = [500, 500]", "reference = [500, 0]", "compensation.reference", "two gains > 0"),
        ("mass_kg = 2.0", "mass_kg = -2.0", "load.mass_kg", "must be > 0 [kg], got -2.0"),
        ("hold = 1.0", "hold = true", "timing.hold", "must be a number [s], got True"),
    ],
)
def test_bad_two_arm_scenarios_are_refused_naming_the_key(tmp_path, capsys, old, new, key, says):
    """Every bad key of a two-arm scenario: one line, the file, the key, what is allowed."""
    assert old in TINY
    err = _refused(tmp_path, TINY.replace(old, new), capsys)
    assert f"key '{key}'" in err and says in err


def test_single_arm_commands_refuse_a_two_arm_scenario(tmp_path):
    """A single-arm reader (deviation-polytope, the benchmarks) given a two-arm file says so."""
    with pytest.raises(ScenarioError, match="two-arm scenario"):
        load_scenario(write_scenario(tmp_path, TINY))


def test_two_arm_cost_benchmark_runs(tmp_path):
    """two_arm_cost.py prints the single- and two-arm costs per simulation step and their ratio."""
    command = [sys.executable, "benchmarks/two_arm_cost.py", "--nsim", "3", "--steps", "30", "--repeat", "1"]
    result = subprocess.run(command, cwd=ROOT, capture_output=True, text=True, check=True, timeout=120)
    figures = json.loads(result.stdout)
    assert figures["single_arm_us_per_env_step"] > 0 and figures["two_arm_us_per_env_step"] > 0
    assert figures["ratio_two_over_single"] > 0 and figures["nsim"] == 3


def test_the_regression_gate_says_it_covers_single_arm_campaigns(campaign, capsys):
    """check-regression on a two-arm campaign stops with one line saying what it covers."""
    from harness.cli.regression import main as regression_main

    _, out = campaign
    assert regression_main([str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert "two-arm campaign" in err and "\n" not in err


def test_any_controller_of_the_harness_holds_the_chain(tmp_path):
    """With the Jacobian transpose on both arms (one batch per gain pair, merged back in order),
    every episode settles, and the 6-D law predicts the hook to nanometres: for this controller
    K_i = K_Px does not depend on the configuration."""
    text = TINY.replace('name = "cartesian_ct"\nposture_kp = 100.0', 'name = "jacobian_transpose"')
    text = text.replace("pairs = [[500, 500], [250, 500]]", "pairs = [[5000, 5000], [2500, 5000]]")
    text = text.split("[compensation]")[0] + "[timing]" + text.split("[timing]")[1]
    scenario = load_campaign_scenario(write_scenario(tmp_path, text))
    assert isinstance(scenario, TwoArmScenario)
    output = TwoArmShardTask(scenario, 0, scenario.n_configs).run()
    episodes = output.episodes.to_pandas()
    assert episodes["variant"].tolist() == ["5000/5000", "2500/5000"] * 2
    assert (episodes["status"] == "ok").all()
    assert (episodes["err_6d_vector"] < 1e-7).all()
    assert episodes["kp_1"].tolist() == [5000.0, 2500.0] * 2
