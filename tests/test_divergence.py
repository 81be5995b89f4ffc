"""A diverging simulation is recorded as ``unstable``, whatever MuJoCo did with it afterwards.

When an acceleration, velocity or position becomes NaN or huge, MuJoCo warns and resets the
simulation to the model's default state, qpos0 = 0 at rest. That state is finite and slow, and
outside the Panda's range (joint 4 lives in [−3.07, −0.07] rad): read only from the state, the
episode would count as ``joint_limit``. The lockstep loop reads MuJoCo's warning counters
first.
"""

from __future__ import annotations

import numpy as np

from controllers import JointComputedTorque
from harness.scenario.plant import Plant
from harness.simulation.episodes import simulate_episodes
from harness.simulation.lockstep import Status, Timeline

READY = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])
CONFIGS = np.array([READY, [0.5, 0.2, -0.3, -1.8, 0.4, 2.0, -0.5]])
TIMELINE = Timeline.from_seconds(
    0.001, hold=0.02, force=0.05, release=0.02, record_rate_hz=100, settle_window=0.01
)
FORCES = np.array([[20.0, 0.0, 0.0], [0.0, 0.0, -20.0]])


def _simulate(model, controller, force=FORCES, plant=None):
    return simulate_episodes(
        model, controller, CONFIGS, force, TIMELINE, settle_tol=1e-8, max_joint_speed=20.0, plant=plant
    )


def _assert_unstable(result):
    assert (result.status == Status.unstable).all(), [Status(s).name for s in result.status]
    assert np.isnan(result.q_final).all() and np.isnan(result.dev_sim).all()


def test_a_gain_of_1e300_diverges_as_unstable(mj_model):
    """kp = 1e300 turns the first round-off error into a torque of ~1e280 N·m: the
    acceleration overflows at once, and every episode is unstable, none a joint_limit."""
    _assert_unstable(_simulate(mj_model, JointComputedTorque(7, 1e300)))


def test_a_torque_bias_of_1e9_diverges_as_unstable(mj_model):
    """A constant 1e9 N·m on every joint accelerates the wrist by more than MuJoCo's 1e10
    bound: every episode is unstable, none a joint_limit."""
    _assert_unstable(_simulate(mj_model, JointComputedTorque(7, 500.0), plant=Plant(torque_bias_nm=1e9)))


def test_one_diverging_episode_leaves_the_others_unchanged(mj_model):
    """A force of 1e12 N on one episode makes it unstable at the onset; the other episode of
    the batch measures exactly what it measures alone."""
    controller = JointComputedTorque(7, 500.0)
    forces = FORCES.copy()
    forces[0] = [1e12, 0.0, 0.0]
    both = _simulate(mj_model, controller, forces)
    alone = _simulate(mj_model, controller)
    assert both.status[0] == Status.unstable and both.status[1] == alone.status[1] != Status.unstable
    np.testing.assert_array_equal(both.dev_sim[1], alone.dev_sim[1])
    np.testing.assert_array_equal(both.trace_q[1], alone.trace_q[1])
    # The diverged episode's trace stops at the onset: its samples before it are kept.
    onset_sample = TIMELINE.force_on // TIMELINE.record_every
    assert (
        np.isfinite(both.trace_q[0, :onset_sample]).all()
        and np.isnan(both.trace_q[0, onset_sample + 1 :]).all()
    )
