"""r arms holding one rigid object: summed stiffness (eq. 21–22), the load shares, the deviation
polytope, the closed chain's poles and the stiffness compensation (eq. 23–24), for any r ≥ 1.

Each arm i holds the object by its tool point. Its controller gives the static 6-D compliance
of the tool pose, ``H_i`` (:meth:`controllers.base.Controller.pose_compliance`): the tool's pose
deviation ``δx_i = (δp_i; δθ_i)`` [m; rad] under a wrench ``w_i = (f_i; τ_i)`` [N; N·m] applied
to it, world axes, is ``H_i w_i``; its stiffness is ``K_i = H_i⁻¹`` (for the Cartesian computed
torque, ``Λ_i K_Px,i``).

**Moving a stiffness to the hook.** The object is rigid, so a small displacement of it, the
twist ``δ_h = (δp_h; δθ)`` of its hook point h, moves arm i's tool point, at ``r_i = p_i − p_h``
from the hook, by ``δp_i = δp_h + δθ × r_i`` and turns it by ``δθ``:

    δx_i = Ad_i δ_h,   Ad_i = [[I, −[r_i]×], [0, I]]

(``[r]×`` the cross-product matrix). By virtual work a wrench ``w_i`` at the tool point is the
wrench ``Ad_iᵀ w_i = (f_i; τ_i + r_i × f_i)`` at the hook. Arm i resists a displacement of the
hook with ``K_i^h = Ad_iᵀ K_i Ad_i``, and the object with all of them (eq. 21, r arms):

    ε̂ = (Σ_i K_i^h)⁻¹ w,   w_i^h = K_i^h ε̂,

``w`` the load at the hook, ``w_i^h`` the share arm i carries (the shares add up to w). The
hook's compliance ``C = (Σ_i K_i^h)⁻¹`` maps a box of loads onto the *deviation polytope* of
the hook (eq. 19 on eq. 21's compliance, :func:`hook_polytopes`).

**Eq. 22, as the paper uses it**: positions only, each arm's 3 × 3 compliance at its own tool
point, summed without moving them, ε̂ = (Σ_i H_i⁻¹)⁻¹ f.

**Compensation (eq. 23–24) for r arms.** When arm j's gains change by ΔK_j (it softens,
ΔK_j < 0), the others change theirs so that the summed stiffness is kept. For two arms eq. 23
has one solution, ΔK₂ = −Λ₂⁻¹ Λ₁ ΔK₁ (the minus sign that eq. 24 as printed drops); for r > 2 it
is underdetermined, and the loss is *split*: with the loss L = Λ_j ΔK_j (the paper's form, the
position blocks at the tool points) or L = Ad_jᵀ Λ_j ΔK_j Ad_j (the adjoint form, the 6-D
stiffnesses at the hook), each remaining arm i takes the share α_i of it,

    paper:   Λ_i ΔK_i = −α_i L,                    ΔK_i = −α_i Λ_i⁻¹ L,
    adjoint: Ad_iᵀ Λ_i ΔK_i Ad_i = −α_i L,         ΔK_i = −α_i Λ_i⁻¹ Ad_i⁻ᵀ L Ad_i⁻¹,

with Σ_{i≠j} α_i = 1, so that Σ_i Λ_i K_i (or Σ_i K_i^h) is kept exactly to first order,
whatever the split. :func:`split_weights` gives two splits:

- ``"stiffness"`` (the default): in proportion to each remaining arm's stiffness in the same
  form, S_i = Λ_i K_i (or K_i^h), measured against the others' sum: α_i = tr(S_rest⁻¹ S_i) / m,
  S_rest = Σ_{i≠j} S_i (m = 3 or 6). The weights add up to one exactly (tr S_rest⁻¹ S_rest = m);
  they do not depend on the units or the frame (tr(S_rest⁻¹ S_i) is invariant under a change of
  coordinates S → Tᵀ S T); and each remaining arm stiffens by about the same fraction of what it
  already gives, so that an arm in a weak configuration, or itself soft, is not asked to
  multiply its gains. Two equal remaining arms share equally.
- ``"equal"``: α_i = 1 / (r − 1), whatever each arm gives.

For two arms both are α = 1: the formulas are eq. 23 (paper) and the two-arm adjoint
compensation, exactly.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from harness.numerics.box import Box
from harness.prediction.compliance_polytopes import combined_compliance
from harness.prediction.polytopes import Zonotopes, zonotopes
from harness.scenario.arms import SPLITS


def cross_matrix(r: np.ndarray) -> np.ndarray:
    """The cross-product matrices [r]× of vectors r (..., 3) -> (..., 3, 3): [r]× v = r × v."""
    out = np.zeros((*r.shape[:-1], 3, 3))
    out[..., 0, 1], out[..., 0, 2] = -r[..., 2], r[..., 1]
    out[..., 1, 0], out[..., 1, 2] = r[..., 2], -r[..., 0]
    out[..., 2, 0], out[..., 2, 1] = -r[..., 1], r[..., 0]
    return out


def point_adjoint(r_hook_tcp: np.ndarray) -> np.ndarray:
    """Ad mapping the object's twist at the hook to its twist at a point r from the hook, world
    axes: (δp_h; δθ) -> (δp_h + δθ × r; δθ), r (..., 3) [m] -> (..., 6, 6)."""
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


def predict_hook(
    H_arms: Sequence[np.ndarray], r_hook_tcp: np.ndarray, wrench_hook: np.ndarray
) -> HookPrediction:
    """Eq. 21 with 6-D stiffnesses moved to the hook, r arms (see the module's docstring).

    Args:
        H_arms: each arm's tool-point 6-D compliance, (k, 6, 6) each.
        r_hook_tcp: each arm's tool point from the hook, world axes [m], (r, k, 3).
        wrench_hook: the load at the hook, (force [N]; torque [N·m]) in world axes, (k, 6).
    """
    K_arms = np.stack([hook_stiffness(H, r) for H, r in zip(H_arms, r_hook_tcp, strict=True)])
    K = K_arms.sum(axis=0)
    deviation = np.linalg.solve(K, wrench_hook[..., None])[..., 0]
    shares = np.matmul(K_arms, deviation[None, :, :, None])[..., 0]
    return HookPrediction(deviation=deviation, shares=shares, stiffness=K)


def hook_compliance(H_arms: Sequence[np.ndarray], r_hook_tcp: np.ndarray) -> np.ndarray:
    """Eq. 21's compliance of the hook, C = (Σ_i K_i^h)⁻¹: the hook's twist (δp [m]; δθ [rad])
    per wrench at the hook [N; N·m], (k, 6, 6)."""
    K = sum(
        (hook_stiffness(H, r) for H, r in zip(H_arms, r_hook_tcp, strict=True)),
        start=np.zeros((len(r_hook_tcp[0]), 6, 6)),
    )
    return np.linalg.inv(K)


def hook_polytopes(H_arms: Sequence[np.ndarray], r_hook_tcp: np.ndarray, box: Box) -> Zonotopes:
    """The deviation polytopes of the hook (eq. 19 on eq. 21's compliance): the hook's
    displacements {C_p x : x ∈ box} for a box of forces (3 values [N]) or of wrenches (6 values
    [N; N·m]) at the hook, with C_p the position rows of :func:`hook_compliance`.

    Args:
        H_arms: each arm's tool-point 6-D compliance, (k, 6, 6) each.
        r_hook_tcp: each arm's tool point from the hook [m], (r, k, 3).
        box: the loads' box, of dimension 3 (forces) or 6 (forces, then torques).
    """
    m = len(box.lo)
    if m not in (3, 6):
        raise ValueError(f"a box of forces (3) or wrenches (6) at the hook, got {m} values")
    return zonotopes(hook_compliance(H_arms, r_hook_tcp)[:, :3, :m], box)


def predict_eq22(H_arms: np.ndarray, force: np.ndarray) -> np.ndarray:
    """Eq. 22 as the paper uses it: ε̂ = (Σ_i H_i⁻¹)⁻¹ f with each arm's 3 × 3 compliance at its
    own tool point, H_arms (r, k, 3, 3) [m/N], f (k, 3) [N] -> (k, 3) [m]."""
    return np.matmul(combined_compliance(H_arms), force[..., None])[..., 0]


def split_weights(stiffness: np.ndarray, losing: int, split: str = "stiffness") -> np.ndarray:
    """How the arms other than ``losing`` share its loss of stiffness (see the module), (r, k):
    zero for the losing arm, adding up to one.

    Args:
        stiffness: each arm's stiffness in the compensation's form (Λ_i K_i at the tool
            points, or K_i^h at the hook), (r, k, m, m).
        losing: the arm whose gains change.
        split: ``"stiffness"`` or ``"equal"``.
    """
    if split not in SPLITS:
        raise ValueError(f"unknown split {split!r}; allowed: {', '.join(SPLITS)}")
    r, k = stiffness.shape[:2]
    if not 0 <= losing < r or r < 2:
        raise ValueError(f"arm {losing} of {r} cannot be made up by the others")
    others = [i for i in range(r) if i != losing]
    alpha = np.zeros((r, k))
    if len(others) == 1:
        alpha[others[0]] = 1.0
    elif split == "equal":
        alpha[others] = 1.0 / len(others)
    else:
        rest = stiffness[others].sum(axis=0)
        m = stiffness.shape[-1]
        for i in others:
            alpha[i] = np.trace(np.linalg.solve(rest, stiffness[i]), axis1=1, axis2=2) / m
    return alpha


def compensation_paper(
    apparent_mass: np.ndarray, losing: int, delta_K: np.ndarray, alpha: np.ndarray
) -> np.ndarray:
    """Eq. 23 for r arms: the others' gain changes ΔK_i = −α_i Λ_i⁻¹ Λ_j ΔK_j, so that
    Σ_i Λ_i (K_i + ΔK_i) = Σ_i Λ_i K_i.

    Args:
        apparent_mass: each arm's apparent mass at its tool point, (r, k, m, m) (the paper's
            variant: the position block, m = 3).
        losing: j, the arm whose gains change.
        delta_K: its gain change ΔK_j [1/s²], (m, m) or (k, m, m).
        alpha: the split (:func:`split_weights`), (r, k).

    Returns:
        ΔK_i [1/s²], (r, k, m, m); zero for arm j.
    """
    L = apparent_mass
    loss = np.matmul(L[losing], np.broadcast_to(delta_K, L[losing].shape))
    out = np.zeros_like(L)
    for i in range(len(L)):
        if i == losing:
            continue
        out[i] = -np.linalg.solve(L[i], alpha[i][:, None, None] * loss)
    return out


def compensation_adjoint(
    apparent_mass: np.ndarray,
    r_hook_tcp: np.ndarray,
    losing: int,
    delta_K: np.ndarray,
    alpha: np.ndarray,
) -> np.ndarray:
    """The others' 6-D gain changes that keep the summed 6-D stiffness at the hook:
    Ad_iᵀ Λ_i ΔK_i Ad_i = −α_i Ad_jᵀ Λ_j ΔK_j Ad_j, i.e. ΔK_i = −α_i Λ_i⁻¹ Ad_i⁻ᵀ (Ad_jᵀ Λ_j ΔK_j
    Ad_j) Ad_i⁻¹.

    Args:
        apparent_mass: each arm's 6 × 6 apparent mass at its tool point, (r, k, 6, 6).
        r_hook_tcp: each arm's tool point from the hook, world axes [m], (r, k, 3).
        losing: j, the arm whose gains change.
        delta_K: its 6 × 6 gain change [1/s²], (6, 6) or (k, 6, 6).
        alpha: the split (:func:`split_weights`), (r, k).

    Returns:
        ΔK_i [1/s²], (r, k, 6, 6); zero for arm j.
    """
    L = apparent_mass
    Ad_j = point_adjoint(r_hook_tcp[losing])
    loss = np.matmul(
        Ad_j.transpose(0, 2, 1),
        np.matmul(L[losing], np.matmul(np.broadcast_to(delta_K, L[losing].shape), Ad_j)),
    )
    out = np.zeros_like(L)
    for i in range(len(L)):
        if i == losing:
            continue
        # Ad_i⁻ᵀ (…) Ad_i⁻¹, with Ad(r)⁻¹ = Ad(−r).
        Ad_i_inv = point_adjoint(-r_hook_tcp[i])
        moved = np.matmul(Ad_i_inv.transpose(0, 2, 1), np.matmul(loss, Ad_i_inv))
        out[i] = -np.linalg.solve(L[i], alpha[i][:, None, None] * moved)
    return out


def closed_loop_poles(
    apparent_mass: np.ndarray,
    gains: Sequence[tuple[np.ndarray, np.ndarray]],
    r_hook_tcp: np.ndarray,
    inertia_hook: np.ndarray,
) -> np.ndarray:
    """The poles of r arms holding the object, linearised at rest [1/s], (k, 12).

    Under the Cartesian computed torque each arm's tool obeys Λ_i (δẍ_i + D_i δẋ_i + K_i δx_i)
    = w_i, the wrench the object applies to it. With δx_i = Ad_i δ_h and the object's own
    inertia M_o at the hook, the object's twist obeys

        (M_o + Σ Ad_iᵀ Λ_i Ad_i) δ̈_h + (Σ Ad_iᵀ Λ_i D_i Ad_i) δ̇_h + (Σ Ad_iᵀ Λ_i K_i Ad_i) δ_h = w,

    whose poles are the eigenvalues of [[0, I], [−A⁻¹K, −A⁻¹D]]: the closed chain is stable
    when all have a negative real part.

    Args:
        apparent_mass: each arm's Λ_i, (r, k, 6, 6).
        gains: each arm's (K_i, D_i), (k, 6, 6) each [1/s², 1/s].
        r_hook_tcp: each arm's tool point from the hook [m], (r, k, 3).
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
