"""Which arm a scenario uses (:class:`RobotDescription`: a shipped robot or the user's own URDF
and SRDF, its tool frame, the joints held fixed, the base pose) and what its joints allow
(:class:`JointLimits`): declarations only; :mod:`harness.robot.model` builds the models."""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from harness.errors import RobotModelError
from harness.robot import catalog

# The base at the world's origin: (x, y, z) [m], (roll, pitch, yaw) [rad].
IDENTITY_POSE = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


@dataclass(frozen=True)
class RobotDescription:
    """Which arm, and how it is set up.

    Attributes:
        model: a shipped robot's name (see :data:`harness.robot.catalog.SHIPPED`), or None
            for the user's own URDF.
        urdf: the user's URDF (absolute path), None for a shipped robot.
        srdf: the user's SRDF (absolute path), or None.
        tcp_frame: the URDF frame whose origin is the tool point.
        locked_joints: (joint, value [rad or m]) pairs of the joints held fixed.
        base_pose: the base's pose in the world, (x, y, z [m], roll, pitch, yaw [rad]) in the
            URDF convention R = Rz(yaw) Ry(pitch) Rx(roll).
    """

    model: str | None
    urdf: Path | None
    srdf: Path | None
    tcp_frame: str
    locked_joints: tuple[tuple[str, float], ...]
    base_pose: tuple[float, ...] = IDENTITY_POSE

    @classmethod
    def shipped(
        cls,
        name: str = catalog.DEFAULT_MODEL,
        *,
        tcp_frame: str | None = None,
        locked_joints: dict[str, float] | None = None,
        base_pose: tuple[float, ...] = IDENTITY_POSE,
    ) -> RobotDescription:
        """A shipped robot, its defaults overridden where given; ``locked_joints`` are added
        to the robot's default locks (and may change their values).

        Raises:
            RobotModelError: the name is unknown.
        """
        if name not in catalog.SHIPPED:
            raise RobotModelError(
                f"unknown robot {name!r}; shipped: {', '.join(catalog.SHIPPED)}", key="model"
            )
        defaults = catalog.SHIPPED[name]
        locked = dict(defaults.locked_joints) | dict(locked_joints or {})
        return cls(
            model=name,
            urdf=None,
            srdf=None,
            tcp_frame=tcp_frame or defaults.tcp_frame,
            locked_joints=tuple(locked.items()),
            base_pose=tuple(float(v) for v in base_pose),
        )

    @property
    def name(self) -> str:
        """The shipped robot's name, or the user URDF's file stem."""
        return self.model if self.model is not None else Path(str(self.urdf)).stem

    def files(self) -> tuple[Path, Path | None]:
        """(URDF, SRDF or None) on this machine."""
        if self.model is not None:
            urdf, srdf = catalog.shipped_files(self.model)
            return urdf, srdf if srdf.is_file() else None
        assert self.urdf is not None
        return self.urdf, self.srdf

    def resolved(self) -> dict[str, Any]:
        """JSON-ready, for the manifest; a user URDF is identified by its content's SHA-256."""
        out: dict[str, Any] = {"model": self.model}
        if self.model is None:
            urdf, srdf = self.files()
            out["urdf"] = str(urdf)
            out["urdf_sha256"] = hashlib.sha256(urdf.read_bytes()).hexdigest()
            out["srdf"] = None if srdf is None else str(srdf)
        out["tcp_frame"] = self.tcp_frame
        out["locked_joints"] = dict(self.locked_joints)
        out["base_pose"] = list(self.base_pose)
        return out


DEFAULT_ROBOT = RobotDescription.shipped()


@dataclass(frozen=True)
class JointLimits:
    """What the robot's joints allow, from its URDF; for the controllers that respect them.

    Attributes:
        q_lower, q_upper: position range [rad or m], (nv,); ±inf for a continuous joint.
        velocity: largest speed [rad/s or m/s], (nv,).
        effort: largest torque [N·m or N], (nv,).
    """

    q_lower: tuple[float, ...]
    q_upper: tuple[float, ...]
    velocity: tuple[float, ...]
    effort: tuple[float, ...]

    def resolved(self) -> dict[str, list[float]]:
        """JSON-ready (an infinite bound is written as None)."""
        return {
            name: [v if np.isfinite(v) else None for v in values]  # type: ignore[misc]
            for name, values in vars(self).items()
        }
