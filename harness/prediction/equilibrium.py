"""The controlled robot's static equilibrium under a constant tool wrench, solved exactly.

Where does the robot come to rest when a constant wrench w (world frame, applied *to* the
robot at the tool point) acts on it under a controller holding q*? With the plant
M q̈ + h(q, q̇) = τ_ctrl(q, q̇) + J(q)ᵀ w at rest, h = g(q), the rest configuration q̂ solves

    r(q) = τ_ctrl(q, q̇ = 0) - g(q) + J(q)ᵀ w = 0,                                  (1)

nv equations in the nv joint coordinates. The paper's formulas (eq. 8, 13, 18) are its
first-order solution; this module solves (1) itself, to round-off, before any force is
applied and without the simulator:

- τ_ctrl is each controller's own ``torque``, the code that drives the simulation, evaluated on
  Pinocchio's kinematics (:mod:`harness.prediction.pinocchio_kinematics`), after a ``reset``
  at q* on Pinocchio's kinematics too: the controller's targets come from Pinocchio's forward
  kinematics, never the simulator's. A new controller gets its exact prediction for free.
- Newton's method from q* (:mod:`harness.prediction.newton`); its first step,
  δq₁ = -K(q*)⁻¹ J(q*)ᵀ w, is the closed loop's linearisation at q*, i.e. the linear
  prediction in joint space (J(q*) δq₁ agrees with the paper's H(q*) f to first order in f).
- The Jacobian K = ∂r/∂q = ∂τ_ctrl/∂q - ∂(g - Jᵀ w)/∂q: the controller's part by forward
  finite differences (the law is code, not formulas), the plant's part with Pinocchio's analytic
  static-torque derivatives, corrected for a wrench fixed in the world.
- Vectorised over a batch: a shard's episodes iterate together; Pinocchio is called once per
  configuration and evaluation, the control laws once per evaluation over the whole batch.
- Non-convergence is data: ``converged`` False, with the residual and the iteration count.

At q̂ the solver also returns what the linearised closed loop needs
(:mod:`harness.prediction.stability`): K, the damping D = ∂τ_ctrl/∂q̇ at rest and M.

Extending it (joints locked at their limits): the unknowns are handed to
:func:`~harness.prediction.newton.solve_newton` as a vector x with a residual and a Jacobian
of (rows, x). Joints held at a limit become fixed coordinates of q and their constraint
torques extra unknowns, r(q_free, λ) = τ_ctrl - g + Jᵀ w + Sᵀ λ, with the same residual
evaluation and the columns of K for the fixed joints replaced by those of Sᵀ.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import numpy as np

from controllers import Controller
from harness.prediction.newton import Jacobian, Residual, solve_newton
from harness.prediction.pinocchio_kinematics import PinocchioKinematics, copy_rows, take_rows
from harness.robot.kinematics import BatchKinematics

RESIDUAL_TOL = 1e-9  # [N·m]: below any torque that matters, above round-off (~1e-13 N·m)
STEP_TOL = 1e-12  # [rad]: a Newton step this small means q̂ is known, whatever the residual's round-off
POSITION_STEP = 1e-7  # [rad]: forward-difference step of ∂τ_ctrl/∂q
VELOCITY_STEP = 1e-6  # [rad/s]: forward-difference step of ∂τ_ctrl/∂q̇
MAX_ITER = 15  # Newton steps under one wrench
FIRST_PASS_ITER = 5  # Newton steps over the whole batch, before the slow rows go on alone
CONTINUATION_STEPS = 4  # the wrench's first increments, in quarters
MAX_CONTINUATION_SPLITS = 16  # smallest increment: 1/16 of the wrench
MAX_CONTINUATION_STAGES = 12  # increments tried at most
CONTINUATION_ITER = 6  # Newton steps per increment: from the last solution, more means too far
CONTINUATION_HALVINGS = 3  # a failing increment is halved rather than searched along


@dataclass(frozen=True)
class Equilibrium:
    """Rest configurations of a batch of episodes, (k, ...) each.

    Attributes:
        q: the rest configuration q̂ [rad], (k, nv); NaN where not converged.
        converged: whether the residual reached the tolerance, (k,).
        residual: largest |r_i(q)| at the last iterate [N·m], (k,).
        iterations: Newton steps taken, (k,).
        stiffness: K = ∂r/∂q at q̂ [N·m/rad], (k, nv, nv); NaN where not converged.
        damping: D = ∂τ_ctrl/∂q̇ at (q̂, 0) [N·m·s/rad], (k, nv, nv); NaN where not converged.
        kin: the kinematics at q̂ (tool pose, J, M...); rows not converged hold NaN poses.
        kin_star: the kinematics at q*.
    """

    q: np.ndarray
    converged: np.ndarray
    residual: np.ndarray
    iterations: np.ndarray
    stiffness: np.ndarray
    damping: np.ndarray
    kin: BatchKinematics
    kin_star: BatchKinematics


class ClosedLoopStatics:
    """The residual (1) of a batch of episodes and its derivatives, rows at a time.

    Args:
        controller: the control law with its gains; it is copied, never modified.
        kinematics: Pinocchio's kinematics of the robot.
        q_star: commanded configurations [rad], (k, nv).
        wrench_world: wrench applied to the robot at the tool point, world axes, (k, 6): force
            [N] then moment [N·m]; or a force alone [N], (k, 3).
        kin_star: the kinematics at q*, when already computed.
    """

    def __init__(
        self,
        controller: Controller,
        kinematics: PinocchioKinematics,
        q_star: np.ndarray,
        wrench_world: np.ndarray,
        kin_star: BatchKinematics | None = None,
    ) -> None:
        k, nv = q_star.shape
        self.nv = nv
        self.controller = controller
        self.kinematics = kinematics
        self.q_star = q_star
        self.wrench = np.zeros((k, 6))
        self.wrench[:, : wrench_world.shape[1]] = wrench_world
        self.kin_star = kinematics.at_rest(q_star) if kin_star is None else kin_star
        # One copy of the law for the batch, one for its finite differences: per episode, its
        # configuration then nv perturbed ones, all holding the episode's q*.
        self._law = copy.deepcopy(controller)
        self._law.reset(q_star, self.kin_star)
        self._kin = take_rows(self.kin_star, np.arange(k))
        self._q = q_star.copy()
        self._per = nv + 1
        source = np.repeat(np.arange(k), self._per)
        self._fd_law = copy.deepcopy(controller)
        self._fd_law.reset(q_star[source], take_rows(self.kin_star, source))
        self._fd_kin = take_rows(self.kin_star, source)
        self._fd_q = q_star[source]
        self._fd_rest = np.zeros_like(self._fd_q)

    def subset(self, rows: np.ndarray) -> ClosedLoopStatics:
        """The same problem for rows ``rows`` only, with its own copies of the control law: the
        laws then run over those rows alone."""
        return ClosedLoopStatics(
            self.controller,
            self.kinematics,
            self.q_star[rows],
            self.wrench[rows],
            take_rows(self.kin_star, rows),
        )

    @property
    def kin(self) -> BatchKinematics:
        """The kinematics at the configurations of the last residual evaluation of each row."""
        return self._kin

    def _torque(self, law: Controller, kin: BatchKinematics, q: np.ndarray, qdot: np.ndarray) -> np.ndarray:
        with np.errstate(all="ignore"):  # rows not being evaluated may hold anything
            return law.torque(kin, q, qdot)

    def _plant(self, kin: BatchKinematics, rows: np.ndarray, wrench: np.ndarray) -> np.ndarray:
        """-g(q) + J(q)ᵀ w of rows ``rows`` of ``kin`` [N·m]."""
        J = kin.J_world_tcp[rows]
        return np.matmul(J.transpose(0, 2, 1), wrench[:, :, None])[:, :, 0] - kin.gravity[rows]

    def residual(self, rows: np.ndarray, q: np.ndarray) -> np.ndarray:
        """r(q) of rows ``rows`` at configurations q [rad] (len(rows), nv), [N·m]."""
        self.kinematics.update(self._kin, q, rows)
        self._q[rows] = q
        tau = self._torque(self._law, self._kin, self._q, np.zeros_like(self._q))[rows]
        return tau + self._plant(self._kin, rows, self.wrench[rows])

    def _fd_rows(self, rows: np.ndarray) -> np.ndarray:
        return (rows[:, None] * self._per + np.arange(self._per)).reshape(-1)

    def stiffness(self, rows: np.ndarray, q: np.ndarray) -> np.ndarray:
        """K = ∂r/∂q of rows ``rows`` at q [rad] (len(rows), nv), [N·m/rad], (len(rows), nv, nv)."""
        a, nv = len(rows), self.nv
        fd_rows = self._fd_rows(rows)
        stencil = np.repeat(q, self._per, axis=0).reshape(a, self._per, nv)
        stencil[:, 1:] += POSITION_STEP * np.eye(nv)
        perturbed = stencil.reshape(-1, nv)
        self.kinematics.update(self._fd_kin, perturbed, fd_rows)
        self._fd_q[fd_rows] = perturbed
        tau = self._torque(self._fd_law, self._fd_kin, self._fd_q, self._fd_rest)[fd_rows]
        tau = tau.reshape(a, self._per, nv)
        d_tau_ctrl = ((tau[:, 1:] - tau[:, :1]) / POSITION_STEP).transpose(0, 2, 1)  # [i, j] = ∂τ_i/∂q_j
        return d_tau_ctrl - self.kinematics.static_torque_derivative(q, self.wrench[rows])

    def damping(self, rows: np.ndarray, q: np.ndarray) -> np.ndarray:
        """D = ∂τ_ctrl/∂q̇ at (q, q̇ = 0) of rows ``rows`` [N·m·s/rad], (len(rows), nv, nv).

        The kinematics at q̇ are those at rest with the tool twist J q̇: J̇q̇ and the Coriolis
        torques are quadratic in q̇ and do not enter a derivative at q̇ = 0.
        """
        a, nv = len(rows), self.nv
        self.kinematics.update(self._kin, q, rows)
        fd_rows = self._fd_rows(rows)
        copy_rows(self._fd_kin, fd_rows, self._kin, np.repeat(rows, self._per))
        self._fd_q[fd_rows] = np.repeat(q, self._per, axis=0)
        qdot = np.zeros_like(self._fd_q)
        qdot[fd_rows] = np.tile(np.vstack((np.zeros(nv), VELOCITY_STEP * np.eye(nv))), (a, 1))
        twist = np.matmul(self._fd_kin.J_world_tcp[fd_rows], qdot[fd_rows][:, :, None])[:, :, 0]
        self._fd_kin.twist[fd_rows] = twist
        tau = self._torque(self._fd_law, self._fd_kin, self._fd_q, qdot)[fd_rows]
        self._fd_kin.twist[fd_rows] = 0.0
        tau = tau.reshape(a, self._per, nv)
        return ((tau[:, 1:] - tau[:, :1]) / VELOCITY_STEP).transpose(0, 2, 1)


def solve_equilibrium(
    controller: Controller,
    kinematics: PinocchioKinematics,
    q_star: np.ndarray,
    wrench_world: np.ndarray,
    *,
    tol: float = RESIDUAL_TOL,
    max_iter: int = MAX_ITER,
    continuation: bool = False,
) -> Equilibrium:
    """The rest configurations q̂ of (1), one per episode, by Newton's method from q*.

    Every episode first takes up to ``max_iter`` Newton steps under the whole wrench. Those
    that have not converged (a large deviation, near a singularity or a fold of the
    equilibrium branch) start again from q* by continuation: the wrench grows in steps from
    zero, each solved by Newton from the last, a step halved when it fails, so that they follow
    the branch of equilibria that starts at q*. An episode whose step falls below
    1/:data:`MAX_CONTINUATION_SPLITS` of the wrench has not converged.

    Equation (1) may have several solutions far from q* (a redundant arm's null space, under a
    large force): Newton's full first step may land nearer another one than the one the branch
    from q* leads to. ``continuation`` follows the branch for every episode from the start,
    which costs a few times more.

    Args:
        controller: the control law with its gains (copied, never modified).
        kinematics: Pinocchio's kinematics of the robot.
        q_star: commanded configurations [rad], (k, nv).
        wrench_world: wrench applied to the robot at the tool point, world axes: (k, 6), force
            [N] then moment [N·m], or (k, 3), a force [N].
        tol: largest |r_i| of a solution [N·m] (a Newton step within :data:`STEP_TOL` also is
            one: a very stiff law's residual can stay above ``tol`` from round-off alone).
        max_iter: Newton steps at most, under the whole wrench and at each continuation step.
        continuation: follow the branch from q* for every episode, not only for those Newton
            under the whole wrench does not solve.
    """
    problem = ClosedLoopStatics(controller, kinematics, q_star, wrench_world)
    k = len(q_star)
    x, iterations = q_star.copy(), np.zeros(k, dtype=np.int32)
    converged = np.zeros(k, dtype=bool)
    going = np.zeros(0, dtype=int)
    if not continuation:
        # Most episodes converge in a few steps; the others go on in a problem of their own,
        # whose control laws then run over their rows only.
        first = solve_newton(
            problem.residual, problem.stiffness, q_star, tol=tol, step_tol=STEP_TOL, max_iter=FIRST_PASS_ITER
        )
        x, iterations = first.x.copy(), first.iterations.copy()
        converged = first.converged.copy()
        going = np.flatnonzero(~first.converged & ~first.failed)
    if len(going) and max_iter > FIRST_PASS_ITER:
        sub = problem.subset(going)
        more = solve_newton(
            sub.residual,
            sub.stiffness,
            x[going],
            tol=tol,
            step_tol=STEP_TOL,
            max_iter=max_iter - FIRST_PASS_ITER,
        )
        x[going], converged[going] = more.x, more.converged
        iterations[going] += more.iterations
    stragglers = np.flatnonzero(~converged)
    if len(stragglers):
        x_sub, it_sub, ok_sub = _continuation(problem.subset(stragglers), tol)
        x[stragglers], converged[stragglers] = x_sub, ok_sub
        iterations[stragglers] += it_sub
    nv = q_star.shape[1]
    rows = np.flatnonzero(converged)
    q = np.full((k, nv), np.nan)
    q[rows] = x[rows]
    residual = np.full(k, np.nan)
    residual[rows] = np.abs(problem.residual(rows, q[rows])).max(axis=1, initial=0.0)
    stiffness = np.full((k, nv, nv), np.nan)
    damping = np.full((k, nv, nv), np.nan)
    stiffness[rows] = problem.stiffness(rows, q[rows])
    damping[rows] = problem.damping(rows, q[rows])
    kin = take_rows(problem.kin, np.arange(k))  # damping() left the rows at q̂
    lost = ~converged
    kin.p_world_tcp[lost] = np.nan
    kin.R_world_tcp[lost] = np.nan
    return Equilibrium(
        q=q,
        converged=converged,
        residual=residual,
        iterations=iterations,
        stiffness=stiffness,
        damping=damping,
        kin=kin,
        kin_star=problem.kin_star,
    )


def _continuation(problem: ClosedLoopStatics, tol: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Follow each row's equilibrium from q* as its wrench grows from zero to the whole.

    Each increment is solved by Newton from the last solution; a failed increment is halved,
    a solved one doubled (up to 1/:data:`CONTINUATION_STEPS` of the wrench). A row stops, not
    converged, when its increment falls below 1/:data:`MAX_CONTINUATION_SPLITS` or after
    :data:`MAX_CONTINUATION_STAGES` increments tried.

    Returns:
        (the rest configurations [rad] (k, nv), the Newton steps taken (k,), whether each row
        reached the whole wrench (k,)).
    """
    k = len(problem.q_star)
    whole = problem.wrench.copy()
    x = problem.q_star.copy()
    reached = np.zeros(k)  # fraction of the wrench solved for
    step = np.full(k, 1.0 / CONTINUATION_STEPS)
    stages = np.zeros(k, dtype=np.int32)
    iterations = np.zeros(k, dtype=np.int32)
    index = np.arange(k)  # row of the (compacted) problem -> row of the result
    while True:
        alive = (reached < 1.0) & (step * MAX_CONTINUATION_SPLITS >= 1.0) & (stages < MAX_CONTINUATION_STAGES)
        rows = np.flatnonzero(alive[index])
        if len(rows) == 0:
            break
        if 2 * len(rows) <= len(index):  # the laws would run mostly over finished rows
            problem, index, rows = problem.subset(rows), index[rows], np.arange(len(rows))
        out = index[rows]
        target = np.minimum(reached[out] + step[out], 1.0)
        problem.wrench[rows] = target[:, None] * whole[out]
        residual, stiffness = _restricted(problem, rows)
        result = solve_newton(
            residual,
            stiffness,
            x[out],
            tol=tol,
            step_tol=STEP_TOL,
            max_iter=CONTINUATION_ITER,
            max_halvings=CONTINUATION_HALVINGS,
        )
        iterations[out] += result.iterations
        stages[out] += 1
        ok = result.converged
        x[out[ok]] = result.x[ok]
        reached[out[ok]] = target[ok]
        step[out[ok]] = np.minimum(2.0 * step[out[ok]], 1.0 / CONTINUATION_STEPS)
        step[out[~ok]] *= 0.5
    return x, iterations, reached >= 1.0


def _restricted(problem: ClosedLoopStatics, rows: np.ndarray) -> tuple[Residual, Jacobian]:
    """The residual and the stiffness of rows ``rows`` of ``problem``, indexed from 0."""

    def residual(local: np.ndarray, q: np.ndarray) -> np.ndarray:
        return problem.residual(rows[local], q)

    def stiffness(local: np.ndarray, q: np.ndarray) -> np.ndarray:
        return problem.stiffness(rows[local], q)

    return residual, stiffness
