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

Inputs are grouped in :class:`QPBlock`, :class:`BlockQPs`, :class:`BlockSolutions` and
:class:`maglev_control.sample.Sample`.  The entry points take each as the NamedTuple or as the
plain tuple of its fields and re-wrap it first: numba types a plain tuple in its compiled
dispatcher but a NamedTuple in Python (about 1 us more per structure and call, measured), so the
per-sample caller passes plain tuples.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from .sample import Sample, step_post, step_pre

#: relative tolerance of the primal feasibility test (per row, relative to 1 + |A V*|)
PRIMAL_TOL = 1e-9
#: relative tolerance of the multiplier sign test (relative to the largest |y| of the set)
DUAL_TOL = 1e-9
#: relative size of the smallest accepted Cholesky pivot (smaller: rows of W dependent)
PIVOT_TOL = 1e-12


class QPBlock(NamedTuple):
    """One half magnet's QP block, unscaled (N moves, nc constraint rows A V).

    Attributes
    ----------
    G : (nc, nc) A H^-1 A'
    HA : (N, nc) H^-1 A'
    V_star : (N,) unconstrained optimum [V]
    z : (nc,) A V*, the rows' values at the unconstrained optimum
    lo, hi : (nc,) bounds of the rows (may be +-inf) [V, A, m]
    """

    G: np.ndarray
    HA: np.ndarray
    V_star: np.ndarray
    z: np.ndarray
    lo: np.ndarray
    hi: np.ndarray


class BlockQPs(NamedTuple):
    """The fixed part of every block of a group (n half magnets), formed at setup.

    Attributes
    ----------
    G : (n, nc, nc) A H^-1 A' per block
    HA : (n, N, nc) H^-1 A' per block
    shift : (nc,) int64, row of the previous step whose activity row r inherits (the same row
        one sample later; the last sample repeats)
    scale : (n,) cost scaling of each block's OSQP problem (its multipliers are y * scale)
    """

    G: np.ndarray
    HA: np.ndarray
    shift: np.ndarray
    scale: np.ndarray


class BlockSolutions(NamedTuple):
    """Solved blocks of one step: the next step's warm starts and first active-set guesses.

    Attributes
    ----------
    ok : (n,) bool, the block was solved
    V : (n, N) its optimum [V]
    y : (n, nc) multipliers of its scaled (OSQP) problem
    up, dn : (n, nc) bool, rows at their upper / lower bound
    """

    ok: np.ndarray
    V: np.ndarray
    y: np.ndarray
    up: np.ndarray
    dn: np.ndarray

    @classmethod
    def empty(cls, n: int, N: int, nc: int) -> "BlockSolutions":
        """No block solved (zeros, all False)."""
        return cls(
            np.zeros(n, dtype=np.bool_),
            np.zeros((n, N)),
            np.zeros((n, nc)),
            np.zeros((n, nc), dtype=np.bool_),
            np.zeros((n, nc), dtype=np.bool_),
        )


@njit(cache=True, error_model="numpy")
def _chol_solve(S, r):  # noqa: C901 - one compiled loop nest: a call per iteration costs time (measured)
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


@njit(cache=True, error_model="numpy")
def solve_block(blk, up, dn, tries):  # noqa: C901 - one compiled loop nest: a call per iteration costs time (measured)
    """Active-set solve of one block.

    Parameters
    ----------
    blk : QPBlock (or the plain tuple of its fields)
    up, dn : (nc,) bool, the first guess: rows at their upper / lower bound (modified in place)
    tries : number of working sets to try

    Returns
    -------
    ok : bool, True if (V, y) is certified optimal
    V : (N,) the optimum (V* if not ok)
    y : (nc,) multipliers of the unscaled problem, OSQP's sign convention
    """
    G, HA, V_star, z, lo, hi = QPBlock(*blk)
    y = np.zeros(z.shape[0])
    for _ in range(tries):
        m = 0
        for i in range(z.shape[0]):
            if up[i] or dn[i]:
                m += 1
        if m == 0:  # restart from the rows that V* violates
            m = _guess_violated_rows(z, lo, hi, up, dn)
            if m == 0:
                return False, V_star, y  # V* is feasible: not a case for this solver
        W = np.empty(m, np.int64)  # the working set in row order, and A_W V* - b_W
        r = np.empty(m)
        c = 0
        for i in range(z.shape[0]):
            if up[i] or dn[i]:
                W[c] = i
                r[c] = z[i] - (hi[i] if up[i] else lo[i])
                c += 1
        S = np.empty((m, m))  # A_W H^-1 A_W' = G[W][:, W]
        for a in range(m):
            for b in range(m):
                S[a, b] = G[W[a], W[b]]
        j_dep, yW = _chol_solve(S, r)
        if j_dep >= 0:  # row W[j_dep] depends on rows before it: try without it
            up[W[j_dep]] = False
            dn[W[j_dep]] = False
            continue
        if _move_one_row(G, z, lo, hi, up, dn, W, yW):
            continue
        V = V_star.copy()  # certified: V = V* - H^-1 A_W' y_W
        for a in range(m):
            for k in range(V.shape[0]):
                V[k] -= HA[k, W[a]] * yW[a]
            y[W[a]] = yW[a]
        return True, V, y
    return False, V_star, y


@njit(cache=True, error_model="numpy")
def _guess_violated_rows(z, lo, hi, up, dn):
    """Set ``up``/``dn`` to the rows V* violates (beyond PRIMAL_TOL); returns their count."""
    m = 0
    for i in range(z.shape[0]):
        tol = PRIMAL_TOL * (1.0 + abs(z[i]))
        up[i] = z[i] > hi[i] + tol
        dn[i] = z[i] < lo[i] - tol
        if up[i] or dn[i]:
            m += 1
    return m


@njit(cache=True, error_model="numpy")
def _move_one_row(G, z, lo, hi, up, dn, W, yW):  # noqa: C901 - one compiled loop nest: a call per iteration costs time (measured)
    """The KKT test of the working set's point; False if it passes, else one row moved and True.

    The row of W with the most wrong-signed multiplier (beyond DUAL_TOL) leaves W; if there is
    none, the most violated row outside W (beyond PRIMAL_TOL) joins it at the bound it violates.
    """
    ymax = 0.0
    for a in range(W.shape[0]):
        ymax = max(ymax, abs(yW[a]))
    worst, i_out = -DUAL_TOL * ymax, -1
    for a in range(W.shape[0]):
        s = yW[a] if up[W[a]] else -yW[a]
        if s < worst:
            worst, i_out = s, W[a]
    if i_out >= 0:
        up[i_out] = False
        dn[i_out] = False
        return True
    nc = z.shape[0]
    inW = np.zeros(nc, np.bool_)
    for a in range(W.shape[0]):
        inW[W[a]] = True
    worst, i_in, side_up = 0.0, -1, False
    for i in range(nc):
        if inW[i]:
            continue
        zi = z[i]
        for a in range(W.shape[0]):
            zi -= G[i, W[a]] * yW[a]
        tol = PRIMAL_TOL * (1.0 + abs(z[i]))
        if zi - hi[i] > tol and zi - hi[i] > worst:
            worst, i_in, side_up = zi - hi[i], i, True
        elif lo[i] - zi > tol and lo[i] - zi > worst:
            worst, i_in, side_up = lo[i] - zi, i, False
    if i_in < 0:
        return False
    if side_up:
        up[i_in] = True
    else:
        dn[i_in] = True
    return True


def compile_now() -> None:
    """Load (or compile) the kernels now, so the first controller sample does not pay for it.

    The arguments have the types of the per-sample call (plain tuples of C-contiguous arrays).
    """
    G = np.eye(2)[None]
    z = np.array([[2.0, 0.0]])
    lo, hi = np.full((1, 2), -1.0), np.full((1, 2), 1.0)
    qps = (G, G.copy(), np.arange(2, dtype=np.int64), np.ones(1))
    sample = (np.zeros((1, 3)), np.zeros(1), z.copy(), lo, hi, z, np.zeros(1, np.bool_))
    prev, new = tuple(BlockSolutions.empty(1, 2, 2)), tuple(BlockSolutions.empty(1, 2, 2))
    solve_blocks(np.zeros(1, np.int64), qps, sample, 2, prev, z.copy(), new)


def compile_sample_now(
    n: int, N: int, nc: int, pre: tuple, qps: tuple, pred: tuple, x: np.ndarray
) -> None:
    """Load (or compile) :func:`sample_step` for a group's plain tuples (``pre``: the
    (FilterGains, OperatingPoint, SampleMaps, DelayPrediction) tuples); writes scratch only.
    """
    obs, op, maps, delay = pre
    smp = tuple(Sample.empty(n, N, nc))
    prev, new = tuple(BlockSolutions.empty(n, N, nc)), tuple(BlockSolutions.empty(n, N, nc))
    s = np.array(op[0], float)
    sample_step(s, s.copy(), np.array(op[1], float), x, obs, op, maps, delay, np.empty_like(x),
                smp, qps, 1, prev, np.empty((n, N)), new, pred, np.empty_like(x),
                np.empty(n))  # fmt: skip


@njit(cache=True, error_model="numpy")
def sample_step(
    s_meas, a_meas, i_meas, x_prior, obs, op, maps, delay, x_filt, smp, qps, tries, prev, V, new,
    pred, x_pred, u,
):  # fmt: skip
    """One controller sample in one call: :func:`maglev_control.sample.step_pre` (observer
    correction, target, V*, bounds; arguments as there, ``x_prior`` its a-priori estimate),
    then :func:`solve_sample`; returns what that returns.
    """
    step_pre(s_meas, a_meas, i_meas, x_prior, obs, op, maps, delay, x_filt, smp)
    return solve_sample(qps, smp, tries, prev, V, new, op, pred, x_filt, delay, x_pred, u)


@njit(cache=True, error_model="numpy")
def solve_sample(qps, sample, tries, prev, V, new, op, pred, x_filt, delay, x_pred, u):
    """The QP part and the end of one controller sample in one call (``qp_mode`` 'auto'):
    V = V*, the blocks V* violates by :func:`solve_blocks`, and, if every block is then solved,
    :func:`maglev_control.sample.step_post` with the first moves (u, x_pred written).

    Arguments as :func:`solve_blocks` (``new`` need not be cleared: only its ``ok`` is reset,
    and nothing reads a block of it that is not ok) and ``step_post``.  Returns (blocks V*
    violates, blocks certified, done); not done: the caller solves the uncertified blocks
    (``~feasible & ~new.ok``) and ends the sample itself.  With no block violated ``new`` is
    not touched (the previous solutions stay the warm starts, as without this kernel).
    """
    smp = Sample(*sample)
    n = V.shape[0]
    for j in range(n):
        for t in range(V.shape[1]):
            V[j, t] = smp.V_star[j, t]
    n_todo = 0
    for j in range(n):
        if not smp.feasible[j]:
            n_todo += 1
    n_cert = 0
    if n_todo:
        todo = np.empty(n_todo, np.int64)
        a = 0
        for j in range(n):
            if not smp.feasible[j]:
                todo[a] = j
                a += 1
        new[0][:] = False
        n_cert = solve_blocks(todo, qps, sample, tries, prev, V, new)
        if n_cert < n_todo:
            return n_todo, n_cert, False
    V0 = np.empty(n)
    for j in range(n):
        V0[j] = V[j, 0]
    step_post(V0, smp.u_s, op, pred, x_filt, delay, x_pred, u)
    return n_todo, n_cert, True


@njit(cache=True, error_model="numpy")
def solve_blocks(todo, qps, sample, tries, prev, V, new):
    """:func:`solve_block` for the blocks ``todo`` of a group, in one call; returns how many were
    certified.

    todo : (k,) int64 blocks to solve; qps : BlockQPs; sample : Sample (its V*, z = A V*, lo,
    hi); tries : working sets per block; prev : BlockSolutions of the previous step; V : (n, N)
    the group's moves; new : BlockSolutions of this step (each structure also as its plain tuple).
    The first guess of block j is its previous step's active set shifted by one sample
    (``prev.up/prev.dn[j, shift]``, where ``prev.ok[j]``), else the rows V* violates.  A certified
    block gets ``new.ok[j] = True``, its optimum in ``V[j]`` and, for the next step, its solution,
    scaled multipliers (``y * scale[j]``, OSQP's problem) and active set in ``new``; the
    others are left for OSQP.
    """
    qps, sample = BlockQPs(*qps), Sample(*sample)
    prev, new = BlockSolutions(*prev), BlockSolutions(*new)
    z, lo, hi, shift = sample.z, sample.lo, sample.hi, qps.shift
    nc = z.shape[1]
    up = np.empty(nc, np.bool_)
    dn = np.empty(nc, np.bool_)
    count = 0
    for a in range(todo.shape[0]):
        j = todo[a]
        for i in range(nc):
            if prev.ok[j]:
                up[i] = prev.up[j, shift[i]]
                dn[i] = prev.dn[j, shift[i]]
            else:
                up[i] = z[j, i] > hi[j, i]
                dn[i] = z[j, i] < lo[j, i]
        blk = QPBlock(qps.G[j], qps.HA[j], sample.V_star[j], z[j], lo[j], hi[j])
        o, Vj, yj = solve_block(blk, up, dn, tries)
        new.ok[j] = o
        if o:
            count += 1
            V[j, :] = Vj
            new.V[j, :] = Vj
            for i in range(nc):
                new.y[j, i] = yj[i] * qps.scale[j]
                new.up[j, i] = yj[i] > 0.0
                new.dn[j, i] = yj[i] < 0.0
    return count
