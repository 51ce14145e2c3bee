"""Certified active-set solve of a QP block = the QP's optimum (OSQP, tight tolerance)."""

import numpy as np
import osqp
import pytest
import scipy.sparse as sp
from control_oracles import NumpyMPC
from control_point_mass_plant import S_NOM, U_MAX, PointMassMagnets, linear_model, simulate

from maglev_control.active_set import QPBlock, solve_block
from maglev_control.mpc import MPCGroup
from maglev_control.params import MPCParams


def _random_block(rng, N=12, n_rest=12):
    """A strictly convex QP like an MPC block: box on V plus lower-triangular 'current' rows."""
    M = rng.normal(size=(N, N))
    H = M @ M.T + 0.1 * np.eye(N)
    g = rng.normal(size=N) * 8.0
    A = np.vstack([np.eye(N), np.tril(rng.uniform(0.2, 1.0, size=(n_rest, N)))])
    lo = np.concatenate([-np.ones(N), np.full(n_rest, -3.0)])
    hi = np.concatenate([np.ones(N), np.full(n_rest, np.inf)])
    return H, g, A, lo, hi


def _osqp(H, g, A, lo, hi):
    s = osqp.OSQP()
    s.setup(
        sp.csc_matrix(np.triu(H)),
        g,
        sp.csc_matrix(A),
        lo,
        np.minimum(hi, 1e30),
        verbose=False,
        eps_abs=1e-12,
        eps_rel=1e-12,
        max_iter=200000,
        polishing=True,
    )
    r = s.solve(raise_error=False)
    assert r.info.status == "solved"
    return r.x, r.y


def _call(H, g, A, lo, hi, up, dn, tries):
    Hinv = np.linalg.inv(H)
    HA = Hinv @ A.T
    G = A @ HA
    V_star = -Hinv @ g
    return solve_block(QPBlock(G, HA, V_star, A @ V_star, lo, hi), up, dn, tries)


def test_certified_solutions_equal_osqp_on_random_blocks():
    rng = np.random.default_rng(3)
    n_cert, worst_x, worst_y = 0, 0.0, 0.0
    for _ in range(60):
        H, g, A, lo, hi = _random_block(rng)
        z = A @ np.linalg.solve(H, -g)
        ok, V, y = _call(H, g, A, lo, hi, z > hi, z < lo, 60)
        x_ref, y_ref = _osqp(H, g, A, lo, hi)
        if not ok:
            continue
        n_cert += 1
        # the certificate: stationarity, feasibility, complementarity, multiplier signs
        assert np.abs(H @ V + g + A.T @ y).max() < 1e-9 * (1 + np.abs(g).max())
        assert np.all(A @ V >= lo - 1e-9) and np.all(A @ V <= hi + 1e-9)
        worst_x = max(worst_x, np.abs(V - x_ref).max())
        worst_y = max(worst_y, np.abs(y - y_ref).max())
    print(
        f"\ncertified {n_cert}/60 random blocks; max |V - V_osqp| = {worst_x:.1e}, "
        f"max |y - y_osqp| = {worst_y:.1e}"
    )
    assert n_cert >= 50
    assert worst_x < 1e-7 and worst_y < 1e-6


def test_no_certificate_means_no_answer():
    """With too few tries for the guess (empty start, several active rows) nothing is claimed."""
    rng = np.random.default_rng(11)
    H, g, A, lo, hi = _random_block(rng)
    g = g * 10.0  # many rows active at the optimum
    x_ref, _ = _osqp(H, g, A, lo, hi)
    n_active = int(
        np.sum(np.isclose(A @ x_ref, lo, atol=1e-7) | np.isclose(A @ x_ref, hi, atol=1e-7))
    )
    assert n_active >= 3
    none = np.zeros(A.shape[0], bool)
    ok, V, _ = _call(H, g, A, lo, hi, none.copy(), none.copy(), 1)
    assert not ok
    ok, V, _ = _call(H, g, A, lo, hi, none.copy(), none.copy(), 200)
    assert ok and np.abs(V - x_ref).max() < 1e-7


def test_dependent_rows_leave_the_working_set():
    """A working set with a repeated row has a singular Schur matrix: the copy is dropped."""
    N = 4
    H, g = np.eye(N), np.full(N, -5.0)
    A = np.vstack([np.eye(N), np.eye(N)[:1]])  # row 4 = row 0
    lo, hi = np.full(N + 1, -1.0), np.full(N + 1, 1.0)
    up = np.array([True, False, False, False, True])
    ok, V, _ = _call(H, g, A, lo, hi, up.copy(), np.zeros(N + 1, bool), 1)
    assert not ok  # one try: spent on dropping the copy
    ok, V, y = _call(H, g, A, lo, hi, up.copy(), np.zeros(N + 1, bool), 10)
    assert ok and np.allclose(V, 1.0, atol=1e-12) and np.all(y[:4] > 0) and y[4] == 0.0


def test_mpc_with_active_sets_equals_osqp_only():
    """Whole controller, voltage bound active: active-set tries vs OSQP alone (tight tolerance)."""
    moves, stats = {}, {}
    for tries in (50, 0):
        p = MPCParams.from_yaml(osqp_eps_abs=1e-10, osqp_eps_rel=1e-10, active_set_tries=tries)
        g = MPCGroup(p, linear_model(n=3), S_NOM)
        pl = PointMassMagnets(n=3)
        pl.set_rest(S_NOM + np.array([2e-3, -1.5e-3, 1e-3]))
        g.reset(pl.gap(), pl.current())
        moves[tries], stats[tries] = simulate(g, pl, 150, p.Ts_s)["u"], dict(g.stats)
    diff = np.abs(moves[50] - moves[0]).max()
    print(
        f"\nmax |u_active_set - u_osqp| = {diff:.2e} V; active-set blocks "
        f"{stats[50]['active_set_solves']}, OSQP blocks {stats[50]['block_solves']} "
        f"(OSQP only: {stats[0]['block_solves']})"
    )
    assert np.isclose(np.abs(moves[0]).max(), U_MAX)
    assert stats[50]["active_set_solves"] > 0 and stats[0]["active_set_solves"] == 0
    assert diff < 1e-6


def test_active_set_tries_is_range_checked():
    with pytest.raises(ValueError, match="active_set_tries"):
        MPCParams.from_yaml(active_set_tries=-1)


@pytest.mark.parametrize("delay", [0, 2])
def test_compiled_step_equals_numpy_step(delay):
    """MPCGroup (compiled sample) = its numpy formulation (control_oracles.NumpyMPC) over a
    closed-loop run with saturation; with a delay of 2 samples, the compiled prediction (closed
    form A^D e + sum G_q v) = the oracle's iteration.
    """
    out = {}
    for compiled in (True, False):
        p = MPCParams.from_yaml()
        g = (MPCGroup if compiled else NumpyMPC)(p, linear_model(n=4), S_NOM, delay=delay)
        pl = PointMassMagnets(n=4)
        pl.set_rest(S_NOM + np.array([2e-3, -1.5e-3, 1e-3, 0.2e-3]))
        g.reset(pl.gap(), pl.current())
        r = simulate(g, pl, 200, p.Ts_s, delay=delay or None)
        out[compiled] = (r["u"], g.observer.x_filt.copy(), dict(g.stats))
    du = np.abs(out[True][0] - out[False][0]).max()
    dx = np.abs(out[True][1] - out[False][1]).max()
    print(f"\nmax |u_compiled - u_numpy| = {du:.1e} V, final estimate difference {dx:.1e}")
    assert np.isclose(np.abs(out[False][0]).max(), U_MAX)  # bounds were active
    assert du < 1e-9 and dx < 1e-12
    assert out[True][2]["active_set_solves"] == out[False][2]["active_set_solves"] > 0


@pytest.mark.parametrize("tries", [1, 50])
def test_one_compiled_call_equals_the_step_by_step_sample(tries):
    """The QP part of a sample in one compiled call (``active_set.solve_sample``) = the same
    sample step by step (``_solve_qp`` + ``_apply``), bit for bit, with the voltage bound active;
    with one try per block most blocks are left to OSQP after the compiled call.
    """
    out = {}
    for one_call in (True, False):
        p = MPCParams.from_yaml(active_set_tries=tries)
        g = MPCGroup(p, linear_model(n=4), S_NOM)
        assert g._one_call
        g._one_call = one_call
        pl = PointMassMagnets(n=4)
        pl.set_rest(S_NOM + np.array([2e-3, -1.5e-3, 1e-3, 0.2e-3]))
        g.reset(pl.gap(), pl.current())
        r = simulate(g, pl, 200, p.Ts_s)
        out[one_call] = (r["u"], g.observer.x_pred.copy(), g.last_V.copy(), dict(g.stats))
    (u1, x1, V1, st1), (u0, x0, V0, st0) = out[True], out[False]
    assert np.isclose(np.abs(u0).max(), U_MAX)  # bounds were active
    assert np.array_equal(u1, u0) and np.array_equal(x1, x0) and np.array_equal(V1, V0)
    for key in ("qp_solves", "active_set_solves", "block_solves", "unconstrained_steps"):
        assert st1[key] == st0[key], key
    assert st1["active_set_solves"] > 0 and (tries > 1 or st1["block_solves"] > 0), st1
