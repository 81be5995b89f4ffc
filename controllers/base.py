"""What every controller provides: a batched control law, its gains declared once, and
optionally a formula for its static compliance.

The contract of a controller, which the harness relies on and ``tests/test_controller_contract.py``
checks for every registered one:

- **Gains** are declared once, in :attr:`Controller.gains` (and boolean :attr:`Controller.flags`):
  the base class binds the constructor's arguments to them (positionally in declaration order,
  or by name), fills the defaults, repeats scalars, checks lengths and signs, sets each as an
  attribute of the instance, and writes the :meth:`Controller.resolved_gains` record.
- :meth:`Controller.reset` starts a batch of ``n`` episodes holding their commanded
  configurations q* (n, nv): the base class keeps them in :attr:`Controller.q_star`, sizes the
  torque buffer :attr:`Controller.tau` (n, nv) and clears :attr:`Controller.failed`; a
  controller that needs more (targets, gravity at q*) extends it and calls ``super().reset``.
- :meth:`Controller.torque` receives the batch's kinematics (world frame, tool point: position
  [m] (n, 3), orientation (n, 3, 3), Jacobian, linear rows first, (n, 6, nv), and the fields
  named in :attr:`Controller.needs`), the joint positions [rad] and velocities [rad/s], (n, nv),
  and the rows to compute; it returns joint torques [N·m], (n, nv), the rows of ``ids`` computed
  and the others left as they were (the returned array may be :attr:`Controller.tau`, which the
  next call overwrites: the caller copies what it keeps).
- Between calls it may keep what :meth:`~Controller.reset` set (targets, gains, buffers), the
  reference of :meth:`~Controller.track`, and caches that change no torque (a QP's warm start),
  but no state that evolves with the calls (no integrator, no filter): the harness evaluates the
  same law at arbitrary states, in any order, to predict its rest (finite differences, Newton).
  The torque is a deterministic function of its arguments and of what ``reset`` set.
- It must not read the simulator's state beyond its arguments (no ``MjData``, no batch): the
  same code then runs on Pinocchio's kinematics for the predictions, and on a noisy, delayed or
  filtered view of the plant in the simulation.
- A compliance formula is optional: a controller whose :meth:`Controller.compliance` returns
  None gets one computed from its ``torque`` (:mod:`harness.prediction.compliance`).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from controllers.declarations import GAIN_KINDS as GAIN_KINDS
from controllers.declarations import JOINT as JOINT
from controllers.declarations import REQUIRED as REQUIRED
from controllers.declarations import SCALAR as SCALAR
from controllers.declarations import TASK as TASK
from controllers.declarations import TASK_DIM as TASK_DIM
from controllers.declarations import Flag as Flag
from controllers.declarations import Gain as Gain
from controllers.declarations import gain_length as gain_length
from controllers.declarations import gain_matrix as gain_matrix
from controllers.declarations import gain_vector as gain_vector
from harness.robot.kinematics import BatchKinematics


def _record(value: object) -> object:
    """A gain's value, JSON-ready."""
    return value.tolist() if isinstance(value, np.ndarray) else value


class Controller(ABC):
    """A torque controller holding a batch of episodes at their commanded configurations.

    A subclass declares its :attr:`gains` (and :attr:`flags`), what it reads (:attr:`needs`)
    and its law (:meth:`torque`); see the module's docstring for the contract. Its constructor
    takes the robot's joints, then the gains, positionally in declaration order or by name.

    Attributes:
        name: the name the harness registers it under (``pyproject.toml``'s entry point), for
            messages; optional for a plugin.
        gains: the gains a scenario may set (see :class:`Gain`).
        flags: its yes/no options (see :class:`Flag`).
        needs: the fields of :class:`~harness.robot.kinematics.BatchKinematics` the control law
            reads beyond the tool pose and Jacobian (see :data:`harness.robot.kinematics.NEEDS`).
        step_needs: those it reads at every step when fewer than ``needs`` (which includes what
            :meth:`reset` reads); None: ``needs``.
        takes_limits: whether the constructor takes the robot's joint limits and the control
            period (keywords ``limits`` and ``dt``).
        tracks: whether the law follows a moving reference (:meth:`track`).
        reduces_to: the registered controller whose law this one is when none of its
            constraints is active (the campaign's summary compares the two); None.
        q_star: the commanded configurations of the batch [rad], (n, nv), from :meth:`reset`.
        tau: the torque buffer [N·m], (n, nv).
        failed: whether the law could not be computed for a simulation (a QP that failed),
            since the reset, (n,).
    """

    name: ClassVar[str] = ""
    gains: ClassVar[tuple[Gain, ...]] = ()
    flags: ClassVar[tuple[Flag, ...]] = ()
    needs: ClassVar[frozenset[str]] = frozenset()
    takes_limits: ClassVar[bool] = False
    step_needs: ClassVar[frozenset[str] | None] = None
    tracks: ClassVar[bool] = True
    reduces_to: ClassVar[str | None] = None

    def __init__(self, n_joints: int, *values: Any, **named: Any) -> None:
        """Args: n_joints: the robot's joints; values, named: the gains and flags, positionally
        in the order of :attr:`gains` or by name.

        Raises:
            TypeError: an unknown or repeated argument, or a required gain missing.
            ValueError: a gain of the wrong length or sign, or not finite.
        """
        cls = type(self)
        if len(values) > len(cls.gains):
            raise TypeError(f"{cls.__name__} takes {len(cls.gains)} gains positionally, got {len(values)}")
        given = dict(zip((g.name for g in cls.gains), values, strict=False))
        for key, value in named.items():
            if key in given:
                raise TypeError(f"{cls.__name__} got gain {key!r} twice")
            given[key] = value
        known = {g.name for g in cls.gains} | {f.name for f in cls.flags}
        unknown = sorted(set(given) - known)
        if unknown:
            raise TypeError(
                f"{cls.__name__} has no gain {unknown[0]!r}; its gains: {', '.join(sorted(known))}"
            )
        self.n_joints = n_joints
        for gain in cls.gains:
            value = given.get(gain.name, gain.default)
            if value is REQUIRED:
                raise TypeError(f"{cls.__name__} needs gain {gain.name!r}")
            setattr(self, gain.name, None if value is None else gain.parse(value, n_joints))
        for flag in cls.flags:
            value = given.get(flag.name, flag.default)
            if not isinstance(value, bool | np.bool_):
                raise ValueError(f"flag {flag.name} must be true or false, got {value!r}")
            setattr(self, flag.name, bool(value))
        self.q_star = np.zeros((0, n_joints))
        self.tau = np.zeros((0, n_joints))
        self.failed = np.zeros(0, dtype=bool)
        self._all = np.zeros(0, dtype=np.int64)
        self._reference: Reference | None = None

    @classmethod
    def gain(cls, name: str) -> Gain:
        """The declaration of gain ``name``.

        Raises:
            KeyError: it has no such gain.
        """
        for gain in cls.gains:
            if gain.name == name:
                return gain
        raise KeyError(name)

    @classmethod
    def has_compliance_formula(cls) -> bool:
        """Whether it gives its force compliance by formula (defines :meth:`compliance`)."""
        return cls.compliance is not Controller.compliance

    @classmethod
    def stiffness_gains(cls) -> tuple[Gain, ...]:
        """The gains declared as stiffnesses, in declaration order."""
        return tuple(g for g in cls.gains if g.stiffness)

    def resolved_gains(self) -> dict[str, object]:
        """Every gain in force, defaults and critical damping included, and every flag, for the
        manifest (what a None gain stands for, :attr:`Gain.computed`, while it stays None)."""
        record: dict[str, object] = {}
        for gain in type(self).gains:
            value = getattr(self, gain.name)
            record[gain.name] = gain.computed if value is None else _record(value)
        for flag in type(self).flags:
            record[flag.name] = getattr(self, flag.name)
        return record

    def reset(self, q_star: np.ndarray, kin: BatchKinematics) -> None:
        """Start a batch of episodes holding the commanded configurations: :attr:`q_star`, the
        torque buffer :attr:`tau` and :attr:`failed` sized for the batch.

        Args:
            q_star: commanded joint configurations [rad], (n, nv).
            kin: the batch's kinematics at those configurations (tool pose targets are read
                from it).
        """
        self.q_star = np.ascontiguousarray(q_star, dtype=float).copy()
        self.tau = np.zeros_like(self.q_star)
        self._all = np.arange(len(q_star))
        self.failed = np.zeros(len(q_star), dtype=bool)

    def track(self, reference: Reference | None) -> None:
        """Follow a moving reference from now on (its arrays are read at every torque call,
        so the caller refreshes them in place), or hold the targets of :meth:`reset` again
        (None). Holding is the tracking law with a constant reference and zero feed-forward,
        computed without the zero terms."""
        self._reference = reference

    def rows(self, ids: np.ndarray | None) -> np.ndarray:
        """The simulations a torque call computes: ``ids``, or all of them (int64 indices)."""
        return self._all if ids is None else ids

    @abstractmethod
    def torque(
        self, kin: BatchKinematics, qpos: np.ndarray, qvel: np.ndarray, ids: np.ndarray | None = None
    ) -> np.ndarray:
        """Joint torques [N·m], (n, nv), from the current state of the batch.

        Args:
            kin: the batch's kinematics (world frame, at the tool point; the fields of
                :attr:`needs` current).
            qpos, qvel: joint positions [rad] and velocities [rad/s], (n, nv).
            ids: the simulations to compute (int64 indices); all when None. The rows of the
                others are left as they were.

        Returns:
            The torques, rows ``ids`` computed: the controller's buffer :attr:`tau` as a rule,
            overwritten by the next call.
        """

    def compliance(self, M: np.ndarray, J_world_tcp: np.ndarray) -> np.ndarray | None:
        """Static compliance H of the tool point [m/N], (k, 3, 3), by formula; None (the
        default): no formula, the harness computes it from :meth:`torque`
        (:func:`harness.prediction.compliance.tangent_compliance`).

        Args:
            M: joint-space inertia [kg·m²], (k, nv, nv).
            J_world_tcp: world-aligned tool Jacobian, linear rows first, (k, 6, nv).

        Returns:
            H such that the static deviation of the tool point is ``H f`` for a force ``f``
            [N] applied at the tool point (world frame, position only), to first order at the
            configuration the controller holds.
        """
        return None

    def wrench_compliance(self, M: np.ndarray, J_world_tcp: np.ndarray) -> np.ndarray | None:
        """Static compliance of the tool point to a whole wrench [m/N, m/(N·m)], (k, 3, 6), by
        formula; None: none (computed from :meth:`torque`).

        Args:
            M: joint-space inertia [kg·m²], (k, nv, nv).
            J_world_tcp: world-aligned tool Jacobian, linear rows first, (k, 6, nv).

        Returns:
            H such that the static deviation of the tool point (world frame, position only) is
            ``H w`` for a wrench ``w = (f, τ)`` applied at the tool point, force [N] then
            torque [N·m], both in world axes. Its first three columns are :meth:`compliance`.
        """
        return None

    def pose_compliance(self, M: np.ndarray, J_world_tcp: np.ndarray) -> np.ndarray | None:
        """Static compliance of the whole tool pose to a whole wrench, (k, 6, 6), by formula;
        None: none (computed from :meth:`torque`).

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
        return None

    def stiffness_parts(self, M: np.ndarray, J_world_tcp: np.ndarray, wrench: bool) -> np.ndarray | None:
        """The compliance's dependence on the stiffness gains, when it is H = Σ_j G_j / k_j over
        the values k_j of :meth:`stiffness_gains` (the other gains fixed); None (the default):
        it is not, or not known, and the gains-for-a-tolerance search is numerical.

        Args:
            M: joint-space inertia at one configuration [kg·m²], (nv, nv).
            J_world_tcp: world-aligned tool Jacobian there, linear rows first, (6, nv).
            wrench: the compliance to a wrench (m = 6) instead of a force (m = 3).

        Returns:
            G, (number of stiffness values, 3, m).
        """
        return None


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
