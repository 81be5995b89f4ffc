"""A controller's static compliance at configurations: its formula, or computed from its law.

The compliance H maps a load at the tool point to the static deviation of the tool,
ε̂ = H f, to first order at the configuration the controller holds. A built-in controller gives
it as a formula of M and J (eq. 8, 13, 18). A controller without one (a plugin) gets it from
its own ``torque`` code, by implicit differentiation of the static equilibrium: holding q (its
targets set by ``reset`` at q), the rest q̂ under a wrench w solves

    r(q̂, w) = τ_ctrl(q̂, 0) − g(q̂) + J(q̂)ᵀ w = 0,    r(q, 0) = 0,

(:mod:`harness.prediction.equilibrium`), so that at w = 0

    ∂q̂/∂w = −K⁻¹ Jᵀ,    K = ∂r/∂q = ∂τ_ctrl/∂q − ∂g/∂q,

and the tool pose moves by J δq̂: the pose compliance is H = J (−K)⁻¹ Jᵀ (6 × 6, position
rows first; the position block J_p (−K)⁻¹ J_pᵀ is the force compliance). ∂τ_ctrl/∂q is taken
by five-point central differences of the law on Pinocchio's kinematics (:data:`STEP`), ∂g/∂q from
Pinocchio's analytic derivatives; nothing comes from the simulator. For the built-ins this is
their formula to 1e-8 relative or better (``tests/test_compliance.py``), eq. 8 included: it is the
exact linearisation of the rest, which eq. 8 is for ``joint_ct``.
"""

from __future__ import annotations

import contextlib
import copy

import numpy as np

from controllers import Controller
from harness.prediction.dynamics import PinocchioDynamics
from harness.prediction.pinocchio_kinematics import PinocchioKinematics, take_rows

FORCE = "force"  # H (k, 3, 3): a force [N] -> the tool point's deviation [m]
WRENCH = "wrench"  # H (k, 3, 6): a wrench [N; N·m] -> the tool point's deviation [m]
POSE = "pose"  # H (k, 6, 6): a wrench -> the tool pose's deviation [m; rad]
LOADS = (FORCE, WRENCH, POSE)
STEP = 3e-5  # [rad]: the finite-difference step h of ∂τ_ctrl/∂q
# The five-point central stencil, f' = (f(−2h) − 8 f(−h) + 8 f(h) − f(2h)) / 12h + O(h⁴). The
# hardest built-in is jacobian_transpose (a 10⁴ N/m task beside a 1 N·m/rad null-space posture):
# its compliance agrees with eq. 18 to 2e-6 with the plain central difference (O(h²)) at
# h = 1e-5, to 5e-9 with this one at h = 3e-5, round-off taking over below (3e-8 at 1e-5).
_OFFSETS = np.array([-2.0, -1.0, 1.0, 2.0])
_WEIGHTS = np.array([1.0, -8.0, 8.0, -1.0]) / 12.0
CHUNK = 256  # configurations differentiated together (4 nv law evaluations each)


def compliance(
    controller: Controller, dynamics: PinocchioDynamics, q: np.ndarray, load: str = FORCE
) -> np.ndarray:
    """The static compliance of ``controller`` holding each configuration q [rad] (k, nv).

    Args:
        controller: the control law with its gains (copied, never modified).
        dynamics: Pinocchio's model of the robot.
        q: finite configurations [rad], (k, nv).
        load: :data:`FORCE` (k, 3, 3) [m/N], :data:`WRENCH` (k, 3, 6) [m/N, m/(N·m)] or
            :data:`POSE` (k, 6, 6) [m/N, m/(N·m); rad/N, rad/(N·m)].

    Returns:
        The controller's formula (``compliance``, ``wrench_compliance``, ``pose_compliance``)
        on M(q), J(q) where it gives one; else :func:`numerical_compliance`'s block.
    """
    if load not in LOADS:
        raise ValueError(f"load must be one of {', '.join(LOADS)}, got {load!r}")
    M, J = dynamics.mass_and_jacobian(q)
    formula = {
        FORCE: controller.compliance,
        WRENCH: controller.wrench_compliance,
        POSE: controller.pose_compliance,
    }[load]
    H = formula(M, J)
    if H is not None:
        return H
    pose = numerical_compliance(controller, dynamics.kinematics, q)
    return {FORCE: pose[:, :3, :3], WRENCH: pose[:, :3, :], POSE: pose}[load]


def numerical_compliance(
    controller: Controller, kinematics: PinocchioKinematics, q: np.ndarray, *, step: float = STEP
) -> np.ndarray:
    """The pose compliance J (−K)⁻¹ Jᵀ of the law holding each configuration q [rad] (k, nv),
    from its ``torque`` (see the module's docstring), (k, 6, 6); NaN rows where q is not
    finite or K is singular."""
    H = np.full((len(q), 6, 6), np.nan)
    rows = np.flatnonzero(np.isfinite(q).all(axis=1))
    for start in range(0, len(rows), CHUNK):
        part = rows[start : start + CHUNK]
        K, J = loop_stiffness(controller, kinematics, q[part], step=step)
        with np.errstate(all="ignore"):
            for i, row in enumerate(part):
                # a singular K has no static compliance (a free direction): NaN
                with contextlib.suppress(np.linalg.LinAlgError):
                    H[row] = J[i] @ np.linalg.solve(-K[i], J[i].T)
    return H


def loop_stiffness(
    controller: Controller, kinematics: PinocchioKinematics, q: np.ndarray, *, step: float = STEP
) -> tuple[np.ndarray, np.ndarray]:
    """K = ∂r/∂q [N·m/rad] (k, nv, nv) of the law holding each configuration q [rad] (k, nv),
    at q with no wrench, and the tool Jacobian there (k, 6, nv).

    The law is reset at q on Pinocchio's kinematics (its targets there), then evaluated at
    rest at q ± h e_j and q ± 2h e_j along each joint j, h = ``step`` [rad].
    """
    k, nv = q.shape
    kin_rest = kinematics.at_rest(q)
    per = len(_OFFSETS) * nv
    source = np.repeat(np.arange(k), per)
    law = copy.deepcopy(controller)
    law.reset(q[source], take_rows(kin_rest, source))
    offsets = (step * _OFFSETS[:, None, None] * np.eye(nv)).reshape(per, nv)  # [offset, joint j]
    stencil = (q[:, None, :] + offsets[None]).reshape(-1, nv)
    kin = take_rows(kin_rest, source)
    # What the law reads at a step only: a plugin that needs no mass matrix costs no crba.
    needs = controller.needs if controller.step_needs is None else controller.step_needs
    kinematics.update(kin, stencil, np.arange(len(stencil)), needs)
    with np.errstate(all="ignore"):
        tau = np.array(law.torque(kin, stencil, np.zeros_like(stencil)), dtype=float)
    tau = tau.reshape(k, len(_OFFSETS), nv, nv)  # [config, offset, perturbed joint j, torque i]
    d_tau = np.einsum("o,koji->kij", _WEIGHTS / step, tau)  # [i, j] = ∂τ_i/∂q_j
    gravity_stiffness = kinematics.static_torque_derivative(q, np.zeros((k, 6)))  # ∂g/∂q
    return d_tau - gravity_stiffness, kin_rest.J_world_tcp
