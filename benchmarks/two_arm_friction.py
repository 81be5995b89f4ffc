"""The paper's two-arm experiment under the Panda's published Coulomb friction, beside the ideal
plant: the hook's deviation, the eq. 22 error, each arm's share of the load, the compensation.

The experiment is ``scenarios/paper-two-arms.toml`` (Fig. 3's three configurations, the six gain
pairs, arm 1 from 500 to 250 made up by arm 2 in the paper's and the adjoint form, at q* and
where the 500/500 pair carries the load, its timing and settling), run through the N-arm
modules: once on the ideal
plant, once with dry friction with stiction on every joint of both arms at the Coulomb torques
f_c of Gaz et al. 2019 (``friction = "coulomb"``, the values of ``paper-table1.toml``), no
viscous term. The predictions know nothing of the friction. The paper measured the eq. 22 error
on two real Pandas, 0.12 ± 0.22 mm (mean ± std over its gain pairs), and the paper's
compensation's ‖dev‖ − ‖dev_ref‖ at 0.34 ± 0.03 mm.

Prints one JSON object: each plant's :func:`chain_experiment.summary`, per episode of the gain
pairs the friction's change of the hook deviation and of arm 1's vertical share, and the exact
closed-chain equilibrium of the reference pair against the ideal plant.

    python3 benchmarks/two_arm_friction.py [--scenario scenarios/paper-two-arms.toml]
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np
from chain_experiment import Experiment, exact_check, run, summary

from harness.campaign.shard import timeline_of
from harness.kinds.registry import load_campaign_scenario
from harness.robot.chain_configurations import ChainConfiguration
from harness.robot.scene import SceneArm, SceneDescription, SharedObject, WeldParameters, load_scene
from harness.scenario.plant import Plant
from harness.scenario.two_arms import TwoArmScenario
from harness.simulation.friction import GAZ2019_COULOMB_NM

COULOMB = Plant(friction="coulomb", coulomb_nm=GAZ2019_COULOMB_NM)


def experiment_of(scenario: TwoArmScenario) -> Experiment:
    """The two-arm scenario as an N-arm experiment: the same scene, configurations, gain pairs
    and compensations (the loss on arm 2 alone, as eq. 23 has it)."""
    d = scenario.scene
    g = d.interface
    scene = load_scene(
        SceneDescription(
            arms=(SceneArm(d.arm_description(0), g.tcp_1), SceneArm(d.arm_description(1), g.tcp_2)),
            shared_object=SharedObject(g.mass_kg, g.size_m, g.hook_m),
            weld=WeldParameters(d.weld.solref, d.weld.solimp),
        )
    )
    c = scenario.compensation
    assert c is not None
    configurations = [
        ChainConfiguration(x.name, x.interface_pose, (x.q_1, x.q_2)) for x in scenario.configurations
    ]
    return Experiment(
        scene=scene,
        configurations=configurations,
        load=np.asarray(scenario.wrench, dtype=float),
        gains=scenario.gain_pairs,
        reference=scenario.gain_pairs.index(c.reference),
        losing=0,
        drop=c.arm_1_to - c.reference[0],
        compensations=[(form, "stiffness", at) for at in c.at for form in c.variants],
        timeline=timeline_of(scenario),
        settle_tol=scenario.criteria.settle_tol,
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="scenarios/paper-two-arms.toml")
    args = parser.parse_args(argv)
    start = time.perf_counter()
    scenario = load_campaign_scenario(args.scenario)
    assert isinstance(scenario, TwoArmScenario)
    experiment = experiment_of(scenario)
    outcomes = {"ideal": run(experiment), "coulomb": run(experiment, [COULOMB])}
    figures: dict[str, object] = {name: summary(experiment, o) for name, o in outcomes.items()}
    ideal, friction = outcomes["ideal"], outcomes["coulomb"]
    rows = np.flatnonzero(ideal.variant_of < len(experiment.gains))
    norm = np.linalg.norm
    episodes = []
    for i in rows:
        episodes.append(
            {
                "configuration": experiment.configurations[ideal.config_of[i]].name,
                "gains": experiment.labels[ideal.variant_of[i]],
                "dev_mm": [1e3 * norm(o.results.episodes.dev_sim[i]) for o in (ideal, friction)],
                "from_q_star_mm": [
                    1e3 * norm(o.results.episodes.dev_sim[i] - o.results.episodes.trace_dev[i, 0])
                    for o in (ideal, friction)
                ],
                "err_eq22_mm": [
                    1e3 * (norm(o.predictions.dev_pred_eq22[i]) - norm(o.predictions.dev_sim_tcp_mean[i]))
                    for o in (ideal, friction)
                ],
                "err_6d_um": [
                    1e6 * (norm(o.predictions.dev_pred_6d[i]) - norm(o.results.episodes.dev_sim[i]))
                    for o in (ideal, friction)
                ],
                "arm_1_vertical_share": [
                    float(o.predictions.load_share_weld[0, i, 2] / experiment.load[2])
                    for o in (ideal, friction)
                ],
                "arm_1_vertical_share_pred": float(
                    ideal.predictions.load_share_pred[0, i, 2] / experiment.load[2]
                ),
            }
        )
    figures["episodes"] = episodes
    # The exact closed-chain equilibrium of the reference pair, against the ideal plant.
    reference = np.flatnonzero(
        (ideal.variant_of == experiment.reference) & (ideal.results.episodes.status == 0)
    )
    figures["exact_ideal_reference"] = exact_check(experiment, ideal, reference)
    figures["wall_s"] = time.perf_counter() - start
    json.dump(figures, sys.stdout, indent=1)
    print()
    return 0


if __name__ == "__main__":
    sys.exit(main())
