"""Tightly coupled reference: guideway + vehicle + magnets as ONE ODE (scipy ``solve_ivp``).

Between two controller samples the whole plant is integrated with an adaptive high-order
method, with the rail under every FAP evaluated from the current modal state of the
beams at every function evaluation and every magnet force applied at its exact moving
position.  The controller is the same sampled MPC (it is a discrete-time system either
way), so the difference between this and the co-simulation is the coupling error of the
step protocol plus the fixed-step integration error (docs/cosim.md).

Meant for short runs (it is 2-3 orders of magnitude slower than the co-simulation).
"""
from __future__ import annotations

import time

import numpy as np
from scipy.integrate import solve_ivp

from maglev_sim.cosim.scheduler import (SERIES_KEYS, RunResult, append_series, build_subsystems,
                                        measure_and_control)
from maglev_sim.scenario import Scenario


def _beam_modal_at(gw, x):
    """Per force: ring slot, modal w-shape (m, n_modes) and slope-shape; mask of forces on ring beams."""
    L = gw.beam.params.span_m
    b = np.floor(x / L).astype(np.int64)
    ids = np.asarray(gw.beam_ids)
    slot = np.full(len(x), -1)
    for s, bid in enumerate(ids):
        slot[b == bid] = s
    on = slot >= 0
    xl = x - b * L
    shp, slope = gw.beam.modal_shapes(np.clip(xl, 0.0, L))
    return slot, on, shp, slope


def run_reference(sc: Scenario, rtol: float = 1e-9, atol: float = 1e-12, method: str = "DOP853") -> RunResult:
    m, gsub, vsub, csubs = build_subsystems(sc)
    gw, mech = m.guideway, m.mech
    rigid = sc.guideway == "rigid"
    nb, nm = np.shape(gw.q)
    omega = np.asarray(gw.beam.omega, dtype=float)
    zeta = float(gw.beam.params.damping_ratio)
    nd, nh = mech.n_dof, mech.n_hm
    v = sc.speed_m_s
    h = m.h_s
    series = {k: [] for k in SERIES_KEYS}
    stable, cause = True, None
    wall0 = time.perf_counter()

    def unpack(y):
        q = y[:nd]
        qd = y[nd:2 * nd]
        phi = y[2 * nd:2 * nd + nh]
        gq = y[2 * nd + nh:2 * nd + nh + nb * nm].reshape(nb, nm)
        gqd = y[2 * nd + nh + nb * nm:].reshape(nb, nm)
        return q, qd, phi, gq, gqd

    def rail(t, gq, gqd, x):
        if rigid:
            z = np.zeros_like(x)
            return z, z, z
        slot, on, shp, slope = _beam_modal_at(gw, x)
        s = np.where(on, slot, 0)
        w = np.einsum("mn,mn->m", shp, gq[s]) * on
        wx = np.einsum("mn,mn->m", slope, gq[s]) * on
        wt = np.einsum("mn,mn->m", shp, gqd[s]) * on
        return w, wx, wt

    def rhs(t, y, u):
        q, qd, phi, gq, gqd = unpack(y)
        x_fap = vsub.x_front0 + v * t + mech.fap_x_m
        w, wx, wt = rail(t, gq, gqd, x_fap)
        dq, dqd, dphi, F, _, _ = vsub.derivatives(t, q, qd, phi, u, w, wt + v * wx)
        if rigid:
            gdd = np.zeros((nb, nm))
        else:
            slot, on, shp, _ = _beam_modal_at(gw, x_fap)
            modal = np.zeros((nb, nm))
            np.add.at(modal, np.where(on, slot, 0), shp * (F * on)[:, None])
            gdd = modal - 2 * zeta * omega * gqd - omega**2 * gq
        return np.concatenate([dq, dqd, dphi, gqd.ravel(), gdd.ravel()])

    k = 0
    for k in range(m.n_steps):
        # outputs at t_k from the exact plant state (the vehicle/guideway objects hold it)
        _, vo, volts, cause = measure_and_control(k, sc, gsub, vsub, csubs, mech)
        stable = stable and cause is None
        append_series(series, vo, volts)
        if cause is not None and sc.stop_on_unsafe:
            break
        y0 = np.concatenate([vsub.q, vsub.qd, vsub.phi, np.ravel(gw.q), np.ravel(gw.qd)])
        t0 = k * h
        sol = solve_ivp(rhs, (t0, t0 + h), y0, method=method, rtol=rtol, atol=atol, args=(volts,))
        if not sol.success:
            raise RuntimeError(f"reference integration failed at t = {t0}: {sol.message}")
        q, qd, phi, gq, gqd = unpack(sol.y[:, -1])
        vsub.q, vsub.qd, vsub.phi = q.copy(), qd.copy(), phi.copy()
        vsub.u_prev = volts.copy()
        vsub._rail_k = None
        vsub.k += 1
        if not rigid:
            gw.q[...] = gq
            gw.qd[...] = gqd
            gw.update_boundaries(float(np.min(vsub.x_front0 + v * (t0 + h) + mech.fap_x_m)))
        gsub.k += 1
    out = {key: np.asarray(val) for key, val in series.items()}
    return RunResult(sc, k + 1, stable, cause, time.perf_counter() - wall0, out, m, [dict(c.mpc.stats) for c in csubs])
