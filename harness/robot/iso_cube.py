"""The ISO 9283 test cube of an arm, its test points, and their configurations by inverse
kinematics: the configurations of the paper's Table I protocol (section V-B).

ISO 9283 places a cube in the most-used part of the workspace, of the largest volume the
workspace allows, with its edges parallel to the base frame; the measuring plane is one of its
diagonal planes, and the test points P2-P5 lie on that plane's diagonals at 10 % of the
diagonal's length from the corners, ``P = c + 0.8 (C − c)`` for the plane's four corners C.
Here the cube must be reachable with the tool pointing down (its z axis along −z of the base,
its rotation about that axis free), every corner by a configuration at least ``margin`` from
the joint limits and free of self-collision, and lie above ``floor`` (the table the base
stands on, plus room for the fingers). Its centre is searched on the base's x-z plane
(the Panda is symmetric about it), on a grid, and its size by bisection at each centre; the
largest cube wins. The diagonal plane used is the one through the cube's lower edge nearest
the base and its upper edge farthest from it (both parallel to y).

Inverse kinematics: damped least squares on Pinocchio's model, the 6-D error being the
position error and the rotation that tilts the tool's z axis onto −z (so the rotation about
the tool axis is left free), with a null-space pull towards a tool-down posture whose first
joint faces the target; steps are clipped to the joint limits less the margin. A solution
counts when its error is below 1e-10 (m and rad).

    iso-cube [--margin RAD] [--json]

prints the cube, the four test points and their configurations, as the ``[sampling]`` lines of
``scenarios/paper-table1.toml``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio

from harness.robot.collision import SelfCollisionChecker
from harness.robot.model import Robot

TOOL_DOWN = np.array([0.0, 0.0, -1.0])
# A tool-down posture of the Panda (its "ready" pose); the first joint is turned to the target.
_POSTURE = np.array([0.0, -0.785398, 0.0, -2.356194, 0.0, 1.570796, 0.785398])


@dataclass(frozen=True)
class Cube:
    """An axis-aligned cube.

    Attributes:
        centre: its centre, base frame [m], (3,).
        side: its edge length [m].
    """

    centre: np.ndarray
    side: float

    def corners(self) -> np.ndarray:
        """The 8 corners [m], (8, 3), x fastest then y then z, from the (−, −, −) corner."""
        h = self.side / 2.0
        signs = np.array([[sx, sy, sz] for sz in (-1, 1) for sy in (-1, 1) for sx in (-1, 1)], dtype=float)
        return self.centre + h * signs

    def plane_corners(self) -> np.ndarray:
        """The 4 corners of the diagonal plane through the lower edge nearest the base
        (x−, z−) and the upper edge farthest from it (x+, z+) [m], (4, 3)."""
        h = self.side / 2.0
        signs = np.array([[-1, -1, -1], [-1, 1, -1], [1, 1, 1], [1, -1, 1]], dtype=float)
        return self.centre + h * signs

    def test_points(self) -> np.ndarray:
        """ISO 9283's P2-P5: ``c + 0.8 (C − c)`` for the plane's corners [m], (4, 3)."""
        return self.centre + 0.8 * (self.plane_corners() - self.centre)


class ToolDownIK:
    """Inverse kinematics of the tool point with the tool pointing down (see the module)."""

    def __init__(self, robot: Robot, margin: float = 0.1) -> None:
        self.robot = robot
        self._model = robot.pin_model
        self._data = self._model.createData()
        self._frame = robot.tcp_frame_id
        self.lower = robot.q_lower + margin
        self.upper = robot.q_upper - margin
        self._collision = SelfCollisionChecker(robot)

    def pose(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The tool's position [m] and orientation at q."""
        pinocchio.framesForwardKinematics(self._model, self._data, q)
        placement = self._data.oMf[self._frame]
        return placement.translation.copy(), placement.rotation.copy()

    def _error(self, q: np.ndarray, target: np.ndarray) -> np.ndarray:
        p, R = self.pose(q)
        z = R[:, 2]
        axis = np.cross(z, TOOL_DOWN)
        s, c = np.linalg.norm(axis), float(z @ TOOL_DOWN)
        rotation = axis / s * np.arctan2(s, c) if s > 1e-15 else np.zeros(3)
        return np.concatenate((target - p, rotation))

    def solve(self, target: np.ndarray, iterations: int = 300) -> np.ndarray | None:
        """A configuration [rad] putting the tool point at ``target`` [m] with the tool down,
        within the limits less the margin and free of self-collision; None if none found."""
        posture = _POSTURE.copy()
        posture[0] = np.arctan2(target[1], target[0])
        q = np.clip(posture, self.lower, self.upper)
        frame = pinocchio.ReferenceFrame.LOCAL_WORLD_ALIGNED
        damping = 1e-4
        for _ in range(iterations):
            e = self._error(q, target)
            if np.linalg.norm(e) < 1e-10:
                break
            J = pinocchio.computeFrameJacobian(self._model, self._data, q, self._frame, frame)
            J_dls = J.T @ np.linalg.inv(J @ J.T + damping * np.eye(6))
            null = np.eye(len(q)) - np.linalg.pinv(J) @ J  # the exact null-space projector
            step = J_dls @ e + null @ (0.2 * (posture - q))
            q = np.clip(q + step, self.lower, self.upper)
        if np.linalg.norm(self._error(q, target)) >= 1e-10:
            return None
        if self._collision.collides(q)[0]:
            return None
        return q


# The grid of cube centres searched, (x, 0, z) [m].
CENTRES_X = np.arange(0.30, 0.71, 0.05)
CENTRES_Z = np.arange(0.20, 0.81, 0.05)


def largest_cube(
    ik: ToolDownIK,
    xs: np.ndarray = CENTRES_X,
    zs: np.ndarray = CENTRES_Z,
    tol: float = 0.005,
    floor: float = 0.05,
) -> Cube:
    """The largest cube centred on the grid of (x, 0, z) [m] whose corners ``ik`` reaches and
    whose bottom is above ``floor`` [m], its side found by bisection to ``tol`` [m] at each
    centre."""
    best = Cube(np.zeros(3), 0.0)
    for x in xs:
        for z in zs:
            centre = np.array([x, 0.0, z])

            def reachable(side: float, centre: np.ndarray = centre) -> bool:
                if centre[2] - side / 2.0 < floor:
                    return False
                return all(ik.solve(corner) is not None for corner in Cube(centre, side).corners())

            lo, hi = 0.0, 0.8
            if not reachable(best.side + tol):
                continue
            lo = best.side + tol
            while hi - lo > tol:
                mid = (lo + hi) / 2.0
                lo, hi = (mid, hi) if reachable(mid) else (lo, mid)
            if lo > best.side:
                best = Cube(centre, float(lo))
    return best
