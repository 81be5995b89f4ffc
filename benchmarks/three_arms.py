"""Three Pandas carrying one load: eq. 21 with r = 3, the 6-D adjoint prediction, and one arm's
loss of stiffness made up by the two others. The proof that N is not 2, before it is a scenario.

The scene (:func:`harness.robot.scene.ring_of_arms`): three Pandas 120° apart around the object,
their bases 0.725 m from the centre facing it (arm 1 at 180°, arm 2 at 300°, arm 3 at 60°), each
holding a 0.5 kg plate (a 0.34 × 0.34 × 0.06 m box) 0.15 m from its centre with its tool axis
down; the hook 5 cm below the plate's centre; the paper's 2 kg load (19.62 N down). Each arm
runs its own Cartesian computed torque (K_Px a 6 × 6 matrix per episode, critical damping,
posture 100 1/s²) knowing only its own arm. Configurations: the symmetric one (the plate level,
0.45 m high) and ``--random`` random feasible ones about it. Gain triples (arm 1, 2, 3):
500/500/500 (the reference), 250/500/500 (arm 1 softened), 250/250/250, 750/500/250; and
arm 1 from 500 to 250 made up by arms 2 and 3: the paper's form and the adjoint form, the loss
split by stiffness and equally, evaluated at q* and where the reference triple carries the load.

Prints one JSON object (:func:`chain_experiment.summary`, per variant too) with the issue's
targets: online 6-D error < 1 µm in median, adjoint compensation (where the arms carry the load)
within 1 %, weld deflection < 1 % of the deviation; with ``--exact``, the exact closed-chain
equilibrium of the reference triple against the simulation.

    python3 benchmarks/three_arms.py [--random 12] [--seed 20240122] [--exact]
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np
from chain_experiment import Experiment, exact_check, run, summary

from harness.robot.chain_configurations import (
    ChainChecker,
    ChainConfiguration,
    sample_configurations,
    solve_configuration,
)
from harness.robot.description import RobotDescription
from harness.robot.scene import Scene, SharedObject, load_scene, ring_of_arms

LOAD = np.array([0.0, 0.0, -2.0 * 9.81, 0.0, 0.0, 0.0])  # [N; N·m]: the paper's 2 kg at the hook
TRIPLES = ((500.0, 500.0, 500.0), (250.0, 500.0, 500.0), (250.0, 250.0, 250.0), (750.0, 500.0, 250.0))
COMPENSATIONS = tuple(
    (form, split, at)
    for form in ("paper", "adjoint")
    for split in ("stiffness", "equal")
    for at in ("q_star", "loaded")
)
LIMIT_MARGIN = 0.2  # [rad]


def three_arm_scene() -> Scene:
    """The scene of the module's docstring."""
    plate = SharedObject(mass_kg=0.5, size_m=(0.34, 0.34, 0.06), hook_m=(0.0, 0.0, -0.05))
    return load_scene(
        ring_of_arms([RobotDescription.shipped("panda")] * 3, plate, base_radius_m=0.725, grasp_radius_m=0.15)
    )


def configurations(scene: Scene, n_random: int, seed: int) -> list[ChainConfiguration]:
    """The symmetric configuration and ``n_random`` random feasible ones about it."""
    arm = scene.arms[0]
    neutral = np.where(arm.limited, 0.5 * (arm.q_lower + arm.q_upper), 0.0)
    preferred = [neutral] * scene.n_arms
    checker = ChainChecker(scene)
    out = [
        solve_configuration(
            scene,
            "symmetric",
            (0.0, 0.0, 0.45, 0.0, 0.0, 0.0),
            preferred,
            limit_margin=LIMIT_MARGIN,
            checker=checker,
        )
    ]
    if n_random:
        drawn, _ = sample_configurations(
            scene,
            np.random.default_rng(seed),
            n_random,
            (0.0, 0.0, 0.42, 0.0, 0.0, 0.0),
            (0.12, 0.12, 0.12, 0.25, 0.25, 0.5),
            preferred,
            limit_margin=LIMIT_MARGIN,
            max_tries=50 * n_random,
        )
        out += drawn
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--random", type=int, default=12, help="random configurations besides the symmetric one"
    )
    parser.add_argument("--seed", type=int, default=20240122)
    parser.add_argument(
        "--exact", action="store_true", help="the exact closed-chain statics of the reference"
    )
    args = parser.parse_args(argv)
    start = time.perf_counter()
    scene = three_arm_scene()
    experiment = Experiment(
        scene=scene,
        configurations=configurations(scene, args.random, args.seed),
        load=LOAD,
        gains=TRIPLES,
        reference=0,
        losing=0,
        drop=-250.0,
        compensations=COMPENSATIONS,
    )
    outcome = run(experiment)
    figures = summary(experiment, outcome)
    e, p = outcome.results.episodes, outcome.predictions
    ok = e.status == 0
    adjoint = outcome.variant_of == experiment.labels.index("adjoint-stiffness-loaded")
    variants = figures["variants"]
    assert isinstance(variants, dict)
    figures["targets"] = {
        "online_6d_median_below_1um": bool(
            np.median(np.linalg.norm(p.dev_pred_6d - e.dev_sim, axis=1)[ok]) < 1e-6
        ),
        "adjoint_loaded_within_1pct": bool(variants["adjoint-stiffness-loaded"]["restored_rel"]["max"] < 0.01)
        and bool((ok | ~adjoint).all()),
        "weld_below_1pct": bool((p.weld_hook_shift / np.linalg.norm(e.dev_sim, axis=1))[ok].max() < 0.01),
    }
    if args.exact:
        figures["exact"] = exact_check(experiment, outcome, np.flatnonzero((outcome.variant_of == 0) & ok))
    figures["wall_s"] = time.perf_counter() - start
    json.dump(figures, sys.stdout, indent=1)
    print()
    return 0


if __name__ == "__main__":
    sys.exit(main())
