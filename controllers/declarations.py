"""What a controller declares of its gains (:class:`Gain`) and switches (:class:`Flag`): names,
kinds (one value per task coordinate, per joint, or one), units, defaults, and how a scenario's
value is parsed and checked. Declarations only; :class:`controllers.base.Controller` uses them."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

# The lengths a gain can have: one per task coordinate (x, y, z, then rotation), one per joint
# of the robot, or a single number.
TASK = "task"
JOINT = "joint"
SCALAR = "scalar"
GAIN_KINDS = (TASK, JOINT, SCALAR)
TASK_DIM = 6


class _Required:
    """The default of a gain a scenario must set."""

    def __repr__(self) -> str:
        return "REQUIRED"


REQUIRED: Any = _Required()


def gain_length(kind: str, n_joints: int) -> int:
    """Number of values of a gain of ``kind`` (:data:`TASK`, :data:`JOINT` or :data:`SCALAR`)."""
    return {TASK: TASK_DIM, JOINT: n_joints, SCALAR: 1}[kind]


def gain_vector(values: float | Sequence[float], length: int, name: str) -> np.ndarray:
    """A gain as a vector of ``length`` values, a scalar repeated.

    Raises:
        ValueError: the gain has another number of values.
    """
    array = np.asarray(values, dtype=float)
    if array.ndim == 0:
        return np.full(length, float(array))
    if array.shape != (length,):
        raise ValueError(f"gain {name} needs {length} values, got {array.size}")
    return array.copy()


def gain_matrix(values: object, size: int, name: str) -> np.ndarray:
    """A full gain matrix, ``size`` × ``size``, or one per simulation, (k, size, size).

    Raises:
        ValueError: the gain has another shape, or is not finite.
    """
    array = np.asarray(values, dtype=float)
    if array.ndim not in (2, 3) or array.shape[-2:] != (size, size):
        raise ValueError(
            f"gain {name} as a matrix needs {size} × {size} values (or k of them), got shape {array.shape}"
        )
    if not np.isfinite(array).all():
        raise ValueError(f"gain {name} must be finite")
    return array.copy()


@dataclass(frozen=True)
class Gain:
    """One gain of a controller, declared once: parsed, checked and recorded by :class:`Controller`.

    Attributes:
        name: its key in a scenario's ``[controllers.<name>]`` table, its constructor keyword
            and the attribute that holds it.
        kind: :data:`TASK` (6 values: x, y, z, then rotation), :data:`JOINT` (one per joint) or
            :data:`SCALAR` (one number); a single number is repeated over the gain's length.
        unit: its SI unit, e.g. ``"1/s²"``, ``"N·m/rad"``; a task gain's translation unit, then
            its rotation's after a comma when they differ (``"N/m, N·m/rad"``).
        default: the value when none is given: a number, or the gain's length of them; None:
            the controller computes it (critical damping), :attr:`computed` saying how;
            :data:`REQUIRED`: it must be given.
        positive: it must be > 0 (otherwise >= 0).
        stiffness: it is a stiffness, the compliance falling as it grows: the gains-for-a-
            tolerance search (:mod:`harness.prediction.gains`) tunes it.
        computed: what a None value stands for, written in :meth:`Controller.resolved_gains`
            while the value stays None.
        matrix: it may also be a full m × m matrix (m its length), or one per simulation,
            (k, m, m), given in code only (no scenario gives one); no sign check then.
    """

    name: str
    kind: str
    unit: str
    default: Any = REQUIRED
    positive: bool = False
    stiffness: bool = False
    computed: str = ""
    matrix: bool = False

    def __post_init__(self) -> None:
        if self.kind not in GAIN_KINDS:
            raise ValueError(
                f"gain {self.name}: kind must be one of {', '.join(GAIN_KINDS)}, got {self.kind!r}"
            )

    @property
    def required(self) -> bool:
        """Whether a scenario must set it."""
        return self.default is REQUIRED

    def length(self, n_joints: int) -> int:
        """Its number of values for an arm of ``n_joints``."""
        return gain_length(self.kind, n_joints)

    def parse(self, value: Any, n_joints: int) -> np.ndarray | float:
        """The gain's value as the controller holds it: a vector of its length, a float for a
        scalar gain, or a matrix for a :attr:`matrix` gain given as one.

        Raises:
            ValueError: a wrong number of values, a value that is not finite, or of the wrong sign.
        """
        length = self.length(n_joints)
        if self.matrix and np.ndim(value) >= 2:
            return gain_matrix(value, length, self.name)
        vector = gain_vector(value, length, self.name)
        if not np.isfinite(vector).all():
            raise ValueError(f"gain {self.name} must be finite, got {vector.tolist()}")
        if np.any(vector <= 0 if self.positive else vector < 0):
            bound = "> 0" if self.positive else ">= 0"
            raise ValueError(f"gain {self.name} must be {bound}, got {vector.tolist()}")
        return float(vector[0]) if self.kind == SCALAR else vector


@dataclass(frozen=True)
class Flag:
    """A yes/no option of a controller (a scenario writes ``true`` or ``false``).

    Attributes:
        name: its scenario key, constructor keyword and attribute.
        default: its value when not given.
        doc: what it switches, in a few words.
    """

    name: str
    default: bool
    doc: str = ""
