"""The benchmark scripts still run, at a tiny size, and report what their README quotes."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from tests.conftest import write_scenario

ROOT = Path(__file__).resolve().parent.parent


def test_step_cost_benchmark_runs_and_reports_every_figure():
    """step_cost.py prints one JSON object with the bare, controlled and naive costs per
    env-step, all positive, and their ratios."""
    result = subprocess.run(
        [
            sys.executable,
            "benchmarks/step_cost.py",
            "--nsim",
            "4",
            "--steps",
            "30",
            "--repeat",
            "1",
            "--naive-episodes",
            "1",
        ],
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=True,
        timeout=120,
    )
    figures = json.loads(result.stdout)
    assert figures["bare_us_per_env_step"] > 0 and figures["naive_us_per_env_step"] > 0
    assert set(figures["controlled_us_per_env_step"]) == {"joint_ct", "cartesian_ct", "jacobian_transpose"}
    assert all(v > 0 for v in figures["ratio_controlled_over_bare"].values())
    assert figures["ratio_naive_over_controlled"] > 0
    assert figures["nsim"] == 4 and figures["nthread"] == 1 and figures["mujoco_version"]


def test_campaign_cost_benchmark_measures_a_real_run(tmp_path):
    """campaign_cost.py runs a campaign to completion and reports its wall time and the
    peak resident memory of its process tree."""
    scenario = write_scenario(tmp_path)
    result = subprocess.run(
        [
            sys.executable,
            "benchmarks/campaign_cost.py",
            str(scenario),
            "--out",
            str(tmp_path / "out"),
            "--workers",
            "1",
        ],
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=True,
        timeout=120,
    )
    figures = json.loads(result.stdout)
    assert figures["returncode"] == 0 and figures["wall_s"] > 0 and figures["peak_pss_mb"] > 10
    assert (tmp_path / "out" / "summary.json").is_file()
