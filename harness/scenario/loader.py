"""Reading scenario files: a single-arm one, and the robot sections of a file of another kind
(a recording's). A file of any kind is read by its kind (:func:`harness.kinds.registry.load_scenario`)."""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from harness.errors import RobotModelError, ScenarioError
from harness.robot.description import RobotDescription
from harness.robot.model import load_robot
from harness.scenario.arms import ARMS
from harness.scenario.model import (
    ROBOT_KEYS,
    TWO_ARMS,
    ControllerSpec,
    Scenario,
)
from harness.scenario.plant import PLANT_KEYS, Plant, parse_plant
from harness.scenario.single_arm import ScenarioParser


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario file.

    Raises:
        ScenarioError: the file is unreadable or any key is unknown, mistyped or out of range.
    """
    path = Path(path)
    data = read_toml(path)
    for key, kind in ((TWO_ARMS, "a two-arm"), (ARMS, "an N-arm")):
        if key in data:
            raise ScenarioError(
                path, key, f"is {kind} scenario: run it with run-campaign; this command takes one arm"
            )
    return parse_scenario(path, data)


def parse_scenario(path: Path, data: dict[str, Any]) -> Scenario:
    """Validate a single-arm scenario's TOML document, read from ``path``.

    Raises:
        ScenarioError: a key is unknown, mistyped or out of range.
    """
    return ScenarioParser(path).scenario(data)


def read_toml(path: Path) -> dict[str, Any]:
    """The TOML document of a scenario file.

    Raises:
        ScenarioError: the file is missing, unreadable or not valid TOML.
    """
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise ScenarioError(path, None, "no such file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(path, None, f"cannot be read ({exc})") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(path, None, f"is not valid TOML ({exc})") from None


@dataclass(frozen=True)
class RobotSections:
    """The ``[robot]``, ``[controllers.<name>]`` and ``[plant]`` sections of a file of another
    kind than a scenario (a recording, :mod:`harness.recording.config`), read with a scenario's
    keys, checks and messages.

    Attributes:
        robot: the arm's description.
        controllers: the controllers, with their gains, in the file's order.
        plant: the ``[plant]`` section (the ideal plant without one).
    """

    robot: RobotDescription
    controllers: tuple[ControllerSpec, ...]
    plant: Plant


def parse_robot_sections(path: Path, data: dict[str, Any], dt: float) -> RobotSections:
    """Read ``[robot]``, ``[controllers.<name>]`` and ``[plant]`` of the TOML document ``data``
    of ``path`` as a scenario's (the control period ``dt`` [s] for the controllers that take it).

    Raises:
        ScenarioError: a key is unknown, mistyped or out of range, naming the file and the key.
    """
    parser = ScenarioParser(path)
    robot = parser.robot(parser.table(data, "robot", ROBOT_KEYS))
    try:
        arm = load_robot(robot)
    except RobotModelError as exc:
        raise parser.error(f"robot.{exc.key}" if exc.key else "robot", str(exc)) from None
    plant = parse_plant(parser.table(data, "plant", tuple(PLANT_KEYS)), arm.nv, robot.name, parser.error)
    controllers = parser.controllers(data, robot.name, arm.nv, arm.joint_limits(), dt)
    return RobotSections(robot=robot, controllers=controllers, plant=plant)
