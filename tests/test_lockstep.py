"""The lockstep loop's machinery: its compiled bookkeeping, episodes left out, its timers, and
kernels compiled once for the simulation and the predictors alike."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from controllers import JointComputedTorque
from harness.simulation import lockstep_kernels
from harness.simulation.episodes import simulate_episodes
from harness.simulation.lockstep import LOOP_PARTS, Status, Timeline
from harness.stopwatch import Stopwatch

READY = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])
CONFIGS = np.array([READY, [0.5, 0.2, -0.3, -1.8, 0.4, 2.0, -0.5], [-0.8, -0.3, 0.6, -2.2, -0.5, 1.4, 1.2]])
FORCES = np.array([[20.0, 0.0, 0.0], [0.0, -20.0, 0.0], [0.0, 0.0, 20.0]])
ROOT = Path(__file__).resolve().parent.parent
TIMELINE = Timeline.from_seconds(
    0.001, hold=0.05, force=0.3, release=0.05, record_rate_hz=100, settle_window=0.05
)


def test_the_kernels_set_the_loops_statuses_and_phases():
    """The compiled bookkeeping writes the very status and phase codes the loop reads."""
    assert (Status.ok, Status.joint_limit) == (lockstep_kernels.OK, lockstep_kernels.JOINT_LIMIT)
    assert (Status.unstable, Status.qp_failed) == (lockstep_kernels.UNSTABLE, lockstep_kernels.QP_FAILED)
    phases = (lockstep_kernels.HOLD, lockstep_kernels.FORCE, lockstep_kernels.RELEASE, lockstep_kernels.DONE)
    assert len(set(phases)) == 4


def test_a_skipped_episode_is_not_run_and_changes_nothing_else(mj_model):
    """An episode left out keeps NaN results and an empty trace; the others of the batch
    measure bit for bit what they measure without it (simulations of a batch are independent)."""
    controller = JointComputedTorque(7, 500.0)
    kwargs: dict[str, Any] = {"settle_tol": 1e-6, "max_joint_speed": 20.0}
    skip = np.array([False, True, False])
    with_skip = simulate_episodes(mj_model, controller, CONFIGS, FORCES, TIMELINE, skip=skip, **kwargs)
    alone = simulate_episodes(mj_model, controller, CONFIGS[~skip], FORCES[~skip], TIMELINE, **kwargs)
    assert np.isnan(with_skip.q_final[1]).all() and np.isnan(with_skip.trace_dev[1]).all()
    assert np.isnan(with_skip.force_s[1])
    fields = ("status", "q_final", "dev_sim", "force_s", "trace_dev", "trace_q", "settle_drift", "q_fixed")
    for field in fields:
        np.testing.assert_array_equal(getattr(with_skip, field)[~skip], getattr(alone, field), err_msg=field)


def test_the_loops_timers_cover_every_part_and_add_up(mj_model):
    """The stopwatch given to a simulation gets every part of the lockstep loop, each
    non-negative, together no longer than the simulation took."""
    start = time.perf_counter()
    watch = Stopwatch()
    controller = JointComputedTorque(7, 500.0)
    simulate_episodes(
        mj_model,
        controller,
        CONFIGS,
        FORCES,
        TIMELINE,
        settle_tol=1e-6,
        max_joint_speed=20.0,
        stopwatch=watch,
    )
    total = time.perf_counter() - start
    assert set(watch.seconds) == set(LOOP_PARTS)
    assert all(v >= 0 for v in watch.seconds.values())
    assert sum(watch.seconds.values()) <= total
    assert watch.seconds["mujoco_step_s"] > 0 and watch.seconds["control_s"] > 0


# Run in an interpreter of its own: the kernels are shared by the whole test process, where
# other tests call the laws with arrays of their own.
COMPILED_ONCE = """
import json
import controllers.cartesian_ct, controllers.cartesian_qp
import controllers.jacobian_transpose, controllers.joint_ct
from harness.campaign.runner import plan_campaign, shard_tasks
from harness.scenario.loader import load_scenario
from harness.campaign.shard import run_shard, warm_up_tasks
from harness.robot import kinematics
scenario = load_scenario("scenarios/smoke.toml")
for task in warm_up_tasks(shard_tasks(scenario, plan_campaign(scenario, 1))):
    run_shard(task)
kernels = {
    "joint_ct": controllers.joint_ct._joint_kernel(7, False),
    "cartesian_ct": controllers.cartesian_ct._cartesian_kernel(7, False),
    "jacobian_transpose": controllers.jacobian_transpose._jacobian_transpose_kernel(7, False),
    "cartesian_qp": controllers.cartesian_qp._qp_kernel(7),
    "reader": kinematics._reader_kernel(7),
}
print(json.dumps({name: len(kernel.signatures) for name, kernel in kernels.items()}))
"""


def test_every_kernel_is_compiled_once_for_the_simulation_and_the_predictors():
    """A shard calls each control law from the simulation (the batch's state) and from the
    exact predictor (its own arrays), and the kinematics reader with the fields each law
    needs: all with the same array types, so that Numba compiles (or loads) each kernel once
    per campaign, not once per caller."""
    command = [sys.executable, "-c", COMPILED_ONCE]
    result = subprocess.run(command, cwd=ROOT, capture_output=True, text=True, check=True, timeout=300)
    counts = json.loads(result.stdout.strip().splitlines()[-1])
    assert counts == dict.fromkeys(counts, 1) and len(counts) == 5
