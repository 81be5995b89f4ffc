"""Two Pandas holding one interface: the closed chain in MuJoCo against the summed-stiffness laws.

Each test states a physical property: the welded chain holds (its residual) at rest and under
load; a configuration symmetric under a half turn splits the load in half; the online 6-D
prediction is exact at the settled state; the adjoint moves twists and wrenches as finite
rigid displacements do; eq. 23's sign keeps the summed stiffness, eq. 24's as printed does not;
each arm's kinematics block is its own arm's.
"""

from __future__ import annotations

import mujoco
import mujoco.batch
import numpy as np
import pinocchio
import pytest

from controllers import CartesianComputedTorque
from harness.kinds.registry import load_campaign_scenario
from harness.prediction.multi_arm import (
    closed_loop_poles,
    compensation_adjoint,
    compensation_paper,
    hook_stiffness,
    point_adjoint,
    predict_hook,
)
from harness.prediction.two_arm import ChainPredictor, gravity_torques, tool_wrench_from_torques
from harness.robot.kinematics import KinematicsReader
from harness.robot.two_arms import TOOL_SITES, load_scene
from harness.scenario.two_arms import TwoArmScenario
from harness.simulation.lockstep import Status, Timeline
from harness.simulation.two_arms import simulate_two_arm_episodes

TIMELINE = Timeline.from_seconds(
    0.001, hold=1.0, force=1.0, release=0.05, record_rate_hz=50, settle_window=0.1, force_max=4.0
)
SETTLE_TOL = 1e-8  # [m]
# Episodes of the shared batch: (configuration, kp_1, kp_2, arm 2's compensation).
EPISODES = [
    (0, 500, 500, None),
    (1, 500, 500, None),
    (2, 500, 500, None),
    (0, 750, 250, None),
    (1, 750, 250, None),
    (2, 750, 250, None),
    (0, 250, 500, None),
    (0, 250, 500, "eq23"),
]


@pytest.fixture(scope="module")
def scenario() -> TwoArmScenario:
    loaded = load_campaign_scenario("scenarios/paper-two-arms.toml")
    assert isinstance(loaded, TwoArmScenario)
    return loaded


@pytest.fixture(scope="module")
def predictor(scenario) -> ChainPredictor:
    return ChainPredictor(load_scene(scenario.scene))


@pytest.fixture(scope="module")
def batch(scenario, predictor):
    """The episodes of :data:`EPISODES` in one lockstep batch, with per-simulation K_Px, the
    compensated one by eq. 23 with the position blocks at q* (the paper's variant)."""
    scene = predictor.scene
    configurations = [scenario.configurations[c] for c, *_ in EPISODES]
    q_star = np.stack([np.concatenate((c.q_1, c.q_2)) for c in configurations])
    star = predictor.state(q_star)
    K = np.array([[k1 * np.eye(6), k2 * np.eye(6)] for _, k1, k2, _ in EPISODES]).transpose(1, 0, 2, 3).copy()
    L_pp = star.position_apparent_mass()
    for row, (_, _, _, kind) in enumerate(EPISODES):
        if kind is not None:
            K[1, row, :3, :3] += compensation_paper(
                (L_pp[0, row : row + 1], L_pp[1, row : row + 1]), -250.0 * np.eye(3)
            )[0]
    controllers = (CartesianComputedTorque(7, K[0]), CartesianComputedTorque(7, K[1]))
    qpos = scene.qpos(q_star[:, :7], q_star[:, 7:], [c.T_world_I for c in configurations])
    wrench = np.tile(np.asarray(scenario.wrench), (len(EPISODES), 1))
    results = simulate_two_arm_episodes(
        scene, controllers, qpos, wrench, TIMELINE, settle_tol=SETTLE_TOL, max_joint_speed=20.0
    )
    return results, K, q_star, wrench


def _compliance(K):
    """Each arm's 6-D compliance at the rows of the batch, from its per-simulation gains."""

    def compliance(arm, rows, M, J):
        return CartesianComputedTorque(7, K[arm][rows]).pose_compliance(M, J)

    return compliance


def test_every_episode_settles(batch):
    """Every episode of the batch comes to rest before and under the load: the two controllers,
    each knowing only its own arm, hold the closed chain, compensated or not."""
    results, *_ = batch
    assert (results.episodes.status == Status.ok).all(), results.episodes.status
    assert (results.episodes.hold_spread <= SETTLE_TOL).all()


def test_the_welded_chain_holds_at_rest_and_under_load(batch, predictor):
    """The welds' residuals, the distance between each arm's tool point and its end of the
    interface, stay at nanometres at rest under the interface's weight and under the 2 kg load,
    and what their give moves the hook stays far below 1 % of the deviation."""
    results, *_ = batch
    assert results.weld_before.max() < 10e-9
    assert results.weld_final.max() < 50e-9
    assert results.weld_rotation_final.max() < 1e-5
    lever = 0.2  # [m], more than the hook's distance to either weld
    shift = (
        np.abs(results.weld_final - results.weld_before).max(axis=1)
        + results.weld_rotation_final.max(axis=1) * lever
    )
    deviation = np.linalg.norm(results.episodes.dev_sim, axis=1)
    assert (shift < 0.01 * deviation).all()
    assert (shift < 5e-6).all()


def test_a_half_turn_symmetric_configuration_splits_the_load_in_half(batch, predictor):
    """Identical arms facing each other in the same joint configuration, the interface and the
    hook symmetric under the half turn about the vertical through the hook (the quasi-neutral
    configuration): each arm carries half the weight, predicted and as its joint torques say;
    the horizontal shares are opposite (an internal force), adding up to the load."""
    results, K, q_star, wrench = batch
    row = np.array([0])
    e = results.episodes
    np.testing.assert_allclose(q_star[0, :7], q_star[0, 7:], atol=1e-12)
    star = predictor.state(q_star[row])
    _, shares = predictor.apriori(_compliance(K), row, star, wrench[row])
    np.testing.assert_allclose(shares[:, 0, 2], 0.5 * wrench[0, 2], rtol=1e-9)
    np.testing.assert_allclose(shares.sum(axis=0)[0], wrench[0], atol=1e-9)
    simulated = []
    for arm in range(2):
        dynamics = predictor.dynamics[arm]
        cols = slice(7 * arm, 7 * arm + 7)
        final = tool_wrench_from_torques(
            dynamics.mass_and_jacobian(e.q_final[row, cols])[1],
            results.tau_final[row, arm],
            gravity_torques(dynamics, e.q_final[row, cols]),
        )
        before = tool_wrench_from_torques(
            dynamics.mass_and_jacobian(e.q_before[row, cols])[1],
            results.tau_before[row, arm],
            gravity_torques(dynamics, e.q_before[row, cols]),
        )
        simulated.append((final - before)[0, :3])
    np.testing.assert_allclose([s[2] for s in simulated], 0.5 * wrench[0, 2], rtol=1e-6)
    np.testing.assert_allclose(simulated[0][:2], -simulated[1][:2], atol=1e-5)


def test_online_6d_prediction_is_exact_at_the_settled_state(batch, predictor):
    """Each arm's 6-D stiffness at its settled configuration, moved to the hook through the
    interface's actual rotation and summed, predicts the hook's deviation to a fraction of a
    micrometre (what is left is the welds' give), at equal and unequal gains, in every
    configuration; the first-order adjoint alone misses by the rotation's second-order term."""
    results, K, q_star, wrench = batch
    e = results.episodes
    rows = np.arange(6)
    star = predictor.state(q_star[rows])
    before, final = predictor.state(e.q_before[rows]), predictor.state(e.q_final[rows])
    online = predictor.online(_compliance(K), rows, star, before, final, wrench[rows])
    error = np.linalg.norm(online.hook[:, :3] - e.dev_sim[rows], axis=1)
    assert error.max() < 1e-6, error
    first = predictor.online(_compliance(K), rows, star, before, final, wrench[rows], secant=False)
    first_error = np.linalg.norm(first.hook[:, :3] - e.dev_sim[rows], axis=1)
    asymmetric = np.array([1, 2, 4, 5])  # the configurations where the interface turns
    assert (first_error[asymmetric] > 3 * error[asymmetric]).all()
    tools = results.p_tcp_final[rows] - results.p_tcp_before[rows]
    np.testing.assert_allclose(online.tools.transpose(1, 0, 2), tools, atol=1e-6)


def test_eq23_sign_keeps_the_summed_stiffness_and_eq24_as_printed_does_not(batch, predictor, rng):
    """Eq. 23, Λ₁(K₁ + ΔK₁) + Λ₂(K₂ + ΔK₂) = Λ₁K₁ + Λ₂K₂, gives ΔK₂ = −Λ₂⁻¹Λ₁ΔK₁: arm 2
    stiffens when arm 1 softens, and the sum is kept. Eq. 24 as printed (no minus) softens
    arm 2 too: the sum loses 2 Λ₁ΔK₁. In simulation the eq. 23 gains bring the deviation back
    towards the reference pair's; the printed ones give arm 2 a negative stiffness along some
    direction in every configuration of the paper's scenario: no controller at all."""
    A = rng.normal(size=(4, 3, 3))
    L1, L2 = A @ A.transpose(0, 2, 1) + np.eye(3), A[::-1] @ A[::-1].transpose(0, 2, 1) + 2 * np.eye(3)
    dK1 = -250.0 * np.eye(3)
    dK2 = compensation_paper((L1, L2), dK1)
    np.testing.assert_allclose(L1 @ dK1 + L2 @ dK2, 0.0, atol=1e-9)
    assert (np.linalg.eigvals(dK2).real > 0).all()  # arm 2 stiffens
    printed = -dK2  # ΔK₂ = Λ₂⁻¹ Λ₁ ΔK₁
    np.testing.assert_allclose(L1 @ dK1 + L2 @ printed, 2 * L1 @ dK1, atol=1e-9)
    results, _K, q_star, _ = batch
    dev = np.linalg.norm(results.episodes.dev_sim, axis=1)
    reference, lost, eq23 = dev[0], dev[6], dev[7]
    assert abs(eq23 - reference) < 0.5 * abs(lost - reference)
    L_pp = predictor.state(q_star[:3]).position_apparent_mass()
    eq23_K2 = 500 * np.eye(3) + compensation_paper((L_pp[0], L_pp[1]), dK1)
    printed_K2 = 500 * np.eye(3) - compensation_paper((L_pp[0], L_pp[1]), dK1)
    assert (np.linalg.eigvals(eq23_K2).real > 500).all()
    assert (np.linalg.eigvals(printed_K2).real.min(axis=1) < 0).all()
    with pytest.raises(ValueError, match="positive eigenvalues"):
        CartesianComputedTorque(7, np.kron(np.eye(2), printed_K2[0]))


def test_adjoint_moves_twists_and_wrenches_as_finite_rigid_displacements(rng):
    """A small rigid displacement of the interface, exp of the hook's twist δ_h, moves a tool
    point rigidly attached to it by Ad δ_h to first order (finite displacement over ε); and a
    wrench at the tool point does the same virtual work as Adᵀ of it at the hook."""
    p_hook = rng.normal(size=3)
    for _ in range(5):
        r = rng.normal(size=3) * 0.2
        twist = rng.normal(size=6)
        Ad = point_adjoint(r[None])[0]
        eps = 1e-6
        # The rigid motion of the object: rotation about the hook, then translation of it.
        R = pinocchio.exp3(eps * twist[3:])
        p_tcp = p_hook + r
        moved = p_hook + eps * twist[:3] + R @ (p_tcp - p_hook)
        finite = np.concatenate(((moved - p_tcp) / eps, pinocchio.log3(R) / eps))
        np.testing.assert_allclose(finite, Ad @ twist, atol=1e-5)
        w_tcp = rng.normal(size=6)
        np.testing.assert_allclose((Ad.T @ w_tcp) @ twist, w_tcp @ finite, rtol=1e-5, atol=1e-5)


def test_hook_stiffness_is_the_tool_spring_seen_through_finite_displacements(rng):
    """A 6-D spring at the tool point, w_tool = −K δx_tool, seen from the hook: displacing the
    object by a small finite motion and moving the spring's wrench back to the hook gives
    −K^h δ_h with K^h = Adᵀ K Ad."""
    r = np.array([0.15, -0.02, 0.05])
    A = rng.normal(size=(6, 6))
    K = A @ A.T + 6 * np.eye(6)
    Kh = hook_stiffness(np.linalg.inv(K)[None], r[None])[0]
    for _ in range(4):
        twist = rng.normal(size=6) * 1e-7
        R = pinocchio.exp3(twist[3:])
        dx_tool = np.concatenate((twist[:3] + R @ r - r, pinocchio.log3(R)))
        w_tool = -K @ dx_tool
        w_hook = np.concatenate((w_tool[:3], w_tool[3:] + np.cross(R @ r, w_tool[:3])))
        np.testing.assert_allclose(w_hook, -Kh @ twist, rtol=1e-5, atol=1e-12)


def test_the_secant_lever_arm_gives_rigid_rotations_exactly(rng):
    """What makes the online prediction exact: a lever arm r turned by R(θ) moves by
    (R(θ) − I) r = s θ × R(θ/2) r, s = 2 sin(φ/2)/φ, for any rotation θ (|θ| = φ)."""
    for angle in (1e-6, 0.05, 0.7, 2.0):
        axis = rng.normal(size=3)
        theta = angle * axis / np.linalg.norm(axis)
        r = rng.normal(size=3)
        s = 2 * np.sin(angle / 2) / angle
        exact = (pinocchio.exp3(theta) - np.eye(3)) @ r
        np.testing.assert_allclose(exact, s * np.cross(theta, pinocchio.exp3(theta / 2) @ r), atol=1e-14)


def test_adjoint_compensation_keeps_the_summed_stiffness_at_the_hook(rng):
    """Arm 2's 6-D gain change from :func:`compensation_adjoint` leaves Σ Ad_iᵀ Λ_i K_i Ad_i, the
    stiffness of the held object at the hook, as it was before arm 1's loss."""
    A = rng.normal(size=(2, 6, 6))
    L = A @ A.transpose(0, 2, 1) + 0.5 * np.eye(6)
    r = np.array([[-0.15, 0.0, 0.05], [0.15, 0.01, 0.05]])
    K1, K2, dK1 = 500 * np.eye(6), 500 * np.eye(6), -250 * np.eye(6)
    dK2 = compensation_adjoint((L[:1], L[1:]), (r[:1], r[1:]), dK1)[0]

    def summed(k1, k2):
        H = np.stack([np.linalg.inv(L[0] @ k1)[None], np.linalg.inv(L[1] @ k2)[None]])
        return predict_hook(H, r[:, None, :], np.ones((1, 6))).stiffness[0]

    np.testing.assert_allclose(summed(K1 + dK1, K2 + dK2), summed(K1, K2), rtol=1e-9, atol=1e-6)


def test_two_identical_massless_couplings_keep_each_arms_poles(rng):
    """With no interface inertia and both arms at the same gain k and critical damping, the
    closed chain's linearised poles are those of one arm's task, −√k, on every mode."""
    A = rng.normal(size=(2, 6, 6))
    L = A @ A.transpose(0, 2, 1) + np.eye(6)
    r = (np.array([[-0.15, 0.0, 0.0]]), np.array([[0.15, 0.0, 0.0]]))
    k = 400.0
    gains = ((k * np.eye(6)[None], 2 * np.sqrt(k) * np.eye(6)[None]),) * 2
    poles = closed_loop_poles((L[:1], L[1:]), gains, r, np.zeros((1, 6, 6)))
    np.testing.assert_allclose(poles.real, -np.sqrt(k), rtol=1e-4)
    np.testing.assert_allclose(poles.imag, 0.0, atol=1e-2 * np.sqrt(k))


def test_each_arms_kinematics_block_is_its_own_arms(scenario, predictor):
    """Reading one arm's dof block of the closed-chain model gives that arm's tool Jacobian,
    mass matrix and gravity torques, as MuJoCo's own functions do on the whole model (the
    other arm's and the interface's columns are zero) and as Pinocchio's model of the arm
    alone at its base pose does."""
    scene = predictor.scene
    model = scene.mujoco_model(0.001)
    c = scenario.configurations[1]
    qpos = scene.qpos(c.q_1[None], c.q_2[None], [c.T_world_I])
    batch = mujoco.batch.Batch(model, 1, 1, persistent=True)
    readers = [
        KinematicsReader(model, batch, site, dofs=dofs)
        for site, dofs in zip(TOOL_SITES, scene.dofs, strict=True)
    ]
    batch.bind("qpos")[:] = qpos
    batch.forward(stage=mujoco.mjtStage.mjSTAGE_VEL)
    data = mujoco.MjData(model)
    data.qpos[:] = qpos[0]
    mujoco.mj_forward(model, data)
    M_full = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, M_full)
    for arm, (reader, site, dofs) in enumerate(zip(readers, TOOL_SITES, scene.dofs, strict=True)):
        kin = reader.update()
        jacp, jacr = np.zeros((3, model.nv)), np.zeros((3, model.nv))
        mujoco.mj_jacSite(model, data, jacp, jacr, model.site(site).id)
        J = np.vstack((jacp, jacr))
        block = slice(dofs.start, dofs.stop)
        np.testing.assert_allclose(kin.J_world_tcp[0], J[:, block], atol=1e-13)
        others = np.ones(model.nv, dtype=bool)
        others[block] = False
        assert not J[:, others].any()
        np.testing.assert_allclose(kin.M[0], M_full[block, block], atol=1e-13)
        np.testing.assert_allclose(kin.bias[0], data.qfrc_bias[block], atol=1e-11)
        q = (c.q_1, c.q_2)[arm][None]
        M_pin, J_pin = predictor.dynamics[arm].mass_and_jacobian(q)
        np.testing.assert_allclose(kin.M[0], M_pin[0], atol=1e-10)
        np.testing.assert_allclose(kin.J_world_tcp[0], J_pin[0], atol=1e-10)
        np.testing.assert_allclose(kin.bias[0], gravity_torques(predictor.dynamics[arm], q)[0], atol=1e-9)
