"""Three Pandas carrying one load: N is not 2.

Each test states a property: at the symmetric configuration each arm carries a third of the 2 kg
load in the simulation too, and the plate goes straight down; the online 6-D prediction with
r = 3 is exact to the welds' give; arm 1's loss made up by arms 2 and 3 in the adjoint form,
where the arms carry the load, restores the reference deviation within 1 %, the paper's form
does not; the benchmark scripts report the issue's targets met and compare the plants.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np

from controllers import CartesianComputedTorque
from harness.prediction.chain import ChainPredictor
from harness.prediction.chain_episodes import compensate, predict_chain_episodes
from harness.robot.chain_configurations import holding_qpos, solve_configuration
from harness.robot.scene import load_scene
from harness.simulation.chain_driver import simulate_chain_episodes
from harness.simulation.lockstep import Status, Timeline
from tests.chain_fixtures import LOAD, THREE_PANDAS, neutral
from tests.conftest import write_scenario

ROOT = Path(__file__).resolve().parent.parent
TIMELINE = Timeline.from_seconds(
    0.001, hold=1.5, force=1.0, release=0.02, record_rate_hz=20, settle_window=0.1, force_max=6.0
)


def test_three_arms_share_the_load_and_make_up_one_arms_loss():
    """The symmetric configuration, 500/500/500 (the reference), 250/500/500 (arm 1 softened)
    and arm 1's loss made up by arms 2 and 3 (adjoint form, split by stiffness, evaluated where
    the reference carries the load; the paper's form at q*)."""
    scene = load_scene(THREE_PANDAS)
    predictor = ChainPredictor(scene)
    q0 = [neutral(scene.arms[0])] * 3
    configuration = solve_configuration(scene, "symmetric", (0, 0, 0.45, 0, 0, 0), q0, limit_margin=0.2)
    n = 4
    qpos = holding_qpos(scene, [configuration] * n)
    q_star = qpos[:, : scene.nv_arms]
    K = np.array(
        [
            [k * np.eye(6) for k in triple]
            for triple in [(500, 500, 500), (250, 500, 500), (250, 500, 500), (250, 500, 500)]
        ]
    )
    K = K.transpose(1, 0, 2, 3).copy()
    star = predictor.state(q_star)
    compensate(K, np.array([3]), star.rows(np.array([3])), 0, -250.0, "paper")
    load = np.tile(LOAD, (n, 1))

    def simulate(rows):
        laws = [CartesianComputedTorque(7, kp=K[arm, rows], posture_kp=100.0) for arm in range(3)]
        return simulate_chain_episodes(
            scene, laws, qpos[rows], load[rows], TIMELINE, settle_tol=1e-8, max_joint_speed=20.0
        )

    first = simulate(np.array([0, 1, 3]))  # the others wait for the reference's rest
    compensate(K, np.array([2]), predictor.state(first.episodes.q_final[:1]), 0, -250.0, "adjoint")
    second = simulate(np.array([2]))
    dev = np.concatenate((first.episodes.dev_sim[:2], second.episodes.dev_sim, first.episodes.dev_sim[2:]))
    assert (first.episodes.status == Status.ok).all() and (second.episodes.status == Status.ok).all()

    batch = np.array([0, 1, 3])

    def six(arm, rows, M, J):
        return CartesianComputedTorque(7, kp=K[arm, batch[rows]]).pose_compliance(M, J)

    def three(arm, rows, M, J):
        return CartesianComputedTorque(7, kp=K[arm, batch[rows]]).compliance(M, J)

    reference = predict_chain_episodes(predictor, first, q_star[batch], load[batch], six, three)
    # Each arm carries a third of the load, from its own joint torques; the plate goes down.
    assert np.allclose(reference.load_share_sim[:, 0, 2], LOAD[2] / 3, atol=1e-3)
    assert np.abs(dev[0, :2]).max() < 1e-9 < -dev[0, 2]
    # The online 6-D law for r = 3 is exact to the welds' give, far below 1 µm.
    error = np.linalg.norm(reference.dev_pred_6d[0] - dev[0])
    assert error <= reference.weld_hook_shift[0] and error < 1e-7
    assert reference.weld_hook_shift[0] < 0.01 * np.linalg.norm(dev[0])
    # Arm 1 softened moves the hook far from the reference; the adjoint compensation where the
    # arms carry the load restores it within 1 %; the paper's form at q* leaves most of it.
    restored = np.linalg.norm(dev - dev[0], axis=1) / np.linalg.norm(dev[0])
    assert restored[1] > 0.3 and restored[2] < 0.01 and restored[3] > 0.1


def test_the_three_arm_benchmark_reports_the_targets_met():
    """benchmarks/three_arms.py on the symmetric configuration alone: every episode settles and
    the three targets (online 6-D error < 1 µm in median, adjoint compensation within 1 %, weld
    deflection < 1 % of the deviation) are met; the exact statics agree within the welds' give."""
    command = [sys.executable, "benchmarks/three_arms.py", "--random", "0", "--exact"]
    result = subprocess.run(command, cwd=ROOT, capture_output=True, text=True, check=True, timeout=300)
    figures = json.loads(result.stdout)
    assert figures["ok"] == figures["episodes"] == 12
    assert all(figures["targets"].values()), figures["targets"]
    assert figures["exact"]["within_weld_shift"]


FRICTION_SCENARIO = """
name = "tiny-two-arms-friction"
seed = 3

[two_arms]
base_pose_1 = [-0.725, 0.0, 0.0, 0.0, 0.0, 0.0]
base_pose_2 = [0.725, 0.0, 0.0, 0.0, 0.0, 3.141592653589793]

[[configurations]]
name = "quasi-neutral"
interface_pose = [0.0, 0.0, 0.45, 0.0, 0.0, 0.0]

[load]
mass_kg = 2.0

[controller]
name = "cartesian_ct"

[gains]
pairs = [[500, 500]]

[compensation]
reference = [500, 500]
arm_1_to = 250
variants = ["adjoint"]
at = ["loaded"]

[timing]
hold = 1.0
force = 0.5
force_max = 3.0
release = 0.05
record_rate_hz = 20.0
"""


def test_the_two_arm_friction_benchmark_compares_the_plants(tmp_path):
    """benchmarks/two_arm_friction.py on one configuration: both plants settle, friction
    shortens the hook's displacement from q*, the eq. 22 error is reported for both, and the
    exact equilibrium agrees with the ideal plant within the welds' give."""
    path = write_scenario(tmp_path, FRICTION_SCENARIO)
    command = [sys.executable, "benchmarks/two_arm_friction.py", "--scenario", str(path)]
    result = subprocess.run(command, cwd=ROOT, capture_output=True, text=True, check=True, timeout=300)
    figures = json.loads(result.stdout)
    assert figures["ideal"]["ok"] == figures["coulomb"]["ok"] == 2
    (episode,) = figures["episodes"]
    assert episode["from_q_star_mm"][1] < episode["from_q_star_mm"][0]
    assert all(np.isfinite(episode["err_eq22_mm"]))
    assert figures["exact_ideal_reference"]["within_weld_shift"]
