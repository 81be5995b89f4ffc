"""The benchmark scripts still run, at a tiny size, and report figures that hold together.

Each runs in this process (its kernels loaded once for all), except the campaign that
``campaign_cost.py`` starts as ``run-campaign`` does. Timings at this size mean nothing, so
the checks are what a regression would break without the machine's speed mattering: every
figure present, the ratios the same as the times they are made of, sums that add up, the
floor computed from the campaign's own episodes (counted here independently), and bounds that
hold on any machine.
"""

from __future__ import annotations

import json
import runpy
import statistics
from pathlib import Path
from typing import Any

import pytest

from harness.campaign.runner import default_shard_configs
from harness.scenario.loader import load_scenario
from tests.conftest import write_scenario

ROOT = Path(__file__).resolve().parent.parent

# A campaign whose steps are known: READY, ±20 N on x, joint_ct, a fixed force phase (force_max
# = force) and a tolerance loose enough that both episodes are ok: 2 × (20 + 100 + 20) steps.
FIXED_STEP_SCENARIO = """
name = "fixed-step"
seed = 1

[sampling]
configurations = [[0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]]

[timing]
dt = 0.001
hold = 0.02
force = 0.1
release = 0.02

[forces]
magnitudes_n = [20.0, -20.0]
axes = ["x"]

[criteria]
settle_window = 0.01
settle_tol = 0.1

[controllers.joint_ct]
kp = 500.0
"""
FIXED_STEPS = 2 * (20 + 100 + 20)
WHOLES = ("wall_s", "simulate_s", "cpu_s")  # a shard's timers that are not one of its parts


@pytest.fixture
def bench_script(monkeypatch, capsys):
    """Run a benchmark script's ``main`` here, from the repository root; its JSON output."""
    monkeypatch.chdir(ROOT)
    monkeypatch.syspath_prepend(str(ROOT / "benchmarks"))

    def run(script: str, *args: str) -> dict[str, Any]:
        code = runpy.run_path(str(ROOT / "benchmarks" / script), run_name="benchmark")["main"](list(args))
        assert code in (None, 0)
        return json.loads(capsys.readouterr().out)

    return run


def test_step_cost_ratios_are_those_of_its_times(bench_script):
    """step_cost.py: every controller's controlled cost, the bare and naive ones. Each ratio
    is a controlled time over the bare time measured just before it: with one repetition,
    the bare times these imply are the very ones whose median is reported; the naive Python
    loop (several MuJoCo calls and NumPy per step) costs microseconds on any machine."""
    figures = bench_script(
        "step_cost.py", "--nsim", "4", "--steps", "30", "--repeat", "1", "--naive-episodes", "1"
    )
    controlled = figures["controlled_us_per_env_step"]
    assert set(controlled) == {"joint_ct", "cartesian_ct", "jacobian_transpose", "cartesian_qp"}
    ratios = figures["ratio_controlled_over_bare"]
    implied_bare = [controlled[name] / ratios[name] for name in controlled]
    assert statistics.median(implied_bare) == pytest.approx(figures["bare_us_per_env_step"], rel=1e-9)
    naive = figures["naive_us_per_env_step"]
    assert figures["ratio_naive_over_controlled"] == pytest.approx(
        naive / controlled["cartesian_ct"], rel=1e-9
    )
    assert min(implied_bare) > 0 and naive > 5.0
    assert (figures["nsim"], figures["nthread"], figures["repeats"]) == (4, 1, 1) and figures[
        "mujoco_version"
    ]


def test_campaign_cost_floor_comes_from_the_campaigns_own_steps(bench_script, tmp_path):
    """campaign_cost.py runs run-campaign to completion; its floor is the episodes' steps
    (known here: every episode ok, a fixed force phase) times the bare step it measured, and
    the campaign, interpreter and imports included, costs more than that floor; the memory
    of the whole tree is at least that of its main process, a Python with MuJoCo loaded."""
    out = tmp_path / "out"
    scenario = write_scenario(tmp_path, FIXED_STEP_SCENARIO)
    figures = bench_script(
        "campaign_cost.py", str(scenario), "--out", str(out), "--workers", "1", "--bare-repeat", "1"
    )
    assert figures["returncode"] == 0 and (out / "summary.json").is_file()
    assert figures["simulated_steps"] == FIXED_STEPS
    # The bare step is measured in a batch of one of the campaign's shards.
    shard = load_scenario(scenario)
    assert figures["bare_nsim"] == default_shard_configs(shard, 1) * len(shard.forces.steps())
    assert figures["floor_s"] == pytest.approx(FIXED_STEPS * figures["bare_us_per_step"] * 1e-6, rel=1e-9)
    assert figures["wall_over_floor"] == pytest.approx(figures["wall_s"] / figures["floor_s"], rel=1e-9)
    cpu_floor = FIXED_STEPS * figures["bare_cpu_us_per_step"] * 1e-6
    assert figures["cpu_over_floor"] == pytest.approx(figures["cpu_s"] / cpu_floor, rel=1e-9)
    assert figures["wall_over_floor"] > 1 and figures["cpu_over_floor"] > 1
    assert figures["peak_rss_mb"] >= figures["peak_main_rss_mb"] > 50 and figures["peak_pss_mb"] > 50


def test_campaign_profile_parts_add_up_to_the_campaign(bench_script, tmp_path):
    """campaign_profile.py: the parts' seconds add up to workers × wall time (the last part,
    ``other``, is what is left, and close to nothing), every share is a fraction, the
    MuJoCo step and the control laws took time, and the floor is the episodes' steps times
    the bare step."""
    scenario = write_scenario(tmp_path, FIXED_STEP_SCENARIO)
    shards = tmp_path / "shards.json"
    figures = bench_script(
        "campaign_profile.py", str(scenario), "--out", str(tmp_path / "out"), "--workers", "1",
        "--bare-repeat", "1", "--shards", str(shards),
    )  # fmt: skip
    seconds, shares, wall = figures["seconds"], figures["shares"], figures["wall_s"]
    assert sum(seconds.values()) == pytest.approx(wall, abs=0.1)  # 15 parts rounded to 0.01 s
    assert -0.01 < shares["other"] < 0.05 and all(0 <= v <= 1 for k, v in shares.items() if k != "other")
    assert seconds["startup"] > 0 and figures["simulated_steps"] == FIXED_STEPS
    assert figures["floor_s"] == pytest.approx(FIXED_STEPS * figures["bare_us_per_step"] * 1e-6, rel=1e-2)
    (shard,) = json.loads(shards.read_text())["shards"]
    assert shard["name"] == "joint_ct-000000-000001"
    assert shard["mujoco_step_s"] > 0 and shard["control_s"] > 0
    parts = sum(value for key, value in shard.items() if key.endswith("_s") and key not in WHOLES)
    assert parts <= shard["wall_s"]


def test_polytope_cost_total_is_the_sum_of_its_parts(bench_script):
    """polytope_cost.py: with one repetition, the total is Pinocchio's, the compliances' and
    the polytopes' times added; every controller's box-over-axis step ratio is there."""
    figures = bench_script(
        "polytope_cost.py", "--configs", "20", "--repeat", "1", "--nsim", "4", "--steps", "10"
    )
    parts = figures["pinocchio_s"] + figures["compliance_s"] + figures["polytopes_s"]
    assert figures["total_s"] == pytest.approx(parts, rel=1e-6)
    assert figures["wrench_polytopes_s"] > 0 and figures["signed_distance_us_per_point"] > 0
    assert figures["configs"] == 20 and figures["controllers"] == 3
    ratios = figures["box_over_axis_step_ratio"]
    assert set(ratios) == {"joint_ct", "cartesian_ct", "jacobian_transpose"} and all(
        r > 0 for r in ratios.values()
    )


def test_predictor_cost_shares_are_fractions_of_consistent_sums(bench_script, tmp_path):
    """predictor_cost.py: per controller, the predictor's and the simulation's times lie
    within their shards' (they are parts of them), the totals are the controllers' sums, and
    each share is the quotient of two of them."""
    scenario = write_scenario(tmp_path)
    figures = bench_script(
        "predictor_cost.py", str(scenario), "--out", str(tmp_path / "out"), "--workers", "1"
    )
    controllers = figures["controllers"]
    assert set(controllers) == {"cartesian_ct", "jacobian_transpose"}
    for entry in controllers.values():
        assert 0 < entry["predict_exact_s"] + entry["simulate_s"] <= entry["shard_s"]
        # The script rounds the times to 1e-3 s and the share to 1e-4: the quotient of the
        # rounded times is within the rounding's bound of the share.
        share = entry["predict_exact_s"] / entry["shard_s"]
        bound = share * (5e-4 / entry["predict_exact_s"] + 5e-4 / entry["shard_s"]) + 5e-5
        assert entry["predict_over_shard"] == pytest.approx(share, abs=bound)
    for key in ("shards", "shard_s", "simulate_s", "predict_exact_s", "predict_limits_s"):
        assert figures["all"][key] == pytest.approx(sum(e[key] for e in controllers.values()), abs=2e-3)


def test_qp_cost_solvers_agree_on_the_same_qps(bench_script):
    """qp_cost.py times cartesian_qp's law and proxsuite on the same QPs; the two solutions
    agree within proxsuite's tolerance along the weakly regularised null space (2 rad/s² on
    the README's 768 QPs; a wrong QP would be off by the task's accelerations, 1e2–1e4)."""
    figures = bench_script("qp_cost.py", "--nsim", "8", "--prox-nsim", "4", "--repeat", "1")
    assert set(figures["law_us"]) == {"far", "cartesian_ct_far", "near"}
    for case in ("far", "near"):
        assert set(figures["proxsuite_us"][case]) == {"cold", "warm", "batch"}
    assert 0 <= figures["max_disagreement"] < 10.0


def test_plant_cost_reports_each_effect_with_its_settings(bench_script):
    """plant_cost.py: a ratio per controller and effect, and each effect's plant settings as
    a scenario would resolve them."""
    figures = bench_script(
        "plant_cost.py", "--nsim", "4", "--steps", "24", "--repeat", "1", "--controllers", "joint_ct",
        "--effects", "coulomb,joint_noise,physics_substeps",
    )  # fmt: skip
    ratios = figures["ratio_over_ideal"]["joint_ct"]
    assert set(ratios) == set(figures["effects"]) == {"coulomb", "joint_noise", "physics_substeps"}
    assert all(r > 0 for r in ratios.values()) and figures["ideal_us_per_env_step"]["joint_ct"] > 0
    assert figures["effects"]["physics_substeps"]["physics_substeps"] == 2


def test_read_datasets_three_libraries_agree_on_a_campaign(bench_script, tmp_path):
    """read_datasets.py: pandas, DuckDB and polars read the same rows and compute the same
    counts and medians from a campaign's Parquet folders (the ``bench`` extra)."""
    pytest.importorskip("duckdb")
    pytest.importorskip("polars")
    from harness.campaign.runner import run_campaign
    from harness.scenario.loader import load_scenario

    out = tmp_path / "out"
    run_campaign(load_scenario(write_scenario(tmp_path, FIXED_STEP_SCENARIO)), out, workers=1)
    figures = bench_script("read_datasets.py", str(out))
    assert figures["agree"] and figures["pandas"]["episodes"] == 2
    assert figures["duckdb"]["by_status"] == {"joint_ct/ok": 2}
