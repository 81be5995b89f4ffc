"""Shared fixtures: the two models of the arm, and small scenario files."""

from __future__ import annotations

import importlib.util
import sys
import textwrap
from pathlib import Path

import mujoco
import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from hypothesis import settings

from harness.campaign import store
from harness.prediction.dynamics import PinocchioDynamics
from harness.robot.model import Robot, load_robot

ROOT = Path(__file__).resolve().parent.parent
# The example plugin (examples/joint_impedance/): registered through its entry point when it is
# installed (pip install -e examples/joint_impedance); otherwise its folder goes on the path, so
# that the tests still run it by its import path (spawned workers inherit the path).
EXAMPLE_DIR = ROOT / "examples" / "joint_impedance"
EXAMPLE_CLASS = "joint_impedance:JointImpedance"
if importlib.util.find_spec("joint_impedance") is None:
    sys.path.insert(0, str(EXAMPLE_DIR))

# Property-based tests are deterministic (the same examples on every run and machine, no example
# database) and bounded (60 examples each, no per-example deadline on a loaded CI machine).
settings.register_profile("harness", derandomize=True, database=None, deadline=None, max_examples=60)
settings.load_profile("harness")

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


def pinocchio_mass_and_jacobian(robot: Robot, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """M [kg·m²] (k, nv, nv) and the world-aligned tool Jacobian (k, 6, nv) at q (k, nv), by
    Pinocchio's own calls, for tests that check a formula apart from the harness's wrappers."""
    import pinocchio

    model = robot.pin_model
    data = model.createData()
    M, J = [], []
    for qi in robot.pin_configuration(q):
        Mi = pinocchio.crba(model, data, qi)
        M.append(np.triu(Mi) + np.triu(Mi, 1).T)  # crba fills the upper triangle
        J.append(
            pinocchio.computeFrameJacobian(
                model, data, qi, robot.tcp_frame_id, pinocchio.ReferenceFrame.LOCAL_WORLD_ALIGNED
            ).reshape(6, -1)
        )
    return np.array(M), np.array(J)


def paper_compliance(controller: str, kp: np.ndarray, M: np.ndarray, J: np.ndarray) -> np.ndarray:
    """The paper's static compliance H [m/N] (k, 3, 3) of a controller with diagonal stiffness
    gains ``kp`` (a joint's, or the task's x, y, z first), written out from its equations:

    - eq. 8, joint computed torque: H = J_p K_Pq⁻¹ M⁻¹ J_pᵀ;
    - eq. 13, Cartesian computed torque (and the QP, which reduces to it): H = K_Px⁻¹ Λ⁻¹ on
      the position, Λ⁻¹ = J M⁻¹ Jᵀ, so H = diag(1/kp_xyz) (J M⁻¹ Jᵀ)_pp;
    - eq. 18, Jacobian transpose: H = K_Px⁻¹ = diag(1/kp_xyz).
    """
    kp = np.asarray(kp, dtype=float)
    Jp, M_inv = J[:, :3, :], np.linalg.inv(M)
    if controller == "joint_ct":
        return Jp @ (M_inv / kp[None, :, None]) @ Jp.transpose(0, 2, 1)
    if controller in ("cartesian_ct", "cartesian_qp"):
        return (Jp @ M_inv @ Jp.transpose(0, 2, 1)) / kp[None, :3, None]
    if controller == "jacobian_transpose":
        return np.broadcast_to(np.diag(1.0 / kp[:3]), (len(M), 3, 3)).copy()
    raise ValueError(f"no paper formula for {controller}")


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


def rewrite_column(path: Path, column: str, dtype: pa.DataType | None = None) -> None:
    """Rewrite the Parquet file ``path`` with ``column`` dropped, or cast to ``dtype``: a file
    off its declared schema, as another tool or an older harness might leave it."""
    table = pq.read_table(path)
    if dtype is None:
        table = table.drop_columns([column])
    else:
        table = table.set_column(table.column_names.index(column), column, table[column].cast(dtype))
    pq.write_table(table, path)
