"""Cost of each plant imperfection per simulated step, as a ratio to the ideal plant.

For every effect of a scenario's ``[plant]`` section alone, ``simulate_episodes`` runs the
same batch (random Panda configurations, ±20 N force steps on x, y and z, the harness's
timeline: hold, force, release) with the ideal plant and then with the effect, back to back;
the ratio of the two times per episode and *physics* step (the plant integrated in n
substeps takes n physics steps per control step) is kept, and its median over the
repetitions reported, since this shared machine's speed drifts. Prints one JSON object:
``ratio_over_ideal`` per controller and effect, ``ideal_us_per_env_step`` per controller, and
the settings.

    python3 benchmarks/plant_cost.py [--nsim 768] [--steps 300] [--repeat 3]
                                      [--controllers cartesian_ct,joint_ct,jacobian_transpose]
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time

import mujoco
import numpy as np

from harness.robot.model import load_robot
from harness.scenario.loader import load_scenario
from harness.scenario.plant import Plant
from harness.simulation.episodes import simulate_episodes
from harness.simulation.friction import GAZ2019_COULOMB_NM
from harness.simulation.lockstep import Timeline

# Each effect alone, at the size of the shipped scenarios.
EFFECTS: dict[str, Plant] = {
    "coulomb": Plant(friction="coulomb", coulomb_nm=GAZ2019_COULOMB_NM),
    "viscous": Plant(friction="coulomb", viscous_nms=0.1),
    "gaz2019": Plant(friction="gaz2019"),
    "armature": Plant(armature=0.1),
    "armature_known": Plant(armature=0.1, armature_known=True),
    "payload": Plant(payload_kg=1.0, payload_com_m=(0.0, 0.0, 0.05)),
    "mass_scale": Plant(mass_scale=1.1),
    "torque_noise": Plant(torque_noise_nm=0.005),
    "torque_bias": Plant(torque_bias_nm=0.1),
    "joint_noise": Plant(joint_noise_rad=1e-5),
    "velocity_filter": Plant(velocity_filter_hz=100.0),
    "control_delay": Plant(control_delay_steps=2),
    "physics_substeps": Plant(physics_substeps=2),
}


def _configurations(model: mujoco.MjModel, n: int) -> np.ndarray:
    rng = np.random.default_rng(0)
    lower, upper = model.jnt_range[:, 0] + 0.3, model.jnt_range[:, 1] - 0.3
    return rng.uniform(lower, upper, size=(n, model.nv))


def _forces(n: int) -> np.ndarray:
    force = np.zeros((n, 3))
    force[np.arange(n), np.arange(n) % 3] = np.where(np.arange(n) % 2 == 0, 20.0, -20.0)
    return force


def run(model, spec, q, steps: int, scenario, plant: Plant | None) -> float:
    """Seconds per episode and physics step of ``simulate_episodes`` with ``plant``."""
    dt = model.opt.timestep
    sixth = steps * dt / 6.0
    timeline = Timeline.from_seconds(
        dt, hold=sixth, force=4 * sixth, release=sixth, record_rate_hz=100.0, settle_window=min(0.1, sixth)
    )
    seeds = [np.random.SeedSequence(0, spawn_key=(2, i)) for i in range(len(q))]
    start = time.perf_counter()
    simulate_episodes(
        model,
        spec.build(),
        q,
        _forces(len(q)),
        timeline,
        settle_tol=scenario.criteria.settle_tol,
        max_joint_speed=scenario.criteria.max_joint_speed,
        plant=plant,
        noise_seeds=seeds,
    )
    substeps = 1 if plant is None else plant.physics_substeps
    return (time.perf_counter() - start) / (len(q) * timeline.end * substeps)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--scenario", default="scenarios/paper-random.toml", help="gains from this scenario")
    parser.add_argument("--nsim", type=int, default=768, help="episodes in the batch (one shard)")
    parser.add_argument("--steps", type=int, default=300, help="control steps per episode")
    parser.add_argument("--repeat", type=int, default=3, help="repetitions; the median ratio is kept")
    parser.add_argument("--controllers", default="cartesian_ct,joint_ct,jacobian_transpose")
    parser.add_argument("--effects", default=",".join(EFFECTS), help="effects to measure")
    args = parser.parse_args(argv)

    scenario = load_scenario(args.scenario)
    model = load_robot(scenario.robot).mujoco_model(scenario.timing.dt)
    q = _configurations(model, args.nsim)
    specs = {c.name: c for c in scenario.controllers}
    chosen = args.controllers.split(",")
    effects = args.effects.split(",")
    for name in chosen:  # compile every kernel before timing anything
        for effect in effects:
            run(model, specs[name], q[:2], 12, scenario, EFFECTS[effect])
    ratios: dict[str, dict[str, list[float]]] = {c: {e: [] for e in effects} for c in chosen}
    ideal: dict[str, list[float]] = {c: [] for c in chosen}
    for _ in range(args.repeat):
        for name in chosen:
            for effect in effects:
                base = run(model, specs[name], q, args.steps, scenario, None)
                with_effect = run(model, specs[name], q, args.steps, scenario, EFFECTS[effect])
                ideal[name].append(base)
                ratios[name][effect].append(with_effect / base)
    result = {
        "ratio_over_ideal": {
            c: {e: round(statistics.median(v), 3) for e, v in by_effect.items()}
            for c, by_effect in ratios.items()
        },
        "ideal_us_per_env_step": {c: round(statistics.median(v) * 1e6, 3) for c, v in ideal.items()},
        "effects": {e: EFFECTS[e].resolved() for e in effects},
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
