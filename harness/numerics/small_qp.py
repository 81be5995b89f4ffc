"""A dense convex QP of a few variables, solved inside the compiled per-simulation kernels.

    minimise ½ xᵀ H x + gᵀ x   subject to   C x ≥ d,     H symmetric positive definite.

The dual active-set method of Goldfarb and Idnani (1983), the method of ``quadprog``: it
starts from the unconstrained minimum −H⁻¹g (no constraint active), adds the most violated
constraint, and takes primal-dual steps, dropping a constraint whose multiplier would turn
negative, until none is violated. Every iterate is optimal for the constraints it holds
active, so a step without violation costs one Cholesky factor and one solve; the QPs of a
controller whose limits are far seldom need more.

Warm start: the active set of the previous call (the previous control step) is tried first,
as the equality-constrained problem it defines; its solution is kept when it is feasible and
its multipliers are non-negative (the KKT conditions), else the method starts afresh.

The products with H⁻¹ are recomputed from H's Cholesky factor at each iteration: for the
7 variables and at most 7 active constraints of a control step, that is a few hundred
operations, cheaper than keeping factorisations up to date.
"""

from __future__ import annotations

import numpy as np

from harness.numerics.small_linalg import cholesky, cholesky_solve, inline

# Statuses of :func:`solve_qp`.
QP_OPTIMAL = 0
QP_INFEASIBLE = 1
QP_MAX_ITER = 2


@inline
def _active_products(L, L_inv_diag, C, active, k, n, HN, MA, MA_inv_diag):
    """H⁻¹ N (n × k) and the factor of Nᵀ H⁻¹ N (k × k) for the active rows N = C[active]."""
    for a in range(k):
        for i in range(n):
            HN[i, a] = C[active[a], i]
        cholesky_solve(L, L_inv_diag, HN[:, a], n)
    for a in range(k):
        for b in range(a + 1):
            acc = 0.0
            for i in range(n):
                acc += C[active[a], i] * HN[i, b]
            MA[a, b] = acc
    cholesky(MA, MA, MA_inv_diag, k)


@inline
def solve_qp(H, g, C, d, x, active, n_active, multipliers, scratch, tol, max_iter) -> tuple[int, int]:
    """Solve the QP into ``x`` (n,); return (status, iterations).

    Args:
        H: (n, n) SPD; g: (n,); C: (m, n); d: (m,).
        x: (n,) the solution, out.
        active: (n,) int64, in: the previous call's active rows, out: this one's.
        n_active: (1,) int64, in and out: how many of ``active`` are used.
        multipliers: (n,) out: the active rows' multipliers (≥ 0).
        scratch: (5 n + 2, n) float64 work space.
        tol: feasibility tolerance on C x − d [the unit of d].
        max_iter: most constraint additions and removals.

    Returns:
        QP_OPTIMAL, QP_INFEASIBLE (the constraints admit no point) or QP_MAX_ITER.
    """
    n = len(g)
    m = len(d)
    L = scratch[0:n]
    HN = scratch[n : 2 * n]
    MA = scratch[2 * n : 3 * n]
    hp = scratch[3 * n]
    z = scratch[3 * n + 1]
    r = scratch[3 * n + 2 : 4 * n + 2, 0]
    L_inv_diag = scratch[4 * n + 2 : 5 * n + 2, 0]
    MA_inv_diag = scratch[4 * n + 2 : 5 * n + 2, 1]
    cholesky(H, L, L_inv_diag, n)

    # Warm start: the previous active set, solved as equalities N x = d_N.
    k = n_active[0]
    if k > 0:
        _active_products(L, L_inv_diag, C, active, k, n, HN, MA, MA_inv_diag)
        for i in range(n):
            x[i] = -g[i]
        cholesky_solve(L, L_inv_diag, x, n)  # x0 = −H⁻¹ g
        for a in range(k):  # λ = (Nᵀ H⁻¹ N)⁻¹ (d_N − N x0)
            acc = d[active[a]]
            for i in range(n):
                acc -= C[active[a], i] * x[i]
            r[a] = acc
        cholesky_solve(MA, MA_inv_diag, r, k)
        accepted = True
        for a in range(k):
            if r[a] < 0.0:
                accepted = False
        if accepted:
            for i in range(n):
                acc = x[i]
                for a in range(k):
                    acc += HN[i, a] * r[a]
                z[i] = acc
            for j in range(m):
                acc = -d[j]
                for i in range(n):
                    acc += C[j, i] * z[i]
                if acc < -tol:
                    accepted = False
                    break
        if accepted:
            for i in range(n):
                x[i] = z[i]
            for a in range(k):
                multipliers[a] = r[a]
            return QP_OPTIMAL, 0

    # Goldfarb-Idnani from the unconstrained minimum.
    for i in range(n):
        x[i] = -g[i]
    cholesky_solve(L, L_inv_diag, x, n)
    k = 0
    iterations = 0
    while iterations < max_iter:
        # The most violated inactive constraint.
        p = -1
        worst = -tol
        for j in range(m):
            held = False
            for a in range(k):
                if active[a] == j:
                    held = True
            if held:
                continue
            acc = -d[j]
            for i in range(n):
                acc += C[j, i] * x[i]
            if acc < worst:
                worst = acc
                p = j
        if p < 0:
            n_active[0] = k
            return QP_OPTIMAL, iterations
        u_p = 0.0
        while iterations < max_iter:
            iterations += 1
            for i in range(n):
                hp[i] = C[p, i]
            cholesky_solve(L, L_inv_diag, hp, n)  # H⁻¹ n_p
            if k > 0:
                _active_products(L, L_inv_diag, C, active, k, n, HN, MA, MA_inv_diag)
                for a in range(k):  # r = (Nᵀ H⁻¹ N)⁻¹ Nᵀ H⁻¹ n_p
                    acc = 0.0
                    for i in range(n):
                        acc += HN[i, a] * C[p, i]
                    r[a] = acc
                cholesky_solve(MA, MA_inv_diag, r, k)
            for i in range(n):  # z = H⁻¹ n_p − H⁻¹ N r: the primal step direction
                acc = hp[i]
                for a in range(k):
                    acc -= HN[i, a] * r[a]
                z[i] = acc
            # Partial step: the first active multiplier to reach zero.
            t1 = np.inf
            drop = -1
            for a in range(k):
                if r[a] > 1e-14 and multipliers[a] / r[a] < t1:
                    t1 = multipliers[a] / r[a]
                    drop = a
            # Full step: constraint p becomes satisfied. A direction z that vanishes (to
            # round-off, relative to n_pᵀ H⁻¹ n_p) means n_p depends on the active normals, and
            # n active constraints leave no room: both take the partial step only.
            zn = 0.0
            scale = 0.0
            s_p = -d[p]
            for i in range(n):
                zn += z[i] * C[p, i]
                scale += hp[i] * C[p, i]
                s_p += C[p, i] * x[i]
            t2 = -s_p / zn if zn > 1e-10 * scale and k < n else np.inf
            t = min(t1, t2)
            if t == np.inf:
                n_active[0] = 0
                return QP_INFEASIBLE, iterations
            if t2 < np.inf:
                for i in range(n):
                    x[i] += t * z[i]
            for a in range(k):
                multipliers[a] -= t * r[a]
            u_p += t
            if t2 <= t1:  # p joins the active set
                active[k] = p
                multipliers[k] = u_p
                k += 1
                break
            # Drop the constraint whose multiplier reached zero, and step again towards p.
            for a in range(drop, k - 1):
                active[a] = active[a + 1]
                multipliers[a] = multipliers[a + 1]
            k -= 1
    n_active[0] = 0
    return QP_MAX_ITER, iterations
