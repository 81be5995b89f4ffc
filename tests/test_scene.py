"""N-arm scenes: the models they build and the closed-chain configurations they hold.

Each test states a property: one arm without an object is the single arm's own MuJoCo model,
byte for byte; two arms are today's two-arm model, byte for byte; each arm's kinematics block in
a scene of different robots is that robot's own; a scene that cannot be meant is refused in one
line; the closed-chain configurations of two arms are today's; three arms 120° apart hold a level
object with the same joints (the three-fold symmetry).
"""

from __future__ import annotations

import mujoco
import mujoco.batch
import numpy as np
import pytest

from harness.kinds.registry import load_campaign_scenario
from harness.robot.chain_configurations import (
    ChainChecker,
    InfeasibleChainError,
    sample_configurations,
    solve_configuration,
)
from harness.robot.closed_chain import solve_configuration as solve_two_arm_configuration
from harness.robot.description import RobotDescription
from harness.robot.kinematics import KinematicsReader
from harness.robot.model import TCP_SITE, load_robot
from harness.robot.scene import SceneArm, SceneDescription, SceneError, SharedObject, load_scene, ring_of_arms
from harness.robot.two_arms import load_scene as load_two_arm_scene
from harness.scenario.two_arms import TwoArmScenario
from tests.chain_fixtures import THREE_PANDAS, neutral, scene_of


def _saved(model: mujoco.MjModel) -> bytes:
    """The model as MuJoCo writes it (every array, every option)."""
    buffer = np.zeros(mujoco.mj_sizeModel(model), dtype=np.uint8)
    mujoco.mj_saveModel(model, None, buffer)
    return buffer.tobytes()


@pytest.fixture(scope="module")
def two_arm_scenario() -> TwoArmScenario:
    loaded = load_campaign_scenario("scenarios/paper-two-arms.toml")
    assert isinstance(loaded, TwoArmScenario)
    return loaded


@pytest.mark.parametrize("name", ["panda", "ur5"])
def test_one_arm_without_object_is_the_single_arms_model_byte_for_byte(name):
    """A scene of one arm and no object builds exactly the model a single-arm campaign steps
    (so that single-arm data stay identical on the N-arm pipeline), at every setting, its tool
    site the load point, its dofs all the arm's."""
    description = RobotDescription.shipped(name, base_pose=(0.1, -0.2, 0.3, 0.0, 0.0, 0.5))
    scene = load_scene(SceneDescription.single(description))
    robot = load_robot(description)
    for contacts, stops in ((False, False), (True, False), (False, True)):
        got = scene.mujoco_model(0.001, contacts=contacts, stops=stops)
        want = robot.mujoco_model(0.001, contacts=contacts, stops=stops)
        assert _saved(got) == _saved(want)
    assert scene.load_site == scene.tool_sites[0] == TCP_SITE
    assert scene.dofs == (range(robot.nv),) and scene.object_qpos is None


def test_two_arms_are_todays_two_arm_model_byte_for_byte(two_arm_scenario):
    """The paper's two-arm scene built as an N-arm scene (prefixes arm1/, arm2/, the interface,
    two site welds) is the model TwoArmScene builds, byte for byte, for the simulation and for
    the collision check."""
    old = load_two_arm_scene(two_arm_scenario.scene)
    new = load_scene(scene_of(two_arm_scenario.scene))
    for contacts in (False, True):
        assert _saved(new.mujoco_model(0.001, contacts=contacts)) == _saved(
            old.mujoco_model(0.001, contacts=contacts)
        )
    assert new.dofs == old.dofs and new.object_qpos == old.interface_qpos


def test_ring_of_two_arms_is_the_paper_two_arm_scene(two_arm_scenario):
    """Two arms on a ring of 0.725 m, grasps 0.15 m from the centre, are the scenario's scene:
    the same base poses and grasps (as rigid transforms, to round-off)."""
    d = two_arm_scenario.scene
    ring = ring_of_arms([d.arm] * 2, SharedObject(), base_radius_m=0.725, grasp_radius_m=0.15)
    old = load_two_arm_scene(d)
    new = load_scene(ring)
    for i in range(2):
        got, want = new.arms[i].pin_model.jointPlacements[1], old.arms[i].pin_model.jointPlacements[1]
        assert np.allclose(got.homogeneous, want.homogeneous, atol=1e-15)
        assert np.allclose(new.T_O_tcp[i].homogeneous, old.T_I_tcp[i].homogeneous, atol=1e-15)


def test_each_arms_block_is_its_own_robots_in_a_scene_of_different_robots(rng):
    """A Panda and a UR5 holding one object: each arm's kinematics read from its block of the
    scene's model (its dofs, its bodies) equal its own model's at the same joints: tool pose,
    Jacobian, mass matrix and gravity, to round-off; the object is in neither."""
    panda = RobotDescription.shipped("panda", base_pose=(-0.6, 0.0, 0.0, 0.0, 0.0, 0.0))
    ur5 = RobotDescription.shipped("ur5", base_pose=(0.5, 0.0, 0.0, 0.0, 0.0, np.pi))
    description = SceneDescription(
        arms=(SceneArm(panda, (-0.15, 0, 0, np.pi, 0, 0)), SceneArm(ur5, (0.15, 0, 0, np.pi, 0, np.pi))),
        shared_object=SharedObject(),
    )
    scene = load_scene(description)
    model = scene.mujoco_model(0.001)
    assert scene.nv_arms == 13 and model.nv == 13 + 6 and model.neq == 2
    n = 4
    q = np.concatenate([rng.uniform(a.q_lower + 0.3, a.q_upper - 0.3, (n, a.nv)) for a in scene.arms], axis=1)
    pose = [scene.tool_targets(scene.T_O_tcp[0].inverse())[0]] * n  # any object pose will do
    batch = mujoco.batch.Batch(model, n, 1, persistent=True)
    batch.bind("qpos")[:] = scene.qpos(q, pose)
    batch.forward(stage=mujoco.mjtStage.mjSTAGE_VEL)
    for arm, dofs, site in zip(scene.arms, scene.dofs, scene.tool_sites, strict=True):
        got = KinematicsReader(model, batch, site, dofs=dofs).update()
        own = arm.mujoco_model(0.001)
        own_batch = mujoco.batch.Batch(own, n, 1, persistent=True)
        own_batch.bind("qpos")[:] = q[:, dofs.start : dofs.stop]
        own_batch.forward(stage=mujoco.mjtStage.mjSTAGE_VEL)
        want = KinematicsReader(own, own_batch, TCP_SITE).update()
        for field in ("p_world_tcp", "R_world_tcp", "J_world_tcp", "M", "gravity"):
            assert np.allclose(getattr(got, field), getattr(want, field), rtol=1e-12, atol=1e-12), field


@pytest.mark.parametrize(
    "arms, shared, says",
    [
        ((), None, "at least one arm"),
        (
            (SceneArm(RobotDescription.shipped()), SceneArm(RobotDescription.shipped())),
            None,
            "need a shared object",
        ),
        ((SceneArm(RobotDescription.shipped()),), SharedObject(), "arms[0].grasp: an arm holding"),
        (
            (SceneArm(RobotDescription.shipped(), (0, 0, 0, 0, 0, 0)),),
            None,
            "arms[0].grasp: there is no object",
        ),
        (
            (SceneArm(RobotDescription.shipped(), (0, 0, 0)),),
            SharedObject(),
            "arms[0].grasp: must be 6 finite",
        ),
    ],
)
def test_a_scene_that_cannot_be_meant_is_refused_in_one_line(arms, shared, says):
    """No arm, several arms and nothing to hold, an arm without its grasp (or with one and no
    object), a grasp that is not a pose: each a SceneError naming the arm's key."""
    with pytest.raises(SceneError, match=None) as caught:
        SceneDescription(arms=arms, shared_object=shared)
    assert says in str(caught.value) and "\n" not in str(caught.value)


def test_two_arm_configurations_are_todays(two_arm_scenario):
    """The paper's three interface poses solved as N-arm configurations give today's joints,
    exactly (the same inverse kinematics, the same checks)."""
    d = two_arm_scenario.scene
    old, new = load_two_arm_scene(d), load_scene(scene_of(d))
    preferred = np.asarray(two_arm_scenario.q_preferred)
    checker = ChainChecker(new)
    for named in two_arm_scenario.named:
        want = solve_two_arm_configuration(
            old, named.name, named.interface_pose, (preferred, preferred), limit_margin=0.2
        )
        got = solve_configuration(
            new, named.name, named.interface_pose, [preferred] * 2, limit_margin=0.2, checker=checker
        )
        assert np.array_equal(got.q[0], want.q_1) and np.array_equal(got.q[1], want.q_2)


def test_three_arms_120_degrees_apart_hold_a_level_object_with_the_same_joints():
    """Three Pandas on a ring, 120° apart, holding a level plate at its centre: the scene turns
    into itself by 120°, so each arm solves the same inverse kinematics problem in its own frame
    and takes the same joints (to IK's tolerance); random poses about it are feasible."""
    scene = load_scene(THREE_PANDAS)
    q0 = neutral(scene.arms[0])
    configuration = solve_configuration(scene, "symmetric", (0, 0, 0.45, 0, 0, 0), [q0] * 3, limit_margin=0.2)
    assert np.allclose(configuration.q[1], configuration.q[0], atol=1e-9)
    assert np.allclose(configuration.q[2], configuration.q[0], atol=1e-9)
    found, tries = sample_configurations(
        scene,
        np.random.default_rng(5),
        3,
        (0, 0, 0.42, 0, 0, 0),
        (0.12, 0.12, 0.12, 0.25, 0.25, 0.5),
        [q0] * 3,
        limit_margin=0.2,
        max_tries=100,
    )
    assert len(found) == 3 and tries >= 3


def test_an_object_pose_out_of_reach_is_refused_naming_the_arm():
    """A plate 1.5 m up is out of every Panda's reach: InfeasibleChainError names arm 1."""
    scene = load_scene(THREE_PANDAS)
    q0 = neutral(scene.arms[0])
    with pytest.raises(InfeasibleChainError, match="arm 1 cannot reach"):
        solve_configuration(scene, "high", (0, 0, 1.5, 0, 0, 0), [q0] * 3, limit_margin=0.2)
