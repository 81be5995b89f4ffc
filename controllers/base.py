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


# A gain matrix's eigenvalue counts as real when its imaginary part is at most this fraction of
# its modulus: the poles -√λ of its critically damped mode then have a damping ratio within 1e-13
# of 1, while the rounding of the eigenvalues of a (nearly) defective matrix, of order √ε ≈ 1e-8,
# stays a hundred times below it, on any LAPACK kernel.
REAL_EIGENVALUE_RTOL = 1e-6
# An eigenvalue at most this fraction of the largest is not positive: a spring that much weaker
# in one direction than in another cannot be meant, and rounding would decide its sign.
POSITIVE_EIGENVALUE_RTOL = 1e-10
# The principal square root X is accepted when ‖X X − K‖ is at most this fraction of ‖X‖².
SQUARE_ROOT_RTOL = 1e-8


def critical_damping_full(K: np.ndarray) -> np.ndarray:
    """Damping 2 K^½ [1/s] that makes every mode of ë + D ė + K e = 0 critically damped, for
    full matrices K [1/s²], (m, m) or (k, m, m), with real positive eigenvalues.

    K^½ is the principal square root: the one whose eigenvalues are the square roots of K's. It
    is a polynomial in K, so it commutes with K and ë + D ė + K e = (d/dt + K^½)² e: on every
    eigenvector, and on every Jordan chain of a defective K, the error decays as
    (a + b t) e^(−√λ t), without overshoot. It is computed without diagonalising K, so that
    repeated or nearly repeated eigenvalues (a compensated two-arm gain has them) give the same
    D on every CPU, whatever basis LAPACK picks for their eigenvectors:

    - a diagonal K: 2 √diag(K), exactly;
    - a symmetric K: V 2 √Σ Vᵀ from ``eigh`` (an orthogonal V, well conditioned always);
    - any other: the Schur method (``scipy.linalg.sqrtm``), checked by ‖X X − K‖.

    Raises:
        ValueError: some K has an eigenvalue that is complex (its mode would oscillate whatever
            the damping 2 K^½) or not positive (no real square root): the message names the
            matrix's index in the batch and its eigenvalues.
    """
    K = np.asarray(K, dtype=float)
    m = K.shape[-1]
    flat = K.reshape(-1, m, m)
    D = np.empty_like(flat)
    for i, k in enumerate(flat):
        where = "" if K.ndim == 2 else f" (matrix {i} of {len(flat)})"
        D[i] = 2.0 * _principal_square_root(k, where)
    return D.reshape(K.shape)


def _principal_square_root(K: np.ndarray, where: str) -> np.ndarray:
    """K^½ of one (m, m) matrix with real positive eigenvalues (see :func:`critical_damping_full`)."""
    import scipy.linalg

    def shown(w: np.ndarray) -> str:
        return np.array2string(np.sort_complex(w), precision=6)

    def refuse(w: np.ndarray) -> ValueError:
        return ValueError(
            f"a full gain matrix needs real positive eigenvalues for critical damping{where}, got {shown(w)}"
        )

    if not np.isfinite(K).all():
        raise ValueError(f"a full gain matrix must be finite for critical damping{where}")
    diagonal = np.diag(K)
    if np.array_equal(K, np.diag(diagonal)):
        if not (diagonal > POSITIVE_EIGENVALUE_RTOL * np.abs(diagonal).max()).all():
            raise refuse(diagonal.astype(complex))
        return np.diag(np.sqrt(diagonal))
    if np.array_equal(K, K.T):
        w, V = np.linalg.eigh(K)
        if not w[0] > POSITIVE_EIGENVALUE_RTOL * np.abs(w).max():
            raise refuse(w.astype(complex))
        X = (V * np.sqrt(w)) @ V.T
        return 0.5 * (X + X.T)
    w = np.linalg.eigvals(K)
    scale = np.abs(w).max()
    if np.any(np.abs(w.imag) > REAL_EIGENVALUE_RTOL * np.abs(w)) or np.any(
        w.real <= POSITIVE_EIGENVALUE_RTOL * scale
    ):
        raise refuse(w)
    X = scipy.linalg.sqrtm(K)
    if np.iscomplexobj(X):
        X = X.real  # the principal root of a real matrix without negative eigenvalues is real
    residual = np.abs(X @ X - K).max()
    if not residual <= SQUARE_ROOT_RTOL * max(np.abs(X).max() ** 2 * len(K), np.abs(K).max()):
        raise ValueError(
            f"a full gain matrix has no accurate principal square root for critical damping{where} "
            f"(‖X X − K‖ = {residual:.3g}): its eigenvalues {shown(w)} are too close to a defective set"
        )
    return X
