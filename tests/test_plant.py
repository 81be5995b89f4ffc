"""The imperfect plant: each effect changes what it should and nothing else.

Episodes are simulated in lockstep on three well-conditioned Panda configurations, a force of
20 N along each axis; every test states the physical property it checks.
"""

from __future__ import annotations

import mujoco
import mujoco.batch
import numpy as np
import pytest

from controllers import CartesianComputedTorque, JointComputedTorque
from harness.prediction.dynamics import PinocchioDynamics
from harness.prediction.linear import predict_deviation
from harness.robot.kinematics import BatchKinematics, KinematicsReader
from harness.robot.model import TCP_SITE
from harness.robot.rigid_body import RigidBodyModel
from harness.scenario.plant import Plant
from harness.simulation.episodes import simulate_episodes
from harness.simulation.friction import GAZ2019_COULOMB_NM, coulomb_kernel, gaz2019_torque
from harness.simulation.lockstep import Status, Timeline
from harness.simulation.plant import plant_model
from harness.simulation.plant_loop import EpisodeNoise
from harness.simulation.settling import window_drift
from tests.conftest import random_configurations

READY = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])
CONFIGS = np.array([READY, [0.5, 0.2, -0.3, -1.8, 0.4, 2.0, -0.5], [-0.8, -0.3, 0.6, -2.2, -0.5, 1.4, 1.2]])
Q = np.repeat(CONFIGS, 3, axis=0)
F = np.tile(np.eye(3) * 20.0, (len(CONFIGS), 1))
# Hold 0.5 s, force 2 s and until still (12 s at most), release 0.1 s; traces at 50 Hz.
TIMELINE = Timeline.from_seconds(0.001, 0.5, 2.0, 0.1, 50, 0.1, force_max=12.0)
SHORT = Timeline.from_seconds(0.001, 0.05, 0.4, 0.05, 50, 0.1)


def _joint_ct(kp: float = 500.0) -> JointComputedTorque:
    return JointComputedTorque(7, [kp] * 7)


def _cartesian_ct() -> CartesianComputedTorque:
    return CartesianComputedTorque(7, [500.0] * 6, posture_kp=[100.0] * 7)


def _seeds(n: int, seed: int = 0) -> list[np.random.SeedSequence]:
    return [np.random.SeedSequence(seed, spawn_key=(2, i)) for i in range(n)]


def _run(model, controller, plant=None, q=Q, force=F, timeline=TIMELINE, settle_tol=1e-9, seeds=None):
    return simulate_episodes(
        model,
        controller,
        q,
        force,
        timeline,
        settle_tol=settle_tol,
        max_joint_speed=20.0,
        plant=plant,
        noise_seeds=seeds if seeds is not None else _seeds(len(q)),
    )


# The ideal plant's joint computed torque, settled to 0.1 nm over the window: the reference the
# effects' static deviations are compared with.
SETTLED = 1e-10


@pytest.fixture(scope="module")
def ideal_joint(mj_model):
    return _run(mj_model, _joint_ct(), settle_tol=SETTLED)


def test_an_ideal_plant_section_runs_the_ideal_loop_bit_for_bit(mj_model):
    """A plant with every key at its default, or with dry friction scaled to zero, is the
    ideal plant: the episodes are bit-identical to those without a plant."""
    base = _run(mj_model, _cartesian_ct(), None, timeline=SHORT)
    for plant in (Plant(), Plant(friction="coulomb", coulomb_nm=0.3, friction_scale=0.0)):
        again = _run(mj_model, _cartesian_ct(), plant, timeline=SHORT)
        for name in ("status", "q_final", "dev_sim", "trace_dev", "trace_q", "settle_spread"):
            np.testing.assert_array_equal(getattr(again, name), getattr(base, name), err_msg=name)


def test_the_controllers_own_model_equals_mujocos(mj_model, rng):
    """The rigid-body model the controller evaluates at its measurements gives MuJoCo's tool
    pose, Jacobian, twist, J̇q̇, mass matrix (armature included) and bias h + g to round-off."""
    model = mj_model.__copy__()
    model.dof_armature[:] = 0.1
    q = random_configurations(model, rng, 16, margin=0.0)
    v = rng.normal(size=q.shape)
    batch = mujoco.batch.Batch(model, len(q), 1, persistent=True)
    reader = KinematicsReader(model, batch, TCP_SITE)
    batch.bind("qpos")[:] = q
    batch.bind("qvel")[:] = v
    batch.forward(stage=mujoco.mjtStage.mjSTAGE_VEL)
    expected = reader.update()
    ours = BatchKinematics.zeros(len(q), 7)
    RigidBodyModel.from_mujoco(model, TCP_SITE).evaluate(q, v, ours, np.arange(len(q)))
    for name in ("p_world_tcp", "R_world_tcp", "J_world_tcp", "twist", "Jdot_qdot", "M", "bias"):
        np.testing.assert_allclose(getattr(ours, name), getattr(expected, name), atol=1e-12, err_msg=name)
    batch.bind("qvel")[:] = 0.0
    batch.forward(stage=mujoco.mjtStage.mjSTAGE_VEL)
    np.testing.assert_allclose(ours.gravity, reader.update().gravity, atol=1e-12)


@pytest.mark.parametrize(
    ("plant", "atol"),
    [
        # Slower transients: the settled state is within the settling criterion's reach of the
        # rest, about settle_tol · τ / window for a mode of time constant τ (measured 2.0 nm
        # at settle_tol 1e-9, 0.20 nm at 1e-10: proportional). Armature the controller does
        # not know leaves the wrist's modes underdamped and slow (measured 22 nm, 2.0 nm).
        (Plant(friction="coulomb", viscous_nms=0.5), 2e-9),
        (Plant(armature=0.1), 2e-8),
        # The same rest reached the same way at rest: measured 1.8e-13, 3.3e-14, 2.8e-14 m.
        (Plant(velocity_filter_hz=100.0), 2e-12),
        (Plant(control_delay_steps=2), 2e-12),
        (Plant(physics_substeps=3), 2e-12),
    ],
    ids=["viscous", "armature", "velocity-filter", "delay", "substeps"],
)
def test_effects_without_a_static_torque_leave_the_static_deviation_unchanged(
    mj_model, ideal_joint, plant, atol
):
    """Viscous damping, rotor inertia the controller does not know, a velocity filter, a delay
    and finer integration act only while the robot moves: at rest the torques balance as in
    the ideal plant, so the settled deviation is the same, to what settling leaves (0.1 nm
    over 0.1 s here) for the effects that slow the transients, to round-off for the others.
    Tolerances: ten times the largest difference measured (12/2026)."""
    result = _run(mj_model, _joint_ct(), plant, settle_tol=SETTLED)
    assert (result.status == Status.ok).all()
    np.testing.assert_allclose(result.dev_sim, ideal_joint.dev_sim, rtol=0, atol=atol)


def test_coulomb_friction_shrinks_the_deviation_within_the_stiction_bound(
    mj_model, pin_dynamics, ideal_joint
):
    """Dry friction τ_f (|τ_f,i| ≤ τ_c,i) opposes the motion: the robot stops short of the
    frictionless equilibrium, every deviation shrinks, and the joints stop where
    M kp (q − q*) − Jᵀ f, the friction the equilibrium needs (joint stiffness M kp times the
    joint deviation, less the force's torques), is within ±τ_c. Stuck, the robot is still: the
    tool does not creep."""
    tau_c = np.array(GAZ2019_COULOMB_NM) * 4.0
    plant = Plant(friction="coulomb", coulomb_nm=tuple(tau_c))
    result = _run(mj_model, _joint_ct(), plant)
    assert (result.status == Status.ok).all()
    assert (np.linalg.norm(result.dev_sim, axis=1) < np.linalg.norm(ideal_joint.dev_sim, axis=1)).all()
    M, J = pin_dynamics.mass_and_jacobian(result.q_final)
    stiffness_torque = np.matmul(M, (result.q_final - Q)[:, :, None])[:, :, 0] * 500.0
    friction = stiffness_torque - np.matmul(J[:, :3].transpose(0, 2, 1), F[:, :, None])[:, :, 0]
    assert (np.abs(friction) <= tau_c * (1 + 1e-6) + 1e-9).all()
    assert (np.abs(friction).max(axis=1) > 0.5 * tau_c.min()).all()  # friction does hold them
    assert result.settle_spread.max() < 1e-12  # stuck means still
    shift = np.linalg.norm(ideal_joint.dev_sim - result.dev_sim, axis=1)
    assert shift.min() > 1e-4  # a fraction of a millimetre at least, at four times f_c


def test_the_friction_solver_predicts_mujocos_next_step(mj_model, rng):
    """The dry friction the solver returns, applied with the other torques, gives MuJoCo's
    next state Coulomb's law joint by joint: joints found sticking have zero velocity (to
    round-off), sliding ones receive −τ_c sign(q̇⁺)."""
    n = 64
    model = plant_model(mj_model, Plant(friction="coulomb", viscous_nms=0.2, armature=0.05))
    batch = mujoco.batch.Batch(model, n, 1, persistent=True)
    qpos, qvel, qfrc = batch.bind("qpos"), batch.bind("qvel"), batch.bind("qfrc_applied")
    qM, bias = batch.bind("M"), batch.bind("qfrc_bias")
    qpos[:] = random_configurations(model, rng, n)
    qvel[:] = rng.normal(scale=0.05, size=(n, 7)) * (rng.random((n, 7)) < 0.5)
    batch.forward(stage=mujoco.mjtStage.mjSTAGE_VEL)
    tau = bias + rng.normal(scale=0.5, size=(n, 7))  # gravity compensated, give or take
    c = np.full(7, 0.3)
    out, sweeps = np.zeros((n, 7)), np.zeros(n, dtype=np.int64)
    rows = np.repeat(np.arange(7), model.M_rownnz)
    coulomb_kernel(7)(
        np.arange(n), qM, rows, model.M_colind.copy(), bias, qvel, tau, c, model.dof_damping.copy(),
        model.opt.timestep, out, sweeps,
    )  # fmt: skip
    assert (sweeps >= 0).all()  # every problem polished to the exact solution
    qfrc[:] = tau + out
    batch.step(stage=mujoco.mjtStage.mjSTAGE_VEL)
    stuck = np.abs(out) < c * (1 - 1e-9)
    assert stuck.any() and (~stuck).any()
    assert np.abs(qvel[stuck]).max() < 1e-12
    np.testing.assert_allclose(out[~stuck], -c[0] * np.sign(qvel[~stuck]), rtol=1e-9)


def test_the_sigmoid_friction_is_zero_at_rest_and_leaves_statics(mj_model, ideal_joint):
    """Gaz et al.'s sigmoid gives no torque at rest (no stiction) and opposes motion both ways,
    so the robot settles where the ideal plant does; its slope at rest (up to 2.2 N·m·s/rad)
    over-damps the light wrist joints, which creep in slowly (10 s allowed, 10 nm over 0.1 s)."""
    np.testing.assert_array_equal(gaz2019_torque(np.zeros(7)), np.zeros(7))
    assert (gaz2019_torque(np.full(7, 0.5)) > 0).all() and (gaz2019_torque(np.full(7, -0.5)) < 0).all()
    timeline = Timeline.from_seconds(0.001, 0.5, 2.0, 0.1, 50, 0.1, force_max=10.0)
    result = _run(mj_model, _joint_ct(), Plant(friction="gaz2019"), timeline=timeline, settle_tol=1e-8)
    assert (result.status == Status.ok).all()
    assert np.nanmax(result.force_s) > 2.5  # slower to settle than the ideal plant
    np.testing.assert_allclose(result.dev_sim, ideal_joint.dev_sim, atol=1e-6)


def test_an_unknown_payload_shifts_the_rest_pose_but_not_the_step_beyond_H(mj_model, pin_dynamics):
    """A payload the controller does not compensate weighs on the tool like a force w = m g: the
    robot sags to the rest pose H(q₀) w before the step, and the step's deviation is then
    H(q_f)(f + w) − H(q₀) w: what H predicts, the payload's sag changing with the configuration
    included, to nanometres."""
    controller = _cartesian_ct()
    plant = Plant(payload_kg=1.0)
    # A 2 s hold: the null-space posture (100 1/s²) takes its time to settle under the sag.
    timeline = Timeline.from_seconds(0.001, 2.0, 2.0, 0.1, 50, 0.1, force_max=6.0)
    result = _run(mj_model, controller, plant, timeline=timeline)
    assert (result.status == Status.ok).all()
    w = np.tile([0.0, 0.0, -9.81], (len(Q), 1)) * 1.0
    before = timeline.force_on // timeline.record_every
    q0 = result.trace_q[:, before]
    sag = -result.trace_dev[:, 0]  # the tool at q* (t = 0) seen from the rest pose
    np.testing.assert_allclose(sag, predict_deviation(controller, pin_dynamics, q0, w), atol=2e-8)
    assert np.linalg.norm(sag, axis=1).min() > 1e-3  # millimetres of sag
    expected = predict_deviation(controller, pin_dynamics, result.q_final, F + w) - predict_deviation(
        controller, pin_dynamics, q0, w
    )
    np.testing.assert_allclose(result.dev_sim, expected, atol=5e-8)


def test_a_known_armature_is_in_the_prediction(mj_model, panda):
    """Rotor inertia the controller's model includes changes its compliance J M⁻¹ Jᵀ; the
    predictor with the same armature matches the settled deviation to nanometres, the URDF's
    model does not."""
    controller = _cartesian_ct()
    result = _run(mj_model, controller, Plant(armature=0.1, armature_known=True))
    assert (result.status == Status.ok).all()
    with_armature = PinocchioDynamics(panda, np.full(7, 0.1))
    online = predict_deviation(controller, with_armature, result.q_final, F)
    assert np.abs(online - result.dev_sim).max() < 1e-8
    nominal = predict_deviation(controller, PinocchioDynamics(panda), result.q_final, F)
    assert np.abs(nominal - result.dev_sim).max() > 1e-3


def _overshoot(result, timeline) -> np.ndarray:
    """The step response's overshoot along x, max ε_x(t) / static ε_x − 1, per episode."""
    return result.trace_dev[:, timeline.sample_force_on, 0].max(axis=1) / result.dev_sim[:, 0] - 1.0


def test_delay_or_a_low_velocity_filter_destabilise_high_gains_first(mj_model):
    """Delay and filtering add phase lag ω τ to the loop, so they erode a stiff loop's margin
    (kp 2·10⁴ 1/s², ω ≈ 140 rad/s) before a soft one's (kp 500, ω ≈ 22 rad/s). A 5-step delay
    makes the stiff loop diverge while the soft one holds. A 10 Hz filter on the velocity the
    damping reads leaves the soft loop without overshoot and takes most of the stiff one's
    damping (damping ratio 1 → 0.08 in the linear model: it overshoots). Without them, neither
    overshoots."""
    q, f = CONFIGS, np.tile([20.0, 0.0, 0.0], (3, 1))
    timeline = Timeline.from_seconds(0.001, 0.01, 0.8, 0.01, 1000, 0.1)  # traces at every step

    def run(kp: float, plant: Plant | None):
        return _run(mj_model, _joint_ct(kp), plant, q, f, timeline, settle_tol=1e-3)

    for kp in (500.0, 2e4):
        ideal = run(kp, None)
        assert (ideal.status == Status.ok).all() and (_overshoot(ideal, timeline) < 0.01).all()
    delay = Plant(control_delay_steps=5)
    assert (run(500.0, delay).status == Status.ok).all()
    assert (run(2e4, delay).status == Status.unstable).all()
    low_pass = Plant(velocity_filter_hz=10.0)
    soft, stiff = run(500.0, low_pass), run(2e4, low_pass)
    assert (_overshoot(soft, timeline) < 0.02).all()
    assert (_overshoot(stiff, timeline) > 0.1).all()


def test_the_same_seed_gives_the_same_noise_whatever_the_batch(mj_model):
    """Noise is drawn per episode from its own seed: the same seeds give identical episodes,
    an episode's noise does not depend on which others share its batch, and other seeds give
    other noise."""
    noise = [EpisodeNoise(_seeds(3), np.full(7, 1e-3), np.full(7, 0.1)) for _ in range(2)]
    for step in (0, 1, 260):
        for a, b in zip(noise[0].at(step), noise[1].at(step), strict=True):
            np.testing.assert_array_equal(a, b)
    plant = Plant(torque_noise_nm=0.05, joint_noise_rad=1e-5)
    seeds = _seeds(4, seed=11)
    q, f = Q[:4], F[:4]
    first = _run(mj_model, _cartesian_ct(), plant, q, f, SHORT, 1e-3, seeds)
    again = _run(mj_model, _cartesian_ct(), plant, q, f, SHORT, 1e-3, seeds)
    alone = _run(mj_model, _cartesian_ct(), plant, q[1:3], f[1:3], SHORT, 1e-3, seeds[1:3])
    other = _run(mj_model, _cartesian_ct(), plant, q, f, SHORT, 1e-3, _seeds(4, seed=12))
    np.testing.assert_array_equal(first.trace_dev, again.trace_dev)
    np.testing.assert_array_equal(first.trace_dev[1:3], alone.trace_dev)
    assert np.abs(first.trace_dev - other.trace_dev)[:, 1:].min(axis=(1, 2)).max() > 0


def test_under_noise_settled_means_not_moving_and_statics_are_window_means(mj_model, ideal_joint):
    """With torque noise the tool jitters by far more than the tolerance, yet the episodes
    settle (their least-squares drift is within the tolerance plus three standard errors), and
    the static deviation, the mean over the settle window from the mean rest pose, is the ideal
    one to within the jitter: a few times the window's spread, the rest pose's window and the
    static one each carrying theirs, and the loop's correlation time (about 0.05 s) not much
    shorter than the windows."""
    result = _run(mj_model, _joint_ct(), Plant(torque_noise_nm=0.02), settle_tol=1e-7)
    assert (result.status == Status.ok).all()
    assert (result.settle_spread > 1e-6).all()  # noisy, yet settled
    error = np.linalg.norm(result.dev_sim - ideal_joint.dev_sim, axis=1)
    assert (error < 3.0 * result.settle_spread).all()


def test_the_window_drift_sees_a_ramp_and_not_noise(rng):
    """A ramp over the window reads as its displacement with no error; white noise reads as a
    drift within three of its standard errors almost always."""
    w = 101
    age = np.arange(w)
    ramp = np.zeros((1, w, 3))
    ramp[0, :, 0] = -age * 1e-9  # 1 nm per step, the newest sample the largest
    drift, se = window_drift(ramp, age)
    np.testing.assert_allclose(drift, [100e-9], rtol=1e-9)
    assert se[0] < 1e-15
    noise = rng.normal(scale=1e-6, size=(400, w, 3))
    drift, se = window_drift(noise, age)
    assert np.mean(drift <= 3 * se) > 0.95


def test_a_move_is_tracked_to_the_configuration(mj_model):
    """The minimum-jerk reference is consistent: its tool twist and acceleration are the time
    derivatives of its tool position, ẋ* = J q̇*, ẍ* = J q̈* + J̇ q̇*. Tracking it from the
    middle of the joint ranges, the robot is at its configuration when the hold ends."""
    from harness.simulation.trajectory import JointMove

    start = np.tile((mj_model.jnt_range[:, 0] + mj_model.jnt_range[:, 1]) / 2.0, (len(CONFIGS), 1))
    model = RigidBodyModel.from_mujoco(mj_model, TCP_SITE)
    move = JointMove.between(start, CONFIGS, 2.0, model)
    ids, h = np.arange(len(CONFIGS)), 1e-5
    samples = []
    for t in (0.7 - h, 0.7, 0.7 + h):
        move._done = False
        move.update(t, ids)
        samples.append({k: getattr(move.reference, k).copy() for k in ("p_world", "twist", "acc")})
    np.testing.assert_allclose(
        samples[1]["twist"][:, :3], (samples[2]["p_world"] - samples[0]["p_world"]) / (2 * h), atol=1e-8
    )
    np.testing.assert_allclose(
        samples[1]["acc"], (samples[2]["twist"] - samples[0]["twist"]) / (2 * h), atol=1e-6
    )
    timeline = Timeline.from_seconds(0.001, 1.0, 0.2, 0.05, 50, 0.1, move=2.0)
    result = simulate_episodes(
        mj_model, _cartesian_ct(), CONFIGS, np.zeros((3, 3)), timeline, settle_tol=1e-6, max_joint_speed=20.0,
        start=start,
    )  # fmt: skip
    assert (result.status == Status.ok).all()
    np.testing.assert_allclose(result.trace_q[:, 0], start)
    np.testing.assert_allclose(
        result.trace_q[:, timeline.force_on // timeline.record_every], CONFIGS, atol=1e-5
    )
