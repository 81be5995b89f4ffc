"""Several arms holding one rigid object: summed stiffness (eq. 21–22), the load split and the
stiffness compensation (eq. 23–24), with Pinocchio's models of the arms.

Each arm i holds the object by its tool point. Its controller gives the static 6-D compliance
of the tool pose, ``H_i`` (:meth:`controllers.base.Controller.pose_compliance`): the tool's
pose deviation ``δx_i = (δp_i; δθ_i)`` [m; rad] under a wrench ``w_i = (f_i; τ_i)`` [N; N·m]
applied to it, world axes, is ``H_i w_i``; its stiffness is ``K_i = H_i⁻¹`` (for the Cartesian
computed torque, ``Λ_i K_Px,i``, eq. 22's term).

**Moving a stiffness to the hook.** The object is rigid, so a small displacement of it, the
twist ``δ_h = (δp_h; δθ)`` of its hook point h, moves arm i's tool point, at ``r_i = p_i − p_h``
from the hook, by ``δp_i = δp_h + δθ × r_i`` and turns it by ``δθ``:

    δx_i = Ad_i δ_h,   Ad_i = [[I, −[r_i]×], [0, I]]

(``[r]×`` the cross-product matrix, ``[r]× v = r × v``). By virtual work a wrench ``w_i`` at
the tool point is the wrench ``Ad_iᵀ w_i = (f_i; τ_i + r_i × f_i)`` at the hook. Arm i therefore
resists a displacement of the hook with the stiffness ``K_i^h = Ad_iᵀ K_i Ad_i``, and the object
with all of them (eq. 21):

    ε̂ = (Σ_i K_i^h)⁻¹ w,   w_i^h = K_i^h ε̂ = K_i^h (Σ_j K_j^h)⁻¹ w,

``w`` the load at the hook, ``w_i^h`` the share of it arm i carries (the shares add up to w).

**Eq. 22, as the paper uses it**: positions only, each arm's 3 × 3 compliance at its own tool
point (``H_i`` of :meth:`Controller.compliance`, ``(Λ_i K_Px,i)⁻¹`` with Λ_i the position block
of the apparent mass), summed without moving them, ε̂ = (Σ_i H_i⁻¹)⁻¹ f: it leaves out the
arms' resistance to the object's rotation and the lever arms between the tool points and the
hook, and it predicts the motion of the tool points' mean, not of the hook.

**Compensation (eq. 23–24).** When arm 1's gains change by ΔK₁ (K₁ → K₁ + ΔK₁, the same sign
convention for both arms), the summed stiffness Λ₁ K₁ + Λ₂ K₂ is kept when Λ₁ ΔK₁ + Λ₂ ΔK₂ = 0,
that is

    ΔK₂ = −Λ₂⁻¹ Λ₁ ΔK₁.

That is what eq. 23 implies; eq. 24 as printed, ΔK₂ = Λ₂⁻¹ Λ₁ ΔK₁, drops the minus sign, and
with it arm 2 would soften too, doubling the loss instead of making it up.
:func:`compensation_paper` applies it as the paper does, to the position blocks at the tool
points; :func:`compensation_adjoint` to the whole 6-D stiffnesses moved to the hook, which keeps
Σ K_i^h, hence the deviation under any wrench at the hook, to first order:

    Ad₂ᵀ Λ₂ ΔK₂ Ad₂ = −Ad₁ᵀ Λ₁ ΔK₁ Ad₁   ⇔   ΔK₂ = −Λ₂⁻¹ Ad₂⁻ᵀ Ad₁ᵀ Λ₁ ΔK₁ Ad₁ Ad₂⁻¹.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from harness.prediction.compliance_polytopes import combined_compliance


def cross_matrix(r: np.ndarray) -> np.ndarray:
    """The cross-product matrices [r]× of vectors r (k, 3) -> (k, 3, 3): [r]× v = r × v."""
    out = np.zeros((*r.shape[:-1], 3, 3))
    out[..., 0, 1], out[..., 0, 2] = -r[..., 2], r[..., 1]
    out[..., 1, 0], out[..., 1, 2] = r[..., 2], -r[..., 0]
    out[..., 2, 0], out[..., 2, 1] = -r[..., 1], r[..., 0]
    return out


def point_adjoint(r_hook_tcp: np.ndarray) -> np.ndarray:
    """Ad mapping the object's twist at the hook to its twist at a point r from the hook, world
    axes: (δp_h; δθ) -> (δp_h + δθ × r; δθ), r (k, 3) [m] -> (k, 6, 6)."""
    k = r_hook_tcp.shape[:-1]
    Ad = np.zeros((*k, 6, 6))
    Ad[..., :3, :3] = np.eye(3)
    Ad[..., 3:, 3:] = np.eye(3)
    Ad[..., :3, 3:] = -cross_matrix(r_hook_tcp)
    return Ad


def hook_stiffness(H_tcp: np.ndarray, r_hook_tcp: np.ndarray) -> np.ndarray:
    """An arm's 6-D stiffness moved to the hook, K^h = Adᵀ H⁻¹ Ad.

    Args:
        H_tcp: its tool point's 6-D compliance, (k, 6, 6) [m/N, m/(N·m); rad/N, rad/(N·m)].
        r_hook_tcp: the tool point from the hook, world axes [m], (k, 3).

    Returns:
        (k, 6, 6): the wrench at the hook [N; N·m] per twist of the hook [m; rad].
    """
    Ad = point_adjoint(r_hook_tcp)
    return np.matmul(Ad.transpose(0, 2, 1), np.linalg.solve(H_tcp, Ad))


@dataclass(frozen=True)
class HookPrediction:
    """The static displacement of a held object's hook, and who carries the load.

    Attributes:
        deviation: ε̂ = (Σ K_i^h)⁻¹ w, the hook's twist (δp [m]; δθ [rad]), (k, 6).
        shares: each arm's share of the load, K_i^h ε̂ (force [N]; torque at the hook [N·m]),
            (r, k, 6); they add up to the load.
        stiffness: Σ K_i^h, (k, 6, 6).
    """

    deviation: np.ndarray
    shares: np.ndarray
    stiffness: np.ndarray


def predict_hook(H_arms: np.ndarray, r_hook_tcp: np.ndarray, wrench_hook: np.ndarray) -> HookPrediction:
    """Eq. 21 with 6-D stiffnesses moved to the hook (see the module's docstring).

    Args:
        H_arms: each arm's tool-point 6-D compliance, (r, k, 6, 6).
        r_hook_tcp: each arm's tool point from the hook, world axes [m], (r, k, 3).
        wrench_hook: the load at the hook, (force [N]; torque [N·m]) in world axes, (k, 6).
    """
    K_arms = np.stack([hook_stiffness(H, r) for H, r in zip(H_arms, r_hook_tcp, strict=True)])
    K = K_arms.sum(axis=0)
    deviation = np.linalg.solve(K, wrench_hook[..., None])[..., 0]
    shares = np.matmul(K_arms, deviation[None, :, :, None])[..., 0]
    return HookPrediction(deviation=deviation, shares=shares, stiffness=K)


def predict_eq22(H_arms: np.ndarray, force: np.ndarray) -> np.ndarray:
    """Eq. 22 as the paper uses it: ε̂ = (Σ_i H_i⁻¹)⁻¹ f with each arm's 3 × 3 compliance at its
    own tool point, H_arms (r, k, 3, 3) [m/N], f (k, 3) [N] -> (k, 3) [m]."""
    return np.matmul(combined_compliance(H_arms), force[..., None])[..., 0]


def compensation_paper(apparent_mass: tuple[np.ndarray, np.ndarray], delta_K1: np.ndarray) -> np.ndarray:
    """Eq. 23 solved for arm 2's gain change, ΔK₂ = −Λ₂⁻¹ Λ₁ ΔK₁ (with the minus sign that
    eq. 24 as printed drops): Λ₁ (K₁ + ΔK₁) + Λ₂ (K₂ + ΔK₂) = Λ₁ K₁ + Λ₂ K₂.

    Args:
        apparent_mass: (Λ₁, Λ₂), each arm's apparent mass at its tool point, (k, m, m)
            (the paper's variant: the position block, m = 3).
        delta_K1: arm 1's gain change [1/s²], (m, m) or (k, m, m).

    Returns:
        ΔK₂ [1/s²], (k, m, m).
    """
    L1, L2 = apparent_mass
    return -np.linalg.solve(L2, np.matmul(L1, np.broadcast_to(delta_K1, L1.shape)))


def compensation_adjoint(
    apparent_mass: tuple[np.ndarray, np.ndarray],
    r_hook_tcp: tuple[np.ndarray, np.ndarray],
    delta_K1: np.ndarray,
) -> np.ndarray:
    """Arm 2's 6-D gain change that keeps the summed 6-D stiffness at the hook:
    Ad₂ᵀ Λ₂ ΔK₂ Ad₂ = −Ad₁ᵀ Λ₁ ΔK₁ Ad₁, i.e. ΔK₂ = −Λ₂⁻¹ Ad₂⁻ᵀ Ad₁ᵀ Λ₁ ΔK₁ Ad₁ Ad₂⁻¹.

    Args:
        apparent_mass: (Λ₁, Λ₂), each arm's 6 × 6 apparent mass at its tool point, (k, 6, 6).
        r_hook_tcp: each arm's tool point from the hook, world axes [m], (k, 3) each.
        delta_K1: arm 1's 6 × 6 gain change [1/s²], (6, 6) or (k, 6, 6).

    Returns:
        ΔK₂ [1/s²], (k, 6, 6).
    """
    L1, L2 = apparent_mass
    Ad1, Ad2 = point_adjoint(r_hook_tcp[0]), point_adjoint(r_hook_tcp[1])
    loss = np.matmul(
        Ad1.transpose(0, 2, 1), np.matmul(L1, np.matmul(np.broadcast_to(delta_K1, L1.shape), Ad1))
    )
    # Ad₂⁻ᵀ (…) Ad₂⁻¹, with Ad(r)⁻¹ = Ad(−r).
    Ad2_inv = point_adjoint(-r_hook_tcp[1])
    moved = np.matmul(Ad2_inv.transpose(0, 2, 1), np.matmul(loss, Ad2_inv))
    del Ad2
    return -np.linalg.solve(L2, moved)


def closed_loop_poles(
    apparent_mass: tuple[np.ndarray, np.ndarray],
    gains: tuple[tuple[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]],
    r_hook_tcp: tuple[np.ndarray, np.ndarray],
    inertia_hook: np.ndarray,
) -> np.ndarray:
    """The poles of the two arms holding the object, linearised at rest [1/s], (k, 12).

    Under the Cartesian computed torque each arm's tool obeys Λ_i (δẍ_i + D_i δẋ_i + K_i δx_i)
    = w_i, the wrench the object applies to it. With δx_i = Ad_i δ_h and the object's own
    inertia M_o at the hook, the object's twist obeys

        (M_o + Σ Ad_iᵀ Λ_i Ad_i) δ̈_h + (Σ Ad_iᵀ Λ_i D_i Ad_i) δ̇_h + (Σ Ad_iᵀ Λ_i K_i Ad_i) δ_h = w,

    whose poles are the eigenvalues of [[0, I], [−A⁻¹K, −A⁻¹D]]: the closed chain is stable
    when all have a negative real part.

    Args:
        apparent_mass: (Λ₁, Λ₂), (k, 6, 6) each.
        gains: ((K₁, D₁), (K₂, D₂)), each (k, 6, 6) [1/s², 1/s].
        r_hook_tcp: each arm's tool point from the hook [m], (k, 3) each.
        inertia_hook: the object's spatial inertia at the hook, world axes, (k, 6, 6).
    """
    A = inertia_hook.copy()
    D = np.zeros_like(A)
    K = np.zeros_like(A)
    for L, (Kp, Kd), r in zip(apparent_mass, gains, r_hook_tcp, strict=True):
        Ad = point_adjoint(r)
        AdT = Ad.transpose(0, 2, 1)
        A += np.matmul(AdT, np.matmul(L, Ad))
        D += np.matmul(AdT, np.matmul(L, np.matmul(Kd, Ad)))
        K += np.matmul(AdT, np.matmul(L, np.matmul(Kp, Ad)))
    k = len(A)
    system = np.zeros((k, 12, 12))
    system[:, :6, 6:] = np.eye(6)
    system[:, 6:, :6] = -np.linalg.solve(A, K)
    system[:, 6:, 6:] = -np.linalg.solve(A, D)
    return np.linalg.eigvals(system)


def spatial_inertia_at(mass: float, inertia_world: np.ndarray, r_hook_com: np.ndarray) -> np.ndarray:
    """A rigid body's spatial inertia at a point, world axes, for twists (δp; δθ) of that point:
    [[m I, −m [c]×], [m [c]×, I_c − m [c]×²]] with c = r_hook_com, the centre of mass from the
    point [m] (k, 3), and I_c its rotational inertia about the centre of mass [kg·m²]
    (k, 3, 3)."""
    C = cross_matrix(r_hook_com)
    k = len(r_hook_com)
    out = np.zeros((k, 6, 6))
    out[:, :3, :3] = mass * np.eye(3)
    out[:, :3, 3:] = -mass * C
    out[:, 3:, :3] = mass * C
    out[:, 3:, 3:] = inertia_world - mass * np.matmul(C, C)
    return out
