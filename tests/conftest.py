"""Shared fixtures: the two models of the arm, and small scenario files."""

from __future__ import annotations

import textwrap
from pathlib import Path

import mujoco
import numpy as np
import pandas as pd
import pytest

from harness.campaign import store
from harness.prediction.dynamics import PinocchioDynamics
from harness.robot.model import Robot, load_robot

# A fixed force step (force_max = force): some episodes end not_settled.
SMALL_SCENARIO = """
name = "tiny"
seed = 7

[sampling]
n_configs = 3

[timing]
dt = 0.001
hold = 0.05
force = 1.0
force_max = 1.0
release = 0.05
record_rate_hz = 50.0

[forces]
magnitudes_n = [20.0, -20.0]
axes = ["x", "z"]

[criteria]
settle_tol = 1e-6

[controllers.cartesian_ct]
kp = 500.0
posture_kp = 100.0

[controllers.jacobian_transpose]
kp = [2000.0, 2000.0, 2000.0, 200.0, 200.0, 200.0]
"""


# Test files whose tests share nothing costly: pytest-xdist may spread them over its workers.
_SPREAD = frozenset({"test_shipped_scenarios.py"})


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Each test file on one pytest-xdist worker (``--dist loadgroup``), so that its module
    fixtures (campaigns run once, read by several tests) are built once; the independent,
    long cases of :data:`_SPREAD` go to whichever worker is free."""
    for item in items:
        if item.path.name not in _SPREAD:
            item.add_marker(pytest.mark.xdist_group(item.path.stem))


@pytest.fixture(scope="session")
def panda() -> Robot:
    return load_robot()


@pytest.fixture(scope="session")
def mj_model(panda: Robot) -> mujoco.MjModel:
    return panda.mujoco_model(0.001)


@pytest.fixture(scope="session")
def pin_dynamics(panda: Robot) -> PinocchioDynamics:
    return PinocchioDynamics(panda)


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)


def random_configurations(
    model: mujoco.MjModel, rng: np.random.Generator, n: int, margin: float = 0.3
) -> np.ndarray:
    """Configurations uniformly within the joint limits, ``margin`` [rad] away from them."""
    lower, upper = model.jnt_range[:, 0] + margin, model.jnt_range[:, 1] - margin
    return rng.uniform(lower, upper, size=(n, model.nv))


def write_scenario(tmp_path: Path, text: str = SMALL_SCENARIO, name: str = "scenario.toml") -> Path:
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return path


def read_dataset(out: Path) -> dict[str, pd.DataFrame]:
    """Every table of a campaign, rows in a canonical order (files may come in any order)."""
    return {
        "episodes": store.read_episodes(out),
        "traces": store.read_traces(out),
        "configs": pd.read_parquet(out / store.CONFIGS),
        "profile": pd.read_parquet(out / store.PROFILE),
    }


def assert_same_dataset(a: Path, b: Path) -> None:
    """The two campaigns hold the same rows and values in every table."""
    first, second = read_dataset(a), read_dataset(b)
    for name in first:
        pd.testing.assert_frame_equal(first[name], second[name], check_exact=True, obj=name)
