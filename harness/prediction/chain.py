"""The predictions of an episode of a scene of r arms holding one object, from Pinocchio's models
of the arms alone.

Nothing here reads the simulator. For configurations of every arm, :class:`ChainPredictor`
computes with Pinocchio each arm's mass matrix, tool Jacobian and tool pose, and from the tool
poses and the grasps where the object, its hook and its centre of mass are (the mean of where
each arm's tool puts them). Each arm's 6-D compliance comes from its controller
(``pose_compliance``); the laws are those of :mod:`harness.prediction.chain_laws`. A single arm
without an object is r = 1 with the object's frame at the tool frame, no mass, the hook at the
tool point.

**A priori** (at q*), the paper's linear prediction: ε̂ = (Σ K_i^h(q*))⁻¹ w for the load w.

**Online** (at the settled configurations), the same law evaluated where it applies. The
object has a weight, which loads the arms before the load step: the state the deviation is
measured from is already displaced from x*. Each state is therefore predicted from x*, with
everything acting on it, and the two are subtracted:

    ε̂_online = δ_h(q_final; w_weight + w) − δ_h(q_before; w_weight).

Within δ_h the object turns by θ from its pose at x*; each tool point then moves by exactly
δp_h + (R(θ) − I) r_i*, which is the adjoint's δp_h + δθ × r with r the lever arm turned
half-way, R(θ/2) r_i*, scaled by 2 sin(φ/2)/φ (φ = |θ|), while the wrench each tool applies
reaches the hook through the settled lever arm r_i. So the online law uses, for arm i,

    K_i^h = Ad(r_i)ᵀ K_i Ad(s R(θ/2) r_i*),

and is exact for the Cartesian computed torque (whose K_i = Λ_i(q) K_Px holds exactly at the
settled configuration, eq. 13): what is left is the welds' give and the settling. The
*first-order* online prediction, Ad(r_i) on both sides, differs by the second-order term of the
object's rotation. For two arms every prediction is :class:`~harness.prediction.two_arm.ChainPredictor`'s
to round-off (a test checks it).

**Eq. 22** (positions only, at the tool points, the paper's), a priori and online likewise.

**Each arm's share of the load in the simulation**, from what the arm measures
(:func:`tool_wrench_from_torques`, its joint torques at rest) or from the weld itself
(:func:`tool_wrench_from_weld`, which holds under friction too).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pinocchio

from harness.prediction.chain_laws import point_adjoint, predict_eq22, predict_hook, spatial_inertia_at
from harness.prediction.dynamics import PinocchioDynamics
from harness.robot.scene import Scene

GRAVITY = np.array([0.0, 0.0, -9.81])  # [m/s²], MuJoCo's default

# (arm index, rows of the episodes, M, J) -> the arm's 6-D compliance at those rows, (k, 6, 6).
PoseCompliance = Callable[[int, np.ndarray, np.ndarray, np.ndarray], np.ndarray]
# (arm index, rows, M, J) -> the arm's 3 x 3 position compliance, (k, 3, 3).
PositionCompliance = Callable[[int, np.ndarray, np.ndarray, np.ndarray], np.ndarray]


@dataclass(frozen=True)
class ChainState:
    """Where everything is, for configurations of every arm, (k, ...) each, world axes.

    Attributes:
        M: each arm's mass matrix [kg·m²], (k, nv_i, nv_i) each.
        J: each arm's world-aligned tool Jacobian, (k, 6, nv_i) each.
        p_tcp: each arm's tool point [m], (r, k, 3).
        R_tcp: each arm's tool orientation, (r, k, 3, 3).
        p_hook: the hook [m], (k, 3): the mean of where each arm's tool puts it.
        p_com: the object's centre of mass [m], (k, 3), likewise.
        R_O: the object's orientation as arm 1's tool puts it, (k, 3, 3).
    """

    M: tuple[np.ndarray, ...]
    J: tuple[np.ndarray, ...]
    p_tcp: np.ndarray
    R_tcp: np.ndarray
    p_hook: np.ndarray
    p_com: np.ndarray
    R_O: np.ndarray

    @property
    def r_hook_tcp(self) -> np.ndarray:
        """Each tool point from the hook [m], (r, k, 3)."""
        return self.p_tcp - self.p_hook[None]

    def apparent_mass(self) -> np.ndarray:
        """Each arm's 6 × 6 apparent mass at its tool point, Λ = (J M⁻¹ Jᵀ)⁻¹, (r, k, 6, 6)."""
        return np.stack(
            [
                np.linalg.inv(np.matmul(J, np.linalg.solve(M, J.transpose(0, 2, 1))))
                for M, J in zip(self.M, self.J, strict=True)
            ]
        )

    def position_apparent_mass(self) -> np.ndarray:
        """Each arm's apparent mass of the tool position alone, ((J M⁻¹ Jᵀ)_pp)⁻¹, (r, k, 3, 3):
        the Λ of eq. 22 as the paper uses it, positions only."""
        out = []
        for M, J in zip(self.M, self.J, strict=True):
            Jp = J[:, :3, :]
            out.append(np.linalg.inv(np.matmul(Jp, np.linalg.solve(M, Jp.transpose(0, 2, 1)))))
        return np.stack(out)

    def rows(self, rows: np.ndarray) -> ChainState:
        """The state of rows ``rows`` only."""
        return ChainState(
            M=tuple(M[rows] for M in self.M),
            J=tuple(J[rows] for J in self.J),
            p_tcp=self.p_tcp[:, rows],
            R_tcp=self.R_tcp[:, rows],
            p_hook=self.p_hook[rows],
            p_com=self.p_com[rows],
            R_O=self.R_O[rows],
        )


@dataclass(frozen=True)
class StatePrediction:
    """A state of the chain predicted from x* under everything acting on it, (k, ...).

    Attributes:
        hook: the hook's displacement from its place at x*, (δp [m]; δθ [rad]), (k, 6).
        tool_wrench: the wrench each arm's tool receives from the object (force [N]; torque
            [N·m]), (r, k, 6).
        tools: each tool point's displacement from x* [m], (r, k, 3).
    """

    hook: np.ndarray
    tool_wrench: np.ndarray
    tools: np.ndarray


class ChainPredictor:
    """The predictions of a scene's episodes (see the module's docstring).

    Args:
        scene: the arms and the object.
    """

    def __init__(self, scene: Scene) -> None:
        self.scene = scene
        self.n_arms = scene.n_arms
        self.dynamics = tuple(PinocchioDynamics(arm) for arm in scene.arms)
        shape = scene.shared_object
        self.mass_kg = scene.object_mass_kg
        self.inertia_O = np.zeros((3, 3)) if shape is None else np.diag(shape.inertia())

    def state(self, q: np.ndarray) -> ChainState:
        """The :class:`ChainState` of configurations q [rad], (k, nv_arms): arm 1's joints, arm
        2's, ..."""
        parts = self.scene.split(q)
        MJ = [d.mass_and_jacobian(qi) for d, qi in zip(self.dynamics, parts, strict=True)]
        poses = [d.tool_poses(qi) for d, qi in zip(self.dynamics, parts, strict=True)]
        hooks, coms = [], []
        for (p, R), T_O_tcp in zip(poses, self.scene.T_O_tcp, strict=True):
            T_tcp_O = T_O_tcp.inverse()
            R_O = np.matmul(R, T_tcp_O.rotation)
            p_O = p + np.matmul(R, T_tcp_O.translation)
            hooks.append(p_O + np.matmul(R_O, self.scene.p_O_hook))
            coms.append(p_O)
        return ChainState(
            M=tuple(m for m, _ in MJ),
            J=tuple(j for _, j in MJ),
            p_tcp=np.stack([p for p, _ in poses]),
            R_tcp=np.stack([R for _, R in poses]),
            p_hook=np.mean(hooks, axis=0),
            p_com=np.mean(coms, axis=0),
            R_O=np.matmul(poses[0][1], self.scene.T_O_tcp[0].rotation.T),
        )

    def weight(self, state: ChainState) -> np.ndarray:
        """The object's weight as a wrench at the hook, (force [N]; torque [N·m]), (k, 6); zero
        without an object."""
        force = np.broadcast_to(self.mass_kg * GRAVITY, state.p_hook.shape)
        return np.concatenate((force, np.cross(state.p_com - state.p_hook, force)), axis=1)

    def inertia_at_hook(self, state: ChainState) -> np.ndarray:
        """The object's spatial inertia at the hook, world axes, (k, 6, 6)."""
        inertia_world = np.matmul(state.R_O, np.matmul(self.inertia_O, state.R_O.transpose(0, 2, 1)))
        return spatial_inertia_at(self.mass_kg, inertia_world, state.p_com - state.p_hook)

    def from_star(
        self,
        compliance: PoseCompliance,
        rows: np.ndarray,
        state: ChainState,
        star: ChainState,
        wrench: np.ndarray,
        *,
        secant: bool = True,
    ) -> StatePrediction:
        """A settled state predicted from x* under ``wrench`` at the hook (weight included).

        Args:
            compliance: each arm's 6-D compliance at the episodes' rows.
            rows: the episodes, (k,).
            state: where the chain settled.
            star: the chain at x* (q*), the same rows.
            wrench: everything acting at the hook, (k, 6).
            secant: the tool points' displacement through the object's actual rotation
                (exact); False, the first-order adjoint at the settled pose.
        """
        theta = _log3(np.matmul(state.R_O, star.R_O.transpose(0, 2, 1)))
        r_now = state.r_hook_tcp
        if secant:
            angle = np.linalg.norm(theta, axis=1)
            half = _exp3(0.5 * theta)
            small = angle < 1e-12
            scale = np.where(small, 1.0, 2.0 * np.sin(0.5 * angle) / np.where(small, 1.0, angle))
            r_moved = scale[None, :, None] * np.matmul(half[None], star.r_hook_tcp[..., None])[..., 0]
        else:
            r_moved = r_now
        K_hook = np.zeros((len(rows), 6, 6))
        K_tool_moved = []
        for arm in range(self.n_arms):
            H = compliance(arm, rows, state.M[arm], state.J[arm])
            K_moved = np.linalg.solve(H, point_adjoint(r_moved[arm]))  # K_i Ad(moved)
            K_tool_moved.append(K_moved)
            K_hook += np.matmul(point_adjoint(r_now[arm]).transpose(0, 2, 1), K_moved)
        hook = np.linalg.solve(K_hook, wrench[..., None])[..., 0]
        tool_wrench = np.stack([np.matmul(K, hook[..., None])[..., 0] for K in K_tool_moved])
        tools = np.stack([np.matmul(point_adjoint(r), hook[..., None])[..., :3, 0] for r in r_moved])
        return StatePrediction(hook=hook, tool_wrench=tool_wrench, tools=tools)

    def online(
        self,
        compliance: PoseCompliance,
        rows: np.ndarray,
        star: ChainState,
        before: ChainState,
        final: ChainState,
        load: np.ndarray,
        *,
        secant: bool = True,
    ) -> StatePrediction:
        """The online prediction of the load's effect: the change, from the state before the
        load to the settled one, of the hook's displacement, of each tool's wrench (its share
        of the load) and of each tool point's displacement."""
        after = self.from_star(compliance, rows, final, star, self.weight(final) + load, secant=secant)
        prior = self.from_star(compliance, rows, before, star, self.weight(before), secant=secant)
        return StatePrediction(
            hook=after.hook - prior.hook,
            tool_wrench=after.tool_wrench - prior.tool_wrench,
            tools=after.tools - prior.tools,
        )

    def apriori(
        self, compliance: PoseCompliance, rows: np.ndarray, star: ChainState, load: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """The a-priori prediction (at q*) of the hook's displacement, (k, 6), and of each arm's
        share of the load at the hook, (r, k, 6)."""
        H = [compliance(arm, rows, star.M[arm], star.J[arm]) for arm in range(self.n_arms)]
        prediction = predict_hook(H, star.r_hook_tcp, load)
        return prediction.deviation, prediction.shares

    def eq22(
        self,
        compliance: PositionCompliance,
        rows: np.ndarray,
        state: ChainState,
        force: np.ndarray,
    ) -> np.ndarray:
        """Eq. 22 at a state: (Σ H_i⁻¹)⁻¹ f with each arm's 3 × 3 compliance, (k, 3) [m]."""
        H = np.stack([compliance(arm, rows, state.M[arm], state.J[arm]) for arm in range(self.n_arms)])
        return predict_eq22(H, force)

    def eq22_online(
        self,
        compliance: PositionCompliance,
        rows: np.ndarray,
        before: ChainState,
        final: ChainState,
        load: np.ndarray,
    ) -> np.ndarray:
        """Eq. 22 online: each settled state's prediction from x* with the forces acting on it,
        subtracted, (k, 3) [m]."""
        after = self.eq22(compliance, rows, final, self.weight(final)[:, :3] + load[:, :3])
        prior = self.eq22(compliance, rows, before, self.weight(before)[:, :3])
        return after - prior


def tool_wrench_from_torques(J: np.ndarray, tau: np.ndarray, gravity: np.ndarray) -> np.ndarray:
    """The wrench an arm's tool receives, from its joint torques at rest: τ − g = −Jᵀ w, so
    w = −(J Jᵀ)⁻¹ J (τ − g) (least squares for a redundant arm: the torques in the null space of
    Jᵀ are the posture's), (k, 6) [N; N·m].

    Args:
        J: the tool Jacobian, (k, 6, nv).
        tau: the joint torques [N·m], (k, nv).
        gravity: the gravity torques [N·m], (k, nv).
    """
    JJt = np.matmul(J, J.transpose(0, 2, 1))
    return -np.linalg.solve(JJt, np.matmul(J, (tau - gravity)[..., None]))[..., 0]


def tool_wrench_from_weld(J: np.ndarray, weld_torque: np.ndarray) -> np.ndarray:
    """The wrench an arm's tool receives, from the joint torques of the weld's constraint force,
    Jᵀ w (the simulator's ``qfrc_constraint`` on the arm's dofs): w = (J Jᵀ)⁻¹ J (Jᵀ w), (k, 6)
    [N; N·m]. Unlike :func:`tool_wrench_from_torques` it holds whatever else acts on the joints
    (friction, a torque bias).

    Args:
        J: the tool Jacobian, (k, 6, nv).
        weld_torque: the weld's joint torques [N·m], (k, nv).
    """
    JJt = np.matmul(J, J.transpose(0, 2, 1))
    return np.linalg.solve(JJt, np.matmul(J, weld_torque[..., None]))[..., 0]


def gravity_torques(dynamics: PinocchioDynamics, q: np.ndarray) -> np.ndarray:
    """Gravity torques g(q) [N·m], (k, nv), from Pinocchio."""
    robot = dynamics.robot
    model = robot.pin_model
    data = model.createData()
    return np.stack(
        [pinocchio.computeGeneralizedGravity(model, data, qi).copy() for qi in robot.pin_configuration(q)]
    )


def _log3(R: np.ndarray) -> np.ndarray:
    return np.stack([pinocchio.log3(r) for r in R]) if len(R) else np.zeros((0, 3))


def _exp3(w: np.ndarray) -> np.ndarray:
    return np.stack([pinocchio.exp3(v) for v in w]) if len(w) else np.zeros((0, 3, 3))
