"""The contract every registered controller keeps, built-ins and installed plugins alike (see
``controllers/base.py``): it holds the robot still at q*, its torques are finite, of the right
shape and deterministic, its declared compliance is the one its law implies, and it runs a
campaign. Run over every entry of the ``force_deviation.controllers`` entry points, plus the
example plugin by its import path when it is not installed."""

from __future__ import annotations

import textwrap

import mujoco
import mujoco.batch
import numpy as np
import pandas as pd
import pytest

from controllers.registry import registered
from harness.campaign import store
from harness.campaign.runner import run_campaign
from harness.prediction.compliance import FORCE, POSE, WRENCH, numerical_compliance
from harness.prediction.exact import predict_exact
from harness.prediction.pinocchio_kinematics import PinocchioKinematics
from harness.robot.kinematics import KinematicsReader
from harness.robot.model import TCP_SITE
from harness.scenario.loader import load_scenario
from harness.scenario.model import ControllerSpec
from harness.simulation.episodes import simulate_episodes
from harness.simulation.lockstep import Status, Timeline
from tests.conftest import EXAMPLE_CLASS, ROOT, random_configurations

CONTRACT = [*registered(), *([] if "joint_impedance" in registered() else [EXAMPLE_CLASS])]
# The built-ins need their stiffness: the smoke scenario's gains. A plugin is built from its
# declared defaults.
SMOKE = {spec.name: spec for spec in load_scenario(ROOT / "scenarios" / "smoke.toml").controllers}
# Two configurations well inside the Panda's joint ranges: the "ready" pose, and one turned.
CONFIGURATIONS = [[0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785], [0.5, -0.3, 0.4, -1.9, 0.3, 1.9, -0.4]]


def spec_of(name: str, panda) -> ControllerSpec:
    """The controller ``name`` (a registered name or an import path) on the Panda."""
    if name in SMOKE:
        return SMOKE[name]
    path = registered().get(name, name)
    return ControllerSpec(name=name, gains=(), limits=panda.joint_limits(), class_path=path)


@pytest.fixture(scope="module")
def states(mj_model, rng_module):
    """Six commanded configurations, states near them (moving), and the MuJoCo kinematics
    there, read through a batch as the simulation reads them."""
    q_star = random_configurations(mj_model, rng_module, 6)
    q = q_star + rng_module.normal(scale=0.05, size=q_star.shape)
    v = rng_module.normal(scale=0.2, size=q_star.shape)
    return q_star, q, v


@pytest.fixture(scope="module")
def rng_module():
    return np.random.default_rng(20)


def _kinematics(mj_model, q: np.ndarray, v: np.ndarray):
    batch = mujoco.batch.Batch(mj_model, len(q), 1, persistent=True)
    reader = KinematicsReader(mj_model, batch, TCP_SITE)
    batch.bind("qpos")[:] = q
    batch.bind("qvel")[:] = v
    batch.forward(stage=mujoco.mjtStage.mjSTAGE_VEL)
    return reader.update()


@pytest.mark.parametrize("name", CONTRACT)
def test_torque_at_rest_holds_the_robot_at_q_star(name, panda, mj_model, states):
    """At q* and at rest the law's torque is gravity's, so the commanded configuration is an
    equilibrium: on Pinocchio's model τ(q*, 0) = g(q*) to 1e-9 N·m, and in MuJoCo the robot,
    left alone under the law, has not moved by a nanometre after half a second."""
    q_star = states[0]
    kin = PinocchioKinematics(panda).at_rest(q_star)
    controller = spec_of(name, panda).build()
    controller.reset(q_star, kin)
    tau = controller.torque(kin, q_star, np.zeros_like(q_star))
    np.testing.assert_allclose(tau, kin.gravity, rtol=0, atol=1e-9)
    timeline = Timeline.from_seconds(
        0.001, hold=0.2, force=0.3, release=0.05, record_rate_hz=50, settle_window=0.1
    )
    result = simulate_episodes(
        mj_model,
        spec_of(name, panda).build(),
        q_star,
        np.zeros((len(q_star), 3)),
        timeline,
        settle_tol=1e-9,
        max_joint_speed=20.0,
    )
    assert (result.status == Status.ok).all(), result.status
    assert np.abs(result.q_final - q_star).max() < 1e-9
    assert np.abs(result.dev_sim).max() < 1e-9


@pytest.mark.parametrize("name", CONTRACT)
def test_torques_are_finite_shaped_and_only_the_rows_asked(name, panda, mj_model, states):
    """Away from rest, moving: the torques are finite, (n, nv); a call for some rows computes
    those rows as the call for all does and leaves the others as they were."""
    q_star, q, v = states
    controller = spec_of(name, panda).build()
    controller.reset(q_star, _kinematics(mj_model, q_star, np.zeros_like(q_star)))
    kin = _kinematics(mj_model, q, v)
    full = np.array(controller.torque(kin, q, v))
    assert full.shape == q.shape and np.isfinite(full).all()
    before = np.array(controller.torque(kin, q_star, np.zeros_like(q)))
    ids = np.array([1, 4], dtype=np.int64)
    after = np.array(controller.torque(kin, q, v, ids))
    np.testing.assert_array_equal(after[ids], full[ids])
    others = np.setdiff1d(np.arange(len(q)), ids)
    np.testing.assert_array_equal(after[others], before[others])


@pytest.mark.parametrize("name", CONTRACT)
def test_torque_is_deterministic_and_keeps_no_state(name, panda, mj_model, states):
    """Two controllers built alike give the same torques bit for bit; and one controller gives
    state A's torques again after computing state B's (no state evolves between calls)."""
    q_star, q, v = states
    at_star = _kinematics(mj_model, q_star, np.zeros_like(q_star))
    a, b = spec_of(name, panda).build(), spec_of(name, panda).build()
    a.reset(q_star, at_star)
    b.reset(q_star, at_star)
    kin = _kinematics(mj_model, q, v)
    first = np.array(a.torque(kin, q, v))
    np.testing.assert_array_equal(np.array(b.torque(kin, q, v)), first)
    other = _kinematics(mj_model, q_star + 0.02, -v)
    a.torque(other, q_star + 0.02, -v)
    np.testing.assert_array_equal(np.array(a.torque(kin, q, v)), first)


@pytest.mark.parametrize("name", CONTRACT)
def test_declared_compliance_is_the_one_its_law_implies(name, panda, pin_dynamics, states):
    """Where the controller declares a compliance formula, it agrees with the one computed
    from its torque (the equilibrium's linearisation at q*) to 1e-6 relative, for a force, a
    wrench and the whole pose, whichever it declares."""
    q_star = states[0]
    controller = spec_of(name, panda).build()
    numerical = numerical_compliance(controller, pin_dynamics.kinematics, q_star)
    M, J = pin_dynamics.mass_and_jacobian(q_star)
    declared = {
        FORCE: (controller.compliance(M, J), numerical[:, :3, :3]),
        WRENCH: (controller.wrench_compliance(M, J), numerical[:, :3, :]),
        POSE: (controller.pose_compliance(M, J), numerical),
    }
    if all(formula is None for formula, _ in declared.values()):
        # No formula to compare with: the computed compliance is checked against the exact
        # equilibrium instead, the central difference of its solved rests under ±0.1 N along
        # each axis (second-order terms cancel; what is left is third order and the solver's
        # tolerance, far below 1e-6 of the deviation).
        f = 0.1
        forces = np.kron(np.eye(3), [[f], [-f]]).reshape(6, 3)
        rows = np.repeat(np.arange(len(q_star)), 6)
        exact = predict_exact(
            controller, pin_dynamics.kinematics, q_star[rows], np.tile(forces, (len(q_star), 1)), dt=None
        )
        assert exact.converged.all()
        dev = exact.dev_world.reshape(len(q_star), 3, 2, 3)  # [config, axis, sign, deviation]
        H_exact = ((dev[:, :, 0] - dev[:, :, 1]) / (2 * f)).transpose(0, 2, 1)
        scale = np.abs(H_exact).max(axis=(1, 2), keepdims=True)
        assert np.abs(numerical[:, :3, :3] - H_exact).max() / scale.min() < 1e-6
        return
    for load, (formula, computed) in declared.items():
        if formula is None:
            continue
        scale = np.abs(formula).max(axis=(1, 2), keepdims=True)
        assert np.abs(computed - formula).max() / scale.min() < 1e-6, load


@pytest.mark.parametrize("name", CONTRACT)
def test_runs_a_two_configuration_campaign(name, panda, tmp_path):
    """A campaign of two configurations and ±20 N along x: every episode settles ``ok``, the
    exact prediction finds the rest the simulation reaches (within the settling tolerance),
    and every prediction, online and a priori, linear and limit-aware, is filled in."""
    spec = spec_of(name, panda)
    gains = "\n".join(
        f"{key} = {str(list(value) if not isinstance(value, bool) else value).lower()}"
        for key, value in spec.gains
    )
    section = f'[controllers."{name}"]\n{gains}\n'
    if spec.class_path and name not in SMOKE:
        section = f'[controllers.plugin]\nclass = "{spec.class_path}"\n{gains}\n'
    text = textwrap.dedent(
        f"""
        name = "contract"
        seed = 3
        [sampling]
        configurations = {CONFIGURATIONS}
        [timing]
        dt = 0.001
        hold = 0.05
        force = 0.5
        force_max = 5.0
        release = 0.05
        record_rate_hz = 50.0
        [forces]
        magnitudes_n = [20.0, -20.0]
        axes = ["x"]
        [criteria]
        settle_tol = 1e-8
        """
    )
    path = tmp_path / "contract.toml"
    path.write_text(text + section)
    scenario = load_scenario(path)
    out = tmp_path / "out"
    summary = run_campaign(scenario, out, workers=1)
    episodes = store.read_episodes(out)
    assert (episodes["status"] == "ok").all(), episodes["status"].tolist()
    assert (episodes["pred_status"] == "ok").all()
    assert np.abs(episodes["err_exact"]).max() < 1e-6
    for column in ("dev_pred_online", "dev_pred_apriori", "dev_pred_exact", "dev_pred_limits"):
        assert np.isfinite(store.column_matrix(episodes, column)).all(), column
    traces = store.read_traces(out)
    assert isinstance(traces, pd.DataFrame) and np.isfinite(traces["dev_pred_x"]).any()
    (controller,) = summary["controllers"]
    assert summary["controllers"][controller]["kept_configs"] == 2
