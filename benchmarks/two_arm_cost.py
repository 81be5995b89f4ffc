"""Cost of one simulated step of a two-arm episode against a single-arm one, per simulation.

Prints one JSON object on stdout:

- ``single_arm_us_per_env_step``: the harness's single-arm episode loop (``simulate_episodes``,
  ``cartesian_ct``, a tool force) divided by episodes x steps;
- ``two_arm_us_per_env_step``: the two-arm loop (``simulate_two_arm_episodes``: both arms'
  kinematics and control laws, the interface's free joint and the two welds in MuJoCo's
  constraint solver, the load at the hook, the welds' residuals) likewise;
- ``ratio_two_over_single``: the median over the repetitions of the ratio of the two,
  measured back to back (this shared machine's speed drifts by tens of percent in minutes);
- ``nsim``, ``steps``, ``repeats``, ``mujoco_version``.

Both run the same number of simulations and steps, from the scenario's gains: the single arm
at random configurations 0.3 rad inside its limits, the two arms at the scenario's
configurations repeated.

    python3 benchmarks/two_arm_cost.py [--scenario scenarios/paper-two-arms.toml] [--nsim 768]
                                       [--steps 600] [--repeat 7]
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time

import mujoco
import numpy as np

from controllers import CartesianComputedTorque
from harness.campaign.scenario import load_campaign_scenario
from harness.campaign.two_arm_scenario import TwoArmScenario
from harness.robot.model import load_robot
from harness.robot.two_arms import load_scene
from harness.simulation.episodes import Timeline, simulate_episodes
from harness.simulation.two_arms import simulate_two_arm_episodes


def _timeline(dt: float, steps: int) -> Timeline:
    sixth = steps * dt / 6.0
    return Timeline.from_seconds(
        dt, hold=sixth, force=4 * sixth, release=sixth, record_rate_hz=100.0, settle_window=min(0.1, sixth)
    )


def single_arm(scenario: TwoArmScenario, nsim: int, steps: int) -> float:
    """Seconds per env-step of the single-arm loop, cartesian_ct at the scenario's first pair."""
    robot = load_robot(scenario.robot)
    model = robot.mujoco_model(scenario.timing.dt)
    rng = np.random.default_rng(0)
    q = rng.uniform(robot.q_lower + 0.3, robot.q_upper - 0.3, size=(nsim, robot.nv))
    force = np.zeros((nsim, 3))
    force[:, 2] = -20.0
    timeline = _timeline(scenario.timing.dt, steps)
    controller = CartesianComputedTorque(
        robot.nv, scenario.gain_pairs[0][0], **dict(scenario.controller_gains)
    )
    start = time.perf_counter()
    simulate_episodes(
        model,
        controller,
        q,
        force,
        timeline,
        settle_tol=scenario.criteria.settle_tol,
        max_joint_speed=scenario.criteria.max_joint_speed,
    )
    return (time.perf_counter() - start) / (nsim * timeline.end)


def two_arms(scenario: TwoArmScenario, nsim: int, steps: int) -> float:
    """Seconds per env-step of the two-arm loop at the scenario's configurations, first pair,
    per-simulation gain matrices (as a campaign runs them)."""
    scene = load_scene(scenario.scene)
    configurations = [scenario.configurations[i % scenario.n_configs] for i in range(nsim)]
    qpos = scene.qpos(
        np.stack([c.q_1 for c in configurations]),
        np.stack([c.q_2 for c in configurations]),
        [c.T_world_I for c in configurations],
    )
    wrench = np.broadcast_to(np.asarray(scenario.wrench), (nsim, 6)).copy()
    common = dict(scenario.controller_gains)
    K = [np.broadcast_to(k * np.eye(6), (nsim, 6, 6)).copy() for k in scenario.gain_pairs[0]]
    controllers = (
        CartesianComputedTorque(scene.nv_arm, K[0], **common),  # type: ignore[arg-type]
        CartesianComputedTorque(scene.nv_arm, K[1], **common),  # type: ignore[arg-type]
    )
    timeline = _timeline(scenario.timing.dt, steps)
    start = time.perf_counter()
    simulate_two_arm_episodes(
        scene,
        controllers,
        qpos,
        wrench,
        timeline,
        settle_tol=scenario.criteria.settle_tol,
        max_joint_speed=scenario.criteria.max_joint_speed,
    )
    return (time.perf_counter() - start) / (nsim * timeline.end)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--scenario", default="scenarios/paper-two-arms.toml", help="a two-arm scenario")
    parser.add_argument("--nsim", type=int, default=768, help="simulations in each batch")
    parser.add_argument("--steps", type=int, default=600, help="steps per episode")
    parser.add_argument("--repeat", type=int, default=7, help="repetitions; the median is kept")
    args = parser.parse_args(argv)
    scenario = load_campaign_scenario(args.scenario)
    if not isinstance(scenario, TwoArmScenario):
        parser.error(f"{args.scenario} is not a two-arm scenario")
    # One untimed run of each compiles (or loads) the kernels and builds the batches.
    single_arm(scenario, args.nsim, 12)
    two_arms(scenario, args.nsim, 12)
    single, double, ratios = [], [], []
    for _ in range(args.repeat):
        s = single_arm(scenario, args.nsim, args.steps)
        d = two_arms(scenario, args.nsim, args.steps)
        single.append(s)
        double.append(d)
        ratios.append(d / s)
    result = {
        "single_arm_us_per_env_step": statistics.median(single) * 1e6,
        "two_arm_us_per_env_step": statistics.median(double) * 1e6,
        "ratio_two_over_single": statistics.median(ratios),
        "nsim": args.nsim,
        "steps": args.steps,
        "repeats": args.repeat,
        "mujoco_version": mujoco.__version__,
    }
    json.dump(result, sys.stdout, indent=2)
    print()
    return 0


if __name__ == "__main__":
    sys.exit(main())
