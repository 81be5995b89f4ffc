"""The defaults a minimal scenario gets measure static deviations: the force acts until the
tool is still (10 s at most), and the paper's fixed step is asked for, not assumed."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from harness.campaign import store
from harness.campaign.runner import run_campaign
from harness.campaign.shard import timeline_of
from harness.scenario.loader import load_scenario
from harness.scenario.model import FORCE_MAX_DEFAULT
from tests.conftest import write_scenario

# jacobian_transpose at 2000 N/m: near-singular configurations settle in seconds, not in the
# shortest force step of 1 s.
SLOW = """
name = "slow"
seed = 7

[sampling]
n_configs = 3

[timing]
hold = 0.05
force = 1.0
release = 0.05
record_rate_hz = 50.0

[forces]
magnitudes_n = [20.0, -20.0]
axes = ["x"]

[criteria]
settle_tol = 1e-6

[controllers.jacobian_transpose]
kp = [2000.0, 2000.0, 2000.0, 200.0, 200.0, 200.0]
"""


def test_a_scenario_without_force_max_gets_ten_seconds_and_a_fixed_step_must_be_asked_for(tmp_path):
    """Without ``force_max`` the force step lasts from ``force`` to 10 s (its resolved form
    says so); ``force_max = force`` is a fixed step, resolved as a scenario of the fixed-step
    days was (no ``force_max`` key, hence the same digest); a ``force`` beyond 10 s with no
    ``force_max`` is a fixed step of ``force``."""
    default = load_scenario(write_scenario(tmp_path, SLOW, "default.toml"))
    assert default.timing.force_max == FORCE_MAX_DEFAULT == 10.0 and not default.timing.fixed_step
    assert default.resolved()["timing"]["force_max"] == 10.0
    timeline = timeline_of(default)
    assert (timeline.force_off_max - timeline.force_on) * timeline.dt == pytest.approx(10.0)
    fixed = load_scenario(
        write_scenario(tmp_path, SLOW.replace("force = 1.0", "force = 1.0\nforce_max = 1.0"))
    )
    assert fixed.timing.fixed_step and "force_max" not in fixed.resolved()["timing"]
    assert timeline_of(fixed).force_off_max == timeline_of(fixed).force_off
    long = load_scenario(write_scenario(tmp_path, SLOW.replace("force = 1.0", "force = 12.0"), "long.toml"))
    assert long.timing.force_max == 12.0 and long.timing.fixed_step


def test_the_default_force_step_measures_the_rest_where_the_fixed_one_reads_a_transient(tmp_path: Path):
    """The same episodes run with the default force step and with the paper's fixed 1 s one:
    those still moving at 1 s are ``not_settled`` under the fixed step; by default they go on
    until the tool is still and are kept, released between 1 and 10 s, and their static
    deviation differs from the one read at 1 s (``dev_fixed``) by more than the settling
    tolerance: the fixed step read a transient."""
    out_default, out_fixed = tmp_path / "default", tmp_path / "fixed"
    run_campaign(load_scenario(write_scenario(tmp_path, SLOW, "default.toml")), out_default, workers=1)
    fixed_text = SLOW.replace("force = 1.0", "force = 1.0\nforce_max = 1.0")
    run_campaign(load_scenario(write_scenario(tmp_path, fixed_text, "fixed.toml")), out_fixed, workers=1)
    default, fixed = store.read_episodes(out_default), store.read_episodes(out_fixed)
    slow = (fixed["status"] == "not_settled").to_numpy()
    assert slow.sum() >= 2, "the scenario no longer has a slow episode to show the difference"
    assert (default["status"][slow] == "ok").all()
    force_s = default["force_s"][slow].to_numpy()
    assert (force_s > 1.0).all() and (force_s < 10.0).all()
    dev_sim = np.stack(default["dev_sim"][slow].to_numpy())
    dev_fixed = np.stack(default["dev_fixed"][slow].to_numpy())
    assert (np.linalg.norm(dev_sim - dev_fixed, axis=1) > 1e-6).all()
    # Where the fixed step was enough, the default is the same episode.
    quick = ~slow & (fixed["status"] == "ok").to_numpy()
    np.testing.assert_array_equal(np.stack(default["dev_sim"][quick]), np.stack(fixed["dev_sim"][quick]))
