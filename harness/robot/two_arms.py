"""Two arms holding one rigid object: the closed-chain scene of the paper's section V-C (Fig. 3).

Two copies of one arm, each its own :class:`~harness.robot.model.Robot` (Pinocchio and MuJoCo
from the same URDF, at its own base pose), hold a rigid *interface* by their tool points. Its
frame ``I`` has its origin at the interface's centre of mass; the scene gives the pose in ``I``
of each arm's tool frame (``T_I_tcp1``, ``T_I_tcp2``: how each hand holds it) and of the
*hook*, the point where the load hangs.

In MuJoCo the scene is one model built through ``MjSpec``: the two arms' specs, as
:meth:`Robot.mujoco_spec` makes them, attached with the name prefixes ``arm1/`` and ``arm2/``;
the interface a free body (its box geometry, mass and inertia set explicitly) carrying a site
at each tool frame's place (``interface/end1``, ``interface/end2``) and one at the hook
(``interface/hook``); the chain closed by two site-to-site weld equality constraints, each
welding an arm's ``tcp`` site to its end of the interface. MuJoCo's constraints are soft: the
weld's ``solref`` and ``solimp`` set how far it gives under load, which the simulation measures
(:mod:`harness.simulation.two_arms`).

The arms' trees are separate: the mass matrix is block-diagonal, each arm's block its own,
and the arms are coupled only through the welds' constraint forces. The model's dofs are arm
1's, arm 2's, then the interface's free joint (position of ``I`` in the world and its
orientation, ``qpos`` (x, y, z, qw, qx, qy, qz)).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field, replace

import mujoco
import numpy as np
import pinocchio

from harness.robot.description import RobotDescription
from harness.robot.model import TCP_SITE, load_robot

PREFIXES = ("arm1/", "arm2/")
INTERFACE = "interface"
HOOK_SITE = "interface/hook"
END_SITES = ("interface/end1", "interface/end2")
TOOL_SITES = tuple(f"{prefix}{TCP_SITE}" for prefix in PREFIXES)
WELDS = ("weld1", "weld2")
_IDENTITY = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


def pose_se3(pose: tuple[float, ...] | np.ndarray) -> pinocchio.SE3:
    """The rigid transform of a pose (x, y, z [m], roll, pitch, yaw [rad]), URDF convention
    R = Rz(yaw) Ry(pitch) Rx(roll)."""
    x, y, z, roll, pitch, yaw = (float(v) for v in pose)
    return pinocchio.SE3(pinocchio.rpy.rpyToMatrix(roll, pitch, yaw), np.array([x, y, z]))


def quat_wxyz(R: np.ndarray) -> np.ndarray:
    """Unit quaternion (w, x, y, z) of a rotation matrix, MuJoCo's convention."""
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, np.ascontiguousarray(R, dtype=float).reshape(-1))
    return quat


@dataclass(frozen=True)
class InterfaceGeometry:
    """The rigid object both arms hold, in its frame ``I`` (origin at its centre of mass).

    Attributes:
        mass_kg: its mass [kg].
        size_m: the full lengths of its box along I's x, y, z [m]; its inertia is a solid
            box's of that size and mass.
        tcp_1: the pose of arm 1's tool frame in I (x, y, z [m], roll, pitch, yaw [rad]).
        tcp_2: the pose of arm 2's tool frame in I.
        hook_m: the hook, where the load acts, in I [m].
    """

    mass_kg: float = 0.5
    size_m: tuple[float, float, float] = (0.3, 0.06, 0.06)
    tcp_1: tuple[float, ...] = (-0.15, 0.0, 0.0, np.pi, 0.0, 0.0)
    tcp_2: tuple[float, ...] = (0.15, 0.0, 0.0, np.pi, 0.0, np.pi)
    hook_m: tuple[float, float, float] = (0.0, 0.0, -0.05)

    def inertia(self) -> np.ndarray:
        """The principal moments of inertia of the solid box about its centre, along I's axes
        [kg·m²], (3,)."""
        a, b, c = self.size_m
        return self.mass_kg / 12.0 * np.array([b * b + c * c, a * a + c * c, a * a + b * b])

    def T_I_tcp(self, arm: int) -> pinocchio.SE3:
        """The pose of arm ``arm``'s (0 or 1) tool frame in I."""
        return pose_se3(self.tcp_1 if arm == 0 else self.tcp_2)

    def resolved(self) -> dict[str, object]:
        """JSON-ready, for the manifest."""
        return {
            "mass_kg": self.mass_kg,
            "size_m": list(self.size_m),
            "tcp_1": list(self.tcp_1),
            "tcp_2": list(self.tcp_2),
            "hook_m": list(self.hook_m),
        }


@dataclass(frozen=True)
class WeldParameters:
    """How stiff MuJoCo's two welds are (its soft-constraint parameters).

    Attributes:
        solref: (time constant [s], damping ratio), or (−stiffness, −damping) in MuJoCo's
            direct form; a time constant below two time steps is raised to it by MuJoCo.
        solimp: (d0, dwidth, width [m], midpoint, power): the impedance, the share of the
            constraint's error that it removes; towards 1, stiffer.
    """

    solref: tuple[float, float] = (0.002, 1.0)
    solimp: tuple[float, float, float, float, float] = (0.9999, 0.9999, 0.001, 0.5, 2.0)

    def resolved(self) -> dict[str, object]:
        """JSON-ready, for the manifest."""
        return {"solref": list(self.solref), "solimp": list(self.solimp)}


@dataclass(frozen=True)
class TwoArmDescription:
    """Which arm, where the two copies stand, what they hold and how the chain is closed.

    Attributes:
        arm: the arm, both copies (its own ``base_pose`` is ignored: each copy has its own).
        base_pose_1, base_pose_2: each copy's base in the world, (x, y, z [m], roll, pitch,
            yaw [rad]), URDF convention.
        interface: the object they hold.
        weld: the welds' stiffness.
    """

    arm: RobotDescription
    base_pose_1: tuple[float, ...] = (-0.725, 0.0, 0.0, 0.0, 0.0, 0.0)
    base_pose_2: tuple[float, ...] = (0.725, 0.0, 0.0, 0.0, 0.0, np.pi)
    interface: InterfaceGeometry = field(default_factory=InterfaceGeometry)
    weld: WeldParameters = field(default_factory=WeldParameters)

    def arm_description(self, arm: int) -> RobotDescription:
        """The description of copy ``arm`` (0 or 1), at its base pose."""
        pose = self.base_pose_1 if arm == 0 else self.base_pose_2
        return replace(self.arm, base_pose=tuple(float(v) for v in pose))

    def resolved(self) -> dict[str, object]:
        """JSON-ready, for the manifest."""
        return {
            "base_pose_1": list(self.base_pose_1),
            "base_pose_2": list(self.base_pose_2),
            "interface": self.interface.resolved(),
            "weld": self.weld.resolved(),
        }


class TwoArmScene:
    """Both arms' models and the closed-chain MuJoCo model of a :class:`TwoArmDescription`.

    Attributes:
        description: what it was built from.
        arms: the two arms, each a :class:`Robot` at its base pose (its Pinocchio model is the
            one the predictions use).
        nv_arm: joints of one arm.
        dofs: each arm's dofs in the MuJoCo model, (range, range).
        interface_qpos: the interface's free-joint coordinates in ``qpos``.
        T_I_tcp: the pose in I of each arm's tool frame.
        p_I_hook: the hook in I [m], (3,).
    """

    def __init__(self, description: TwoArmDescription) -> None:
        self.description = description
        self.arms = (load_robot(description.arm_description(0)), load_robot(description.arm_description(1)))
        self.nv_arm = self.arms[0].nv
        n = self.nv_arm
        self.dofs = (range(0, n), range(n, 2 * n))
        self.interface_qpos = slice(2 * n, 2 * n + 7)
        self.T_I_tcp = (description.interface.T_I_tcp(0), description.interface.T_I_tcp(1))
        self.p_I_hook = np.asarray(description.interface.hook_m, dtype=float)
        self._models: dict[tuple[float, bool], mujoco.MjModel] = {}

    @property
    def name(self) -> str:
        """The arm's name."""
        return self.arms[0].name

    def mujoco_model(self, dt: float, *, contacts: bool = False) -> mujoco.MjModel:
        """The closed-chain MuJoCo model, built once per time step and contact setting.

        Args:
            dt: time step [s].
            contacts: keep collision detection and joint limits on (the collision check); the
                simulations run without either, as for one arm.
        """
        key = (dt, contacts)
        if key not in self._models:
            self._models[key] = self._build(dt, contacts)
        return self._models[key]

    def _build(self, dt: float, contacts: bool) -> mujoco.MjModel:
        model = self.mujoco_spec(dt, contacts=contacts).compile()
        expected = [f"{p}{name}" for p in PREFIXES for name in self.arms[0].joint_names]
        names = [model.joint(i).name for i in range(model.njnt - 1)]
        if names != expected or model.nv != 2 * self.nv_arm + 6:
            raise RuntimeError(f"the two-arm model's joints {names} are not the arms' {expected}")
        return model

    def mujoco_spec(self, dt: float, *, contacts: bool = False) -> mujoco.MjSpec:
        """A fresh, uncompiled ``MjSpec`` of the scene, as :meth:`mujoco_model` compiles it
        (a picture adds its floor and lights to it, :mod:`harness.render.scene_model`)."""
        spec = mujoco.MjSpec()
        # What each arm's URDF spec sets for its own compiler and options (the attach keeps
        # the parent's).
        spec.compiler.fusestatic = True
        spec.compiler.discardvisual = True
        spec.compiler.balanceinertia = False
        spec.option.timestep = dt
        if not contacts:
            spec.option.disableflags |= (
                mujoco.mjtDisableBit.mjDSBL_CONTACT | mujoco.mjtDisableBit.mjDSBL_LIMIT
            )
        for arm, prefix in zip(self.arms, PREFIXES, strict=True):
            spec.attach(
                arm.mujoco_spec(dt, contacts=contacts), prefix=prefix, frame=spec.worldbody.add_frame()
            )
        geometry = self.description.interface
        body = spec.worldbody.add_body(
            name=INTERFACE,
            mass=geometry.mass_kg,
            inertia=geometry.inertia(),
            explicitinertial=True,
        )
        body.add_freejoint(name=INTERFACE)
        body.add_geom(
            name=f"{INTERFACE}/bar",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=0.5 * np.asarray(geometry.size_m, dtype=float),
            density=0.0,
        )
        for site, T in zip(END_SITES, self.T_I_tcp, strict=True):
            body.add_site(name=site, pos=T.translation, quat=quat_wxyz(T.rotation))
        body.add_site(name=HOOK_SITE, pos=self.p_I_hook)
        weld = self.description.weld
        # Site-to-site welds hold the two site frames together; of ``data`` only the torque
        # scale (index 10) is used.
        data = np.zeros(12)
        data[10] = 1.0
        for name, tool, end in zip(WELDS, TOOL_SITES, END_SITES, strict=True):
            spec.add_equality(
                name=name,
                type=mujoco.mjtEq.mjEQ_WELD,
                objtype=mujoco.mjtObj.mjOBJ_SITE,
                name1=tool,
                name2=end,
                data=data,
                solref=list(weld.solref),
                solimp=list(weld.solimp),
            )
        return spec

    def tool_targets(self, T_world_I: pinocchio.SE3) -> tuple[pinocchio.SE3, pinocchio.SE3]:
        """Each arm's tool pose in the world when the interface is at ``T_world_I``."""
        return T_world_I * self.T_I_tcp[0], T_world_I * self.T_I_tcp[1]

    def qpos(self, q_1: np.ndarray, q_2: np.ndarray, T_world_I: list[pinocchio.SE3]) -> np.ndarray:
        """MuJoCo's ``qpos`` of configurations: both arms' joints [rad] (k, nv_arm) each, and the
        interface's pose, (k, nq)."""
        k, n = len(q_1), self.nv_arm
        out = np.zeros((k, 2 * n + 7))
        out[:, :n], out[:, n : 2 * n] = q_1, q_2
        for i, T in enumerate(T_world_I):
            out[i, 2 * n : 2 * n + 3] = T.translation
            out[i, 2 * n + 3 :] = quat_wxyz(T.rotation)
        return out


@functools.cache
def load_scene(description: TwoArmDescription) -> TwoArmScene:
    """The scene of a description, built once per process."""
    return TwoArmScene(description)
