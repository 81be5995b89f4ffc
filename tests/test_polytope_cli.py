"""``deviation-polytope`` and ``paper-fig1``: what they print is the library's polytope for the
controller's H at q, and every bad input is one line with exit status 2."""

from __future__ import annotations

import json

import numpy as np
import pytest

from harness.analysis.fig1 import fig1_panels
from harness.cli import fig1
from harness.cli.polytope import main
from harness.numerics.box import Box
from harness.scenario.loader import load_scenario
from tests.conftest import paper_compliance, pinocchio_mass_and_jacobian, write_scenario

Q1 = "1.91,1.08,-0.13,-1.18,0.03,2.19,1.87"
Q1_ARRAY = np.array([float(v) for v in Q1.split(",")])


def _run(capsys, *args: str) -> tuple[int, str, str]:
    status = main(list(args))
    out, err = capsys.readouterr()
    return status, out, err


def _json(capsys, *args: str) -> dict:
    status, out, err = _run(capsys, *args, "--json")
    assert status == 0, err
    return json.loads(out)


def test_json_is_the_polytope_of_the_controllers_compliance(capsys, panda):
    """The JSON's vertices are H(q) times the box's vertex forces, in the box's order, with H
    the controller's compliance at q and the gains given (3 values: the translational ones,
    the rotation keeping the scenario's); the volume is |det H| times the box's, the largest
    deviation the longest vertex, its direction that vertex's."""
    doc = _json(capsys, "--controller", "cartesian_ct", "--q", Q1, "--kp", "1,2,3", "--force-box", "20,10,5")
    assert doc["kp"] == [1.0, 2.0, 3.0, 500.0, 500.0, 500.0]
    # H of eq. 13 from Pinocchio's M and J, apart from the controller's own compliance.
    H = paper_compliance(
        "cartesian_ct", np.array(doc["kp"]), *pinocchio_mass_and_jacobian(panda, Q1_ARRAY[None])
    )[0]
    forces = Box.symmetric([20.0, 10.0, 5.0]).vertices()
    np.testing.assert_allclose(doc["vertex_forces"], forces)
    np.testing.assert_allclose(doc["vertices"], forces @ H.T, rtol=1e-12)
    assert doc["volume"] == pytest.approx(abs(np.linalg.det(H)) * 40 * 20 * 10, rel=1e-12)
    norms = np.linalg.norm(forces @ H.T, axis=1)
    assert doc["max_deviation"] == pytest.approx(norms.max(), rel=1e-12)
    np.testing.assert_allclose(doc["max_direction"], (forces @ H.T)[norms.argmax()] / norms.max())


def test_max_deviation_gives_the_admissible_forces(capsys, panda):
    """With --max-deviation the admissible force vertices map through H onto the corners of
    the deviation box (eq. 20 against eq. 19), and the largest admissible force along each
    axis puts the deviation on the box's boundary."""
    doc = _json(
        capsys,
        "--controller",
        "joint_ct",
        "--q",
        Q1,
        "--force-box",
        "20,20,20",
        "--max-deviation",
        "0.002,0.001,0.003",
    )
    H = paper_compliance("joint_ct", np.full(7, 500.0), *pinocchio_mass_and_jacobian(panda, Q1_ARRAY[None]))[
        0
    ]
    tolerance = Box.symmetric([0.002, 0.001, 0.003])
    np.testing.assert_allclose(
        np.array(doc["admissible_force_vertices"]) @ H.T, tolerance.vertices(), atol=1e-15
    )
    for axis, f in enumerate(doc["max_admissible_force"]):
        deviation = H[:, axis] * f
        assert np.max(np.abs(deviation) / tolerance.hi) == pytest.approx(1.0, rel=1e-12)


def test_tolerance_gives_gains_that_fit(capsys):
    """--tolerance prints, per controller, the gains a scenario takes (7 for joint_ct, 6 for the
    others) and the resulting polytope, which fits the tolerance and touches it."""
    doc = _json(
        capsys,
        "--controller",
        "all",
        "--q",
        Q1,
        "--force-box",
        "20,20,20",
        "--tolerance",
        "0.002,0.002,0.002",
    )
    scenario = load_scenario("scenarios/paper-random.toml")  # the default scenario: all its controllers
    assert list(doc["controllers"]) == [spec.name for spec in scenario.controllers]
    for name, entry in doc["controllers"].items():
        assert len(entry["gains"]) == (7 if name == "joint_ct" else 6)
        reach = np.abs(np.array(entry["vertices"])).max(axis=0)
        assert reach.max() == pytest.approx(0.002, rel=1e-9)
        assert (reach <= 0.002 * (1 + 1e-9)).all()


def test_torque_box_uses_the_wrench_compliance(capsys):
    """A torque box makes the compliance 3 × 6: more vertices (a 6-D box's zonotope), a larger
    volume for the Cartesian computed torque, none for the Jacobian transpose, whose position
    does not feel a torque."""
    base = ("--q", Q1, "--force-box", "20,20,20")
    for name, grows in (("cartesian_ct", True), ("jacobian_transpose", False)):
        force = _json(capsys, "--controller", name, *base)
        wrench = _json(capsys, "--controller", name, *base, "--torque-box", "2,2,2")
        assert len(wrench["vertex_forces"][0]) == 6
        if grows:
            assert wrench["volume"] > force["volume"] * 1.01 and len(wrench["vertices"]) > 8
        else:
            assert wrench["volume"] == pytest.approx(force["volume"], rel=1e-12)


def test_text_output_and_plot(capsys, tmp_path):
    """The text output names the polytope's figures and the admissible forces; --plot writes
    a PNG."""
    picture = tmp_path / "p.png"
    status, out, err = _run(
        capsys,
        "--controller",
        "jacobian_transpose",
        "--q",
        Q1,
        "--force-box",
        "20,20,20",
        "--kp",
        "2000,2000,2000",
        "--max-deviation",
        "0.01,0.01,0.01",
        "--plot",
        str(picture),
    )
    assert status == 0, err
    assert "volume 8e-06 m³" in out  # (40 N / 2000 N/m)³
    assert "largest admissible force along x 20 N" in out  # 0.01 m × 2000 N/m
    assert picture.stat().st_size > 10_000


def test_simulate_reports_settled_vertex_deviations(capsys, tmp_path):
    """--simulate runs the vertex forces in MuJoCo with the scenario's timeline: for the
    Jacobian transpose the settled deviations are the predicted vertices (eq. 18 exact)."""
    scenario = write_scenario(
        tmp_path,
        """
        name = "short"
        seed = 1
        [sampling]
        n_configs = 1
        [timing]
        hold = 0.05
        force = 1.5
        force_max = 1.5
        release = 0.05
        [controllers.jacobian_transpose]
        kp = [4000.0, 4000.0, 4000.0, 400.0, 400.0, 400.0]
        """,
    )
    doc = _json(
        capsys,
        "--controller",
        "jacobian_transpose",
        "--q",
        Q1,
        "--force-box",
        "20,20,20",
        "--scenario",
        str(scenario),
        "--simulate",
    )
    simulated = np.array(doc["vertex_deviations"]["simulated"])
    np.testing.assert_allclose(simulated, doc["vertices"], atol=5e-8)
    assert doc["simulation"]["status"] == ["ok"] * 8


def _singular_scenario(tmp_path):
    return write_scenario(
        tmp_path,
        """
        name = "two-joints"
        seed = 1
        [sampling]
        n_configs = 1
        [robot.locked_joints]
        panda_joint3 = 0.0
        panda_joint4 = -1.5
        panda_joint5 = 0.0
        panda_joint6 = 1.5
        panda_joint7 = 0.0
        [controllers.cartesian_ct]
        kp = 500.0
        """,
        name="two.toml",
    )


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--q", "0.1,0.2", "--force-box", "20,20,20"], "has 7 joints, got 2"),
        (
            ["--q", "0,2.5,0,-1,0,1,0", "--force-box", "20,20,20"],
            "joint 2 (panda_joint2) = 2.5 rad is outside its range",
        ),
        (["--q", Q1, "--force-box", "20,0,20"], "--force-box: half-widths must be > 0"),
        (["--q", Q1, "--force-box", "20,-1,20"], "--force-box: half-widths must be > 0"),
        (["--q", Q1, "--force-box", "20,20"], "--force-box: needs 3 values"),
        (
            ["--q", Q1, "--force-box", "20,20,20", "--torque-box", "0,1,1"],
            "--torque-box: half-widths must be > 0",
        ),
        (["--q", Q1, "--force-box", "a,b,c"], "not a comma-separated list of numbers"),
        (["--q", Q1, "--force-box", "20,20,20", "--kp", "1,2"], "--kp: cartesian_ct takes 6"),
        (["--q", Q1, "--force-box", "20,20,20", "--kp", "1,2,-3"], "--kp: gains must be > 0"),
        (
            ["--q", Q1, "--force-box", "20,20,20", "--tolerance", "0.002,0,0.002"],
            "--tolerance: half-widths must be > 0",
        ),
        (["--q", Q1, "--force-box", "20,20,20", "--margin", "-1"], "--margin: must be >= 0"),
    ],
)
def test_bad_input_is_one_line_and_status_2(capsys, args, message):
    """A wrong number of joints, q outside the limits, a zero or negative box, malformed
    numbers or gains: one line on stderr naming the problem, exit status 2."""
    status, out, err = _run(capsys, "--controller", "cartesian_ct", *args)
    assert status == 2
    assert out == ""
    assert err.count("\n") == 1 and message in err and "Traceback" not in err


def test_unknown_controller_and_usage_errors_are_one_line(capsys):
    """An unknown controller, and argparse's own usage errors, are one line too."""
    status, _, err = _run(capsys, "--controller", "pid", "--q", Q1, "--force-box", "1,1,1")
    assert status == 2 and err.count("\n") == 1 and "unknown controller 'pid'" in err
    with pytest.raises(SystemExit) as info:
        main(["--q", Q1])
    assert info.value.code == 2
    assert capsys.readouterr().err.count("\n") == 1


def test_singular_compliance_for_eq20_names_the_configuration(capsys, tmp_path):
    """A two-joint arm (the Panda with five joints locked) cannot move its tool along every
    axis: its H is singular, and eq. 20 is refused with one line naming the configuration."""
    scenario = _singular_scenario(tmp_path)
    args = [
        "--controller",
        "cartesian_ct",
        "--q",
        "0.3,0.5",
        "--force-box",
        "1,1,1",
        "--scenario",
        str(scenario),
    ]
    status, out, err = _run(capsys, *args)
    assert status == 0 and "volume 0 m³" in out  # eq. 19 still holds: a flat polytope
    status, _, err = _run(capsys, *args, "--max-deviation", "0.01,0.01,0.01")
    assert status == 2 and err.count("\n") == 1
    assert "singular" in err and "q = [0.3, 0.5]" in err


def test_paper_fig1(capsys, tmp_path):
    """paper-fig1 draws the six panels and prints their figures: the Jacobian transpose's
    polytope is the force cube through K_Px = I (8 m³, √3 m), the computed torques' volumes are
    |det H| times the cube's."""
    out_png = tmp_path / "fig1.png"
    assert fig1.main(["--out", str(out_png), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert out_png.stat().st_size > 50_000
    panels = {(p["configuration"], p["controller"]): p for p in doc["panels"]}
    assert len(panels) == 6
    for row in (1, 2):
        jt = panels[(row, "jacobian_transpose")]
        assert jt["volume"] == pytest.approx(8.0) and jt["max_deviation"] == pytest.approx(np.sqrt(3.0))
    for panel in fig1_panels():
        H = panel.polytope.H[0]
        assert panel.polytope.volume[0] == pytest.approx(8.0 * abs(np.linalg.det(H)), rel=1e-12)


def test_exact_gives_the_equilibrium_deviations_at_the_vertices(capsys):
    """--exact adds the deviations at the controlled robot's static equilibria under the vertex
    forces: for jacobian_transpose they are the linear polytope's vertices (eq. 18 is exact);
    for cartesian_ct they differ from them by the change of Λ over the deviation, millimetres
    to centimetres at these 35 N vertex forces, while keeping their size within a factor of 2."""
    exact = {}
    for name in ("jacobian_transpose", "cartesian_ct"):
        doc = _json(capsys, "--controller", name, "--q", Q1, "--force-box", "20,20,20", "--exact")
        vertices = np.array(doc["vertex_deviations"]["predicted"])
        exact[name] = np.array(doc["vertex_deviations"]["exact"])
        assert exact[name].shape == (8, 3) and np.isfinite(exact[name]).all()
        if name == "jacobian_transpose":
            np.testing.assert_allclose(exact[name], vertices, atol=1e-9)
        else:
            gap = np.linalg.norm(exact[name] - vertices, axis=1)
            ratio = np.linalg.norm(exact[name], axis=1) / np.linalg.norm(vertices, axis=1)
            assert gap.min() > 1e-3 and (ratio > 0.5).all() and (ratio < 2.0).all()
