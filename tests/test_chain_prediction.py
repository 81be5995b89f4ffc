"""The N-arm predictions: today's two-arm figures to round-off, and the laws for r arms.

Each test states a property: for two arms the predictor, the laws and a whole shard's
prediction columns are today's to round-off; the split of a loss adds up to one whatever the
coordinates; the compensated gains keep the summed stiffness for three arms; three identical
arms each carry a third of a load that the symmetry directs straight down; the hook's deviation
polytope has the predicted deviations at its vertices and the volume |det C| times the box's;
r identical massless couplings keep each arm's poles.
"""

from __future__ import annotations

import numpy as np
import pytest

from controllers import CartesianComputedTorque
from harness.campaign.two_arm_shard import TwoArmShardTask
from harness.kinds.registry import load_campaign_scenario
from harness.numerics.box import Box
from harness.prediction import multi_arm
from harness.prediction.chain import ChainPredictor
from harness.prediction.chain_episodes import chain_max_pole_real, compensate, predict_chain_episodes
from harness.prediction.chain_laws import (
    closed_loop_poles,
    compensation_adjoint,
    compensation_paper,
    hook_compliance,
    hook_polytopes,
    hook_stiffness,
    point_adjoint,
    predict_hook,
    split_weights,
)
from harness.prediction.two_arm import ChainPredictor as TwoArmPredictor
from harness.robot.chain_configurations import solve_configuration
from harness.robot.scene import load_scene
from harness.robot.two_arms import load_scene as load_two_arm_scene
from harness.scenario.two_arms import TwoArmScenario
from harness.simulation.chain_driver import simulate_chain_episodes
from harness.simulation.chain_results import merge_results
from harness.simulation.lockstep import Timeline
from tests.chain_fixtures import LOAD, THREE_PANDAS, neutral, scene_of
from tests.conftest import write_scenario
from tests.test_two_arm_campaign import TINY


def _spd(rng: np.random.Generator, k: int, m: int, scale: float = 1.0) -> np.ndarray:
    A = rng.standard_normal((k, m, m))
    return scale * (np.matmul(A, A.transpose(0, 2, 1)) + m * np.eye(m))


@pytest.fixture(scope="module")
def paper() -> TwoArmScenario:
    loaded = load_campaign_scenario("scenarios/paper-two-arms.toml")
    assert isinstance(loaded, TwoArmScenario)
    return loaded


def test_two_arm_predictions_are_todays_to_round_off(paper, rng):
    """On configurations near the paper's three (q* and two displaced states, as if settled),
    with unequal full gains: the state, the a-priori, online and first-order 6-D predictions,
    the load shares and eq. 22 of the N-arm predictor equal the two-arm predictor's to 1e-12
    relative."""
    old = TwoArmPredictor(load_two_arm_scene(paper.scene))
    new = ChainPredictor(load_scene(scene_of(paper.scene)))
    q_star = np.stack([np.concatenate((c.q_1, c.q_2)) for c in paper.configurations])
    before = q_star + rng.normal(0, 1e-3, q_star.shape)
    final = q_star + rng.normal(0, 5e-3, q_star.shape)
    K = np.stack([_spd(rng, 3, 6, 50.0), _spd(rng, 3, 6, 80.0)])
    load = np.tile(paper.wrench, (3, 1))
    rows = np.arange(3)

    def six(arm, r, M, J):
        return CartesianComputedTorque(7, K[arm][r]).pose_compliance(M, J)

    def three(arm, r, M, J):
        return CartesianComputedTorque(7, K[arm][r]).compliance(M, J)

    def close(a, b):
        return np.allclose(a, b, rtol=1e-12, atol=1e-15 * max(1.0, np.abs(b).max()))

    s_old, s_new = old.state(q_star), new.state(q_star)
    assert (
        close(np.stack(s_new.M), s_old.M)
        and close(s_new.p_hook, s_old.p_hook)
        and close(s_new.R_O, s_old.R_I)
    )
    assert close(s_new.apparent_mass(), s_old.apparent_mass())
    for a, b in zip(new.apriori(six, rows, s_new, load), old.apriori(six, rows, s_old, load), strict=True):
        assert close(a, b)
    b_old, f_old, b_new, f_new = old.state(before), old.state(final), new.state(before), new.state(final)
    for secant in (True, False):
        got = new.online(six, rows, s_new, b_new, f_new, load, secant=secant)
        want = old.online(six, rows, s_old, b_old, f_old, load, secant=secant)
        for field in ("hook", "tool_wrench", "tools"):
            assert close(getattr(got, field), getattr(want, field)), field
    assert close(
        new.eq22_online(three, rows, b_new, f_new, load), old.eq22_online(three, rows, b_old, f_old, load)
    )


def test_two_arm_laws_are_todays_to_round_off(rng):
    """The r-arm laws with two arms are the two-arm ones: eq. 21 and its shares, eq. 23 in the
    paper's and the adjoint form (the whole loss on the one arm left, α = 1) and the poles."""
    k = 5
    H = np.stack([np.linalg.inv(_spd(rng, k, 6, 1e3)) for _ in range(2)])
    r = rng.normal(0, 0.2, (2, k, 3))
    w = rng.normal(0, 10, (k, 6))
    got, want = predict_hook(list(H), r, w), multi_arm.predict_hook(H, r, w)
    assert np.allclose(got.deviation, want.deviation, rtol=1e-13) and np.allclose(
        got.shares, want.shares, rtol=1e-12
    )
    L = np.stack([_spd(rng, k, 6), _spd(rng, k, 6)])
    dK = -250.0 * np.eye(6)
    alpha = split_weights(np.stack([_spd(rng, k, 6)] * 2), 0)
    assert np.array_equal(alpha, [np.zeros(k), np.ones(k)])
    assert np.array_equal(
        compensation_paper(L, 0, dK, alpha)[1], multi_arm.compensation_paper((L[0], L[1]), dK)
    )
    assert np.array_equal(
        compensation_adjoint(L, r, 0, dK, alpha)[1],
        multi_arm.compensation_adjoint((L[0], L[1]), (r[0], r[1]), dK),
    )
    gains = [(_spd(rng, k, 6, 100.0), _spd(rng, k, 6, 5.0)) for _ in range(2)]
    inertia = _spd(rng, k, 6, 0.01)
    new_poles = closed_loop_poles(L, gains, r, inertia)
    old_poles = multi_arm.closed_loop_poles((L[0], L[1]), (gains[0], gains[1]), (r[0], r[1]), inertia)
    assert np.array_equal(new_poles, old_poles)


def test_a_whole_two_arm_shard_is_predicted_as_today(tmp_path):
    """A two-arm shard (one configuration; 500/500, 250/500, and arm 1's loss made up in both
    forms where the pair carries the load) simulated by the N-arm driver and predicted by the
    N-arm modules gives every prediction column of today's shard, and its compensated gains and
    poles, to 1e-9 relative (they are bit for bit the same today)."""
    scenario = load_campaign_scenario(write_scenario(tmp_path, TINY))
    assert isinstance(scenario, TwoArmScenario)
    table = TwoArmShardTask(scenario, 0, 1).run().episodes

    def column(name):
        values = table[name].to_pylist()
        return np.array(values, dtype=float)

    scene = load_scene(scene_of(scenario.scene))
    predictor = ChainPredictor(scene)
    variants = scenario.variants()
    n = len(variants)
    c = scenario.configurations[0]
    qpos = np.repeat(scene.qpos(np.concatenate((c.q_1, c.q_2))[None], [c.T_world_I]), n, axis=0)
    q_star = qpos[:, : scene.nv_arms]
    K = np.stack(
        [np.stack([v.kp_1 * np.eye(6) for v in variants]), np.stack([v.kp_2 * np.eye(6) for v in variants])]
    )
    wrench = np.tile(scenario.wrench, (n, 1))
    timeline = Timeline.from_seconds(
        scenario.timing.dt, scenario.timing.hold, scenario.timing.force, scenario.timing.release,
        scenario.timing.record_rate_hz, scenario.criteria.settle_window, scenario.timing.force_max,
    )  # fmt: skip
    common = dict(scenario.controller_gains)

    def simulate(rows):
        laws = [CartesianComputedTorque(7, kp=K[arm, rows], **common) for arm in range(2)]
        return simulate_chain_episodes(
            scene, laws, qpos[rows], wrench[rows], timeline,
            settle_tol=scenario.criteria.settle_tol, max_joint_speed=scenario.criteria.max_joint_speed,
        )  # fmt: skip

    loaded = np.array([i for i, v in enumerate(variants) if v.at == "loaded"])
    first = np.array([i for i, v in enumerate(variants) if v.at != "loaded"])
    assert scenario.compensation is not None
    reference = scenario.compensation.reference
    ref = next(i for i, v in enumerate(variants) if (v.kp_1, v.kp_2) == reference and not v.at)
    part = simulate(first)
    state = predictor.state(np.repeat(part.episodes.q_final[[list(first).index(ref)]], len(loaded), axis=0))
    for j, row in enumerate(loaded):
        compensate(K, np.array([row]), state.rows(np.array([j])), 0, -250.0, variants[row].compensation)
    results = merge_results([(first, part), (loaded, simulate(loaded))], n)

    def six(arm, rows, M, J):
        return CartesianComputedTorque(7, kp=K[arm, rows]).pose_compliance(M, J)

    def three(arm, rows, M, J):
        return CartesianComputedTorque(7, kp=K[arm, rows]).compliance(M, J)

    p = predict_chain_episodes(predictor, results, q_star, wrench, six, three)
    pairs = {
        "dev_sim": results.episodes.dev_sim,
        "dev_pred_6d": p.dev_pred_6d,
        "dev_pred_6d_first_order": p.dev_pred_6d_first_order,
        "dev_pred_6d_apriori": p.dev_pred_6d_apriori,
        "dev_pred_6d_tcp_mean": p.dev_pred_6d_tcp_mean,
        "dev_pred_eq22": p.dev_pred_eq22,
        "dev_pred_eq22_apriori": p.dev_pred_eq22_apriori,
        "dev_sim_tcp_mean": p.dev_sim_tcp_mean,
        "dev_sim_tcp_1": p.dev_sim_tcp[0],
        "dev_sim_tcp_2": p.dev_sim_tcp[1],
        "load_share_sim_1": p.load_share_sim[0],
        "load_share_sim_2": p.load_share_sim[1],
        "load_share_pred_1": p.load_share_pred[0],
        "load_share_pred_2": p.load_share_pred[1],
        "load_share_pred_1_apriori": p.load_share_pred_apriori[0],
        "weld_hook_shift_m": p.weld_hook_shift,
        "kp_matrix_2": K[1].reshape(n, 36),
        "max_pole_real": chain_max_pole_real(predictor, predictor.state(q_star), K),
    }
    for name, got in pairs.items():
        want = column(name)
        assert np.allclose(got, want, rtol=1e-9, atol=1e-9 * np.abs(want).max()), name


def test_the_stiffness_split_adds_up_to_one_whatever_the_coordinates(rng):
    """The shares of a loss split by stiffness add up to one, are positive, are equal for equal
    arms, and do not change when every stiffness is seen in other coordinates (S → Tᵀ S T)."""
    k = 4
    S = np.stack([_spd(rng, k, 6, s) for s in (1.0, 2.0, 5.0, 3.0)])
    alpha = split_weights(S, 0)
    assert np.allclose(alpha.sum(axis=0), 1.0, rtol=1e-14) and (alpha[1:] > 0).all() and (alpha[0] == 0).all()
    T = rng.standard_normal((k, 6, 6)) + 3 * np.eye(6)
    moved = np.matmul(T.transpose(0, 2, 1), np.matmul(S, T))
    assert np.allclose(split_weights(moved, 0), alpha, rtol=1e-10)
    equal = split_weights(np.stack([S[0], S[1], S[1]]), 0)
    assert np.allclose(equal[1], 0.5) and np.allclose(equal[2], 0.5)
    assert np.allclose(split_weights(S, 2, "equal")[[0, 1, 3]], 1 / 3)


@pytest.mark.parametrize("split", ["stiffness", "equal"])
def test_three_arm_compensation_keeps_the_summed_stiffness(rng, split):
    """With arm 1 softened and its loss spread over arms 2 and 3, the adjoint form keeps
    Σ Ad_iᵀ Λ_i K_i Ad_i at the hook, and the paper's form Σ Λ_i K_i at the tool points, exactly
    (to round-off), with either split."""
    k = 3
    L = np.stack([_spd(rng, k, 6) for _ in range(3)])
    r = rng.normal(0, 0.2, (3, k, 3))
    K = np.stack([500.0 * np.broadcast_to(np.eye(6), (k, 6, 6)) for _ in range(3)]).copy()
    Ad = point_adjoint(r)

    def at_hook(K):
        return np.matmul(Ad.transpose(0, 1, 3, 2), np.matmul(L, np.matmul(K, Ad))).sum(axis=0)

    before = at_hook(K)
    softened = K.copy()
    softened[0] -= 250.0 * np.eye(6)
    S = np.matmul(Ad.transpose(0, 1, 3, 2), np.matmul(L, np.matmul(K, Ad)))
    softened += compensation_adjoint(L, r, 0, -250.0 * np.eye(6), split_weights(S, 0, split))
    assert np.allclose(at_hook(softened), before, rtol=1e-10)
    Lp = L[:, :, :3, :3]
    paper = K[:, :, :3, :3].copy()
    paper[0] -= 250.0 * np.eye(3)
    paper += compensation_paper(
        Lp, 0, -250.0 * np.eye(3), split_weights(np.matmul(Lp, K[:, :, :3, :3]), 0, split)
    )
    assert np.allclose(
        np.matmul(Lp, paper).sum(axis=0), np.matmul(Lp, K[:, :, :3, :3]).sum(axis=0), rtol=1e-10
    )


def test_three_identical_arms_each_carry_a_third_of_the_load():
    """Three Pandas 120° apart with equal gains holding the plate level at its centre: eq. 21
    with r = 3 sends the hook straight down, without tilting the plate, and gives each arm a
    third of the 2 kg load: the scene turns into itself by 120°, which leaves no horizontal
    direction to move or tilt towards. It does not forbid a turn about the vertical (the arms'
    postures are not mirror-symmetric: joint 7 at π/4), and the plate does turn, by 0.1 mrad."""
    scene = load_scene(THREE_PANDAS)
    predictor = ChainPredictor(scene)
    q0 = neutral(scene.arms[0])
    configuration = solve_configuration(scene, "symmetric", (0, 0, 0.45, 0, 0, 0), [q0] * 3, limit_margin=0.2)
    star = predictor.state(configuration.q_all[None])
    law = CartesianComputedTorque(7, kp=500.0)
    H = [law.pose_compliance(star.M[i], star.J[i]) for i in range(3)]
    prediction = predict_hook(H, star.r_hook_tcp, LOAD[None])
    assert np.allclose(prediction.deviation[0, [0, 1, 3, 4]], 0.0, atol=1e-12)
    assert prediction.deviation[0, 2] < 0 and 1e-5 < abs(prediction.deviation[0, 5]) < 1e-3
    assert np.allclose(prediction.shares[:, 0, 2], LOAD[2] / 3, rtol=1e-9)
    assert np.allclose(prediction.shares.sum(axis=0), LOAD, atol=1e-10)


def test_the_hooks_deviation_polytope_has_the_predicted_deviations_at_its_vertices(rng):
    """For a box of forces at the hook, the polytope of eq. 19 on eq. 21's compliance has as
    vertices the hook deviations eq. 21 predicts for the box's vertices (each a vertex or
    inside), and the volume |det C_pp| Π(hi − lo); a wrench box's polytope contains the force
    box's."""
    k = 3
    H = [np.linalg.inv(_spd(rng, k, 6, 2e3)) for _ in range(3)]
    r = rng.normal(0, 0.2, (3, k, 3))
    box = Box(np.array([-10.0, -5.0, -30.0]), np.array([10.0, 5.0, 0.0]))
    polytopes = hook_polytopes(H, r, box)
    C = hook_compliance(H, r)
    corners = box.vertices()
    for i in range(k):
        wrenches = np.concatenate((corners, np.zeros((len(corners), 3))), axis=1)
        predicted = predict_hook(
            [h[i : i + 1].repeat(len(corners), 0) for h in H],
            r[:, i : i + 1].repeat(len(corners), 1),
            wrenches,
        )
        vertices = polytopes.vertices(i)
        for point in predicted.deviation[:, :3]:
            distance = np.linalg.norm(vertices - point, axis=1).min()
            assert (
                distance < 1e-12 or polytopes.signed_distance(point[None, None].repeat(k, 0))[i, 0] <= 1e-12
            )
    volume = np.abs(np.linalg.det(C[:, :3, :3])) * np.prod(box.hi - box.lo)
    assert np.allclose(polytopes.volume, volume, rtol=1e-9)
    wide = hook_polytopes(
        H, r, Box(np.concatenate((box.lo, [-1.0] * 3)), np.concatenate((box.hi, [1.0] * 3)))
    )
    assert (wide.volume > polytopes.volume).all()


def test_r_identical_massless_couplings_keep_each_arms_poles(rng):
    """Three identical arms at the same point (no lever arms) holding a massless object: the
    chain's poles are each arm's own task poles, the roots of s² + D s + K = 0 per mode
    (critical damping 2√k: a double root at −√k)."""
    k = 2
    L = np.stack([_spd(rng, k, 6)] * 3)
    kp = np.array([100.0, 400.0, 900.0, 100.0, 400.0, 900.0])
    gains = [
        (np.broadcast_to(np.diag(kp), (k, 6, 6)), np.broadcast_to(np.diag(2 * np.sqrt(kp)), (k, 6, 6)))
    ] * 3
    poles = closed_loop_poles(L, gains, np.zeros((3, k, 3)), np.zeros((k, 6, 6)))
    want = np.sort(np.repeat(-np.sqrt(kp), 2))
    for i in range(k):
        assert np.allclose(np.sort(poles[i].real), want, atol=1e-4) and np.abs(poles[i].imag).max() < 1e-3


def test_hook_stiffness_of_an_arm_at_the_hook_is_its_own(rng):
    """An arm holding the object at the hook itself (r = 0): its stiffness at the hook is its
    tool's, K^h = H⁻¹."""
    H = np.linalg.inv(_spd(rng, 2, 6, 100.0))
    assert np.allclose(hook_stiffness(H, np.zeros((2, 3))), np.linalg.inv(H), rtol=1e-12)
