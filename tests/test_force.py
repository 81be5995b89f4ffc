"""The external force acts at the tool point: the joint torques Jᵀ f equal MuJoCo's own
mapping of a force applied at that point (mj_applyFT), not at a body's centre of mass."""

from __future__ import annotations

import mujoco
import mujoco.batch
import numpy as np

from harness.robot.kinematics import KinematicsReader
from harness.robot.model import TCP_SITE
from tests.conftest import random_configurations


def test_tool_force_maps_to_jacobian_transpose(mj_model, rng):
    q = random_configurations(mj_model, rng, 4, margin=0.0)
    batch = mujoco.batch.Batch(mj_model, len(q), 1, persistent=True)
    reader = KinematicsReader(mj_model, batch, TCP_SITE)
    batch.bind("qpos")[:] = q
    batch.forward(stage=mujoco.mjtStage.mjSTAGE_VEL)
    kin = reader.update()
    site = mj_model.site(TCP_SITE)
    data = mujoco.MjData(mj_model)
    for i in range(len(q)):
        f = rng.normal(size=3) * 20.0
        data.qpos[:] = q[i]
        mujoco.mj_forward(mj_model, data)
        expected = np.zeros(mj_model.nv)
        mujoco.mj_applyFT(mj_model, data, f, np.zeros(3), data.site_xpos[site.id], site.bodyid[0], expected)
        np.testing.assert_allclose(kin.J_world_tcp[i, :3].T @ f, expected, atol=1e-12)
        # The same force at link 7's centre of mass would give other torques.
        at_com = np.zeros(mj_model.nv)
        mujoco.mj_applyFT(mj_model, data, f, np.zeros(3), data.xipos[site.bodyid[0]], site.bodyid[0], at_com)
        assert np.abs(at_com - expected).max() > 1e-3
