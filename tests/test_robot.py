"""MuJoCo and Pinocchio describe the same robot, built from the same URDF."""

from __future__ import annotations

import mujoco
import numpy as np
import pinocchio

from harness.robot import model as robot
from tests.conftest import random_configurations


def _mujoco_terms(model, q):
    data = mujoco.MjData(model)
    data.qpos[:] = q
    mujoco.mj_forward(model, data)
    M = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, M)
    jacp, jacr = np.zeros((3, model.nv)), np.zeros((3, model.nv))
    site = model.site(robot.TCP_SITE).id
    mujoco.mj_jacSite(model, data, jacp, jacr, site)
    R = data.site_xmat[site].reshape(3, 3)
    return M, np.vstack((jacp, jacr)), data.qfrc_bias.copy(), data.site_xpos[site].copy(), R


def test_models_agree_on_random_configurations(mj_model, pin_panda, rng):
    """Mass matrix, world-aligned tool Jacobian, gravity torques and tool pose agree to
    round-off on random configurations (at rest, so MuJoCo's bias is gravity alone)."""
    pm, pd = pin_panda.model, pin_panda.model.createData()
    for q in random_configurations(mj_model, rng, 20, margin=0.0):
        M, J, g, p, R = _mujoco_terms(mj_model, q)
        M_pin = pinocchio.crba(pm, pd, q)
        M_pin = np.triu(M_pin) + np.triu(M_pin, 1).T
        J_pin = pinocchio.computeFrameJacobian(
            pm, pd, q, pin_panda.tcp_frame_id, pinocchio.LOCAL_WORLD_ALIGNED
        )
        g_pin = pinocchio.computeGeneralizedGravity(pm, pd, q)
        pinocchio.framesForwardKinematics(pm, pd, q)
        T = pd.oMf[pin_panda.tcp_frame_id]
        np.testing.assert_allclose(M, M_pin, atol=1e-12)
        np.testing.assert_allclose(J, J_pin, atol=1e-12)
        np.testing.assert_allclose(g, g_pin, atol=1e-10)
        np.testing.assert_allclose(p, T.translation, atol=1e-12)
        np.testing.assert_allclose(R, T.rotation, atol=1e-12)


def test_tool_point_is_the_urdf_tcp(mj_model, pin_panda):
    """At the zero configuration the TCP sits 0.107 + 0.1034 m beyond link 7 along its z
    axis, as the URDF's fixed joints compose."""
    pm, pd = pin_panda.model, pin_panda.model.createData()
    q = np.zeros(7)
    pinocchio.framesForwardKinematics(pm, pd, q)
    link7 = pd.oMf[pm.getFrameId("panda_link7")]
    tcp = pd.oMf[pin_panda.tcp_frame_id]
    np.testing.assert_allclose(link7.actInv(tcp).translation, [0, 0, 0.2104], atol=1e-12)
    _, _, _, p, _ = _mujoco_terms(mj_model, q)
    np.testing.assert_allclose(p, tcp.translation, atol=1e-12)


def test_fingers_are_locked_and_simulated_without_contacts(mj_model, pin_panda):
    """Both models have the 7 arm joints only; the simulation model has contacts and joint
    limit constraints off (limits are detected, not simulated)."""
    assert mj_model.nv == pin_panda.model.nv == 7
    assert tuple(mj_model.joint(i).name for i in range(7)) == robot.ARM_JOINTS
    flags = mujoco.mjtDisableBit
    assert mj_model.opt.disableflags & flags.mjDSBL_CONTACT
    assert mj_model.opt.disableflags & flags.mjDSBL_LIMIT
    np.testing.assert_allclose(mj_model.jnt_range[:, 0], pin_panda.q_lower)
    np.testing.assert_allclose(mj_model.jnt_range[:, 1], pin_panda.q_upper)
