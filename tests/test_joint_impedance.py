"""The example plugin, ``examples/joint_impedance/`` (the Franka examples' joint impedance), through
the whole harness: its physics (the exact rest K (q − q*) = J(q)ᵀ f, the compliance J K⁻¹ Jᵀ,
the gravity stiffness with g(q*) compensated), its campaign on spawned workers and on Dask,
``deviation-polytope`` with the numerical gain search, and the bad ``class`` values a scenario
can hold. The plugin is found by its import path whether or not it is installed."""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys
import textwrap
from typing import Any

import numpy as np
import pandas as pd
import pinocchio
import pytest
from joint_impedance import FRANKA_DAMPING, FRANKA_STIFFNESS, JointImpedance
from scipy.optimize import root

from controllers import Controller
from controllers.registry import import_path
from harness.campaign import store
from harness.campaign.runner import run_campaign
from harness.cli.campaign import run_campaign_main
from harness.cli.polytope import main as polytope_main
from harness.numerics.box import Box
from harness.prediction.compliance import numerical_compliance
from harness.prediction.exact import predict_exact
from harness.prediction.gains import gains_for_tolerance, joint_gains
from harness.scenario.loader import load_scenario
from tests.conftest import EXAMPLE_CLASS, EXAMPLE_DIR, ROOT, assert_same_dataset, random_configurations

READY = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]
SCENARIO = f"""
name = "joint-impedance-tiny"
seed = 5
[sampling]
configurations = [{READY}, [0.5, -0.3, 0.4, -1.9, 0.3, 1.9, -0.4]]
[timing]
dt = 0.001
hold = 0.05
force = 0.5
force_max = 5.0
release = 0.05
record_rate_hz = 50.0
[forces]
magnitudes_n = [20.0]
axes = ["y"]
[criteria]
settle_tol = 1e-8
[controllers.plugin]
class = "{EXAMPLE_CLASS}"
"""


def test_the_example_is_the_franka_examples_joint_impedance():
    """Importable as joint_impedance:JointImpedance, its gains the Franka examples' defaults,
    its module under 60 lines (the tutorial shows it whole)."""
    controller = JointImpedance(7)
    assert import_path(JointImpedance) == EXAMPLE_CLASS
    assert controller.resolved_gains() == {
        "stiffness": list(FRANKA_STIFFNESS),
        "damping": list(FRANKA_DAMPING),
        "gravity_at_target": False,
    }
    assert FRANKA_STIFFNESS == (600.0, 600.0, 600.0, 600.0, 250.0, 150.0, 50.0)
    assert FRANKA_DAMPING == (30.0, 30.0, 30.0, 30.0, 10.0, 10.0, 5.0)
    assert len((EXAMPLE_DIR / "joint_impedance.py").read_text().splitlines()) < 60


def test_exact_rest_solves_the_joint_spring_equation(pin_dynamics, mj_model, rng):
    """With gravity compensated at the measured q the rest under a tool force f solves
    K (q − q*) = J_p(q)ᵀ f exactly: the harness's exact predictor (Newton on the law's own
    torque) and a direct solve of that equation (scipy's root, Jacobians from Pinocchio's
    computeFrameJacobian) agree to 1e-10 rad; the linear rest q* + K⁻¹ J_p(q*)ᵀ f misses it by
    the change of J over the deviation, a few per cent of the joints' travel under 20 N."""
    controller = JointImpedance(7)
    K = np.diag(controller.stiffness)
    q_star = random_configurations(mj_model, rng, 4)
    force = 20.0 * rng.normal(size=(4, 3)) / np.sqrt(3.0)
    exact = predict_exact(controller, pin_dynamics.kinematics, q_star, force, dt=0.001)
    assert exact.converged.all() and exact.stable.all()
    for i in range(len(q_star)):

        def spring(q: np.ndarray, i: int = i) -> np.ndarray:
            J = pin_dynamics.mass_and_jacobian(q[None])[1][0, :3]
            return K @ (q - q_star[i]) - J.T @ force[i]

        direct = root(spring, q_star[i], tol=1e-13)
        assert np.abs(spring(direct.x)).max() < 1e-9  # [N·m]
        np.testing.assert_allclose(exact.q[i], direct.x, rtol=0, atol=1e-10)
        J_star = pin_dynamics.mass_and_jacobian(q_star[i : i + 1])[1][0, :3]
        linear = q_star[i] + np.linalg.solve(K, J_star.T @ force[i])
        travel = np.abs(direct.x - q_star[i]).max()
        assert 1e-3 * travel < np.abs(linear - direct.x).max() < 0.1 * travel


def test_compliance_is_J_K_inverse_J_transpose(pin_dynamics, mj_model, rng):
    """The compliance the harness computes from the law is J_p K⁻¹ J_pᵀ (position block) to
    1e-9 relative: gravity compensated at the measured q adds no stiffness."""
    q = random_configurations(mj_model, rng, 8)
    controller = JointImpedance(7)
    _, J = pin_dynamics.mass_and_jacobian(q)
    expected = J[:, :3] @ np.linalg.solve(np.diag(controller.stiffness), J[:, :3].transpose(0, 2, 1))
    computed = numerical_compliance(controller, pin_dynamics.kinematics, q)[:, :3, :3]
    assert np.abs(computed - expected).max() / np.abs(expected).max() < 1e-9


def test_gravity_at_q_star_brings_in_the_gravity_stiffness(panda, pin_dynamics, mj_model, rng):
    """Compensating g(q*) instead leaves g(q*) − g(q) in the loop: the stiffness becomes
    K + ∂g/∂q (∂g/∂q from Pinocchio's computeGeneralizedGravityDerivatives), which the
    computed compliance matches to 1e-9, and which moves it by 0.1 % or more from J K⁻¹ Jᵀ."""
    q = random_configurations(mj_model, rng, 8)
    controller = JointImpedance(7, gravity_at_target=True)
    _, J = pin_dynamics.mass_and_jacobian(q)
    data = panda.pin_model.createData()
    dg = np.array(
        [
            pinocchio.computeGeneralizedGravityDerivatives(panda.pin_model, data, qi)
            for qi in panda.pin_configuration(q)
        ]
    )
    K = np.diag(controller.stiffness)
    Jp, JpT = J[:, :3], J[:, :3].transpose(0, 2, 1)
    expected = Jp @ np.linalg.solve(K + dg, JpT)
    computed = numerical_compliance(controller, pin_dynamics.kinematics, q)[:, :3, :3]
    assert np.abs(computed - expected).max() / np.abs(expected).max() < 1e-9
    without = Jp @ np.linalg.solve(K, JpT)
    change = np.abs(computed - without).max(axis=(1, 2)) / np.abs(without).max(axis=(1, 2))
    print(f"gravity stiffness changes the compliance by {change.min():.2%} to {change.max():.2%}")
    assert (change > 1e-3).all()


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The tiny plugin scenario on one worker, one configuration per shard."""
    root = tmp_path_factory.mktemp("plugin")
    path = root / "scenario.toml"
    path.write_text(textwrap.dedent(SCENARIO))
    out = root / "one"
    run_campaign(load_scenario(path), out, workers=1, shard_configs=1)
    return path, out


def test_the_plugin_runs_on_spawned_workers_and_on_dask(reference, tmp_path):
    """Workers build the plugin from its import path: two spawned processes, and a two-worker
    Dask LocalCluster, write exactly the dataset of the in-process run."""
    path, one = reference
    episodes = store.read_episodes(one)
    assert (episodes["status"] == "ok").all() and (episodes["pred_status"] == "ok").all()
    manifest = store.read_json(one / store.MANIFEST)
    assert manifest["scenario"]["controllers"]["plugin"]["class"] == EXAMPLE_CLASS
    spawned = tmp_path / "spawned"
    run_campaign(load_scenario(path), spawned, workers=2, shard_configs=1)
    assert_same_dataset(one, spawned)
    dask = tmp_path / "dask"
    run_campaign(load_scenario(path), dask, executor="dask", workers=2, shard_configs=1)
    assert_same_dataset(one, dask)


def test_deviation_polytope_tunes_the_plugin_by_the_generic_search(reference, capsys):
    """``deviation-polytope`` on the plugin: the gains for ±5 mm under ±20 N put the polytope's
    farthest vertex on the tolerance (1e-9), joint 7 (it turns about the tool axis) keeps its
    stiffness, the exact vertex deviations stay within the tolerance but for second order,
    and the numerical search finds the minimum of the problem's convex form H = Σ J_j J_jᵀ / k_j
    (solved there as joint_ct's is) to 1e-5. With a torque box, the polytope is that of the
    computed 3 × 6 compliance J_p K⁻¹ Jᵀ, and eq. 20's admissible forces exist."""
    path, _ = reference
    q = ",".join(str(v) for v in READY)
    argv = ["--scenario", str(path), "--controller", "plugin", "--q", q, "--force-box", "20,20,20"]
    status = polytope_main([*argv, "--tolerance", "0.005,0.005,0.005", "--exact", "--json"])
    out, err = capsys.readouterr()
    assert status == 0, err
    doc = json.loads(out)
    assert doc["held"] == [6] and doc["gains"][6] == FRANKA_STIFFNESS[6]
    predicted = np.array(doc["vertex_deviations"]["predicted"])
    assert np.abs(predicted).max() == pytest.approx(0.005, rel=1e-9)
    exact = np.array(doc["vertex_deviations"]["exact"])
    assert np.abs(exact).max() < 0.005 * 1.05
    from harness.prediction.dynamics import PinocchioDynamics
    from harness.robot.model import load_robot

    dynamics = PinocchioDynamics(load_robot())
    J = dynamics.mass_and_jacobian(np.array([READY]))[1][0, :3]
    G = np.einsum("ij,mj->jim", J, J)  # J_j J_jᵀ, rank one
    box, tolerance = Box.symmetric([20.0] * 3), Box.symmetric([0.005] * 3)
    k, _ = joint_gains(G, box, tolerance)
    np.testing.assert_allclose(doc["gains"][:6], k[:6], rtol=1e-5)
    # A wrench box and eq. 20 on the computed 3 × 6 compliance: J_p K⁻¹ Jᵀ.
    status = polytope_main([*argv, "--torque-box", "1,1,1", "--max-deviation", "0.01,0.01,0.01", "--json"])
    out, err = capsys.readouterr()
    assert status == 0, err
    wrench = json.loads(out)
    J6 = dynamics.mass_and_jacobian(np.array([READY]))[1][0]
    H6 = J @ np.linalg.solve(np.diag(FRANKA_STIFFNESS), J6.T)
    vertices = Box.symmetric([20.0, 20.0, 20.0, 1.0, 1.0, 1.0]).vertices()
    reach = np.abs(vertices @ H6.T).max(axis=0)
    np.testing.assert_allclose(np.abs(wrench["vertices"]).max(axis=0), reach, rtol=1e-8)
    assert len(wrench["admissible_force_vertices"]) >= 8 and min(wrench["max_admissible_force"]) > 0


def test_generic_search_reproduces_the_closed_forms(pin_dynamics):
    """With their ``stiffness_parts`` hidden, the built-ins go through the numerical search:
    it finds cartesian_ct's and jacobian_transpose's closed forms and joint_ct's convex
    minimum to 1e-5."""
    from controllers import CONTROLLERS

    q = np.array(READY)
    box, tolerance = Box.symmetric([20.0] * 3), Box.symmetric([0.002] * 3)
    gains: dict[str, dict[str, Any]] = {
        "joint_ct": {"kp": 500.0},
        "cartesian_ct": {"kp": 500.0, "posture_kp": 100.0},
        "jacobian_transpose": {"kp": [2000.0] * 3 + [200.0] * 3},
    }
    for name, given in gains.items():
        cls = CONTROLLERS[name]
        hidden: type[Controller] = type(
            "Hidden", (cls,), {"stiffness_parts": lambda self, M, J, wrench: None}
        )

        def make(values: Any, c: type[Controller] = cls) -> Controller:
            return c(7, **values)

        def make_hidden(values: Any, c: type[Controller] = hidden) -> Controller:
            return c(7, **values)

        closed = gains_for_tolerance(make, given, pin_dynamics, q, box, tolerance)
        searched = gains_for_tolerance(make_hidden, given, pin_dynamics, q, box, tolerance)
        assert searched.held == closed.held, name
        np.testing.assert_allclose(searched.kp, closed.kp, rtol=1e-5, err_msg=name)


BAD_CLASS = {
    "a module that does not import": ("no_such_module:Controller", "cannot import module 'no_such_module'"),
    "a missing attribute": (
        "joint_impedance:JointImpedence",
        "has no attribute 'JointImpedence'; its controller classes: JointImpedance",
    ),
    "not a Controller": ("collections:OrderedDict", "is not a subclass of controllers.Controller"),
    "not a class": ("math:pi", "is a float, not a class"),
    "an abstract Controller": ("controllers.base:Controller", "is abstract: it does not define torque"),
    "not an import path": ("JointImpedance", "unknown controller 'JointImpedance'"),
    "a module that fails": ("broken_plugin:Anything", "importing module 'broken_plugin'"),
}


@pytest.mark.parametrize("case", BAD_CLASS, ids=list(BAD_CLASS))
def test_a_bad_class_is_one_line_and_exit_2(case, tmp_path, capsys, monkeypatch):
    """``run-campaign`` on a scenario whose ``class`` cannot give a controller prints one line
    naming the file, the key and what went wrong, and exits with status 2."""
    value, message = BAD_CLASS[case]
    (tmp_path / "broken_plugin.py").write_text("raise RuntimeError('this plugin is broken')\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    path = tmp_path / "bad.toml"
    path.write_text(textwrap.dedent(SCENARIO).replace(f'class = "{EXAMPLE_CLASS}"', f'class = "{value}"'))
    status = run_campaign_main([str(path), "--out", str(tmp_path / "out"), "--workers", "1"])
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if not line.startswith("campaign ")]
    assert status == 2
    assert len(lines) == 1 and message in lines[0], err
    assert str(path) in lines[0] and "'controllers.plugin.class'" in lines[0]


@pytest.mark.parametrize(
    ("extra", "key", "message"),
    [
        ("stifness = 600.0", "controllers.plugin.stifness", "allowed here: class, stiffness, damping"),
        ("gravity_at_target = 1", "controllers.plugin.gravity_at_target", "must be true or false"),
        ("stiffness = [600.0, 600.0]", "controllers.plugin.stiffness", "list of 7 numbers"),
        ("stiffness = 0.0", "controllers.plugin.stiffness", "> 0"),
        ("class = 3", "controllers.plugin.class", "must be a string"),
    ],
)
def test_bad_plugin_gains_name_the_key(tmp_path, extra, key, message):
    """A plugin's table is checked against its declared gains and flags like a built-in's."""
    text = textwrap.dedent(SCENARIO)
    if extra.startswith("class"):
        text = text.replace(f'class = "{EXAMPLE_CLASS}"', extra)
    else:
        text += extra + "\n"
    path = tmp_path / "bad.toml"
    path.write_text(text)
    from harness.errors import ScenarioError

    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    assert f"'{key}'" in str(info.value) and message in str(info.value)


def test_one_class_twice_under_two_names(reference, tmp_path):
    """One class under two names with different gains, and a third time named by its import
    path: three controllers, each recorded with its class and gains, so the digest tells them
    apart."""
    path, _ = reference
    text = path.read_text() + textwrap.dedent(
        f"""
        [controllers.stiff]
        class = "{EXAMPLE_CLASS}"
        stiffness = 2000.0
        gravity_at_target = true
        """
    )
    text += f'[controllers."{EXAMPLE_CLASS}"]\ndamping = 20.0\n'
    other = tmp_path / "twice.toml"
    other.write_text(text)
    scenario = load_scenario(other)
    soft, stiff, by_path = (dataclasses.asdict(c) for c in scenario.controllers)
    assert soft["class_path"] == stiff["class_path"] == by_path["class_path"] == EXAMPLE_CLASS
    assert by_path["name"] == EXAMPLE_CLASS
    record = scenario.resolved()["controllers"]
    assert record["stiff"]["stiffness"] == [2000.0] * 7 and record["stiff"]["gravity_at_target"] is True
    assert record["plugin"]["stiffness"] == list(FRANKA_STIFFNESS)
    assert scenario.digest() != load_scenario(path).digest()


def test_step_cost_times_a_plugin_by_its_import_path():
    """``benchmarks/step_cost.py --controller package.module:Class`` times the plugin (with its
    default gains) against the bare step."""
    command = [
        sys.executable, "benchmarks/step_cost.py", "--nsim", "4", "--steps", "30", "--repeat", "1",
        "--naive-episodes", "1", "--controller", EXAMPLE_CLASS,
    ]  # fmt: skip
    env = {**os.environ, "PYTHONPATH": str(EXAMPLE_DIR)}  # importable whether installed or not
    result = subprocess.run(
        command, cwd=ROOT, capture_output=True, text=True, check=True, timeout=120, env=env
    )
    figures = json.loads(result.stdout)
    assert set(figures["controlled_us_per_env_step"]) == {EXAMPLE_CLASS}
    assert figures["ratio_controlled_over_bare"][EXAMPLE_CLASS] > 0
    assert figures["ratio_naive_over_controlled"] is None


def test_limits_polytopes_and_report_work_for_the_plugin(tmp_path):
    """A plugin campaign with joint stops and a force box: a 40 N push along −x bends the elbow,
    15 mrad below its upper limit, onto its stop; the limit-aware predictions (the plugin's own
    law with the elbow locked) lock that joint and find the simulated deviation to 0.1 µm;
    ``polytopes.parquet`` holds the plugin's polytopes from its computed compliance (the
    simulated vertex deviations within 15 % of the polytope's size of its vertices, online and a
    priori: second order in the deviation, the elbow's stop included), and the report renders
    its limits section."""
    from harness.analysis.report import load_campaign, render_report

    text = textwrap.dedent(SCENARIO).replace(
        "configurations = [", "configurations = [[0.3, -0.4, 0.2, -0.085, 0.1, 1.6, 0.8], "
    )
    text = text.replace(
        'magnitudes_n = [20.0]\naxes = ["y"]',
        'magnitudes_n = [-40.0]\naxes = ["x"]\nbox_n = [20.0, 20.0, 20.0]',
    )
    text += '[plant]\njoint_limits = "stop"\n'
    path = tmp_path / "limits.toml"
    path.write_text(text)
    out = tmp_path / "out"
    summary = run_campaign(load_scenario(path), out, workers=1)
    episodes = store.read_episodes(out)
    down = episodes[(episodes["axis"] == "x") & (episodes["config_id"] == 0)].iloc[0]
    assert down["status"] == "ok"
    np.testing.assert_array_equal(down["limit_active"], [False, False, False, True, False, False, False])
    np.testing.assert_array_equal(down["pred_limit_active"], down["limit_active"])
    assert abs(down["err_limits"]) < 1e-7 and abs(down["err_limits_online"]) < 1e-7
    polytopes = summary["polytopes"]["controllers"]["plugin"]
    assert polytopes["kept_configs"] == 3 and polytopes["deviations"] == 3 * 8
    table = pd.read_parquet(out / store.POLYTOPES)
    assert (table["controller"] == "plugin").all() and (table["volume_apriori"] > 0).all()
    for column in ("max_vertex_error_apriori", "max_vertex_error_online"):
        assert (table[column] < 0.15 * table["max_dev_apriori"]).all(), column
    index = render_report(load_campaign(out), tmp_path / "report").read_text()
    assert 'id="limits"' in index and "computed from its control law" in index
