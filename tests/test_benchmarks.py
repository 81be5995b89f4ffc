"""The benchmark scripts still run, at a tiny size, and report what their README quotes."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from tests.conftest import write_scenario

ROOT = Path(__file__).resolve().parent.parent


def _run_benchmark(script: str, *args: str) -> dict:
    """Run a benchmark script from the repository root; its JSON output."""
    command = [sys.executable, f"benchmarks/{script}", *args]
    result = subprocess.run(command, cwd=ROOT, capture_output=True, text=True, check=True, timeout=120)
    return json.loads(result.stdout)


def test_step_cost_benchmark_runs_and_reports_every_figure():
    """step_cost.py prints one JSON object with the bare, controlled and naive costs per
    env-step, all positive, and their ratios."""
    figures = _run_benchmark(
        "step_cost.py", "--nsim", "4", "--steps", "30", "--repeat", "1", "--naive-episodes", "1"
    )
    assert figures["bare_us_per_env_step"] > 0 and figures["naive_us_per_env_step"] > 0
    assert set(figures["controlled_us_per_env_step"]) == {
        "joint_ct",
        "cartesian_ct",
        "jacobian_transpose",
        "cartesian_qp",
    }
    assert all(v > 0 for v in figures["ratio_controlled_over_bare"].values())
    assert figures["ratio_naive_over_controlled"] > 0
    assert figures["nsim"] == 4 and figures["nthread"] == 1 and figures["mujoco_version"]


def test_campaign_cost_benchmark_measures_a_real_run(tmp_path):
    """campaign_cost.py runs a campaign to completion and reports its wall time and the
    peak memory of its process tree."""
    out = tmp_path / "out"
    figures = _run_benchmark(
        "campaign_cost.py", str(write_scenario(tmp_path)), "--out", str(out), "--workers", "1"
    )
    assert figures["returncode"] == 0 and figures["wall_s"] > 0 and figures["peak_pss_mb"] > 10
    assert (out / "summary.json").is_file()


def test_polytope_cost_benchmark_runs_and_reports_every_figure():
    """polytope_cost.py prints the polytope timings (positive) and the box-over-axis step-cost
    ratio of every controller."""
    figures = _run_benchmark(
        "polytope_cost.py", "--configs", "20", "--repeat", "1", "--nsim", "4", "--steps", "10"
    )
    for key in ("pinocchio_s", "compliance_s", "polytopes_s", "total_s", "wrench_polytopes_s"):
        assert figures[key] > 0
    assert figures["configs"] == 20 and figures["signed_distance_us_per_point"] > 0
    assert set(figures["box_over_axis_step_ratio"]) == {"joint_ct", "cartesian_ct", "jacobian_transpose"}


def test_predictor_cost_benchmark_times_the_predictor_inside_a_real_run(tmp_path):
    """predictor_cost.py runs a campaign to completion and reports, per controller and in all,
    the predictor's and the simulation's summed seconds and the predictor's share, a fraction."""
    out = tmp_path / "out"
    figures = _run_benchmark(
        "predictor_cost.py", str(write_scenario(tmp_path)), "--out", str(out), "--workers", "1"
    )
    assert set(figures["controllers"]) == {"cartesian_ct", "jacobian_transpose"}
    for entry in (*figures["controllers"].values(), figures["all"]):
        assert entry["predict_exact_s"] > 0 and entry["simulate_s"] > 0 and entry["predict_limits_s"] > 0
        assert 0 < entry["predict_over_shard"] < 1
    assert (out / "summary.json").is_file()


def test_qp_cost_benchmark_compares_the_solvers_on_the_same_qps():
    """qp_cost.py times cartesian_qp's law (far from and near a limit) and proxsuite on the same
    QPs, all positive, and says how far apart their solutions are."""
    figures = _run_benchmark("qp_cost.py", "--nsim", "8", "--prox-nsim", "4", "--repeat", "1")
    assert all(v > 0 for v in figures["law_us"].values())
    for case in ("far", "near"):
        assert set(figures["proxsuite_us"][case]) == {"cold", "warm", "batch"}
        assert all(v > 0 for v in figures["proxsuite_us"][case].values())
    assert figures["max_disagreement"] >= 0


def test_plant_cost_benchmark_reports_a_ratio_per_effect():
    """plant_cost.py prints, per controller and plant effect, the cost per step over the ideal
    plant's, all positive."""
    figures = _run_benchmark(
        "plant_cost.py", "--nsim", "4", "--steps", "24", "--repeat", "1", "--controllers", "joint_ct",
        "--effects", "coulomb,joint_noise,physics_substeps",
    )  # fmt: skip
    ratios = figures["ratio_over_ideal"]["joint_ct"]
    assert set(ratios) == {"coulomb", "joint_noise", "physics_substeps"} and all(
        r > 0 for r in ratios.values()
    )
    assert figures["ideal_us_per_env_step"]["joint_ct"] > 0
