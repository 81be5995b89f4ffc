"""What every controller provides: a batched control law and its static compliance."""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from harness.robot.kinematics import BatchKinematics

# The lengths a gain can have: one per task coordinate (x, y, z, then rotation), one per joint
# of the robot, or a single number.
TASK = "task"
JOINT = "joint"
SCALAR = "scalar"
TASK_DIM = 6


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


class Controller(ABC):
    """A torque controller holding a batch of episodes at their commanded configurations.

    Attributes:
        name: the controller's name in scenarios and in the data.
        gains: the gains a scenario may set, each with its kind, :data:`TASK` (6 values) or
            :data:`JOINT` (one per joint); a scalar is repeated. ``kp`` is required, the others
            have defaults.
        needs: the fields of :class:`~harness.robot.kinematics.BatchKinematics` the control law
            reads beyond the tool pose and Jacobian (see :data:`harness.robot.kinematics.NEEDS`).
        step_needs: those it reads at every step when fewer than ``needs`` (which includes what
            :meth:`reset` reads); None: ``needs``.
    """

    name: ClassVar[str]
    gains: ClassVar[Mapping[str, str]]
    needs: ClassVar[frozenset[str]]
    # Whether the constructor takes the robot's joint limits and the control period
    # (keywords ``limits`` and ``dt``).
    takes_limits: ClassVar[bool] = False
    # The gains that must be > 0 (the others must be >= 0).
    positive_gains: ClassVar[frozenset[str]] = frozenset({"kp"})
    step_needs: ClassVar[frozenset[str] | None] = None
    # Whether the law follows a moving reference (:meth:`track`).
    tracks: ClassVar[bool] = True

    def __init__(self, n_joints: int, **gains: Any) -> None:
        """Args: n_joints: the robot's joints; gains: as :attr:`gains` names them."""
        self.n_joints = n_joints
        self._q_star = np.zeros((0, n_joints))
        self._tau = np.zeros((0, n_joints))
        self._all = np.zeros(0, dtype=np.int64)
        self.failed = np.zeros(0, dtype=bool)
        self._reference: Reference | None = None

    def _start(self, q_star: np.ndarray) -> None:
        """Hold ``q_star`` (n, nv): the commanded configurations, the torque buffer, and
        :attr:`failed`: whether the law could not be computed for a simulation (a QP that
        failed), since the reset."""
        self._q_star = np.ascontiguousarray(q_star, dtype=float).copy()
        self._tau = np.zeros_like(self._q_star)
        self._all = np.arange(len(q_star))
        self.failed = np.zeros(len(q_star), dtype=bool)

    def track(self, reference: Reference | None) -> None:
        """Follow a moving reference from now on (its arrays are read at every torque call,
        so the caller refreshes them in place), or hold the targets of :meth:`reset` again
        (None). Holding is the tracking law with a constant reference and zero feed-forward,
        computed without the zero terms."""
        self._reference = reference

    def _rows(self, ids: np.ndarray | None) -> np.ndarray:
        """The simulations a torque call computes: ``ids``, or all of them."""
        return self._all if ids is None else ids

    @abstractmethod
    def resolved_gains(self) -> dict[str, object]:
        """Every gain in force, defaults and critical damping included, for the manifest."""

    @abstractmethod
    def reset(self, q_star: np.ndarray, kin: BatchKinematics) -> None:
        """Start a batch of episodes holding the commanded configurations.

        Args:
            q_star: commanded joint configurations [rad], (n, nv).
            kin: the batch's kinematics at those configurations (tool pose targets are read
                from it).
        """

    @abstractmethod
    def torque(
        self, kin: BatchKinematics, qpos: np.ndarray, qvel: np.ndarray, ids: np.ndarray | None = None
    ) -> np.ndarray:
        """Joint torques [N·m], (n, nv), from the current state of the batch.

        Args:
            kin: the batch's kinematics.
            qpos, qvel: joint positions [rad] and velocities [rad/s], (n, nv).
            ids: the simulations to compute (int64 indices); all when None. The rows of the
                others are left as they were.

        Returns:
            The controller's torque buffer, overwritten by the next call.
        """

    @abstractmethod
    def compliance(self, M: np.ndarray, J_world_tcp: np.ndarray) -> np.ndarray:
        """Static compliance H of the tool point [m/N], (k, 3, 3).

        Args:
            M: joint-space inertia [kg·m²], (k, nv, nv).
            J_world_tcp: world-aligned tool Jacobian, linear rows first, (k, 6, nv).

        Returns:
            H such that the static deviation of the tool point is ``H f`` for a force ``f``
            [N] applied at the tool point (world frame, position only).
        """

    def wrench_compliance(self, M: np.ndarray, J_world_tcp: np.ndarray) -> np.ndarray:
        """Static compliance of the tool point to a whole wrench [m/N, m/(N·m)], (k, 3, 6).

        Args:
            M: joint-space inertia [kg·m²], (k, nv, nv).
            J_world_tcp: world-aligned tool Jacobian, linear rows first, (k, 6, nv).

        Returns:
            H such that the static deviation of the tool point (world frame, position only) is
            ``H w`` for a wrench ``w = (f, τ)`` applied at the tool point, force [N] then
            torque [N·m], both in world axes. Its first three columns are :meth:`compliance`.
        """
        raise NotImplementedError(f"controller {self.name!r} gives no wrench compliance")

    def pose_compliance(self, M: np.ndarray, J_world_tcp: np.ndarray) -> np.ndarray:
        """Static compliance of the whole tool pose to a whole wrench, (k, 6, 6).

        Args:
            M: joint-space inertia [kg·m²], (k, nv, nv).
            J_world_tcp: world-aligned tool Jacobian, linear rows first, (k, 6, nv).

        Returns:
            H such that the static deviation of the tool pose, δx = (p − p*; log(R R*ᵀ))
            [m; rad] in world axes, is ``H w`` for a wrench ``w = (f, τ)`` [N; N·m] applied at
            the tool point in world axes. Its first three rows are :meth:`wrench_compliance`.
            Its inverse is the tool's 6-D stiffness, the ``K_i`` that several arms holding
            one object sum (eq. 21), once moved to a common point.
        """
        raise NotImplementedError(f"controller {self.name!r} gives no pose compliance")


@dataclass(frozen=True)
class Reference:
    """A moving target, one per simulation, refreshed in place by whoever moves it.

    Attributes:
        q: joint positions q*(t) [rad], (n, nv): the joint controller's target and the
            Cartesian controllers' posture.
        qd: joint velocities q̇*(t) [rad/s], (n, nv).
        qdd: joint accelerations q̈*(t) [rad/s²], (n, nv).
        p_world: tool positions x*(t) [m], (n, 3).
        R_world: tool orientations, (n, 3, 3).
        twist: tool twists ẋ*(t) [m/s; rad/s], (n, 6).
        acc: tool accelerations ẍ*(t) [m/s²; rad/s²], (n, 6).
    """

    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    p_world: np.ndarray
    R_world: np.ndarray
    twist: np.ndarray
    acc: np.ndarray

    @classmethod
    def zeros(cls, n: int, nv: int) -> Reference:
        """Arrays for ``n`` simulations of an arm of ``nv`` joints."""
        return cls(
            q=np.zeros((n, nv)),
            qd=np.zeros((n, nv)),
            qdd=np.zeros((n, nv)),
            p_world=np.zeros((n, 3)),
            R_world=np.zeros((n, 3, 3)),
            twist=np.zeros((n, 6)),
            acc=np.zeros((n, 6)),
        )


# Stand-ins for the feed-forward arrays of a kernel compiled without tracking (never read).
NO_VECTORS = np.zeros((0, 0))


@dataclass(frozen=True)
class ToolPoseTarget:
    """The tool pose x* = fk(q*) a Cartesian controller holds, one per simulation.

    Attributes:
        p_world: target positions [m], (n, 3).
        R_world: target orientations, (n, 3, 3).
    """

    p_world: np.ndarray
    R_world: np.ndarray

    @classmethod
    def hold(cls, kin: BatchKinematics) -> ToolPoseTarget:
        """The batch's current tool poses as targets."""
        return cls(kin.p_world_tcp.copy(), kin.R_world_tcp.copy())


def critical_damping(kp: np.ndarray) -> np.ndarray:
    """Damping 2√kp [1/s] that makes ë + kd ė + kp e = 0 critically damped, kp in [1/s²]."""
    return 2.0 * np.sqrt(kp)


def critical_damping_full(K: np.ndarray) -> np.ndarray:
    """Damping 2 K^½ [1/s] that makes every mode of ë + D ė + K e = 0 critically damped, for
    full matrices K [1/s²], (m, m) or (k, m, m), with real positive eigenvalues: the principal
    square root V Σ^½ V⁻¹ of K = V Σ V⁻¹, which commutes with K and has the square roots of its
    eigenvalues, so that each eigenvector of K is a critically damped mode. (A diagonal K gives
    V = I and D = 2√K exactly.)

    Raises:
        ValueError: some K has a complex or non-positive eigenvalue (no real square root damps
            it critically), or cannot be diagonalised.
    """
    w, V = np.linalg.eig(K)
    scale = np.abs(w).max(axis=-1, keepdims=True)
    if np.any(np.abs(w.imag) > 1e-9 * scale) or np.any(w.real <= 0):
        raise ValueError(f"a full gain matrix needs real positive eigenvalues for critical damping, got {w}")
    V = V.real
    if np.any(np.linalg.cond(V) > 1e8):
        raise ValueError("a full gain matrix that cannot be diagonalised has no critical damping")
    return 2.0 * np.matmul(V * np.sqrt(w.real)[..., None, :], np.linalg.inv(V))
