"""A serial arm, one URDF for both the simulator (MuJoCo) and the predictions (Pinocchio).

A :class:`~harness.robot.description.RobotDescription` says which arm a scenario uses: a robot shipped by
example-robot-data (``panda``, ``ur5``, ``xarm7``, ``kinova``) or the user's own URDF and SRDF;
its tool frame; the joints held fixed, with their values; and the pose of its base in the
world. :class:`Robot` builds both models from that one file:

- Pinocchio's model, with the locked joints removed by ``buildReducedModel``;
- MuJoCo's, through ``MjSpec``: the locked joints deleted and their bodies set at the locked
  value, and the tool point a site on the body that carries the tool frame's parent joint,
  at the frame's placement read from Pinocchio (MuJoCo fuses fixed links into their parents,
  so a fixed tool frame has no body of its own). Geoms are named ``<URDF link>/<index>`` so
  that contacts map back to the links the SRDF names, even after fusion. The URDF's joint
  friction (the xArm7's 1 N·m) is left out: it is an imperfection of the plant, not part of
  the model the controllers and the predictions share.

Both models have the same joints in the same order; a test checks that they agree on the mass
matrix, the tool Jacobian, gravity and the tool pose for every shipped robot. Continuous joints
(no limits) are angles in the harness; Pinocchio stores them as (cos, sin), which
:meth:`Robot.pin_configuration` converts to.
"""

from __future__ import annotations

import contextlib
import functools
import os
import re
import sys
import tempfile
import xml.etree.ElementTree as ET
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import pinocchio

from harness.errors import RobotModelError
from harness.robot import catalog
from harness.robot.description import DEFAULT_ROBOT, IDENTITY_POSE, JointLimits, RobotDescription

TCP_SITE = "tcp"
# Joint stops (MuJoCo's limit constraints) made stiff: a 2 ms time constant (MuJoCo's floor at
# a 1 ms step) and an impedance of 0.9999 at once, instead of 20 ms and 0.9-0.95.
STOP_SOLREF = (0.002, 1.0)
STOP_SOLIMP = (0.9999, 0.9999, 0.001, 0.5, 2.0)
# [rad or m]: a joint this close to its limit is at it. Stops hold a joint at or micro-radians
# beyond its limit; a joint at rest this close to one by chance is unlikely.
AT_LIMIT_TOL = 1e-6


def _rotation_rpy(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """R = Rz(yaw) Ry(pitch) Rx(roll), the URDF's fixed-axis convention."""
    return pinocchio.rpy.rpyToMatrix(roll, pitch, yaw)


def _quat_of(R: np.ndarray) -> np.ndarray:
    """Unit quaternion (w, x, y, z) of a rotation matrix."""
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, np.ascontiguousarray(R).reshape(-1))
    return quat


class Robot:
    """Both models of one arm, built from its description.

    Attributes:
        description: what it was built from.
        pin_model: Pinocchio's model, locked joints removed.
        tcp_frame_id: the tool frame's id in ``pin_model``.
        joint_names: the moving joints, in the models' order.
        nv: their number.
        limited: whether each joint has a range (False for continuous joints), (nv,).
        q_lower, q_upper: the joint range [rad or m], (nv,); ±inf where unlimited.

    Raises:
        RobotModelError: a file is missing or unreadable, the tool frame or a locked joint is
            not in the model (the message lists what is), or the arm has a joint the harness
            cannot handle. Its ``key`` names the ``[robot]`` scenario key at fault.
    """

    def __init__(self, description: RobotDescription) -> None:
        self.description = description
        urdf, srdf = description.files()
        if not urdf.is_file():
            raise RobotModelError(f"no URDF at {urdf}", key="urdf")
        if srdf is not None and not srdf.is_file():
            raise RobotModelError(f"no SRDF at {srdf}", key="srdf")
        self._urdf, self._srdf = urdf, srdf
        full = _read_urdf(urdf)
        # The SRDF is read now, so that a bad one is refused with the scenario, not in a worker.
        self._disabled_pairs = frozenset() if srdf is None else _read_srdf(srdf)
        all_joints = list(full.names)[1:]
        locked = dict(description.locked_joints)
        unknown = [name for name in locked if name not in all_joints]
        if unknown:
            raise RobotModelError(
                f"no joint {', '.join(map(repr, unknown))} in {urdf.name}; joints: {', '.join(all_joints)}",
                key="locked_joints",
            )
        q_ref = pinocchio.neutral(full)
        for name, value in locked.items():
            joint = full.joints[full.getJointId(name)]
            if joint.nq != 1:
                raise RobotModelError(
                    f"joint {name!r} cannot be locked: only 1-dof joints can", "locked_joints"
                )
            lower, upper = full.lowerPositionLimit[joint.idx_q], full.upperPositionLimit[joint.idx_q]
            if not lower <= value <= upper:
                raise RobotModelError(
                    f"joint {name!r} locked at {value:g} is outside its range [{lower:g}, {upper:g}]",
                    key=f"locked_joints.{name}",
                )
            q_ref[joint.idx_q] = value
        if len(locked) == len(all_joints):
            raise RobotModelError(
                f"every joint of {urdf.name} is locked ({', '.join(all_joints)}): at least one must move",
                key="locked_joints",
            )
        model = pinocchio.buildReducedModel(full, [full.getJointId(n) for n in locked], q_ref)
        if not model.existFrame(description.tcp_frame):
            frames = sorted({f.name for f in model.frames} - {"universe"})
            raise RobotModelError(
                f"no frame {description.tcp_frame!r} in {urdf.name}; frames: {', '.join(frames)}",
                key="tcp_frame",
            )
        self.tcp_frame_id = model.getFrameId(description.tcp_frame)
        if model.frames[self.tcp_frame_id].parentJoint == 0:
            raise RobotModelError(
                f"frame {description.tcp_frame!r} is not moved by any joint of {urdf.name}", key="tcp_frame"
            )
        self.joint_names = tuple(model.names[1:])
        self.nv = model.nv
        self._continuous = np.zeros(self.nv, dtype=bool)
        self.q_lower = np.full(self.nv, -np.inf)
        self.q_upper = np.full(self.nv, np.inf)
        for joint_id in range(1, model.njoints):
            joint = model.joints[joint_id]
            name = model.names[joint_id]
            if joint.nv != 1 or joint.nq not in (1, 2):
                raise RobotModelError(
                    f"joint {name!r} ({joint.shortname()}) is not revolute, continuous or prismatic", "urdf"
                )
            if joint.nq == 2:
                self._continuous[joint.idx_v] = True
            else:
                self.q_lower[joint.idx_v] = model.lowerPositionLimit[joint.idx_q]
                self.q_upper[joint.idx_v] = model.upperPositionLimit[joint.idx_q]
        self.limited = ~self._continuous
        self._idx_q = np.array([model.joints[j].idx_q for j in range(1, model.njoints)])
        _place_base(model, description.base_pose)
        self.pin_model = model
        self._mujoco_models: dict[tuple[float, bool, bool], mujoco.MjModel] = {}

    @property
    def name(self) -> str:
        """The robot's name."""
        return self.description.name

    def joint_limits(self) -> JointLimits:
        """The joints' position range, largest speed and torque, from the URDF."""
        model = self.pin_model
        return JointLimits(
            q_lower=tuple(self.q_lower.tolist()),
            q_upper=tuple(self.q_upper.tolist()),
            velocity=tuple(np.asarray(model.velocityLimit, dtype=float).tolist()),
            effort=tuple(np.asarray(model.effortLimit, dtype=float).tolist()),
        )

    def limit_side(self, q: np.ndarray, tol: float = AT_LIMIT_TOL) -> np.ndarray:
        """Which joints of configurations q [rad or m], (..., nv), are at a limit (within
        ``tol`` of it, or beyond): +1 at the upper one, −1 at the lower one, 0 for neither or
        where q is NaN, (..., nv) int8."""
        with np.errstate(invalid="ignore"):
            upper = self.limited & (q >= self.q_upper - tol)
            lower = self.limited & (q <= self.q_lower + tol)
        return upper.astype(np.int8) - lower.astype(np.int8)

    def pin_configuration(self, q: np.ndarray) -> np.ndarray:
        """Pinocchio's configuration vectors of joint configurations q [rad or m], (..., nv)
        -> (..., nq): a continuous joint's angle becomes its (cos, sin)."""
        if not self._continuous.any():
            return q
        out = np.empty((*q.shape[:-1], self.pin_model.nq))
        revolute = ~self._continuous
        out[..., self._idx_q[revolute]] = q[..., revolute]
        angles = q[..., self._continuous]
        out[..., self._idx_q[self._continuous]] = np.cos(angles)
        out[..., self._idx_q[self._continuous] + 1] = np.sin(angles)
        return out

    def sample_configurations(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """``n`` configurations uniform within the joint ranges, a continuous joint over one
        turn [-π, π) [rad or m], (n, nv)."""
        lower = np.where(self.limited, self.q_lower, -np.pi)
        upper = np.where(self.limited, self.q_upper, np.pi)
        return rng.uniform(lower, upper, size=(n, self.nv))

    def disabled_collision_pairs(self) -> frozenset[frozenset[str]]:
        """Link pairs whose collisions the SRDF disables (adjacent or never in contact)."""
        return self._disabled_pairs

    def mujoco_model(self, dt: float, *, contacts: bool = False, stops: bool = False) -> mujoco.MjModel:
        """The MuJoCo model of the arm, built once per time step and setting.

        Args:
            dt: time step [s].
            contacts: keep collision detection and joint-limit constraints on (for the
                self-collision check).
            stops: keep the joint-limit constraints on, contacts off: a joint that reaches its
                limit stays there (``[plant] joint_limits = "stop"``). The stops are made stiff
                (:data:`STOP_SOLREF`, :data:`STOP_SOLIMP`), so that a joint held against one
                passes it by micro-radians, not milliradians. Without either, the robot moves by
                its rigid-body dynamics alone, and reaching a joint limit is detected, not
                simulated.
        """
        key = (dt, contacts, stops)
        if key not in self._mujoco_models:
            self._mujoco_models[key] = self._build_mujoco(dt, contacts, stops)
        return self._mujoco_models[key]

    def _build_mujoco(self, dt: float, contacts: bool, stops: bool = False) -> mujoco.MjModel:
        spec = self.mujoco_spec(dt, contacts=contacts, stops=stops)
        try:
            model = spec.compile()
        except ValueError as exc:
            raise RobotModelError(f"MuJoCo cannot build {self._urdf.name}: {exc}", key="urdf") from None
        names = tuple(model.joint(i).name for i in range(model.njnt))
        if names != self.joint_names:
            raise RobotModelError(f"MuJoCo's joints {names} differ from Pinocchio's {self.joint_names}")
        return model

    def mujoco_spec(self, dt: float, *, contacts: bool = False, stops: bool = False) -> mujoco.MjSpec:
        """A fresh, uncompiled ``MjSpec`` of the arm, as :meth:`mujoco_model` compiles it: the
        steps a scene of several arms repeats for each (see :mod:`harness.robot.two_arms`).

        Args:
            dt: time step [s].
            contacts: keep collision detection and joint limits on.
            stops: keep the (stiff) joint limits on, contacts off.
        """
        spec = mujoco.MjSpec.from_string(self._urdf_for_mujoco())
        locked = dict(self.description.locked_joints)
        # A URDF's equalities are its mimic tags: those of locked joints go first.
        for equality in list(spec.equalities):
            if {equality.name1, equality.name2} - set(locked):
                raise RobotModelError(
                    f"mimic joints {equality.name1!r}, {equality.name2!r} are not supported: lock them",
                    key="locked_joints",
                )
            spec.delete(equality)
        joint_body = {joint.name: body for body in spec.bodies for joint in body.joints}
        for name, value in locked.items():
            _lock(joint_body[name], value)
        for joint in list(spec.joints):
            if joint.name in locked:
                spec.delete(joint)
            else:
                # A URDF's joint friction would be dry friction the controllers and the
                # predictions know nothing of: the ideal plant leaves it out (viscous damping
                # stays: it shapes the transients, not the static deviation).
                joint.frictionloss = 0.0
                joint.damping = np.zeros_like(joint.damping)
        _load_undecodable_meshes(spec)
        for body in spec.bodies:
            for i, geom in enumerate(body.geoms):
                geom.name = f"{body.name}/{i}"
        _place_world_children(spec, self.description.base_pose)
        frame = self.pin_model.frames[self.tcp_frame_id]
        parent = joint_body[self.pin_model.names[frame.parentJoint]]
        parent.add_site(
            name=TCP_SITE, pos=frame.placement.translation, quat=_quat_of(frame.placement.rotation)
        )
        spec.option.timestep = dt
        disabled = mujoco.mjtDisableBit
        if stops:
            for joint in spec.joints:
                joint.solref_limit = STOP_SOLREF
                joint.solimp_limit = STOP_SOLIMP
        if not contacts:
            spec.option.disableflags |= disabled.mjDSBL_CONTACT
        if not contacts and not stops:
            spec.option.disableflags |= disabled.mjDSBL_LIMIT
        return spec

    def _urdf_for_mujoco(self) -> str:
        """The URDF text with mesh paths made absolute and MuJoCo's compiler told to keep them."""
        text = self._urdf.read_text()
        text = text.replace(catalog.PACKAGE_PREFIX, f"{catalog.robots_dir()}/")
        compiler = (
            f'<mujoco><compiler strippath="false" discardvisual="true" fusestatic="true" '
            f'balanceinertia="false" meshdir="{self._urdf.parent}"/></mujoco>'
        )
        return re.sub(r"(<robot[^>]*>)", r"\1" + compiler, text, count=1)


def _read_urdf(urdf: Path) -> pinocchio.Model:
    """Pinocchio's model of a URDF file.

    The file is parsed as XML first, so that a file that is not XML is refused with the
    parser's line and column; urdfdom, which Pinocchio reads URDFs with, prints its own
    diagnostics on the process's stderr from C++, so they are caught around the call and folded
    into the message when it fails, and passed on unchanged when it succeeds.

    Raises:
        RobotModelError: the file is not XML, or not a URDF Pinocchio can read (key ``urdf``).
    """
    try:
        ET.parse(urdf)
    except (OSError, ET.ParseError) as exc:
        raise RobotModelError(f"{urdf} cannot be read as a URDF: it is not XML ({exc})", key="urdf") from None
    with _captured_stderr() as said:
        try:
            model = pinocchio.buildModelFromUrdf(str(urdf))
        except (RuntimeError, ValueError) as exc:
            failure: Exception | None = exc
        else:
            failure = None
    if failure is not None:
        # urdfdom's lines, less their "Error:" prefixes and its own source locations.
        detail = " ".join(line.strip() for line in said().splitlines() if line.strip())
        detail = re.sub(r"\s*at line \d+ in \S+", "", re.sub(r"Error:\s*", "", detail)).strip()
        reason = f"urdfdom: {detail}" if detail else str(failure)
        raise RobotModelError(f"{urdf} cannot be read as a URDF ({reason})", key="urdf") from None
    sys.stderr.write(said())
    return model


@contextlib.contextmanager
def _captured_stderr() -> Iterator[Callable[[], str]]:
    """What the process writes on file descriptor 2 (C++ libraries included) while inside;
    the function yielded returns it once the block has ended."""
    sys.stderr.flush()
    saved = os.dup(2)
    text = ""
    with tempfile.TemporaryFile(mode="w+b") as sink:
        os.dup2(sink.fileno(), 2)
        try:
            yield lambda: text
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            sink.seek(0)
            text = sink.read().decode(errors="replace")


def _read_srdf(srdf: Path) -> frozenset[frozenset[str]]:
    """The link pairs an SRDF's ``disable_collisions`` tags name.

    Raises:
        RobotModelError: the file is not XML, or a tag lacks a link (key ``srdf``).
    """
    try:
        root = ET.parse(srdf).getroot()
    except (OSError, ET.ParseError) as exc:
        raise RobotModelError(f"{srdf} cannot be read as an SRDF ({exc})", key="srdf") from None
    pairs = []
    for element in root.iter("disable_collisions"):
        if "link1" not in element.attrib or "link2" not in element.attrib:
            raise RobotModelError(
                f"{srdf}: a disable_collisions tag needs link1 and link2, got {element.attrib}", key="srdf"
            )
        pairs.append(frozenset((element.attrib["link1"], element.attrib["link2"])))
    return frozenset(pairs)


def _pose_matrix(pose: tuple[float, ...]) -> pinocchio.SE3:
    x, y, z, roll, pitch, yaw = pose
    return pinocchio.SE3(_rotation_rpy(roll, pitch, yaw), np.array([x, y, z]))


def _place_base(model: pinocchio.Model, pose: tuple[float, ...]) -> None:
    """Move the whole arm by the base pose: the joints and frames hung on the universe."""
    if pose == IDENTITY_POSE:
        return
    base = _pose_matrix(pose)
    for joint_id in range(1, model.njoints):
        if model.parents[joint_id] == 0:
            model.jointPlacements[joint_id] = base * model.jointPlacements[joint_id]
    for frame_id, frame in enumerate(model.frames):
        if frame.parentJoint == 0 and frame.name != "universe":
            frame.placement = base * frame.placement
            model.frames[frame_id] = frame


def _place_world_children(spec: mujoco.MjSpec, pose: tuple[float, ...]) -> None:
    """Move the bodies and geoms hung on MuJoCo's world body by the base pose."""
    if pose == IDENTITY_POSE:
        return
    base = _pose_matrix(pose)
    quat_base = _quat_of(base.rotation)
    for element in [*spec.worldbody.bodies, *spec.worldbody.geoms]:
        quat = np.zeros(4)
        mujoco.mju_mulQuat(quat, quat_base, np.asarray(element.quat, dtype=float))
        element.pos = base.rotation @ np.asarray(element.pos) + base.translation
        element.quat = quat


def _lock(body: Any, value: float) -> None:
    """Set a body at its joint's locked value, before the joint is deleted."""
    joint = next(iter(body.joints))
    if np.any(joint.pos):
        raise RobotModelError(f"joint {joint.name!r} is not at its body's origin", key="locked_joints")
    axis = np.asarray(joint.axis, dtype=float) / np.linalg.norm(joint.axis)
    quat = np.asarray(body.quat, dtype=float)
    if joint.type == mujoco.mjtJoint.mjJNT_HINGE:
        turn = np.zeros(4)
        mujoco.mju_axisAngle2Quat(turn, axis, value)
        out = np.zeros(4)
        mujoco.mju_mulQuat(out, quat, turn)
        body.quat = out
    elif joint.type == mujoco.mjtJoint.mjJNT_SLIDE:
        R = np.zeros(9)
        mujoco.mju_quat2Mat(R, quat / np.linalg.norm(quat))
        body.pos = np.asarray(body.pos) + R.reshape(3, 3) @ axis * value
    else:
        raise RobotModelError(
            f"joint {joint.name!r} cannot be locked: only 1-dof joints can", "locked_joints"
        )


def _load_undecodable_meshes(spec: mujoco.MjSpec) -> None:
    """Give MuJoCo the vertices of meshes it cannot decode (COLLADA), read by Coal's loader.

    MuJoCo collides a mesh as its convex hull, which the vertices alone define.
    """
    meshes = [mesh for mesh in spec.meshes if mesh.file.lower().endswith(".dae")]
    if not meshes:
        return
    import coal  # installed with Pinocchio

    loader = coal.MeshLoader()
    for mesh in meshes:
        path = Path(mesh.file) if Path(mesh.file).is_absolute() else Path(spec.meshdir) / mesh.file
        try:
            vertices = loader.load(str(path)).vertices()
        except (RuntimeError, ValueError) as exc:
            raise RobotModelError(f"cannot read the mesh {path} ({exc})", key="urdf") from None
        mesh.file = ""
        mesh.uservert = np.asarray(vertices, dtype=np.float32).reshape(-1)


@functools.cache
def load_robot(description: RobotDescription = DEFAULT_ROBOT) -> Robot:
    """The robot of a description, built once per process."""
    return Robot(description)
