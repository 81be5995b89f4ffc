"""A scene of N arms (N ≥ 1), each its own robot, optionally holding one rigid object together.

A :class:`SceneDescription` lists the arms, each a :class:`SceneArm`: its robot (any shipped
model or a URDF, as :class:`~harness.robot.description.RobotDescription` says, with its own base pose
in the world) and, when the scene has a shared object, its *grasp*, the pose of its tool frame in
the object's frame ``O``. The arms may be different robots. The optional :class:`SharedObject`
is a rigid box (its mass, size and a solid box's inertia) whose frame ``O`` has its origin at
its centre of mass; it carries the *hook*, where the load acts.

The *load point* is the hook when there is an object; a single arm without one (N = 1, the
single-arm experiments) takes the load at its tool point.

:class:`Scene` builds the models:

- Pinocchio's model of each arm alone, at its base pose (what the predictions use);
- one MuJoCo model through ``MjSpec``. A single arm without an object is exactly the arm's own
  model (:meth:`Robot.mujoco_model`, the same object), so that single-arm data do not change.
  Otherwise each arm's spec, as :meth:`Robot.mujoco_spec` makes it, is attached with the name
  prefix ``arm{i}/`` (``arm1/``, ``arm2/``, ...); the object is a free body named
  ``interface`` (the paper's word) with its box geometry and explicit inertia, a site at each
  grasp (``interface/end{i}``) and one at the hook (``interface/hook``); the chain is closed by
  one site-to-site weld per arm (``weld{i}``), welding the arm's ``tcp`` site to its end of the
  object. For two arms this is the model :class:`~harness.robot.two_arms.TwoArmScene` builds
  (a test checks the compiled models byte for byte).

The arms' trees are separate: the mass matrix is block-diagonal, each arm's block its own, and
the arms are coupled only through the welds' constraint forces. The model's dofs are arm 1's,
arm 2's, ..., then the object's free joint (``qpos`` x, y, z, qw, qx, qy, qz of ``O``).
"""

from __future__ import annotations

import functools
import itertools
from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import mujoco
import numpy as np
import pinocchio

from harness.errors import HarnessError
from harness.robot.description import RobotDescription
from harness.robot.model import TCP_SITE, load_robot

OBJECT = "interface"
HOOK_SITE = f"{OBJECT}/hook"
IDENTITY_POSE = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


class SceneError(HarnessError):
    """A scene that cannot be built: the message names the arm and what is wrong."""


def arm_prefix(arm: int) -> str:
    """The MuJoCo name prefix of arm ``arm`` (0-based) in a scene of several arms: ``arm1/``..."""
    return f"arm{arm + 1}/"


def end_site(arm: int) -> str:
    """The object's site where arm ``arm`` (0-based) holds it: ``interface/end1``..."""
    return f"{OBJECT}/end{arm + 1}"


def weld_name(arm: int) -> str:
    """The weld of arm ``arm`` (0-based) to the object: ``weld1``..."""
    return f"weld{arm + 1}"


def pose_se3(pose: Sequence[float] | np.ndarray) -> pinocchio.SE3:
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
class SceneArm:
    """One arm of a scene.

    Attributes:
        robot: which robot, with its base pose in the world (``robot.base_pose``).
        grasp: the pose of its tool frame in the object's frame O, (x, y, z [m], roll, pitch,
            yaw [rad]); None in a scene without an object.
    """

    robot: RobotDescription
    grasp: tuple[float, ...] | None = None

    def resolved(self) -> dict[str, object]:
        """JSON-ready, for the manifest."""
        return {"robot": self.robot.resolved(), "grasp": None if self.grasp is None else list(self.grasp)}


@dataclass(frozen=True)
class SharedObject:
    """The rigid object the arms hold, in its frame O (origin at its centre of mass).

    Attributes:
        mass_kg: its mass [kg].
        size_m: the full lengths of its box along O's x, y, z [m]; its inertia is a solid
            box's of that size and mass.
        hook_m: the hook, where the load acts, in O [m].
    """

    mass_kg: float = 0.5
    size_m: tuple[float, float, float] = (0.3, 0.06, 0.06)
    hook_m: tuple[float, float, float] = (0.0, 0.0, -0.05)

    def inertia(self) -> np.ndarray:
        """The principal moments of inertia of the solid box about its centre, along O's axes
        [kg·m²], (3,)."""
        a, b, c = self.size_m
        return self.mass_kg / 12.0 * np.array([b * b + c * c, a * a + c * c, a * a + b * b])

    def resolved(self) -> dict[str, object]:
        """JSON-ready, for the manifest."""
        return {"mass_kg": self.mass_kg, "size_m": list(self.size_m), "hook_m": list(self.hook_m)}


@dataclass(frozen=True)
class WeldParameters:
    """How stiff MuJoCo's welds are (its soft-constraint parameters).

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
class SceneDescription:
    """The arms, the object they hold (if any) and how the chain is closed.

    Attributes:
        arms: the arms, at least one.
        shared_object: the object every arm holds by its tool point, or None (a single arm,
            loaded at its tool point).
        weld: the welds' stiffness (with an object).

    Raises:
        SceneError: no arm; several arms without an object; an arm without a grasp in a scene
            with an object, or with one in a scene without.
    """

    arms: tuple[SceneArm, ...]
    shared_object: SharedObject | None = None
    weld: WeldParameters = field(default_factory=WeldParameters)

    def __post_init__(self) -> None:
        if not self.arms:
            raise SceneError("a scene needs at least one arm")
        if self.shared_object is None and len(self.arms) > 1:
            raise SceneError(f"{len(self.arms)} arms need a shared object to hold: the load acts on it")
        for i, arm in enumerate(self.arms):
            if self.shared_object is not None and arm.grasp is None:
                raise SceneError(f"arms[{i}].grasp: an arm holding the object needs its grasp")
            if self.shared_object is None and arm.grasp is not None:
                raise SceneError(f"arms[{i}].grasp: there is no object to hold")
            if arm.grasp is not None and (len(arm.grasp) != 6 or not np.isfinite(arm.grasp).all()):
                raise SceneError(f"arms[{i}].grasp: must be 6 finite numbers, got {list(arm.grasp)}")

    @classmethod
    def single(cls, robot: RobotDescription) -> SceneDescription:
        """One arm, loaded at its tool point."""
        return cls(arms=(SceneArm(robot),))

    @property
    def n_arms(self) -> int:
        """How many arms."""
        return len(self.arms)

    def resolved(self) -> dict[str, object]:
        """JSON-ready, for the manifest."""
        out: dict[str, object] = {"arms": [arm.resolved() for arm in self.arms]}
        if self.shared_object is not None:
            out["shared_object"] = self.shared_object.resolved()
            out["weld"] = self.weld.resolved()
        return out


class Scene:
    """The arms' models and the scene's MuJoCo model of a :class:`SceneDescription`.

    Attributes:
        description: what it was built from.
        arms: each arm, a :class:`Robot` at its base pose (its Pinocchio model is the one the
            predictions use).
        n_arms: their number.
        dofs: each arm's dofs in the MuJoCo model (and in a configuration's joint vector).
        nv_arms: the arms' joints together.
        has_object: whether the arms hold a shared object.
        object_qpos: the object's free-joint coordinates in ``qpos``; None without an object.
        tool_sites: each arm's tool site in the MuJoCo model.
        load_site: the site of the load point (the hook, or the single arm's tool point).
        T_O_tcp: each arm's grasp, the pose of its tool frame in O (identity without an
            object: then O is the tool frame).
        p_O_hook: the hook in O [m], (3,) (zero without an object: the tool point).
    """

    def __init__(self, description: SceneDescription) -> None:
        self.description = description
        self.arms = tuple(load_robot(arm.robot) for arm in description.arms)
        self.n_arms = len(self.arms)
        starts = np.concatenate(([0], np.cumsum([arm.nv for arm in self.arms])))
        self.dofs = tuple(range(int(a), int(b)) for a, b in itertools.pairwise(starts))
        self.nv_arms = int(starts[-1])
        self.has_object = description.shared_object is not None
        self.object_qpos = slice(self.nv_arms, self.nv_arms + 7) if self.has_object else None
        if self.has_object:
            self.tool_sites = tuple(f"{arm_prefix(i)}{TCP_SITE}" for i in range(self.n_arms))
            self.load_site = HOOK_SITE
            self.T_O_tcp = tuple(pose_se3(arm.grasp) for arm in description.arms)  # type: ignore[arg-type]
            assert description.shared_object is not None
            self.p_O_hook = np.asarray(description.shared_object.hook_m, dtype=float)
        else:
            self.tool_sites = (TCP_SITE,)
            self.load_site = TCP_SITE
            self.T_O_tcp = (pinocchio.SE3.Identity(),)
            self.p_O_hook = np.zeros(3)
        self._models: dict[tuple[float, bool, bool], mujoco.MjModel] = {}

    @property
    def shared_object(self) -> SharedObject | None:
        """The object the arms hold, or None."""
        return self.description.shared_object

    @property
    def object_mass_kg(self) -> float:
        """The object's mass [kg], zero without one."""
        return 0.0 if self.shared_object is None else self.shared_object.mass_kg

    def split(self, q: np.ndarray) -> tuple[np.ndarray, ...]:
        """Each arm's joints of configurations of the whole scene, q [rad] (k, nv_arms)."""
        return tuple(q[..., d.start : d.stop] for d in self.dofs)

    def mujoco_model(self, dt: float, *, contacts: bool = False, stops: bool = False) -> mujoco.MjModel:
        """The scene's MuJoCo model, built once per time step and setting.

        Args:
            dt: time step [s].
            contacts: keep collision detection and joint limits on (the collision check).
            stops: keep the arms' (stiff) joint limits on, contacts off (``joint_limits =
                "stop"``). Without either, the simulations run without contacts and limits, as
                for one arm.
        """
        if not self.has_object:
            return self.arms[0].mujoco_model(dt, contacts=contacts, stops=stops)
        key = (dt, contacts, stops)
        if key not in self._models:
            self._models[key] = self._build(dt, contacts, stops)
        return self._models[key]

    def _build(self, dt: float, contacts: bool, stops: bool) -> mujoco.MjModel:
        spec = mujoco.MjSpec()
        # What each arm's URDF spec sets for its own compiler and options (the attach keeps
        # the parent's).
        spec.compiler.fusestatic = True
        spec.compiler.discardvisual = True
        spec.compiler.balanceinertia = False
        spec.option.timestep = dt
        if not contacts:
            spec.option.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT
        if not contacts and not stops:
            spec.option.disableflags |= mujoco.mjtDisableBit.mjDSBL_LIMIT
        for i, arm in enumerate(self.arms):
            spec.attach(
                arm.mujoco_spec(dt, contacts=contacts, stops=stops),
                prefix=arm_prefix(i),
                frame=spec.worldbody.add_frame(),
            )
        shape = self.shared_object
        assert shape is not None
        body = spec.worldbody.add_body(
            name=OBJECT, mass=shape.mass_kg, inertia=shape.inertia(), explicitinertial=True
        )
        body.add_freejoint(name=OBJECT)
        body.add_geom(
            name=f"{OBJECT}/bar",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=0.5 * np.asarray(shape.size_m, dtype=float),
            density=0.0,
        )
        for i, T in enumerate(self.T_O_tcp):
            body.add_site(name=end_site(i), pos=T.translation, quat=quat_wxyz(T.rotation))
        body.add_site(name=HOOK_SITE, pos=self.p_O_hook)
        weld = self.description.weld
        # Site-to-site welds hold the two site frames together; of ``data`` only the torque
        # scale (index 10) is used.
        data = np.zeros(12)
        data[10] = 1.0
        for i, tool in enumerate(self.tool_sites):
            spec.add_equality(
                name=weld_name(i),
                type=mujoco.mjtEq.mjEQ_WELD,
                objtype=mujoco.mjtObj.mjOBJ_SITE,
                name1=tool,
                name2=end_site(i),
                data=data,
                solref=list(weld.solref),
                solimp=list(weld.solimp),
            )
        try:
            model = spec.compile()
        except ValueError as exc:
            raise SceneError(f"MuJoCo cannot build the scene: {exc}") from None
        expected = [f"{arm_prefix(i)}{name}" for i, arm in enumerate(self.arms) for name in arm.joint_names]
        names = [model.joint(j).name for j in range(model.njnt - 1)]
        if names != expected or model.nv != self.nv_arms + 6:
            raise SceneError(f"the scene's joints {names} are not the arms' {expected}")
        return model

    def tool_targets(self, T_world_O: pinocchio.SE3) -> tuple[pinocchio.SE3, ...]:
        """Each arm's tool pose in the world when the object is at ``T_world_O``."""
        return tuple(T_world_O * T for T in self.T_O_tcp)

    def qpos(self, q: np.ndarray, T_world_O: Sequence[pinocchio.SE3] | None = None) -> np.ndarray:
        """MuJoCo's ``qpos`` of configurations: every arm's joints [rad] (k, nv_arms), and with
        an object its poses (k of them), (k, nq)."""
        q = np.atleast_2d(q)
        if not self.has_object:
            return q.copy()
        if T_world_O is None or len(T_world_O) != len(q):
            raise ValueError("a scene with an object needs one object pose per configuration")
        n = self.nv_arms
        out = np.zeros((len(q), n + 7))
        out[:, :n] = q
        for i, T in enumerate(T_world_O):
            out[i, n : n + 3] = T.translation
            out[i, n + 3 :] = quat_wxyz(T.rotation)
        return out


def ring_of_arms(
    robots: Sequence[RobotDescription],
    shared_object: SharedObject,
    *,
    base_radius_m: float,
    grasp_radius_m: float,
    first_angle_rad: float = np.pi,
    weld: WeldParameters | None = None,
) -> SceneDescription:
    """r arms around the object, evenly spaced, each facing it (the paper's Fig. 3 for r = 2).

    Arm i stands at the angle θ_i = ``first_angle_rad`` + 2π i / r about the world's z axis,
    its base at ``base_radius_m`` (cos θ_i, sin θ_i, 0) turned by θ_i + π about z (facing the
    centre); it holds the object at ``grasp_radius_m`` (cos θ_i, sin θ_i, 0) in O, its tool axis
    pointing down (roll π) and its hand turned as its base (yaw θ_i + π). With r = 2 and
    θ_0 = π this is the two-arm scenario's scene (bases at x = ∓0.725 m for a radius of 0.725).

    Args:
        robots: each arm's robot (its own ``base_pose`` is replaced).
        shared_object: the object.
        base_radius_m: the bases' distance from the world's z axis [m].
        grasp_radius_m: the grasps' distance from the object's centre [m].
        first_angle_rad: θ_0 [rad].
        weld: the welds' stiffness (MuJoCo's stiffest at 1 ms when None).
    """
    r = len(robots)
    arms = []
    for i, robot in enumerate(robots):
        theta = first_angle_rad + 2.0 * np.pi * i / r
        c, s = float(np.cos(theta)), float(np.sin(theta))
        yaw = float(np.arctan2(-s, -c))  # θ + π, in (−π, π]
        base = (base_radius_m * c, base_radius_m * s, 0.0, 0.0, 0.0, yaw)
        grasp = (grasp_radius_m * c, grasp_radius_m * s, 0.0, np.pi, 0.0, yaw)
        arms.append(SceneArm(replace(robot, base_pose=base), grasp))
    return SceneDescription(
        arms=tuple(arms), shared_object=shared_object, weld=WeldParameters() if weld is None else weld
    )


@functools.cache
def load_scene(description: SceneDescription) -> Scene:
    """The scene of a description, built once per process."""
    return Scene(description)
