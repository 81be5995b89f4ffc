"""Joint friction of the plant, as joint torques computed at every physics step, compiled.

**Dry (Coulomb) friction with stiction**, solved exactly rather than left to MuJoCo's soft
``frictionloss`` constraints, which creep (0.7-480 µm/s at the tool depending on their
``solref`` and ``solimp``, see ``NOTES.md``) and double the cost of a step of this arm. The
plant is MuJoCo's semi-implicit Euler step, whose next velocity is, with M̃ = M + h D (D the
joint damping, h the physics step),

    M̃ v⁺ = r + h τ_f,   r = M̃ v + h (τ − h(q, v) − D v),

τ the torques applied besides friction and h(q, v) MuJoCo's bias. The friction torques τ_f,
|τ_f,i| ≤ c_i, are those of the maximum-dissipation principle: v⁺ minimises

    ½ v⁺ᵀ M̃ v⁺ − rᵀ v⁺ + h Σ c_i |v⁺_i|,

a strictly convex problem whose optimality conditions are Coulomb's law joint by joint:
τ_f,i = −c_i sign(v⁺_i) where v⁺_i ≠ 0, and |τ_f,i| ≤ c_i where the joint sticks (v⁺_i = 0).
It is solved per simulation by coordinate descent from the current velocity (soft thresholding
gives exact zeros), then polished, after 1, 2, 4, 8... sweeps, exactly on the sticking set
found: M̃_FF v⁺_F = r_F + h τ_f,F with the sliding joints' τ_f,F = −c_F sign(v⁺_F), their signs
and the sticking joints' bounds checked. A joint
that sticks has v⁺ = 0 to round-off, so it stays where it is: a stuck robot is still, and
settling keeps its meaning. The case where every joint sticks, τ_f = −r / h within the bounds,
needs no solve at all.

**The Panda's identified friction** (Gaz, Cognetti, Oliva, Robuffo Giordano, De Luca, IEEE
RA-L 2019, Table I of its supplementary material), a sigmoid per joint that is zero at rest,

    τ_f(q̇) = φ1 / (1 + e^(−φ2 (q̇ + φ3))) − φ1 / (1 + e^(−φ2 φ3)),

the torque friction takes from the motion, applied as −τ_f from the velocity at each physics
step (explicitly: its slope at rest, φ1 φ2 / 4 ≤ 2.2 N·m·s/rad, is far below what a 1 ms step
of this arm's lightest joint can take).
"""

from __future__ import annotations

import numpy as np

from harness.numerics.small_linalg import cholesky, cholesky_solve, jit, kernel_cache

# Gaz et al. 2019, per joint: φ1 [N·m], φ2 [s/rad], φ3 [rad/s].
GAZ2019_PHI = np.array(
    [
        [0.54615, 5.1181, 0.039533],
        [0.87224, 9.0657, 0.025882],
        [0.64068, 10.136, -0.04607],
        [1.2794, 5.5903, 0.036194],
        [0.83904, 8.3469, 0.026226],
        [0.30301, 17.133, -0.021047],
        [0.56489, 10.336, 0.0035526],
    ]
)
# The same paper's classical fit τ_f = f_v q̇ + f_c sign(q̇) + f_o (supplementary Table III):
# Coulomb torques f_c [N·m] and viscous coefficients f_v [N·m·s/rad].
GAZ2019_COULOMB_NM = (0.2450, 0.1523, 0.1827, 0.3591, 0.2669, 0.1658, 0.2109)
GAZ2019_VISCOUS_NMS = (0.0665, 0.1987, 0.0399, 0.2257, 0.1023, -0.0132, 0.0638)

_CD_SWEEPS = 64  # coordinate-descent sweeps at most, polished after 1, 2, 4, 8... of them


def gaz2019_torque(qvel: np.ndarray, scale: float = 1.0) -> np.ndarray:
    """τ_f(q̇) of the Panda's sigmoid model [N·m], (..., 7), for velocities [rad/s], (..., 7):
    the torque friction takes from the motion (the plant receives −τ_f)."""
    phi1, phi2, phi3 = GAZ2019_PHI.T
    return scale * (phi1 / (1.0 + np.exp(-phi2 * (qvel + phi3))) - phi1 / (1.0 + np.exp(-phi2 * phi3)))


@kernel_cache
def sigmoid_kernel(nv: int, stamp: int):
    """out[s] += −scale τ_f(q̇[s]) for each simulation of ``ids`` (:func:`gaz2019_torque`)."""

    @jit
    def kernel(ids, qvel, phi, scale, out):
        for s in ids:
            for j in range(nv):
                p1, p2, p3 = phi[j, 0], phi[j, 1], phi[j, 2]
                tau = p1 / (1.0 + np.exp(-p2 * (qvel[s, j] + p3))) - p1 / (1.0 + np.exp(-p2 * p3))
                out[s, j] -= scale * tau

    return kernel


@kernel_cache
def coulomb_kernel(nv: int, stamp: int):
    """The dry-friction torques of the module's box problem for each simulation of ``ids``.

    Arguments: ids; qM, M_rows, M_cols (MuJoCo's sparse M and its layout); bias (h(q, v)),
    qvel, tau (the torques applied besides friction), all (n, nv); c (the bounds [N·m]),
    damping (D [N·m·s/rad]), (nv,); h (the physics step [s]); out (n, nv), the friction
    torques written; stats (n,) int64, the coordinate-descent sweeps each needed (0: every
    joint stuck, −1: not polished, the descent's result used).
    """

    @jit
    def kernel(ids, qM, M_rows, M_cols, bias, qvel, tau, c, damping, h, out, stats):
        _ = stamp  # keys the disk cache to the inlined routines' sources
        Mt = np.zeros((nv, nv))
        L = np.zeros((nv, nv))
        L_inv = np.empty(nv)
        r = np.empty(nv)
        x = np.empty(nv)
        rhs = np.empty(nv)
        free = np.empty(nv, dtype=np.int64)
        sign = np.empty(nv)
        for s in ids:
            for k in range(len(M_rows)):
                Mt[M_rows[k], M_cols[k]] = qM[s, k]
                Mt[M_cols[k], M_rows[k]] = qM[s, k]
            for i in range(nv):
                Mt[i, i] += h * damping[i]
            stuck = True
            for i in range(nv):
                acc = h * (tau[s, i] - bias[s, i] - damping[i] * qvel[s, i])
                for k in range(nv):
                    acc += Mt[i, k] * qvel[s, k]
                r[i] = acc
                if abs(r[i]) > h * c[i]:
                    stuck = False
            if stuck:
                # Every joint sticks: v⁺ = 0, τ_f = −r / h within the bounds.
                for i in range(nv):
                    out[s, i] = -r[i] / h
                stats[s] = 0
                continue
            # Coordinate descent from the current velocity.
            for i in range(nv):
                x[i] = qvel[s, i]
            polished = False
            sweeps = 0
            while sweeps < _CD_SWEEPS and not polished:
                for i in range(nv):
                    acc = r[i]
                    for k in range(nv):
                        if k != i:
                            acc -= Mt[i, k] * x[k]
                    bound = h * c[i]
                    if acc > bound:
                        x[i] = (acc - bound) / Mt[i, i]
                    elif acc < -bound:
                        x[i] = (acc + bound) / Mt[i, i]
                    else:
                        x[i] = 0.0
                sweeps += 1
                if sweeps & (sweeps - 1) != 0:  # polish after 1, 2, 4, 8... sweeps
                    continue
                # Polish on the sticking set found: solve for the sliding joints exactly.
                nf = 0
                for i in range(nv):
                    if x[i] != 0.0 or c[i] == 0.0:
                        free[nf] = i
                        sign[i] = 1.0 if x[i] > 0.0 else (-1.0 if x[i] < 0.0 else 0.0)
                        nf += 1
                for a in range(nf):
                    i = free[a]
                    rhs[a] = r[i] - h * c[i] * sign[i]
                    for b in range(a + 1):
                        L[a, b] = Mt[i, free[b]]
                cholesky(L, L, L_inv, nf)
                cholesky_solve(L, L_inv, rhs, nf)
                ok = True
                for a in range(nf):
                    i = free[a]
                    if c[i] > 0.0 and rhs[a] * sign[i] <= 0.0:
                        ok = False
                if ok:
                    # The sticking joints' friction must hold them: |r_i − (M̃ v⁺)_i| ≤ h c_i.
                    for i in range(nv):
                        if x[i] == 0.0 and c[i] > 0.0:
                            acc = r[i]
                            for a in range(nf):
                                acc -= Mt[i, free[a]] * rhs[a]
                            if abs(acc) > h * c[i] * (1.0 + 1e-12):
                                ok = False
                if ok:
                    for i in range(nv):
                        x[i] = 0.0
                    for a in range(nf):
                        x[free[a]] = rhs[a]
                    polished = True
            stats[s] = sweeps if polished else -1
            # τ_f = (M̃ v⁺ − r) / h, within the bounds.
            for i in range(nv):
                acc = -r[i]
                for k in range(nv):
                    acc += Mt[i, k] * x[k]
                value = acc / h
                out[s, i] = min(c[i], max(-c[i], value))

    return kernel
