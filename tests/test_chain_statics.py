"""The exact static equilibrium of arms holding one object, against finite differences and a long
simulation.

Each test states a property: the residual's Jacobian is its derivative (finite differences);
at the rest found every arm, every weld and the object are in equilibrium and the shares add
up to the load; a long simulation of the soft-welded chain comes to rest where the rigid-weld
equilibrium says, to within what the welds' measured give can move the hook.
"""

from __future__ import annotations

import numpy as np
import pytest

from controllers import CartesianComputedTorque
from harness.kinds.registry import load_campaign_scenario
from harness.prediction.chain import ChainPredictor
from harness.prediction.chain_episodes import predict_chain_episodes
from harness.prediction.chain_statics import ClosedChainStatics, predict_chain_exact
from harness.robot.chain_configurations import holding_qpos, solve_configuration
from harness.robot.scene import load_scene
from harness.scenario.two_arms import TwoArmScenario
from harness.simulation.chain_driver import simulate_chain_episodes
from harness.simulation.lockstep import Status, Timeline
from tests.chain_fixtures import LOAD, THREE_PANDAS, neutral, scene_of

# Long enough, and still enough, that the simulation is at its rest to a nanometre.
LONG = Timeline.from_seconds(
    0.001, hold=3.0, force=3.0, release=0.01, record_rate_hz=10, settle_window=0.2, force_max=12.0
)
GAINS = ((500.0, 500.0, 500.0), (250.0, 750.0, 500.0))


@pytest.fixture(scope="module")
def three_arms():
    """The three Pandas at the symmetric configuration and a tilted one."""
    scene = load_scene(THREE_PANDAS)
    q0 = [neutral(scene.arms[0])] * 3
    configurations = [
        solve_configuration(scene, "symmetric", (0, 0, 0.45, 0, 0, 0), q0, limit_margin=0.2),
        solve_configuration(scene, "tilted", (0.05, -0.04, 0.38, 0.15, -0.1, 0.2), q0, limit_margin=0.2),
    ]
    return scene, configurations


def _law(gains):
    def law(arm, rows):
        return CartesianComputedTorque(7, kp=gains[arm], posture_kp=100.0)

    return law


def test_the_residuals_jacobian_is_its_derivative(three_arms, rng):
    """At a point away from the rest (joints, object pose and wrenches perturbed), the analytic
    Jacobian of the closed chain's residual (each arm's law by its own finite differences, the
    welds and the object analytically) equals central differences of the residual to 1e-8 of
    its largest entry."""
    scene, configurations = three_arms
    predictor = ChainPredictor(scene)
    q = np.stack([c.q_all for c in configurations])
    star = predictor.state(q)
    law = _law(GAINS[1])
    statics = ClosedChainStatics(
        scene, [law(i, None) for i in range(3)], q, star.p_com, star.R_O, np.tile(LOAD, (2, 1))
    )
    x = statics.x_star + 1e-3 * rng.standard_normal(statics.x_star.shape)
    x[:, statics.w0 :] = 5.0 * rng.standard_normal((2, 18))
    rows = np.arange(2)
    analytic = statics.jacobian(rows, x.copy())
    numeric = np.zeros_like(analytic)
    step = 1e-6
    for j in range(statics.size):
        up, down = x.copy(), x.copy()
        up[:, j] += step
        down[:, j] -= step
        numeric[:, :, j] = (statics.residual(rows, up) - statics.residual(rows, down)) / (2 * step)
    assert np.abs(analytic - numeric).max() < 1e-8 * np.abs(numeric).max()


def test_at_the_rest_found_everything_balances(three_arms):
    """The rests under the weight and under weight and load converge in a few Newton steps to
    a residual of nanonewtons, and the arms' shares of the load add up to the load (its force
    exactly; its moment about the hook, but for the weight's, which turns with the plate)."""
    scene, configurations = three_arms
    predictor = ChainPredictor(scene)
    q = np.stack([c.q_all for c in configurations])
    star = predictor.state(q)
    exact = predict_chain_exact(scene, _law(GAINS[1]), q, star.p_com, star.R_O, np.tile(LOAD, (2, 1)))
    for rest in (exact.before, exact.after):
        assert rest.converged.all() and (rest.iterations <= 6).all() and (rest.residual < 1e-9).all()
    assert np.allclose(exact.shares[:, :, :3].sum(axis=0), LOAD[:3], atol=1e-9)


def test_a_long_simulation_rests_where_the_rigid_chain_is_in_equilibrium(three_arms):
    """Three Pandas, equal and unequal gains, the symmetric and a tilted configuration: after
    seconds of load the simulated hook's displacement equals the exact equilibrium's, solved
    with rigid welds from each controller's own law on Pinocchio's models, to within what the
    soft welds' measured give moves the hook (tens of nanometres on millimetres), and each arm's
    share of the load to a millinewton."""
    scene, configurations = three_arms
    predictor = ChainPredictor(scene)
    n = len(configurations) * len(GAINS)
    qpos = holding_qpos(scene, configurations)[np.repeat(np.arange(len(configurations)), len(GAINS))]
    q = qpos[:, : scene.nv_arms]
    K = np.array([[g * np.eye(6) for g in GAINS[i % len(GAINS)]] for i in range(n)]).transpose(1, 0, 2, 3)
    load = np.tile(LOAD, (n, 1))
    laws = [CartesianComputedTorque(7, kp=K[arm], posture_kp=100.0) for arm in range(3)]
    results = simulate_chain_episodes(scene, laws, qpos, load, LONG, settle_tol=1e-10, max_joint_speed=20.0)
    assert (results.episodes.status == Status.ok).all()
    star = predictor.state(q)

    def law(arm, rows):
        return CartesianComputedTorque(7, kp=K[arm, rows[0]], posture_kp=100.0)

    exact = predict_chain_exact(scene, law, q, star.p_com, star.R_O, load)

    def six(arm, rows, M, J):
        return CartesianComputedTorque(7, kp=K[arm, rows]).pose_compliance(M, J)

    def three(arm, rows, M, J):
        return CartesianComputedTorque(7, kp=K[arm, rows]).compliance(M, J)

    p = predict_chain_episodes(predictor, results, q, load, six, three)
    gap = np.linalg.norm(results.episodes.dev_sim - exact.hook[:, :3], axis=1)
    assert (gap <= p.weld_hook_shift).all() and (gap < 1e-7).all()
    assert (np.linalg.norm(results.episodes.dev_sim, axis=1) > 2e-3).all()
    assert np.abs(exact.shares[:, :, :3] - p.load_share_weld).max() < 1e-3


def test_two_arms_rest_where_the_rigid_chain_is_in_equilibrium():
    """The paper's two-arm experiment at 500/500 in its three configurations: the same agreement
    with a long simulation, within the welds' give."""
    scenario = load_campaign_scenario("scenarios/paper-two-arms.toml")
    assert isinstance(scenario, TwoArmScenario)
    scene = load_scene(scene_of(scenario.scene))
    predictor = ChainPredictor(scene)
    configurations = scenario.configurations
    q = np.stack([np.concatenate((c.q_1, c.q_2)) for c in configurations])
    qpos = scene.qpos(q, [c.T_world_I for c in configurations])
    load = np.tile(scenario.wrench, (len(q), 1))
    laws = [CartesianComputedTorque(7, kp=500.0, posture_kp=100.0) for _ in range(2)]
    results = simulate_chain_episodes(scene, laws, qpos, load, LONG, settle_tol=1e-10, max_joint_speed=20.0)
    star = predictor.state(q)
    exact = predict_chain_exact(
        scene,
        lambda arm, rows: CartesianComputedTorque(7, kp=500.0),
        q,
        star.p_com,
        star.R_O,
        load,
        groups=[np.arange(3)],
    )
    lever = np.linalg.norm(star.r_hook_tcp, axis=2).max(axis=0)
    shift = (
        np.abs(results.weld_final - results.weld_before).max(axis=1)
        + results.weld_rotation_final.max(axis=1) * lever
    )
    gap = np.linalg.norm(results.episodes.dev_sim - exact.hook[:, :3], axis=1)
    assert (gap <= shift).all() and (gap < 2e-7).all()
