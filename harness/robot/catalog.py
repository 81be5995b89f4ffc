"""The robots the harness ships, from example-robot-data, and where their files are.

example-robot-data installs no Python module, only data: its robots live inside the installed
distribution under ``cmeel.prefix/share/example-robot-data/robots/``, found here through
``importlib.metadata`` so that no site-packages path is hard-coded. A shipped robot is named
in a scenario (``[robot] model = "ur5"``) and resolved to its files on the machine that loads
it, so that a scenario travels to cluster workers whose installs live elsewhere.
"""

from __future__ import annotations

import importlib.metadata
from dataclasses import dataclass
from pathlib import Path

from harness.errors import RobotModelError

_ROBOTS_DIR = "cmeel.prefix/share/example-robot-data/robots"
PACKAGE_PREFIX = "package://example-robot-data/robots/"


@dataclass(frozen=True)
class ShippedRobot:
    """A robot of example-robot-data and the harness's defaults for it.

    Attributes:
        urdf: the URDF, relative to example-robot-data's ``robots`` folder.
        srdf: its SRDF (the link pairs whose collisions are disabled), same folder.
        tcp_frame: the URDF frame used as the tool point by default.
        locked_joints: joints held fixed by default, with their values [rad or m].
    """

    urdf: str
    srdf: str
    tcp_frame: str
    locked_joints: tuple[tuple[str, float], ...] = ()


SHIPPED: dict[str, ShippedRobot] = {
    # The fingers are locked at 0: the hand and fingers are a rigid payload of link 7.
    "panda": ShippedRobot(
        urdf="panda_description/urdf/panda.urdf",
        srdf="panda_description/srdf/panda.srdf",
        tcp_frame="panda_hand_tcp",
        locked_joints=(("panda_finger_joint1", 0.0), ("panda_finger_joint2", 0.0)),
    ),
    "ur5": ShippedRobot(
        urdf="ur_description/urdf/ur5_robot.urdf", srdf="ur_description/srdf/ur5.srdf", tcp_frame="tool0"
    ),
    "xarm7": ShippedRobot(
        urdf="xarm_description/urdf/xarm7.urdf", srdf="xarm_description/srdf/xarm7.srdf", tcp_frame="link_eef"
    ),
    # A six-joint Jaco 2 whose joints 1, 4 and 6 are continuous; its fingers are fixed joints.
    "kinova": ShippedRobot(
        urdf="kinova_description/robots/kinova.urdf",
        srdf="kinova_description/srdf/kinova.srdf",
        tcp_frame="j2s6s200_end_effector",
    ),
}
DEFAULT_MODEL = "panda"


def robots_dir() -> Path:
    """example-robot-data's ``robots`` folder inside the installed distribution."""
    try:
        dist = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError as exc:
        raise RobotModelError(
            "example-robot-data is not installed: run `python3 -m pip install example-robot-data`"
        ) from exc
    path = Path(str(dist.locate_file(_ROBOTS_DIR)))
    if not path.is_dir():
        raise RobotModelError(f"example-robot-data has no robots folder at {path}")
    return path


def shipped_files(name: str) -> tuple[Path, Path]:
    """(URDF, SRDF) paths of a shipped robot on this machine.

    Raises:
        RobotModelError: the name is unknown (the message lists the shipped ones), or its
            files are missing from the installed example-robot-data.
    """
    if name not in SHIPPED:
        raise RobotModelError(f"unknown robot {name!r}; shipped: {', '.join(SHIPPED)}", key="model")
    robot = SHIPPED[name]
    root = robots_dir()
    urdf, srdf = root / robot.urdf, root / robot.srdf
    if not urdf.is_file():
        raise RobotModelError(f"the {name} URDF is missing from example-robot-data: {urdf}", key="model")
    return urdf, srdf
