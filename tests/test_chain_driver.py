"""The N-arm lockstep driver against today's drivers, and friction across a closed chain.

Each test states a property: one arm without an object gives, bit for bit, what the single-arm
episodes give, with the ideal plant, an imperfect plant and a move; two arms give, bit for bit,
what the two-arm episodes give; from rest, dry friction makes the hook's static displacement
smaller than the ideal plant's, never larger, and at the static state each arm's joints are in
equilibrium with friction within its Coulomb bounds; the weld's own force and the arms' torques
say the same load shares on the ideal plant; what a chain's plant cannot do is refused.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from controllers import CartesianComputedTorque, JointComputedTorque
from harness.kinds.registry import load_campaign_scenario
from harness.prediction.chain import (
    ChainPredictor,
    gravity_torques,
    tool_wrench_from_torques,
    tool_wrench_from_weld,
)
from harness.robot.description import RobotDescription
from harness.robot.model import load_robot
from harness.robot.scene import SceneDescription, load_scene
from harness.robot.two_arms import load_scene as load_two_arm_scene
from harness.scenario.plant import ChainPlantError, Plant
from harness.scenario.two_arms import TwoArmScenario
from harness.simulation.chain_driver import simulate_chain_episodes
from harness.simulation.episodes import simulate_episodes
from harness.simulation.friction import GAZ2019_COULOMB_NM
from harness.simulation.lockstep import Status, Timeline
from harness.simulation.two_arms import simulate_two_arm_episodes
from tests.chain_fixtures import scene_of

TIMELINE = Timeline.from_seconds(
    0.001, hold=1.0, force=1.0, release=0.05, record_rate_hz=50, settle_window=0.1, force_max=4.0
)
COULOMB = Plant(friction="coulomb", coulomb_nm=GAZ2019_COULOMB_NM)


def _identical(a, b) -> list[str]:
    """The fields of two results dataclasses that differ (NaN equal to NaN)."""
    return [
        f.name
        for f in dataclasses.fields(a)
        if not np.array_equal(getattr(a, f.name), getattr(b, f.name), equal_nan=True)
    ]


@pytest.fixture(scope="module")
def two_arms():
    """The paper's two-arm scene, old and new, its three configurations and the 2 kg load."""
    scenario = load_campaign_scenario("scenarios/paper-two-arms.toml")
    assert isinstance(scenario, TwoArmScenario)
    old, new = load_two_arm_scene(scenario.scene), load_scene(scene_of(scenario.scene))
    configurations = scenario.configurations
    q = np.stack([np.concatenate((c.q_1, c.q_2)) for c in configurations])
    poses = [c.T_world_I for c in configurations]
    return old, new, q, poses, np.tile(scenario.wrench, (len(q), 1))


PLANTS = [
    None,
    Plant(
        friction="coulomb",
        coulomb_nm=GAZ2019_COULOMB_NM,
        viscous_nms=0.05,
        torque_noise_nm=0.01,
        control_delay_steps=2,
        physics_substeps=2,
        joint_noise_rad=1e-5,
        velocity_filter_hz=100.0,
    ),
    Plant(friction="gaz2019", armature=0.1, payload_kg=0.2, torque_bias_nm=0.05),
]


@pytest.mark.parametrize("plant", PLANTS, ids=["ideal", "coulomb-noise-delay", "gaz2019-model-errors"])
@pytest.mark.parametrize("move", [0.0, 0.2], ids=["hold", "move"])
def test_one_arm_without_object_is_the_single_arm_episode_bit_for_bit(plant, move, rng):
    """One arm, no object, a force at the tool point: the N-arm driver gives every field of
    simulate_episodes bit for bit, for a Cartesian and a joint-space law, with the ideal plant
    and with imperfect ones (friction, noise, delay, substeps, filter, model errors), holding or
    moving first."""
    description = RobotDescription.shipped()
    robot, scene = load_robot(description), load_scene(SceneDescription.single(description))
    n = 3
    q = 0.5 * (robot.q_lower + robot.q_upper) + rng.uniform(-0.3, 0.3, (n, robot.nv))
    force = rng.uniform(-20.0, 20.0, (n, 3))
    timeline = Timeline.from_seconds(
        0.001,
        hold=0.2,
        force=0.3,
        release=0.02,
        record_rate_hz=50,
        settle_window=0.05,
        force_max=0.5,
        move=move,
    )
    start = None if move == 0 else q + 0.1
    seeds = [np.random.SeedSequence(11, spawn_key=(i,)) for i in range(n)]
    for law in (CartesianComputedTorque(7, kp=500.0), JointComputedTorque(7, kp=400.0)):
        want = simulate_episodes(
            robot.mujoco_model(0.001),
            law,
            q,
            force,
            timeline,
            settle_tol=1e-8,
            max_joint_speed=20.0,
            settle_tol_rad=1e-6,
            noise_seeds=seeds,
            plant=plant,
            start=start,
        )
        got = simulate_chain_episodes(
            scene,
            [law],
            scene.qpos(q),
            force,
            timeline,
            plants=None if plant is None else [plant],
            start=None if start is None else scene.qpos(start),
            settle_tol=1e-8,
            max_joint_speed=20.0,
            settle_tol_rad=1e-6,
            noise_seeds=seeds,
        )
        assert _identical(want, got.episodes) == []


def test_two_arms_are_the_two_arm_episodes_bit_for_bit(two_arms):
    """The paper's two-arm experiment (three configurations, per-episode 6 × 6 gains, one pair
    unequal): every field of simulate_two_arm_episodes bit for bit, the tool points, torques
    and weld residuals included; rot_sim, which the two-arm driver leaves NaN, is the
    interface's rotation."""
    old, new, q, poses, wrench = two_arms
    K = (np.stack([500 * np.eye(6), 750 * np.eye(6), 500 * np.eye(6)]), np.stack([500 * np.eye(6)] * 3))
    K[1][2, :3, :3] = 250 * np.eye(3)

    def laws():
        return (CartesianComputedTorque(7, K[0]), CartesianComputedTorque(7, K[1]))

    want = simulate_two_arm_episodes(
        old,
        laws(),
        old.qpos(q[:, :7], q[:, 7:], poses),
        wrench,
        TIMELINE,
        settle_tol=1e-8,
        max_joint_speed=20.0,
    )
    got = simulate_chain_episodes(
        new, laws(), new.qpos(q, poses), wrench, TIMELINE, settle_tol=1e-8, max_joint_speed=20.0
    )
    assert (want.episodes.status == Status.ok).all()
    assert _identical(want.episodes, got.episodes) == ["rot_sim"]
    assert np.isnan(want.episodes.rot_sim).all() and np.isfinite(got.episodes.rot_sim).all()
    for name in ("p_tcp_before", "p_tcp_final", "weld_before", "weld_final", "weld_rotation_final"):
        assert np.array_equal(getattr(want, name), getattr(got, name)), name
    assert np.array_equal(want.tau_before, np.stack(got.tau_before, axis=1))
    assert np.array_equal(want.tau_final, np.stack(got.tau_final, axis=1))


@pytest.fixture(scope="module")
def friction_pair(two_arms):
    """The two-arm experiment at 500/500 and 250/750 on the ideal plant and under the published
    Coulomb friction of the Panda on every joint of both arms."""
    _, scene, q, poses, wrench = two_arms
    rows = np.repeat(np.arange(len(q)), 2)
    K1 = np.stack([k * np.eye(6) for k in (500, 250)] * len(q))
    K2 = np.stack([k * np.eye(6) for k in (500, 750)] * len(q))
    out = {}
    for name, plants in (("ideal", None), ("coulomb", [COULOMB])):
        out[name] = simulate_chain_episodes(
            scene,
            (CartesianComputedTorque(7, K1), CartesianComputedTorque(7, K2)),
            scene.qpos(q[rows], [poses[i] for i in rows]),
            wrench[rows],
            TIMELINE,
            settle_tol=1e-8,
            max_joint_speed=20.0,
            plants=plants,
        )
    return scene, q[rows], out


def test_dry_friction_makes_the_hook_move_less_from_rest_never_more(friction_pair):
    """From rest at q*, under the interface's weight and then the 2 kg load, the hook's static
    displacement is smaller under dry friction than on the ideal plant in every configuration
    and gain pair: friction takes some of the load off the controllers, and never adds to it.
    (The load step alone, measured from a rest where friction already holds part of the weight,
    has no such order.)"""
    _, _, out = friction_pair
    total = {}
    for name, results in out.items():
        e = results.episodes
        assert (e.status == Status.ok).all(), (name, e.status)
        # The hook's displacement from where it started (the first trace sample, at q*).
        total[name] = np.linalg.norm(e.dev_sim - e.trace_dev[:, 0], axis=1)
    assert (total["coulomb"] < total["ideal"]).all()


def test_at_rest_under_friction_each_arm_is_in_equilibrium_within_its_coulomb_bounds(friction_pair):
    """At the static state under friction, each arm's commanded torques, gravity and the weld's
    force leave on every joint a torque that its dry friction can hold, |τ_f| ≤ f_c (the joint
    sticks: the chain is at rest, not creeping), and some joints use most of it."""
    scene, _, out = friction_pair
    results = out["coulomb"]
    predictor = ChainPredictor(scene)
    bound = np.asarray(GAZ2019_COULOMB_NM)
    used = []
    for arm, (dynamics, q_final) in enumerate(
        zip(predictor.dynamics, scene.split(results.episodes.q_final), strict=True)
    ):
        friction = -(
            results.tau_final[arm] + results.weld_torque_final[arm] - gravity_torques(dynamics, q_final)
        )
        assert (np.abs(friction) <= bound * (1 + 1e-6) + 1e-9).all()
        used.append(np.abs(friction).max(axis=1) / bound.max())
    assert np.max(used) > 0.3


def test_the_welds_force_and_the_arms_torques_say_the_same_load_shares(friction_pair):
    """On the ideal plant each arm's share of the load from its joint torques at rest,
    −(J Jᵀ)⁻¹ J (τ − g), equals its share from the weld's force on its joints to 10 µN (on
    shares of 5–15 N; the weld's force is the last physics step's, measured here at 3 µN at
    most); and the shares add up to the 2 kg load."""
    scene, _, out = friction_pair
    results = out["ideal"]
    predictor = ChainPredictor(scene)
    e = results.episodes
    before, final = predictor.state(e.q_before), predictor.state(e.q_final)
    total = np.zeros((len(e.q_final), 3))
    for arm, dynamics in enumerate(predictor.dynamics):
        q_b, q_f = scene.split(e.q_before)[arm], scene.split(e.q_final)[arm]
        torques = tool_wrench_from_torques(
            final.J[arm], results.tau_final[arm], gravity_torques(dynamics, q_f)
        )
        torques -= tool_wrench_from_torques(
            before.J[arm], results.tau_before[arm], gravity_torques(dynamics, q_b)
        )
        weld = tool_wrench_from_weld(final.J[arm], results.weld_torque_final[arm])
        weld -= tool_wrench_from_weld(before.J[arm], results.weld_torque_before[arm])
        assert np.abs(torques[:, :3] - weld[:, :3]).max() < 1e-5
        total += weld[:, :3]
    assert np.allclose(total, [0.0, 0.0, -2.0 * 9.81], atol=2e-3)


def test_what_a_chains_plant_cannot_do_is_refused_naming_the_arm_and_the_key(two_arms):
    """Arms holding an object under joint noise (a measurement effect of the single arm's loop)
    are refused in one line naming the arm and the key; so are two controllers that are one
    object (a law holds one arm's targets)."""
    _, scene, q, poses, wrench = two_arms
    qpos = scene.qpos(q[:1], poses[:1])
    laws = (CartesianComputedTorque(7, 500.0), CartesianComputedTorque(7, 500.0))
    noisy = Plant(joint_noise_rad=1e-5)
    with pytest.raises(ChainPlantError, match=r"arms\[1\]\.plant\.joint_noise_rad: not available"):
        simulate_chain_episodes(
            scene,
            laws,
            qpos,
            wrench[:1],
            TIMELINE,
            settle_tol=1e-8,
            max_joint_speed=20.0,
            plants=[COULOMB, noisy],
        )
    with pytest.raises(ValueError, match="its own controller"):
        simulate_chain_episodes(
            scene, [laws[0]] * 2, qpos, wrench[:1], TIMELINE, settle_tol=1e-8, max_joint_speed=20.0
        )


def test_a_chains_noisy_delayed_plant_is_deterministic_and_each_arm_draws_its_own_noise(two_arms):
    """Torque noise, a bias, a delay and substeps on both arms of the chain: the same seeds give
    the same episode bit for bit, other seeds another one; arm 2's noise is not arm 1's (each
    arm draws from its own stream), so the half-turn symmetric configuration, which splits the
    load exactly in half on the ideal plant, no longer does to the nanonewton."""
    _, scene, q, poses, wrench = two_arms
    plant = Plant(
        friction="coulomb",
        coulomb_nm=GAZ2019_COULOMB_NM,
        torque_noise_nm=0.01,
        torque_bias_nm=0.02,
        control_delay_steps=1,
        physics_substeps=2,
    )
    timeline = Timeline.from_seconds(
        0.001, hold=0.3, force=0.3, release=0.01, record_rate_hz=50, settle_window=0.05, force_max=0.5
    )

    def run(seed):
        laws = (CartesianComputedTorque(7, 500.0), CartesianComputedTorque(7, 500.0))
        return simulate_chain_episodes(
            scene,
            laws,
            scene.qpos(q[:1], poses[:1]),
            wrench[:1],
            timeline,
            settle_tol=1e-6,
            max_joint_speed=20.0,
            plants=[plant],
            noise_seeds=[np.random.SeedSequence(seed, spawn_key=(0,))],
        )

    a, b, c = run(1), run(1), run(2)
    assert _identical(a.episodes, b.episodes) == []
    assert not np.array_equal(a.episodes.trace_dev, c.episodes.trace_dev, equal_nan=True)
    share = [a.weld_torque_final[arm] - a.weld_torque_before[arm] for arm in range(2)]
    assert np.isfinite(share[0]).all() and not np.allclose(share[0], share[1], atol=1e-9)
