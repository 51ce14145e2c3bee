"""Certified active-set solve of one half magnet's QP block (compiled with numba).

The block is the condensed QP of ``mpc.py`` (unscaled):

    min_V  1/2 V' H V + g' V   s.t.  lo <= A V <= hi,     H > 0,  V* = -H^-1 g.

For a guessed working set W (rows at their upper or lower bound) the equality-constrained optimum
is V = V* - H^-1 A_W' y_W with the Schur complement system

    (A_W H^-1 A_W') y_W = A_W V* - b_W,

and every row's value is A V = A V* - G[:, W] y_W with G = A H^-1 A'.  If all rows lie inside
their bounds and each multiplier has the sign of its bound (y >= 0 at an upper, <= 0 at a lower
bound), the point satisfies the KKT conditions; for a strictly convex QP it is then the unique
optimum.  A guess that fails is updated one row at a time: the row with the most wrong-signed
multiplier leaves W; if there is none, the most violated row joins W at the bound it violates.
(Moving all offending rows at once, block principal pivoting, left a quarter of the blocks at
600 km/h uncertified after 4 tries, many of them cycling; one row at a time certified all of them
within 40.)  Nothing is returned unless certified, so the
caller's fallback (OSQP) sees every case this cannot settle.

The Schur matrix is factorised by a Cholesky decomposition written out here, because a pivot that
vanishes is how dependent rows in W are detected: such a row leaves W (at the optimum it is then
either implied by the others or violated, which the next test sees).
"""
from __future__ import annotations

import numpy as np
from numba import njit

#: relative tolerance of the primal feasibility test (per row, relative to 1 + |A V*|)
PRIMAL_TOL = 1e-9
#: relative tolerance of the multiplier sign test (relative to the largest |y| of the set)
DUAL_TOL = 1e-9
#: relative size of the smallest accepted Cholesky pivot (smaller: rows of W dependent)
PIVOT_TOL = 1e-12


@njit(cache=True)
def _chol_solve(S, r):
    """Solve S x = r for SPD ``S`` (m, m); returns (j, x): j = -1, or the first tiny pivot."""
    m = S.shape[0]
    L = np.zeros((m, m))
    big = 0.0
    for i in range(m):
        big = max(big, S[i, i])
    for j in range(m):
        d = S[j, j]
        for k in range(j):
            d -= L[j, k] * L[j, k]
        if d <= PIVOT_TOL * big:
            return j, r
        L[j, j] = np.sqrt(d)
        for i in range(j + 1, m):
            v = S[i, j]
            for k in range(j):
                v -= L[i, k] * L[j, k]
            L[i, j] = v / L[j, j]
    x = r.copy()
    for i in range(m):
        v = x[i]
        for k in range(i):
            v -= L[i, k] * x[k]
        x[i] = v / L[i, i]
    for i in range(m - 1, -1, -1):
        v = x[i]
        for k in range(i + 1, m):
            v -= L[k, i] * x[k]
        x[i] = v / L[i, i]
    return -1, x


@njit(cache=True)
def solve_block(G, HA, z, lo, hi, up, dn, V_star, tries):
    """Active-set solve of one block.

    Parameters
    ----------
    G : (nc, nc) A H^-1 A'
    HA : (N, nc) H^-1 A'
    z : (nc,) A V* (the rows' values at the unconstrained optimum)
    lo, hi : (nc,) bounds of the rows (may be +-inf)
    up, dn : (nc,) bool, the first guess: rows at their upper / lower bound (modified in place)
    V_star : (N,) unconstrained optimum
    tries : number of working sets to try

    Returns
    -------
    ok : bool, True if (V, y) is certified optimal
    V : (N,) the optimum (V* if not ok)
    y : (nc,) multipliers of the unscaled problem, OSQP's sign convention
    """
    nc = z.shape[0]
    y = np.zeros(nc)
    for _ in range(tries):
        m = 0
        for i in range(nc):
            if up[i] or dn[i]:
                m += 1
        if m == 0:                       # restart from the rows that V* violates
            for i in range(nc):
                tol = PRIMAL_TOL * (1.0 + abs(z[i]))
                up[i] = z[i] > hi[i] + tol
                dn[i] = z[i] < lo[i] - tol
                if up[i] or dn[i]:
                    m += 1
            if m == 0:
                return False, V_star, y  # V* is feasible: not a case for this solver
        W = np.empty(m, np.int64)
        r = np.empty(m)
        c = 0
        for i in range(nc):
            if up[i] or dn[i]:
                W[c] = i
                r[c] = z[i] - (hi[i] if up[i] else lo[i])
                c += 1
        S = np.empty((m, m))
        for a in range(m):
            for b in range(m):
                S[a, b] = G[W[a], W[b]]
        j_dep, yW = _chol_solve(S, r)
        if j_dep >= 0:           # row W[j_dep] depends on rows before it: try without it
            up[W[j_dep]] = False
            dn[W[j_dep]] = False
            continue
        ymax = 0.0
        for a in range(m):
            ymax = max(ymax, abs(yW[a]))
        # the most wrong-signed multiplier leaves the set; if there is none, the most violated row joins
        worst, i_out = -DUAL_TOL * ymax, -1
        for a in range(m):
            s = yW[a] if up[W[a]] else -yW[a]
            if s < worst:
                worst, i_out = s, W[a]
        if i_out >= 0:
            up[i_out] = False
            dn[i_out] = False
            continue
        inW = np.zeros(nc, np.bool_)
        for a in range(m):
            inW[W[a]] = True
        worst, i_in, side_up = 0.0, -1, False
        for i in range(nc):
            if inW[i]:
                continue
            zi = z[i]
            for a in range(m):
                zi -= G[i, W[a]] * yW[a]
            tol = PRIMAL_TOL * (1.0 + abs(z[i]))
            if zi - hi[i] > tol and zi - hi[i] > worst:
                worst, i_in, side_up = zi - hi[i], i, True
            elif lo[i] - zi > tol and lo[i] - zi > worst:
                worst, i_in, side_up = lo[i] - zi, i, False
        if i_in >= 0:
            if side_up:
                up[i_in] = True
            else:
                dn[i_in] = True
            continue
        V = V_star.copy()
        for a in range(m):
            for k in range(V.shape[0]):
                V[k] -= HA[k, W[a]] * yW[a]
            y[W[a]] = yW[a]
        return True, V, y
    return False, V_star, y


def compile_now() -> None:
    """Load (or compile) the kernels now, so the first controller sample does not pay for it."""
    G = np.eye(2)[None]
    z = np.array([[2.0, 0.0]])
    lo, hi = np.full((1, 2), -1.0), np.full((1, 2), 1.0)
    solve_blocks(np.zeros(1, np.int64), G, G.copy(), z, lo, hi, z.copy(), np.zeros(1, np.bool_), z > hi, z < lo,
                 np.arange(2, dtype=np.int64), 2, np.ones(1), z.copy(), np.zeros(1, np.bool_), z.copy(), z.copy(),
                 z > hi, z < lo)


@njit(cache=True)
def step_pre(s_meas, a_meas, i_meas, use_acc, s0, i0, x_pred, C, L, T_0, T_d, W, c_lo, c_hi, u0, base, xs_idx,
             N, x_filt, e0, u_s, lo, hi, z, feasible):
    """Observer correction, target, LQR sequence and constraint bounds of a group (``MPCGroup.step``).

    Writes x_filt (n, 4), e0 (n, 3), u_s (n,), lo/hi (n, nc), z = A V* (n, nc) and feasible (n,)
    (lo <= z <= hi in every row: V* is the block's optimum); returns the
    stacked fast-path product r = W e0 (n, N + 2 (nc - N)), whose first N columns are V*.
    Same formulas as the numpy path of ``mpc.py`` (observer.py eq.: x+ = x- + L (y - C x-)).
    """
    n = s_meas.shape[0]
    ny = C.shape[1]
    nc = c_lo.shape[1]
    nr = nc - N
    y = np.empty(ny)
    r = np.empty((n, W.shape[1]))
    for j in range(n):
        y[0] = s_meas[j] - s0[j]
        y[1] = i_meas[j] - i0[j]
        if use_acc:
            y[2] = a_meas[j]
        for a in range(ny):
            v = y[a]
            for b in range(4):
                v -= C[j, a, b] * x_pred[j, b]
            y[a] = v                                   # innovation
        for b in range(4):
            v = x_pred[j, b]
            for a in range(ny):
                v += L[j, b, a] * y[a]
            x_filt[j, b] = v
        d = x_filt[j, 3]
        for b in range(3):
            e0[j, b] = x_filt[j, b] - (T_0[j, b] + T_d[j, b] * d)
        u_s[j] = T_0[j, 3] + T_d[j, 3] * d
        for a in range(W.shape[1]):
            v = 0.0
            for b in range(3):
                v += W[j, a, b] * e0[j, b]
            r[j, a] = v
        off = u0[j] + u_s[j]
        for t in range(N):
            lo[j, t] = c_lo[j, t] - off
            hi[j, t] = c_hi[j, t] - off
            z[j, t] = r[j, t]
        for g in range(xs_idx.shape[0]):
            xs = T_0[j, xs_idx[g]] + T_d[j, xs_idx[g]] * d
            for t in range(N):
                c = N * (g + 1) + t
                off = base[g, j] + xs + r[j, N + N * g + t]
                lo[j, c] = c_lo[j, c] - off
                hi[j, c] = c_hi[j, c] - off
                z[j, c] = r[j, N + nr + N * g + t]
        ok = True
        for c in range(nc):
            if not (z[j, c] >= lo[j, c] and z[j, c] <= hi[j, c]):
                ok = False
                break
        feasible[j] = ok
    return r


@njit(cache=True)
def step_post(V0, u_s, u0, u_max, Aa, Ba, x_filt, x_pred, u):
    """Applied voltage u = clip(u0 + u_s + V_0) and the observer's time update x- = Aa x + Ba du."""
    n = u0.shape[0]
    for j in range(n):
        uj = min(max(u0[j] + (u_s[j] + V0[j]), -u_max[j]), u_max[j])
        u[j] = uj
        du = uj - u0[j]
        for a in range(4):
            v = 0.0
            for b in range(4):
                v += Aa[j, a, b] * x_filt[j, b]
            x_pred[j, a] = v + Ba[j, a] * du


@njit(cache=True)
def solve_blocks(todo, G, HA, z, lo, hi, V_star, prev_ok, prev_up, prev_dn, shift, tries, scale, V, ok,
                 new_V, new_y, new_up, new_dn):
    """:func:`solve_block` for the blocks ``todo`` of a group, in one call; returns how many were certified.

    The first guess of block j is its previous step's active set shifted by one sample
    (``prev_up/prev_dn[j, shift]``, where ``prev_ok[j]``), else the rows V* violates.  A certified
    block gets ``ok[j] = True``, its optimum in ``V[j]`` and, for the next step, its solution,
    scaled multipliers (``y * scale[j]``, OSQP's problem) and active set in ``new_*[j]``; the
    others are left for OSQP.
    """
    nc = z.shape[1]
    up = np.empty(nc, np.bool_)
    dn = np.empty(nc, np.bool_)
    count = 0
    for a in range(todo.shape[0]):
        j = todo[a]
        for i in range(nc):
            if prev_ok[j]:
                up[i] = prev_up[j, shift[i]]
                dn[i] = prev_dn[j, shift[i]]
            else:
                up[i] = z[j, i] > hi[j, i]
                dn[i] = z[j, i] < lo[j, i]
        o, Vj, yj = solve_block(G[j], HA[j], z[j], lo[j], hi[j], up, dn, V_star[j], tries)
        ok[j] = o
        if o:
            count += 1
            V[j, :] = Vj
            new_V[j, :] = Vj
            for i in range(nc):
                new_y[j, i] = yj[i] * scale[j]
                new_up[j, i] = yj[i] > 0.0
                new_dn[j, i] = yj[i] < 0.0
    return count
