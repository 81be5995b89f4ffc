"""The Franka Panda, one URDF for both the simulator (MuJoCo) and the predictions (Pinocchio).

The URDF is example-robot-data's ``panda_description/urdf/panda.urdf``, located through the
installed distribution. The two finger joints are locked at 0 in both models, so the arm has
7 degrees of freedom and carries the hand and fingers as a rigid payload. The tool point is
the URDF's ``panda_hand_tcp`` frame: in MuJoCo, whose compiler fuses fixed links into their
parent, it is a site on ``panda_link7``.
"""

from __future__ import annotations

import functools
import importlib.metadata
import re
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np
import pinocchio

from harness.errors import RobotModelError

ARM_JOINTS = tuple(f"panda_joint{i}" for i in range(1, 8))
FINGER_JOINTS = ("panda_finger_joint1", "panda_finger_joint2")
TCP_FRAME = "panda_hand_tcp"
TCP_SITE = "tcp"
FLANGE_BODY = "panda_link7"
NV = 7

# panda_link7 -> panda_hand_tcp, composed from the URDF's fixed joints:
# flange +0.107 m along z, hand rotated -45 deg about z, TCP +0.1034 m along z.
_P_LINK7_TCP = np.array([0.0, 0.0, 0.107 + 0.1034])  # [m]
_QUAT_LINK7_TCP = np.array([np.cos(-np.pi / 8), 0.0, 0.0, np.sin(-np.pi / 8)])  # (w, x, y, z)

_ROBOTS_DIR = "cmeel.prefix/share/example-robot-data/robots"
_URDF = "panda_description/urdf/panda.urdf"
_SRDF = "panda_description/srdf/panda.srdf"


def robots_dir() -> Path:
    """The example-robot-data ``robots`` folder inside the installed distribution."""
    try:
        dist = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError as exc:
        raise RobotModelError(
            "example-robot-data is not installed: run `pip install example-robot-data`"
        ) from exc
    path = Path(str(dist.locate_file(_ROBOTS_DIR)))
    if not (path / _URDF).is_file():
        raise RobotModelError(f"the Panda URDF is missing from example-robot-data: {path / _URDF}")
    return path


def urdf_path() -> Path:
    """Path of ``panda.urdf``."""
    return robots_dir() / _URDF


def srdf_disabled_pairs() -> frozenset[frozenset[str]]:
    """Link pairs whose collisions ``panda.srdf`` disables (adjacent or never in contact)."""
    root = ET.parse(robots_dir() / _SRDF).getroot()
    return frozenset(
        frozenset((e.attrib["link1"], e.attrib["link2"])) for e in root.iter("disable_collisions")
    )


@functools.cache
def _urdf_for_mujoco() -> str:
    """The URDF text with mesh paths made absolute and MuJoCo's compiler told to keep them."""
    robots = robots_dir()
    text = (robots / _URDF).read_text()
    text = text.replace("package://example-robot-data/robots/", f"{robots}/")
    compiler = (
        '<mujoco><compiler strippath="false" discardvisual="true" fusestatic="true" '
        'balanceinertia="false"/></mujoco>'
    )
    return re.sub(r"(<robot[^>]*>)", r"\1" + compiler, text, count=1)


def mujoco_model(dt: float, *, contacts: bool = False) -> mujoco.MjModel:
    """The MuJoCo model of the arm, built from the URDF through ``MjSpec``.

    Args:
        dt: time step [s].
        contacts: keep collision detection on (for the self-collision check). The campaign's
            simulations run without contacts or joint-limit constraints: the robot moves by its
            rigid-body dynamics alone, and reaching a joint limit is detected, not simulated.

    Geoms are named ``<URDF link>/<index>`` so that contacts can be mapped back to the links
    that ``panda.srdf`` refers to, even after the compiler fuses the hand into ``panda_link7``.
    """
    spec = mujoco.MjSpec.from_string(_urdf_for_mujoco())
    # The finger mimic tag became an equality naming both finger joints: it goes first.
    for equality in list(spec.equalities):
        spec.delete(equality)
    for joint in list(spec.joints):
        if joint.name in FINGER_JOINTS:
            spec.delete(joint)
    for body in spec.bodies:
        for i, geom in enumerate(body.geoms):
            geom.name = f"{body.name}/{i}"
    spec.body(FLANGE_BODY).add_site(name=TCP_SITE, pos=_P_LINK7_TCP, quat=_QUAT_LINK7_TCP)
    spec.option.timestep = dt
    disabled = mujoco.mjtDisableBit
    if not contacts:
        spec.option.disableflags |= disabled.mjDSBL_CONTACT | disabled.mjDSBL_LIMIT
    model = spec.compile()
    joint_names = tuple(model.joint(i).name for i in range(model.njnt))
    if joint_names != ARM_JOINTS:
        raise RobotModelError(f"unexpected joints in the MuJoCo Panda: {joint_names}")
    return model


@dataclass(frozen=True)
class PinocchioPanda:
    """The Pinocchio model of the arm (fingers locked at 0) and its tool frame id."""

    model: pinocchio.Model
    tcp_frame_id: int

    @classmethod
    def load(cls) -> PinocchioPanda:
        full = pinocchio.buildModelFromUrdf(str(urdf_path()))
        locked = [full.getJointId(name) for name in FINGER_JOINTS]
        model = pinocchio.buildReducedModel(full, locked, pinocchio.neutral(full))
        if tuple(model.names[1:]) != ARM_JOINTS:
            raise RobotModelError(f"unexpected joints in the Pinocchio Panda: {model.names[1:]}")
        return cls(model=model, tcp_frame_id=model.getFrameId(TCP_FRAME))

    @property
    def q_lower(self) -> np.ndarray:
        """Lower joint limits [rad], (7,)."""
        return np.array(self.model.lowerPositionLimit)

    @property
    def q_upper(self) -> np.ndarray:
        """Upper joint limits [rad], (7,)."""
        return np.array(self.model.upperPositionLimit)
