"""Cost of one simulated step of one episode: bare MuJoCo, the harness, and a naive loop.

Prints one JSON object on stdout:

- ``bare_us_per_env_step``: ``mujoco.batch.Batch`` stepping the Panda with zero torques, one
  ``step`` call per time step and nothing else in between;
- ``controlled_us_per_env_step``: per controller, the harness's episode loop
  (``simulate_episodes``: kinematics, control law, force step, recording, exclusion checks)
  divided by episodes x steps;
- ``naive_us_per_env_step``: the usual single-``MjData`` Python loop with the same Cartesian
  controller computed from ``mj_fullM`` / ``mj_jacSite`` per step;
- ``breakdown_us_per_env_step``: per controller, where its controlled step goes, from the loop's
  own timers (:data:`~harness.simulation.lockstep.LOOP_PARTS`: MuJoCo's step, the control law
  with the force's torques, the kinematics read, the bookkeeping with the set-up of the batch,
  the settle checks, the trace recording) and ``other`` (the results' assembly after the loop),
  named without their ``_s``, medians over the repetitions; ``step_in_loop_over_bare``:
  MuJoCo's step inside the loop over the bare step measured just before it (what the loop's
  memory traffic costs the step);
- ``ratio_controlled_over_bare`` per controller, ``ratio_naive_over_controlled`` for
  ``cartesian_ct`` (null when it is not timed); ``nsim``, ``nthread``, ``mujoco_version``,
  ``repeats``.

The controllers are the scenario's, or those of ``--controller`` (repeatable): a name of the
scenario's ``[controllers.<name>]`` tables, a registered name, or an import path
``package.module:Class`` (a plugin, with its declared default gains).

Every time is the median of ``--repeat`` runs measured in this one process, on the same
model, batch size and thread count. Every ratio is the median over the repetitions of the
ratio of two measurements made back to back (bare then controlled; controlled then naive for
``cartesian_ct``), since this shared machine's speed drifts. With ``--cpu-time``, every time is
the process's processor time instead of wall time (the MuJoCo threads' included), which other
work on a shared machine disturbs less: it still slows the caches MuJoCo's step relies on.

    python3 benchmarks/step_cost.py [--nsim 768] [--nthread 1] [--steps 600] [--repeat 7]
                                    [--controller package.module:Class] [--cpu-time]
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time

import mujoco
import mujoco.batch
import numpy as np

from controllers import CartesianComputedTorque
from controllers.registry import resolve
from harness.robot.kinematics import pose_error
from harness.robot.model import TCP_SITE, load_robot
from harness.scenario.loader import load_scenario
from harness.scenario.model import ControllerSpec, Scenario
from harness.simulation.episodes import simulate_episodes
from harness.simulation.lockstep import LOOP_PARTS, Timeline
from harness.stopwatch import Stopwatch

# The clock of every measurement: wall time, or with --cpu-time the process's processor time.
clock = time.perf_counter


class _Laps(Stopwatch):
    """The loop's stopwatch on :data:`clock`."""

    def __init__(self) -> None:
        super().__init__()
        self._last = clock()

    def lap(self, part: str) -> None:
        now = clock()
        self.seconds[part] = self.seconds.get(part, 0.0) + now - self._last
        self._last = now

    def restart(self) -> None:
        self._last = clock()


_READY = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])


def _configurations(model: mujoco.MjModel, n: int) -> np.ndarray:
    rng = np.random.default_rng(0)
    lower, upper = model.jnt_range[:, 0] + 0.3, model.jnt_range[:, 1] - 0.3
    return rng.uniform(lower, upper, size=(n, model.nv))


def _forces(n: int) -> np.ndarray:
    force = np.zeros((n, 3))
    force[np.arange(n), np.arange(n) % 3] = np.where(np.arange(n) % 2 == 0, 20.0, -20.0)
    return force


def bare(model: mujoco.MjModel, q: np.ndarray, steps: int, nthread: int) -> float:
    """Seconds per env-step of the batch stepping with zero torques."""
    batch = mujoco.batch.Batch(model, len(q), nthread, persistent=True)
    batch.bind("qpos")[:] = q
    batch.forward()
    stage = mujoco.mjtStage.mjSTAGE_VEL  # the harness's call: derived fields kept current
    start = clock()
    for _ in range(steps):
        batch.step(stage=stage)
    return (clock() - start) / (len(q) * steps)


def controlled(
    model, controller, q, steps: int, nthread: int, scenario, parts: dict[str, float] | None = None
) -> float:
    """Seconds per env-step of the harness's episode loop, force step and recording included;
    ``parts`` is given the same per part (the loop's timers, and ``other``)."""
    dt = model.opt.timestep
    third = steps * dt / 6.0
    timeline = Timeline.from_seconds(
        dt,
        hold=third,
        force=4 * third,
        release=third,
        record_rate_hz=scenario.timing.record_rate_hz,
        settle_window=min(0.1, third),
    )
    watch = _Laps()  # the loop times its parts whether given a stopwatch or not: no cost added
    start = clock()
    simulate_episodes(
        model,
        controller,
        q,
        _forces(len(q)),
        timeline,
        settle_tol=scenario.criteria.settle_tol,
        max_joint_speed=scenario.criteria.max_joint_speed,
        nthread=nthread,
        stopwatch=watch,
    )
    total = clock() - start
    env_steps = len(q) * timeline.end
    if parts is not None:
        parts.update({part: watch.seconds.get(part, 0.0) / env_steps for part in LOOP_PARTS})
        parts["other"] = total / env_steps - sum(parts.values())
    return total / env_steps


def naive(model, q_star: np.ndarray, steps: int, kp: float, posture_kp: float) -> float:
    """Seconds per env-step of one MjData stepped in a Python loop, episode after episode,
    with the Cartesian computed-torque controller written per step as users usually do."""
    data = mujoco.MjData(model)
    site = model.site(TCP_SITE).id
    kd, posture_kd = 2 * np.sqrt(kp), 2 * np.sqrt(posture_kp)
    M = np.zeros((model.nv, model.nv))
    jacp, jacr = np.zeros((3, model.nv)), np.zeros((3, model.nv))
    jdp, jdr = np.zeros((3, model.nv)), np.zeros((3, model.nv))
    start = clock()
    for qs, f in zip(q_star, _forces(len(q_star)), strict=True):
        data.qpos[:] = qs
        data.qvel[:] = 0
        mujoco.mj_forward(model, data)
        p_star, R_star = data.site_xpos[site].copy(), data.site_xmat[site].reshape(3, 3).copy()
        for k in range(steps):
            mujoco.mj_fullM(model, data, M)
            mujoco.mj_jacSite(model, data, jacp, jacr, site)
            mujoco.mj_jacDot(model, data, jdp, jdr, data.site_xpos[site], model.site_bodyid[site])
            J = np.vstack((jacp, jacr))
            e = pose_error(
                p_star[None], R_star[None], data.site_xpos[site][None], data.site_xmat[site].reshape(1, 3, 3)
            )[0]
            xdd = kp * e - kd * (J @ data.qvel) - np.concatenate((jdp, jdr)) @ data.qvel
            qdd_p = posture_kp * (qs - data.qpos) - posture_kd * data.qvel
            Minv_Jt = np.linalg.solve(M, J.T)
            y = np.linalg.solve(J @ Minv_Jt, xdd - J @ qdd_p)
            tau = M @ (qdd_p + Minv_Jt @ y) + data.qfrc_bias
            if steps // 6 <= k < 5 * steps // 6:
                tau += jacp.T @ f
            data.qfrc_applied[:] = tau
            mujoco.mj_step(model, data)
    return (clock() - start) / (len(q_star) * steps)


def timed_controllers(scenario: Scenario, names: list[str] | None) -> list[ControllerSpec]:
    """The scenario's controllers, or those named: a scenario table's, or a registered name or
    an import path with the class's default gains."""
    if not names:
        return list(scenario.controllers)
    specs = {spec.name: spec for spec in scenario.controllers}
    robot = load_robot(scenario.robot)
    out = []
    for name in names:
        if name not in specs:
            path, _ = resolve(name)
            specs[name] = ControllerSpec(
                name, (), robot.nv, robot.joint_limits(), scenario.timing.dt, class_path=path
            )
        out.append(specs[name])
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--scenario", default="scenarios/paper-random.toml", help="gains from this scenario")
    parser.add_argument("--nsim", type=int, default=768, help="episodes in the batch (default: one shard)")
    parser.add_argument("--nthread", type=int, default=1, help="MuJoCo threads of the batch")
    parser.add_argument("--steps", type=int, default=600, help="steps per episode")
    parser.add_argument("--repeat", type=int, default=7, help="repetitions; the median is kept")
    parser.add_argument("--naive-episodes", type=int, default=4, help="episodes of the naive loop")
    parser.add_argument(
        "--controller",
        action="append",
        help="time this controller instead of the scenario's (repeatable): a scenario table's name, "
        "a registered name, or package.module:Class with its default gains",
    )
    parser.add_argument(
        "--cpu-time", action="store_true", help="processor time instead of wall time (a shared machine)"
    )
    args = parser.parse_args(argv)
    global clock
    clock = time.process_time if args.cpu_time else time.perf_counter

    scenario = load_scenario(args.scenario)
    model = load_robot(scenario.robot).mujoco_model(scenario.timing.dt)
    q = _configurations(model, args.nsim)
    cartesian = next(c for c in scenario.controllers if c.name == "cartesian_ct").build()
    assert isinstance(cartesian, CartesianComputedTorque)
    timed = timed_controllers(scenario, args.controller)
    controllers = [c.name for c in timed]
    times: dict[str, list[float]] = {name: [] for name in ["bare", "naive", *controllers]}
    ratios: dict[str, list[float]] = {name: [] for name in ["naive", *controllers]}
    breakdown: dict[str, dict[str, list[float]]] = {name: {} for name in controllers}
    step_excess: dict[str, list[float]] = {name: [] for name in controllers}
    # This machine's speed drifts by tens of percent over minutes: each ratio is taken between
    # two measurements made back to back, and its median over the repetitions is reported.
    for _ in range(args.repeat):
        for spec in timed:
            bare_s = bare(model, q, args.steps, args.nthread)
            parts: dict[str, float] = {}
            controlled_s = controlled(model, spec.build(), q, args.steps, args.nthread, scenario, parts)
            for part, seconds in parts.items():
                breakdown[spec.name].setdefault(part, []).append(seconds)
            step_excess[spec.name].append(parts["mujoco_step_s"] / bare_s)
            times["bare"].append(bare_s)
            times[spec.name].append(controlled_s)
            ratios[spec.name].append(controlled_s / bare_s)
            if spec.name == "cartesian_ct":
                naive_s = naive(
                    model,
                    q[: args.naive_episodes],
                    args.steps,
                    float(cartesian.kp[0]),
                    float(cartesian.posture_kp[0]),
                )
                times["naive"].append(naive_s)
                ratios["naive"].append(naive_s / controlled_s)
    us = {name: statistics.median(values) * 1e6 for name, values in times.items() if values}
    ratio = {name: statistics.median(values) for name, values in ratios.items() if values}
    result = {
        "bare_us_per_env_step": us["bare"],
        "controlled_us_per_env_step": {name: us[name] for name in controllers},
        "naive_us_per_env_step": us.get("naive"),
        "breakdown_us_per_env_step": {
            name: {part.removesuffix("_s"): statistics.median(seconds) * 1e6 for part, seconds in of.items()}
            for name, of in breakdown.items()
        },
        "step_in_loop_over_bare": {name: statistics.median(values) for name, values in step_excess.items()},
        "ratio_controlled_over_bare": {name: ratio[name] for name in controllers},
        "ratio_naive_over_controlled": ratio.get("naive"),
        "nsim": args.nsim,
        "nthread": args.nthread,
        "steps": args.steps,
        "repeats": args.repeat,
        "clock": "processor" if args.cpu_time else "wall",
        "mujoco_version": mujoco.__version__,
    }
    json.dump(result, sys.stdout, indent=2)
    print()
    return 0


if __name__ == "__main__":
    sys.exit(main())
