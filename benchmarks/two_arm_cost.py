"""Cost of one simulated step of a two-arm episode against a single-arm one, per simulation.

Prints one JSON object on stdout:

- ``single_arm_us_per_env_step``: the harness's single-arm episode loop (``simulate_episodes``,
  ``cartesian_ct``, a tool force) divided by episodes x steps;
- ``two_arm_us_per_env_step``: the two-arm loop (``simulate_two_arm_episodes``: both arms'
  kinematics and control laws, the interface's free joint and the two welds in MuJoCo's
  constraint solver, the load at the hook, the welds' residuals) likewise;
- ``ratio_two_over_single``: the median over the repetitions of the ratio of the two,
  measured back to back (this shared machine's speed drifts by tens of percent in minutes);
- where the time goes, ``bare_us_per_env_step``: MuJoCo's step alone with zero torques, of the
  single arm (``single``), of the closed chain (``two_arms``) and of the same scene with its
  welds switched off (``two_arms_no_welds``, the two arms and the free interface), with
  ``bare_ratio_two_over_single`` and ``bare_ratio_welds``, the closed chain over the same
  scene without welds, back to back as well;
- ``nsim``, ``steps``, ``repeats``, ``mujoco_version``.

Both run the same number of simulations and steps, from the scenario's gains: the single arm
at random configurations 0.3 rad inside its limits, the two arms at the scenario's
configurations repeated.

    python3 benchmarks/two_arm_cost.py [--scenario scenarios/paper-two-arms.toml] [--nsim 768]
                                       [--steps 600] [--repeat 7]
"""

from __future__ import annotations

import argparse
import copy
import json
import statistics
import sys
import time

import mujoco
import mujoco.batch
import numpy as np

from controllers import CartesianComputedTorque
from harness.kinds.registry import load_campaign_scenario
from harness.robot.model import load_robot
from harness.robot.two_arms import load_scene
from harness.scenario.two_arms import TwoArmScenario
from harness.simulation.episodes import simulate_episodes
from harness.simulation.lockstep import Timeline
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


def bare(model: mujoco.MjModel, qpos: np.ndarray, steps: int) -> float:
    """Seconds per env-step of MuJoCo's batch step alone, zero torques, from ``qpos``."""
    batch = mujoco.batch.Batch(model, len(qpos), 1, persistent=True)
    batch.bind("qpos")[:] = qpos
    batch.forward()
    stage = mujoco.mjtStage.mjSTAGE_VEL
    start = time.perf_counter()
    for _ in range(steps):
        batch.step(stage=stage)
    return (time.perf_counter() - start) / (len(qpos) * steps)


def bare_models(scenario: TwoArmScenario, nsim: int) -> dict[str, tuple[mujoco.MjModel, np.ndarray]]:
    """The three models of the bare steps, each with its initial ``qpos`` (nsim, nq)."""
    scene = load_scene(scenario.scene)
    configurations = [scenario.configurations[i % scenario.n_configs] for i in range(nsim)]
    q_1, q_2 = np.stack([c.q_1 for c in configurations]), np.stack([c.q_2 for c in configurations])
    qpos = scene.qpos(q_1, q_2, [c.T_world_I for c in configurations])
    two = scene.mujoco_model(scenario.timing.dt)
    no_welds = copy.copy(two)
    no_welds.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_EQUALITY
    single = load_robot(scenario.robot).mujoco_model(scenario.timing.dt)
    return {"single": (single, q_1), "two_arms": (two, qpos), "two_arms_no_welds": (no_welds, qpos)}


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
    models = bare_models(scenario, args.nsim)
    single, double, ratios = [], [], []
    bare_times: dict[str, list[float]] = {name: [] for name in models}
    bare_ratios: dict[str, list[float]] = {"two_over_single": [], "welds": []}
    for _ in range(args.repeat):
        s = single_arm(scenario, args.nsim, args.steps)
        d = two_arms(scenario, args.nsim, args.steps)
        single.append(s)
        double.append(d)
        ratios.append(d / s)
        times = {name: bare(model, qpos, args.steps) for name, (model, qpos) in models.items()}
        for name, value in times.items():
            bare_times[name].append(value)
        bare_ratios["two_over_single"].append(times["two_arms"] / times["single"])
        bare_ratios["welds"].append(times["two_arms"] / times["two_arms_no_welds"])
    result = {
        "single_arm_us_per_env_step": statistics.median(single) * 1e6,
        "two_arm_us_per_env_step": statistics.median(double) * 1e6,
        "ratio_two_over_single": statistics.median(ratios),
        "bare_us_per_env_step": {name: statistics.median(v) * 1e6 for name, v in bare_times.items()},
        "bare_ratio_two_over_single": statistics.median(bare_ratios["two_over_single"]),
        "bare_ratio_welds": statistics.median(bare_ratios["welds"]),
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
