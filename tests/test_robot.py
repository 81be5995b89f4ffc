"""MuJoCo and Pinocchio describe the same robot, built from the same URDF, for every shipped
robot and for the set-up options of a scenario (base pose, locked joints)."""

from __future__ import annotations

import mujoco
import numpy as np
import pinocchio
import pytest

from harness.errors import RobotModelError
from harness.robot import catalog
from harness.robot.description import RobotDescription
from harness.robot.model import TCP_SITE, Robot, load_robot


def _mujoco_terms(model, q):
    data = mujoco.MjData(model)
    data.qpos[:] = q
    mujoco.mj_forward(model, data)
    M = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, M)
    jacp, jacr = np.zeros((3, model.nv)), np.zeros((3, model.nv))
    site = model.site(TCP_SITE).id
    mujoco.mj_jacSite(model, data, jacp, jacr, site)
    R = data.site_xmat[site].reshape(3, 3)
    return M, np.vstack((jacp, jacr)), data.qfrc_bias.copy(), data.site_xpos[site].copy(), R


def _pinocchio_terms(robot: Robot, q):
    pm, pd = robot.pin_model, robot.pin_model.createData()
    qp = robot.pin_configuration(q)
    M = pinocchio.crba(pm, pd, qp)
    M = np.triu(M) + np.triu(M, 1).T
    J = pinocchio.computeFrameJacobian(pm, pd, qp, robot.tcp_frame_id, pinocchio.LOCAL_WORLD_ALIGNED)
    g = pinocchio.computeGeneralizedGravity(pm, pd, qp)
    pinocchio.framesForwardKinematics(pm, pd, qp)
    T = pd.oMf[robot.tcp_frame_id]
    return M, J, g, T.translation.copy(), T.rotation.copy()


def _assert_models_agree(robot: Robot, rng, n=12):
    model = robot.mujoco_model(0.001)
    assert model.nv == robot.nv and tuple(model.joint(i).name for i in range(model.njnt)) == robot.joint_names
    for q in robot.sample_configurations(rng, n):
        for mj, pin, name in zip(_mujoco_terms(model, q), _pinocchio_terms(robot, q), "MJgpR", strict=True):
            np.testing.assert_allclose(mj, pin, atol=1e-10, err_msg=f"{robot.name}: {name} at q = {q}")


@pytest.mark.parametrize("name", list(catalog.SHIPPED))
def test_models_agree_on_random_configurations(name, rng):
    """Mass matrix, world-aligned tool Jacobian, gravity torques and tool pose agree to
    round-off on random configurations (at rest, so MuJoCo's bias is gravity alone)."""
    _assert_models_agree(load_robot(RobotDescription.shipped(name)), rng)


def test_models_agree_with_a_base_pose_and_a_locked_arm_joint(rng):
    """A base moved and turned in the world, and a locked joint on the way to the tool at a
    non-zero value, move both models the same way."""
    description = RobotDescription.shipped(
        "panda", locked_joints={"panda_joint7": 0.4}, base_pose=(0.3, -0.2, 0.5, 0.1, -0.2, 2.5)
    )
    robot = Robot(description)
    assert robot.nv == 6 and "panda_joint7" not in robot.joint_names
    _assert_models_agree(robot, rng)


def test_tool_point_is_the_urdf_tcp(mj_model, panda):
    """At the zero configuration the Panda's TCP sits 0.107 + 0.1034 m beyond link 7 along its
    z axis, as the URDF's fixed joints compose."""
    pm, pd = panda.pin_model, panda.pin_model.createData()
    q = np.zeros(7)
    pinocchio.framesForwardKinematics(pm, pd, q)
    link7 = pd.oMf[pm.getFrameId("panda_link7")]
    tcp = pd.oMf[panda.tcp_frame_id]
    np.testing.assert_allclose(link7.actInv(tcp).translation, [0, 0, 0.2104], atol=1e-12)
    _, _, _, p, _ = _mujoco_terms(mj_model, q)
    np.testing.assert_allclose(p, tcp.translation, atol=1e-12)


def test_fingers_are_locked_and_simulated_without_contacts(mj_model, panda):
    """Both models have the 7 arm joints only; the simulation model has contacts and joint
    limit constraints off (limits are detected, not simulated)."""
    assert mj_model.nv == panda.nv == 7
    assert panda.joint_names == tuple(f"panda_joint{i}" for i in range(1, 8))
    flags = mujoco.mjtDisableBit
    assert mj_model.opt.disableflags & flags.mjDSBL_CONTACT
    assert mj_model.opt.disableflags & flags.mjDSBL_LIMIT
    np.testing.assert_allclose(mj_model.jnt_range[:, 0], panda.q_lower)
    np.testing.assert_allclose(mj_model.jnt_range[:, 1], panda.q_upper)


def test_continuous_joints_are_sampled_over_one_turn(rng):
    """The Jaco's continuous joints (1, 4, 6) have no range in either model and are sampled
    uniformly over [-π, π); its revolute joints stay within their ranges."""
    kinova = load_robot(RobotDescription.shipped("kinova"))
    model = kinova.mujoco_model(0.001)
    continuous = np.array([True, False, False, True, False, True])
    np.testing.assert_array_equal(~kinova.limited, continuous)
    np.testing.assert_array_equal(model.jnt_limited.astype(bool), kinova.limited)
    q = kinova.sample_configurations(rng, 4000)
    assert (q[:, continuous] >= -np.pi).all() and (q[:, continuous] < np.pi).all()
    assert (q[:, continuous].min(axis=0) < -3.0).all() and (q[:, continuous].max(axis=0) > 3.0).all()
    limited = kinova.limited
    assert (q[:, limited] >= kinova.q_lower[limited]).all() and (
        q[:, limited] <= kinova.q_upper[limited]
    ).all()
    # An angle and the same angle a turn away are one configuration to Pinocchio.
    np.testing.assert_allclose(
        kinova.pin_configuration(q[:3]), kinova.pin_configuration(q[:3] + 2 * np.pi * continuous), atol=1e-12
    )


@pytest.mark.parametrize(
    ("description", "key", "listed"),
    [
        (dict(tcp_frame="flange"), "tcp_frame", "panda_hand_tcp"),
        (dict(locked_joints={"panda_joint9": 0.0}), "locked_joints", "panda_joint1"),
    ],
    ids=["unknown tcp frame", "unknown locked joint"],
)
def test_bad_descriptions_name_the_key_and_list_what_exists(description, key, listed):
    with pytest.raises(RobotModelError) as info:
        Robot(RobotDescription.shipped("panda", **description))
    assert info.value.key == key and listed in str(info.value)
