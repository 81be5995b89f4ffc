"""The batched kinematics read from MuJoCo's derived fields equal MuJoCo's own functions."""

from __future__ import annotations

import mujoco
import mujoco.batch
import numpy as np

from harness.robot.kinematics import kinematics_at, rotation_log
from harness.robot.model import TCP_SITE
from tests.conftest import random_configurations


def _site_jacobian(model, q):
    data = mujoco.MjData(model)
    data.qpos[:] = q
    mujoco.mj_forward(model, data)
    jacp, jacr = np.zeros((3, model.nv)), np.zeros((3, model.nv))
    mujoco.mj_jacSite(model, data, jacp, jacr, model.site(TCP_SITE).id)
    return np.vstack((jacp, jacr)), data


def test_jacobian_mass_matrix_and_gravity_match_mujoco(mj_model, rng):
    """J, M and g of the batch equal mj_jacSite, mj_fullM and qfrc_bias at rest."""
    q = random_configurations(mj_model, rng, 5, margin=0.0)
    kin = kinematics_at(mj_model, q, np.zeros_like(q))
    for i in range(len(q)):
        J, data = _site_jacobian(mj_model, q[i])
        M = np.zeros((mj_model.nv, mj_model.nv))
        mujoco.mj_fullM(mj_model, data, M)
        np.testing.assert_allclose(kin.J_world_tcp[i], J, atol=1e-14)
        np.testing.assert_allclose(kin.M[i], M, atol=1e-14)
        np.testing.assert_allclose(kin.gravity[i], data.qfrc_bias, atol=1e-12)


def test_jdot_qdot_matches_finite_differences(mj_model, rng):
    """J̇q̇ equals the central finite difference of J along q̇, times q̇."""
    q = random_configurations(mj_model, rng, 3)
    v = rng.normal(size=q.shape)
    kin = kinematics_at(mj_model, q, v)
    h = 1e-6
    for i in range(len(q)):
        J_plus, _ = _site_jacobian(mj_model, q[i] + h * v[i])
        J_minus, _ = _site_jacobian(mj_model, q[i] - h * v[i])
        expected = (J_plus - J_minus) / (2 * h) @ v[i]
        np.testing.assert_allclose(kin.Jdot_qdot[i], expected, atol=1e-7)


def test_rotation_log_inverts_the_exponential(rng):
    """log(exp(ω)) = ω for rotation vectors of all sizes below π, tiny ones included."""
    omegas = np.vstack([rng.normal(size=(20, 3)) * s for s in (1e-9, 1e-4, 0.3, 1.0)])
    R = np.empty((len(omegas), 3, 3))
    for i, w in enumerate(omegas):
        quat = np.zeros(4)
        mujoco.mju_axisAngle2Quat(quat, w / max(np.linalg.norm(w), 1e-300), np.linalg.norm(w))
        mat = np.zeros(9)
        mujoco.mju_quat2Mat(mat, quat)
        R[i] = mat.reshape(3, 3)
    np.testing.assert_allclose(rotation_log(R), omegas, atol=1e-12)
