"""The models pictures are drawn from: the simulated scene's own spec, with a floor, a sky, a
light and colours added, and nothing that moves changed (same joints, same ``qpos`` layout).
"""

from __future__ import annotations

import functools

import mujoco
import numpy as np

from harness.robot.description import RobotDescription
from harness.robot.model import load_robot
from harness.robot.two_arms import INTERFACE, PREFIXES, TwoArmDescription, load_scene

FLOOR = "render/floor"
# Arm 1 light grey, arm 2 light blue (two arms told apart), the carried object wood-coloured.
ARM_RGBA = ((0.9, 0.9, 0.9, 1.0), (0.6, 0.72, 0.92, 1.0))
OBJECT_RGBA = (0.82, 0.6, 0.34, 1.0)
_DT = 0.001  # [s] the model's time step: no simulation runs on a picture's model


def _decorate(spec: mujoco.MjSpec) -> None:
    """Add the floor (at z = 0, moved per picture), a sky, a light; keep render-only geoms."""
    # The robot's URDF compiler discards geoms that collide with nothing: the floor is one.
    spec.compiler.discardvisual = False
    spec.add_texture(
        name="render/sky",
        type=mujoco.mjtTexture.mjTEXTURE_SKYBOX,
        builtin=mujoco.mjtBuiltin.mjBUILTIN_GRADIENT,
        rgb1=[1.0, 1.0, 1.0],
        rgb2=[0.78, 0.8, 0.83],
        width=64,
        height=64,
    )
    spec.add_texture(
        name="render/grid",
        type=mujoco.mjtTexture.mjTEXTURE_2D,
        builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER,
        rgb1=[0.8, 0.8, 0.8],
        rgb2=[0.7, 0.7, 0.7],
        width=64,
        height=64,
    )
    material = spec.add_material(name="render/floor", texrepeat=[10, 10])
    material.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "render/grid"
    spec.worldbody.add_geom(
        name=FLOOR,
        type=mujoco.mjtGeom.mjGEOM_PLANE,
        size=[2.5, 2.5, 0.05],
        material="render/floor",
        contype=0,
        conaffinity=0,
    )
    # A light from above that casts no shadow (shadow maps speckle thin drawn geoms), and the
    # camera's head light.
    spec.worldbody.add_light(
        name="render/sun",
        pos=[1.0, -1.0, 4.0],
        dir=[-0.25, 0.25, -1.0],
        type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL,
        diffuse=[0.45, 0.45, 0.45],
        castshadow=False,
    )
    spec.visual.headlight.diffuse = [0.5, 0.5, 0.5]
    spec.visual.headlight.ambient = [0.32, 0.32, 0.32]


def _compile(spec: mujoco.MjSpec, reference: mujoco.MjModel) -> mujoco.MjModel:
    model = spec.compile()
    if model.nq != reference.nq or model.njnt != reference.njnt:
        raise RuntimeError("the picture's model must have the simulated model's joints")
    return model


@functools.cache
def arm_model(description: RobotDescription) -> mujoco.MjModel:
    """One arm's picture model (its tool site ``tcp`` as in the simulation)."""
    robot = load_robot(description)
    spec = robot.mujoco_spec(_DT)
    _decorate(spec)
    for geom in spec.geoms:
        if geom.name != FLOOR:
            geom.rgba = ARM_RGBA[0]
    return _compile(spec, robot.mujoco_model(_DT))


@functools.cache
def two_arm_model(description: TwoArmDescription) -> mujoco.MjModel:
    """The two-arm scene's picture model: arm 1 grey, arm 2 blue, the object wood-coloured."""
    scene = load_scene(description)
    spec = scene.mujoco_spec(_DT)
    _decorate(spec)
    for geom in spec.geoms:
        if geom.name.startswith(INTERFACE):
            geom.rgba = OBJECT_RGBA
        elif geom.name != FLOOR:
            geom.rgba = ARM_RGBA[1] if geom.name.startswith(PREFIXES[1]) else ARM_RGBA[0]
    return _compile(spec, scene.mujoco_model(_DT))


def place_floor(model: mujoco.MjModel, lowest_z: float) -> None:
    """Put the floor at z = 0, or just below ``lowest_z`` [m] when the scene reaches lower."""
    model.geom_pos[model.geom(FLOOR).id, 2] = min(0.0, lowest_z - 0.01)


def geom_corners(model: mujoco.MjModel, data: mujoco.MjData) -> np.ndarray:
    """The world corners of every geom's bounding box but the floor's [m], (8 ngeom', 3), at
    ``data``'s kinematics: what a camera must see."""
    keep = np.array([model.geom_type[i] != mujoco.mjtGeom.mjGEOM_PLANE for i in range(model.ngeom)])
    aabb = model.geom_aabb[keep]  # centre (3) and half sizes (3), geom frame
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=float)
    local = aabb[:, None, :3] + signs[None] * aabb[:, None, 3:]
    R = data.geom_xmat[keep].reshape(-1, 3, 3)
    return (np.einsum("gij,gkj->gki", R, local) + data.geom_xpos[keep][:, None, :]).reshape(-1, 3)
