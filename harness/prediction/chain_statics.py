"""The exact static equilibrium of r arms holding one rigid object: the weld as a constraint.

Where do the arms and the object come to rest under the object's weight and a load at its hook,
each arm under its own controller holding its q*? With the welds rigid (the paper's model;
MuJoCo's soft welds give by nanometres, which a simulation measures), the unknowns are every
arm's joints q_i, the object's pose (p_O, R_O) and the wrench w_i the object applies to each
tool (force [N]; torque [N·m], at the tool point, world axes), and the equations are

    τ_ctrl,i(q_i) − g_i(q_i) + J_i(q_i)ᵀ w_i = 0                      each arm at rest (nv_i)
    fk_i(q_i) = T_world_O T_O_tcp_i                                   each weld holds (6)
    W_weight(R_O) + W_load − Σ_i Ad_iᵀ w_i = 0                        the object at rest (6)

with Ad_iᵀ w_i = (f_i; τ_i + r_i × f_i) the tool's wrench moved to the hook (r_i the tool point
from the hook) and W_weight = (m g; c × m g), c the centre of mass from the hook: Σ nv_i + 6 + 6 r
equations in as many unknowns. As for one arm (:mod:`harness.prediction.equilibrium`), each
controller's own ``torque`` is evaluated on Pinocchio's kinematics of its arm alone, after a
``reset`` at q* on Pinocchio's kinematics: nothing comes from the simulator.

It is solved by Newton's method (:func:`~harness.prediction.newton.solve_newton`) from x*, the
object's orientation as R_O = exp(φ) R_O* (φ unknown), first under the weight alone (the state
before the load step), then under the weight and the load from there. The Jacobian: each arm's
∂r_i/∂q_i is :class:`~harness.prediction.equilibrium.ClosedLoopStatics`' (the law by finite
differences, the plant analytically), ∂r_i/∂w_i = J_iᵀ; the welds' rows J_i and
Jlog(E_i) E_iᵀ J_ω,i (E_i = R_i R_T,iᵀ) against the arm, −I, [R_O g_i]× J_l(φ) and
−Jlog(E_i) J_l(φ) against the object; the object's rows −Ad_iᵀ against the wrenches and the
derivative of the lever arms against φ (a test checks the whole against finite differences).
The welds' rows are scaled by :data:`WELD_SCALE` so that one tolerance fits every row.

:func:`predict_chain_exact` gives the load's effect as the simulation measures it: the hook's
displacement, and each arm's share of the load, from the rest under the weight to the rest
under weight and load.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio

from controllers import Controller
from harness.prediction.chain import GRAVITY
from harness.prediction.chain_laws import cross_matrix
from harness.prediction.equilibrium import ClosedLoopStatics
from harness.prediction.newton import solve_newton
from harness.prediction.pinocchio_kinematics import PinocchioKinematics
from harness.robot.scene import Scene

WELD_SCALE = 1e4  # [N/m, N·m/rad]: a weld's pose error of 1e-13 m weighs 1e-9, the tolerance
RESIDUAL_TOL = 1e-9  # [N·m, N]: as for one arm
STEP_TOL = 1e-12  # [rad, m, N]: a Newton step this small means the rest is known
MAX_ITER = 30


@dataclass(frozen=True)
class ChainEquilibrium:
    """Rest states of a batch of episodes of a scene, (k, ...) each; NaN where not converged.

    Attributes:
        q: every arm's joints at rest [rad], (k, nv_arms).
        p_com: the object's origin, its centre of mass [m], (k, 3).
        R_O: its orientation, (k, 3, 3).
        p_hook: the hook [m], (k, 3).
        tool_wrench: the wrench the object applies to each tool, (force [N]; torque [N·m]) at
            the tool point, world axes, (r, k, 6).
        converged: whether the residual reached the tolerance (or the step its), (k,).
        residual: largest residual component at the rest [N·m, N, and WELD_SCALE × m], (k,).
        iterations: Newton steps taken, (k,).
    """

    q: np.ndarray
    p_com: np.ndarray
    R_O: np.ndarray
    p_hook: np.ndarray
    tool_wrench: np.ndarray
    converged: np.ndarray
    residual: np.ndarray
    iterations: np.ndarray


class ClosedChainStatics:
    """The residual of the closed chain's statics and its Jacobian (see the module), rows at a
    time, with every arm's controller.

    Args:
        scene: the arms and the object (an object is needed).
        controllers: each arm's control law with its gains (copied, never modified).
        q_star: commanded configurations [rad], (k, nv_arms).
        p_O_star, R_O_star: the object's pose at q*, (k, 3) [m] and (k, 3, 3).
        wrench_hook: the load at the hook, (force [N]; torque [N·m]) world axes, (k, 6).
        weight: whether the object's weight acts.
    """

    def __init__(
        self,
        scene: Scene,
        controllers: Sequence[Controller],
        q_star: np.ndarray,
        p_O_star: np.ndarray,
        R_O_star: np.ndarray,
        wrench_hook: np.ndarray,
        *,
        weight: bool = True,
    ) -> None:
        if not scene.has_object:
            raise ValueError("the closed chain's statics need arms holding an object")
        k = len(q_star)
        self.scene = scene
        self.r = scene.n_arms
        self.problems = tuple(
            ClosedLoopStatics(c, PinocchioKinematics(arm), np.ascontiguousarray(q), np.zeros((k, 6)))
            for c, arm, q in zip(controllers, scene.arms, scene.split(q_star), strict=True)
        )
        self.R_O_star = R_O_star
        self.load = np.asarray(wrench_hook, dtype=float)
        mass = scene.object_mass_kg if weight else 0.0
        self.weight_force = mass * GRAVITY
        self.g_p = np.stack([T.translation for T in scene.T_O_tcp])  # grasp points in O [m]
        self.G_R = np.stack([T.rotation for T in scene.T_O_tcp])
        self.h = scene.p_O_hook
        n = scene.nv_arms
        self.o = n  # object's p_O then φ
        self.w0 = n + 6  # the wrenches
        self.size = n + 6 + 6 * self.r
        self.x_star = np.zeros((k, self.size))
        self.x_star[:, :n] = q_star
        self.x_star[:, n : n + 3] = p_O_star

    def _split(self, rows: np.ndarray, x: np.ndarray):
        """The unknowns of ``x`` (len(rows), size): joints per arm, p_O, R_O (and exp(φ)'s
        left Jacobian), wrenches (r, k, 6)."""
        q = self.scene.split(x[:, : self.o])
        p_O = x[:, self.o : self.o + 3]
        phi = x[:, self.o + 3 : self.o + 6]
        exp_phi = np.stack([pinocchio.exp3(v) for v in phi])
        J_left = np.matmul(exp_phi, np.stack([pinocchio.Jexp3(v) for v in phi]))
        R_O = np.matmul(exp_phi, self.R_O_star[rows])
        w = np.stack([x[:, self.w0 + 6 * i : self.w0 + 6 * i + 6] for i in range(self.r)])
        return q, p_O, R_O, J_left, w

    def _arms(self, rows: np.ndarray, q: tuple[np.ndarray, ...], w: np.ndarray) -> list[np.ndarray]:
        """Each arm's residual τ_ctrl − g + Jᵀ w at (q_i, w_i), its kinematics left there."""
        out = []
        for problem, q_i, w_i in zip(self.problems, q, w, strict=True):
            problem.wrench[rows] = w_i
            out.append(problem.residual(rows, np.ascontiguousarray(q_i)))
        return out

    def residual(self, rows: np.ndarray, x: np.ndarray) -> np.ndarray:
        """The residual of rows ``rows`` at ``x`` (len(rows), size)."""
        q, p_O, R_O, _, w = self._split(rows, x)
        parts = self._arms(rows, q, w)
        lever = np.zeros((len(rows), 3))
        f_total = np.zeros((len(rows), 3))
        for i, problem in enumerate(self.problems):
            kin = problem.kin
            p_target = p_O + np.matmul(R_O, self.g_p[i])
            E = np.matmul(kin.R_world_tcp[rows], np.matmul(R_O, self.G_R[i]).transpose(0, 2, 1))
            parts.append(WELD_SCALE * (kin.p_world_tcp[rows] - p_target))
            parts.append(WELD_SCALE * np.stack([pinocchio.log3(e) for e in E]))
            r_i = np.matmul(R_O, self.g_p[i] - self.h)
            f_total += w[i, :, :3]
            lever += w[i, :, 3:] + np.cross(r_i, w[i, :, :3])
        c = -np.matmul(R_O, self.h)  # the centre of mass from the hook
        force = self.weight_force + self.load[rows, :3] - f_total
        torque = np.cross(c, self.weight_force) + self.load[rows, 3:] - lever
        parts += [force, torque]
        return np.concatenate(parts, axis=1)

    def jacobian(self, rows: np.ndarray, x: np.ndarray) -> np.ndarray:
        """∂residual/∂x of rows ``rows`` at ``x``, (len(rows), size, size)."""
        k = len(rows)
        q, _, R_O, J_left, w = self._split(rows, x)
        self._arms(rows, q, w)  # the kinematics at x
        out = np.zeros((k, self.size, self.size))
        n, o, w0 = self.scene.nv_arms, self.o, self.w0
        eye = np.eye(3)
        F = cross_matrix(np.broadcast_to(self.weight_force, (k, 3)))
        c = -np.matmul(R_O, self.h)
        bal = n + 6 * self.r  # the object's rows
        out[:, bal + 3 : bal + 6, o + 3 : o + 6] = np.matmul(F, np.matmul(cross_matrix(c), J_left))
        for i, (problem, dofs) in enumerate(zip(self.problems, self.scene.dofs, strict=True)):
            a = slice(dofs.start, dofs.stop)
            J = problem.kin.J_world_tcp[rows]
            # The arm at rest.
            out[:, a, a] = problem.stiffness(rows, np.ascontiguousarray(q[i]))
            out[:, a, w0 + 6 * i : w0 + 6 * i + 6] = J.transpose(0, 2, 1)
            # The weld: position, then rotation.
            weld = n + 6 * i
            E = np.matmul(problem.kin.R_world_tcp[rows], np.matmul(R_O, self.G_R[i]).transpose(0, 2, 1))
            J_log = np.stack([pinocchio.Jlog3(e) for e in E])
            out[:, weld : weld + 3, a] = WELD_SCALE * J[:, :3]
            out[:, weld + 3 : weld + 6, a] = WELD_SCALE * np.matmul(
                J_log, np.matmul(E.transpose(0, 2, 1), J[:, 3:])
            )
            out[:, weld : weld + 3, o : o + 3] = -WELD_SCALE * eye
            grasp = np.matmul(R_O, self.g_p[i])
            out[:, weld : weld + 3, o + 3 : o + 6] = WELD_SCALE * np.matmul(cross_matrix(grasp), J_left)
            out[:, weld + 3 : weld + 6, o + 3 : o + 6] = -WELD_SCALE * np.matmul(J_log, J_left)
            # The object at rest: −Ad_iᵀ against the wrench, the lever arm against φ.
            r_i = np.matmul(R_O, self.g_p[i] - self.h)
            cols = slice(w0 + 6 * i, w0 + 6 * i + 6)
            out[:, bal : bal + 3, cols][:, :, :3] = -eye
            block = out[:, bal + 3 : bal + 6, cols]
            block[:, :, :3] = -cross_matrix(r_i)
            block[:, :, 3:] = -eye
            out[:, bal + 3 : bal + 6, cols] = block
            lever = np.matmul(cross_matrix(w[i, :, :3]), np.matmul(cross_matrix(r_i), J_left))
            out[:, bal + 3 : bal + 6, o + 3 : o + 6] -= lever
        return out

    def equilibrium(
        self, x: np.ndarray, converged: np.ndarray, residual: np.ndarray, iterations: np.ndarray
    ) -> ChainEquilibrium:
        """The :class:`ChainEquilibrium` of solutions x (k, size)."""
        k = len(x)
        rows = np.arange(k)
        _, p_O, R_O, _, w = self._split(rows, x)
        p_hook = p_O + np.matmul(R_O, self.h)
        lost = ~converged
        q_all = x[:, : self.o].copy()
        for array in (q_all, p_O, p_hook):
            array[lost] = np.nan
        R_O = R_O.copy()
        R_O[lost] = np.nan
        w = w.copy()
        w[:, lost] = np.nan
        return ChainEquilibrium(
            q=q_all,
            p_com=p_O.copy(),
            R_O=R_O,
            p_hook=p_hook,
            tool_wrench=w,
            converged=converged,
            residual=residual,
            iterations=iterations,
        )


def solve_chain_equilibrium(
    statics: ClosedChainStatics, x0: np.ndarray | None = None, *, tol: float = RESIDUAL_TOL
) -> tuple[ChainEquilibrium, np.ndarray]:
    """Newton's method on :class:`ClosedChainStatics` from ``x0`` (x* when None).

    Returns:
        The rests, and the solutions x (k, size) (a start for a further load).
    """
    start = statics.x_star if x0 is None else x0
    result = solve_newton(
        statics.residual, statics.jacobian, start, tol=tol, step_tol=STEP_TOL, max_iter=MAX_ITER
    )
    return statics.equilibrium(result.x, result.converged, result.residual, result.iterations), result.x


@dataclass(frozen=True)
class ChainExactPrediction:
    """The exact prediction of a load step on a scene's episodes, (k, ...) each.

    Attributes:
        hook: the hook's displacement from the rest under the weight to the rest under weight
            and load, (δp [m]; rotation vector log(R_after R_beforeᵀ) [rad]), (k, 6).
        shares: each arm's share of the load, the change of the wrench the object applies to
            its tool, moved to the hook (force [N]; torque [N·m] about the hook), (r, k, 6).
        before: the rest under the weight alone.
        after: the rest under weight and load.
    """

    hook: np.ndarray
    shares: np.ndarray
    before: ChainEquilibrium
    after: ChainEquilibrium


# (arm, rows) -> the arm's control law for the episodes ``rows``, one that holds for any batch
# size (gains shared by the rows: the statics evaluate it on finite-difference stencils).
ArmLaw = Callable[[int, np.ndarray], Controller]


def predict_chain_exact(
    scene: Scene,
    law: ArmLaw,
    q_star: np.ndarray,
    p_O_star: np.ndarray,
    R_O_star: np.ndarray,
    load: np.ndarray,
    groups: Sequence[np.ndarray] | None = None,
) -> ChainExactPrediction:
    """The exact prediction of each episode's load step (see the module's docstring).

    Args:
        scene: the arms and the object.
        law: each arm's control law for a group of episodes.
        q_star: commanded configurations [rad], (k, nv_arms).
        p_O_star, R_O_star: the object's pose at q* [m], (k, 3) and (k, 3, 3).
        load: the load at the hook, (force [N]; torque [N·m]) world axes, (k, 6).
        groups: the episodes solved together, each sharing its arms' laws; every episode alone
            when None (as per-episode gains need).
    """
    k = len(q_star)
    parts = [np.array([i]) for i in range(k)] if groups is None else [np.asarray(g) for g in groups]
    solved = [_predict_group(scene, law, rows, q_star, p_O_star, R_O_star, load) for rows in parts]
    order = np.concatenate(parts)
    inverse = np.empty(k, dtype=np.int64)
    inverse[order] = np.arange(k)

    def gather(values: list[np.ndarray], axis: int = 0) -> np.ndarray:
        return np.take(np.concatenate(values, axis=axis), inverse, axis=axis)

    def state(which: int) -> ChainEquilibrium:
        eqs = [s[which] for s in solved]
        return ChainEquilibrium(
            q=gather([e.q for e in eqs]),
            p_com=gather([e.p_com for e in eqs]),
            R_O=gather([e.R_O for e in eqs]),
            p_hook=gather([e.p_hook for e in eqs]),
            tool_wrench=gather([e.tool_wrench for e in eqs], axis=1),
            converged=gather([e.converged for e in eqs]),
            residual=gather([e.residual for e in eqs]),
            iterations=gather([e.iterations for e in eqs]),
        )

    before, after = state(0), state(1)
    rotation = np.full((k, 3), np.nan)
    ok = before.converged & after.converged
    for row in np.flatnonzero(ok):
        rotation[row] = pinocchio.log3(after.R_O[row] @ before.R_O[row].T)
    hook = np.concatenate((after.p_hook - before.p_hook, rotation), axis=1)
    g_p = np.stack([T.translation for T in scene.T_O_tcp])
    shares = np.zeros((scene.n_arms, k, 6))
    for i in range(scene.n_arms):
        moved = []
        for rest in (after, before):
            r_i = np.matmul(rest.R_O, g_p[i] - scene.p_O_hook)
            f = rest.tool_wrench[i, :, :3]
            moved.append(np.concatenate((f, rest.tool_wrench[i, :, 3:] + np.cross(r_i, f)), axis=1))
        shares[i] = moved[0] - moved[1]
    return ChainExactPrediction(hook=hook, shares=shares, before=before, after=after)


def _predict_group(
    scene: Scene,
    law: ArmLaw,
    rows: np.ndarray,
    q_star: np.ndarray,
    p_O_star: np.ndarray,
    R_O_star: np.ndarray,
    load: np.ndarray,
) -> tuple[ChainEquilibrium, ChainEquilibrium]:
    """The rests of one group of episodes: under the weight, then under weight and load."""
    controllers = [law(arm, rows) for arm in range(scene.n_arms)]
    q, p, R = q_star[rows], p_O_star[rows], R_O_star[rows]
    weight_only = ClosedChainStatics(scene, controllers, q, p, R, np.zeros((len(rows), 6)))
    before, x_before = solve_chain_equilibrium(weight_only)
    loaded = ClosedChainStatics(scene, controllers, q, p, R, load[rows])
    after, _ = solve_chain_equilibrium(loaded, x_before)
    return before, after
