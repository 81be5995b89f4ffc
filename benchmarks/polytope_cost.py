"""Cost of the deviation polytopes over a batch of configurations, and of a box campaign's step.

Prints one JSON object on stdout:

- ``pinocchio_s``: Pinocchio's M and J at ``--configs`` random Panda configurations;
- ``compliance_s``: the three controllers' H (3 × 3) from them;
- ``polytopes_s``: the three batches of polytopes (vertices, facets, volume) and their largest
  deviations; ``total_s`` the three together (what "polytopes for N configurations × 3
  controllers" costs, Pinocchio included); ``wrench_polytopes_s`` the same with H 3 × 6 and a
  torque box;
- ``signed_distance_us_per_point``: the signed distance of 16 points per polytope;
- ``pycapacity_s``: pycapacity's ``hyper_plane_shift_method`` (facets only), one matrix at a
  time, over the same 3 × N matrices, when pycapacity is installed;
- ``box_over_axis_step_ratio``: per controller, the cost of one simulated step of
  ``simulate_episodes`` with a box's forces (its vertices and interior forces) over the same
  with axis-aligned ±20 N forces, measured back to back (median of per-repetition ratios).

Times are medians of ``--repeat`` runs in this process.

    python3 benchmarks/polytope_cost.py [--configs 1000] [--repeat 7] [--nsim 256] [--steps 300]
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from typing import Any

import numpy as np

from controllers import CONTROLLERS
from harness.numerics.box import Box
from harness.prediction.dynamics import PinocchioDynamics
from harness.prediction.polytopes import zonotopes
from harness.robot.model import load_robot
from harness.scenario.loader import load_scenario
from harness.simulation.episodes import simulate_episodes
from harness.simulation.lockstep import Timeline

GAINS: dict[str, dict[str, Any]] = {
    "joint_ct": {"kp": 500.0},
    "cartesian_ct": {"kp": 500.0},
    "jacobian_transpose": {"kp": [2000.0] * 3 + [200.0] * 3},
}
FORCE_BOX = Box.symmetric([20.0, 20.0, 20.0])
WRENCH_BOX = Box.symmetric([20.0, 20.0, 20.0, 2.0, 2.0, 2.0])


def _formula(H: np.ndarray | None) -> np.ndarray:
    """A built-in's compliance formula (the three timed here all have one)."""
    assert H is not None
    return H


def polytope_costs(configs: int, repeat: int) -> dict[str, object]:
    robot = load_robot()
    dynamics = PinocchioDynamics(robot)
    q = robot.sample_configurations(np.random.default_rng(0), configs)
    controllers = [CONTROLLERS[name](robot.nv, **gains) for name, gains in GAINS.items()]
    runs: dict[str, list[float]] = {
        k: [] for k in ("pinocchio", "compliance", "polytopes", "total", "wrench", "sd")
    }
    for _ in range(repeat):
        t0 = time.perf_counter()
        M, J = dynamics.mass_and_jacobian(q)
        t1 = time.perf_counter()
        Hs = [_formula(c.compliance(M, J)) for c in controllers]
        t2 = time.perf_counter()
        for H in Hs:
            zonotopes(H, FORCE_BOX).max_deviation()
        t3 = time.perf_counter()
        for c in controllers:
            zonotopes(_formula(c.wrench_compliance(M, J)), WRENCH_BOX).max_deviation()
        t4 = time.perf_counter()
        P = zonotopes(Hs[1], FORCE_BOX)
        points = np.concatenate([P.vertex_points * 1.01, P.vertex_points * 0.5], axis=1)  # 16 each
        t5 = time.perf_counter()
        P.signed_distance(points)
        t6 = time.perf_counter()
        for key, value in zip(runs, (t1 - t0, t2 - t1, t3 - t2, t3 - t0, t4 - t3, t6 - t5), strict=True):
            runs[key].append(value)
    out: dict[str, object] = {
        "configs": configs,
        "controllers": len(controllers),
        "pinocchio_s": statistics.median(runs["pinocchio"]),
        "compliance_s": statistics.median(runs["compliance"]),
        "polytopes_s": statistics.median(runs["polytopes"]),
        "total_s": statistics.median(runs["total"]),
        "wrench_polytopes_s": statistics.median(runs["wrench"]),
        "signed_distance_us_per_point": statistics.median(runs["sd"]) / (configs * 16) * 1e6,
    }
    try:
        from pycapacity.algorithms import hyper_plane_shift_method
    except ImportError:
        return out
    M, J = dynamics.mass_and_jacobian(q)
    Hs = [_formula(c.compliance(M, J)) for c in controllers]
    start = time.perf_counter()
    for H in Hs:
        for i in range(len(q)):
            hyper_plane_shift_method(H[i], FORCE_BOX.lo, FORCE_BOX.hi)
    out["pycapacity_s"] = time.perf_counter() - start
    return out


def step_ratio(nsim: int, steps: int, repeat: int) -> dict[str, float]:
    """Per-step cost with box forces over axis forces, per controller."""
    scenario = load_scenario("scenarios/paper-polytopes.toml")
    robot = load_robot()
    model = robot.mujoco_model(0.001)
    q = robot.sample_configurations(np.random.default_rng(1), nsim)
    box = np.resize(scenario.forces.vectors(), (nsim, 3))
    axis = np.zeros((nsim, 3))
    axis[np.arange(nsim), np.arange(nsim) % 3] = np.where(np.arange(nsim) % 2 == 0, 20.0, -20.0)
    timeline = Timeline.from_seconds(0.001, 0.01, steps * 0.001, 0.001, 100.0, steps * 0.0005)
    ratios = {}
    for name, gains in GAINS.items():
        per_run = []
        for _ in range(repeat):
            costs = []
            for forces in (axis, box):
                controller = CONTROLLERS[name](robot.nv, **gains)
                start = time.perf_counter()
                simulate_episodes(
                    model, controller, q, forces, timeline, settle_tol=1e-8, max_joint_speed=20.0
                )
                costs.append(time.perf_counter() - start)
            per_run.append(costs[1] / costs[0])
        ratios[name] = statistics.median(per_run)
    return ratios


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--configs", type=int, default=1000)
    parser.add_argument("--repeat", type=int, default=7)
    parser.add_argument("--nsim", type=int, default=256, help="episodes of the step-ratio batches")
    parser.add_argument("--steps", type=int, default=300, help="force steps of the step-ratio episodes")
    args = parser.parse_args(argv)
    figures = polytope_costs(args.configs, args.repeat)
    figures["box_over_axis_step_ratio"] = step_ratio(args.nsim, args.steps, args.repeat)
    figures["repeats"] = args.repeat
    print(json.dumps(figures))


if __name__ == "__main__":
    main()
