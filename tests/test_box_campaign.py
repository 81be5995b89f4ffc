"""Campaigns with a box of forces: the scenario keys, the episodes' ``force`` column, and
``polytopes.parquet`` checked against the predictions and the simulation."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest

from harness.analysis.report import load_campaign, render_report
from harness.campaign import store
from harness.campaign.runner import plan_campaign, run_campaign
from harness.errors import ScenarioError
from harness.numerics.box import Box
from harness.scenario.loader import load_scenario
from tests.conftest import paper_compliance, pinocchio_mass_and_jacobian, write_scenario

BOX_SCENARIO = """
name = "box"
seed = 3

[sampling]
n_configs = 2

[timing]
hold = 0.05
force = 1.5
force_max = 1.5
release = 0.05
record_rate_hz = 50.0

[forces]
box_n = [20.0, 10.0, 15.0]
box_interior = 3

[controllers.cartesian_ct]
kp = 500.0

[controllers.jacobian_transpose]
kp = [2000.0, 2000.0, 2000.0, 200.0, 200.0, 200.0]
"""


def test_box_forces_in_the_scenario(tmp_path):
    """box_n alone runs only the box: its 8 vertices in the box's vertex order, then the
    interior forces, drawn inside the box from the seed (the same each load, other with
    another seed); with magnitudes_n or axes the axis steps come first."""
    scenario = load_scenario(write_scenario(tmp_path, BOX_SCENARIO))
    steps = scenario.forces.steps()
    assert [axis for axis, _ in steps] == ["vertex"] * 8 + ["interior"] * 3
    vectors = scenario.forces.vectors()
    np.testing.assert_array_equal(vectors[:8], Box.symmetric([20.0, 10.0, 15.0]).vertices())
    assert (np.abs(vectors[8:]) <= [20.0, 10.0, 15.0]).all()
    np.testing.assert_allclose([m for _, m in steps], np.linalg.norm(vectors, axis=1))
    again = load_scenario(write_scenario(tmp_path, BOX_SCENARIO, name="again.toml"))
    np.testing.assert_array_equal(again.forces.vectors(), vectors)
    other = load_scenario(write_scenario(tmp_path, BOX_SCENARIO.replace("seed = 3", "seed = 4"), "o.toml"))
    assert not np.allclose(other.forces.vectors()[8:], vectors[8:])
    both = load_scenario(
        write_scenario(tmp_path, BOX_SCENARIO.replace("[forces]", "[forces]\naxes = ['z']"), "b.toml")
    )
    assert [axis for axis, _ in both.forces.steps()][:2] == ["z", "z"] and len(both.forces.steps()) == 13
    assert scenario.resolved()["forces"] == {
        "magnitudes_n": [],
        "axes": [],
        "box_n": [20.0, 10.0, 15.0],
        "box_interior": 3,
        "box_inside_tol": 1e-9,
    }


@pytest.mark.parametrize(
    ("forces", "key", "message"),
    [
        ("box_n = [20.0, 0.0, 20.0]", "forces.box_n", "must be 3 numbers > 0"),
        ("box_n = [20.0, -1.0, 20.0]", "forces.box_n", "must be 3 numbers > 0"),
        ("box_n = [20.0, 20.0]", "forces.box_n", "must be 3 numbers > 0"),
        ("box_interior = 4", "forces.box_interior", "goes with 'box_n'"),
        ("box_n = [1.0, 1.0, 1.0]\nbox_interior = -1", "forces.box_interior", "must be >= 0"),
        ("box_n = [1.0, 1.0, 1.0]\nbox_inside_tol = 0.0", "forces.box_inside_tol", "must be > 0"),
    ],
)
def test_bad_box_keys_are_refused(tmp_path, forces, key, message):
    """A zero, negative or short box, interior forces without a box, a negative count or a
    non-positive tolerance are refused naming the key."""
    text = BOX_SCENARIO.replace("box_n = [20.0, 10.0, 15.0]\nbox_interior = 3", forces)
    with pytest.raises(ScenarioError, match=message) as info:
        load_scenario(write_scenario(tmp_path, text))
    assert info.value.key == key


def test_scenarios_without_a_box_keep_their_digest():
    """The shipped scenarios without box keys resolve without them: the smoke scenario keeps
    the digest its committed regression baseline records."""
    from harness.analysis.regression import BASELINE_DIR

    baseline = json.loads((BASELINE_DIR / "smoke.json").read_text())
    scenario = load_scenario(BASELINE_DIR.parent.parent / "scenarios" / "smoke.toml")
    assert "box_n" not in scenario.resolved()["forces"]
    assert scenario.digest() == baseline["scenario_digest"]


@pytest.fixture(scope="module")
def box_campaign(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("box")
    scenario = load_scenario(write_scenario(tmp, BOX_SCENARIO))
    out = tmp / "out"
    summary = run_campaign(scenario, out, workers=1)
    return scenario, out, summary


def test_episodes_carry_their_force(box_campaign):
    """Every episode has ``force``, the vector applied at the tool point (world frame, N), and
    box episodes have ``axis`` vertex or interior with ``force_n`` the force's norm."""
    scenario, out, _ = box_campaign
    episodes = store.read_episodes(out)
    forces = np.stack(episodes["force"].to_numpy())
    n_steps = len(scenario.forces.steps())
    np.testing.assert_array_equal(forces, np.tile(scenario.forces.vectors(), (len(episodes) // n_steps, 1)))
    assert set(episodes["axis"]) == {"vertex", "interior"}
    np.testing.assert_allclose(episodes["force_n"], np.linalg.norm(forces, axis=1))


def test_force_is_rebuilt_for_episodes_written_before_it(tmp_path, box_campaign):
    """An episodes file without ``force`` (written before the column existed) reads back with
    ``force`` rebuilt from ``axis`` and ``force_n``."""
    frame = pd.DataFrame(
        {"episode_id": [0, 1], "axis": ["x", "z"], "force_n": [20.0, -5.0], "status": ["ok", "ok"]}
    )
    (tmp_path / store.EPISODES).mkdir()
    frame.to_parquet(tmp_path / store.EPISODES / "old.parquet")
    read = store.read_episodes(tmp_path)
    np.testing.assert_array_equal(np.stack(read["force"].to_numpy()), [[20.0, 0.0, 0.0], [0.0, 0.0, -5.0]])


def test_polytopes_table_matches_predictions_and_simulation(box_campaign, panda):
    """polytopes.parquet has one row per configuration × controller; its a-priori vertices are
    H(q*) times the box's vertex forces; online, the exact laws (eq. 13, 18) put every settled
    deviation of a kept configuration in the polytope at its settled configuration, vertex
    forces on their vertices (to the settling left by the 10 nm criterion); and the summary's
    margin scale is the largest a-priori gauge."""
    scenario, out, summary = box_campaign
    table = pd.read_parquet(out / store.POLYTOPES)
    assert len(table) == scenario.n_configs * len(scenario.controllers)
    for column in (
        "config_id",
        "controller",
        "volume_apriori",
        "max_dev_apriori",
        "vertices_apriori",
        "inside_apriori",
        "inside_online",
        "max_signed_distance_apriori",
        "max_signed_distance_online",
        "max_vertex_error_online",
    ):
        assert column in table
    q_star = plan_campaign(scenario).q_star
    M, J = pinocchio_mass_and_jacobian(panda, q_star)
    vertices = Box.symmetric(scenario.forces.box_n).vertices()
    for spec in scenario.controllers:
        # H of eq. 13 and 18 from Pinocchio's M and J, apart from the controllers' code.
        H = paper_compliance(spec.name, np.array(dict(spec.gains)["kp"]), M, J)
        rows = table[table["controller"] == spec.name].sort_values("config_id")
        np.testing.assert_allclose(
            np.stack(rows["vertices_apriori"].to_numpy()).reshape(-1, 8, 3),
            np.einsum("kij,vj->kvi", H, vertices),
            rtol=1e-12,
        )
        np.testing.assert_allclose(
            rows["volume_apriori"], np.abs(np.linalg.det(H)) * 40 * 20 * 30, rtol=1e-10
        )
        kept = rows[rows["kept"]]
        assert len(kept) > 0, f"{spec.name} kept no configuration"
        # Online the laws are exact: what remains is settling (10 nm criterion) and round-off.
        assert (kept["max_vertex_error_online"] < 1e-7).all()
        assert (kept["max_signed_distance_online"] < 1e-7).all()
        if spec.name == "cartesian_ct":
            assert (kept["inside_online"] == 1.0).all()  # settles to picometres
        else:  # H = K⁻¹ whatever q: the a-priori polytope is the online one
            np.testing.assert_array_equal(kept["inside_apriori"], kept["inside_online"])
    entry = summary["polytopes"]["controllers"]["cartesian_ct"]
    kept = table[(table["controller"] == "cartesian_ct") & table["kept"]]
    assert entry["margin_apriori_scale"] == pytest.approx(max(kept["scale_apriori"].max() - 1.0, 0.0))
    assert json.loads((out / store.SUMMARY).read_text())["polytopes"]["inside_tol"] == 1e-9
    assert pq.read_schema(out / store.POLYTOPES).field("vertices_apriori").type.list_size == 24


def test_report_has_a_polytope_section(box_campaign):
    """campaign-report adds the polytope section (containment table, signed-distance
    distribution, a predicted polytope with its simulated deviations) for a box campaign."""
    _, out, _ = box_campaign
    index = render_report(load_campaign(out), out / "report")
    page = index.read_text()
    assert 'id="polytopes"' in page and "margin_apriori_scale" in page
    for name in ("polytope-signed-distance.png", "polytope-example.png"):
        assert (out / "report" / name).stat().st_size > 10_000
