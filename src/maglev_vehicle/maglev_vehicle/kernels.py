"""Compiled (numba) right-hand side and RK4 step of vehicle mechanics + magnets.

The equations of :class:`maglev_vehicle.magnet.MagnetModel` and
:meth:`VehicleMechanics.accelerations`, written as loops so that one vehicle step is one call
instead of ~150 small numpy operations, with the sparse mechanics matrices in CSR form (measured
for 76 DOF and 48 half magnets: RK4 step 265 us with numpy, see bench/README.md for the compiled
figure).  This is the vehicle's only implementation of them; the numpy formulation is the oracle
of the package's tests (``test/vehicle_oracles.py``).

Equations (per half magnet j, paper Sec. 2.2 / docs of ``magnet.py``):

    s_c   = clip(s, s_lo, s_hi)
    P_par = (mu0 A / s_c + mu0 w/pi ln(1 + pi r / s_c)) / 2 + P_sigma
    F     = -Phi^2 P_par' / (2 P_par^2)
    H     = Phi / P_par + l_fe B / (mu0 mu_r(B)),       B = Phi / A_fe   (saturation on)
    u_c   = chopper(u) clipped to +-u_max
    dPhi  = (N u_c - R H) / (N^2 + G_e R)
    q''   = M^-1 (C_fap' (F0 - F) - D q' - K q) + f_ext

Inputs are grouped in :class:`maglev_vehicle.magnet.MagnetConstants`,
:class:`maglev_vehicle.mechanics.MechanicsCSR` and :class:`RhsOutputs`.  The entry points take
each as the NamedTuple or as the plain (nested) tuple of its fields (:func:`plain`) and re-wrap
it first: numba types a plain tuple in its compiled dispatcher but a NamedTuple in Python (about
1 us more per structure and call, measured), so the per-step caller keeps plain tuples.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from .magnet import (
    ROW_DEN,
    ROW_EDDY_G,
    ROW_IRON_AREA,
    ROW_IRON_LENGTH,
    ROW_LEAKAGE,
    ROW_MU0_AREA,
    ROW_MU0_FRINGE_PI,
    ROW_MU0_FRINGE_REACH,
    ROW_PI_REACH,
    ROW_R,
    ROW_TURNS,
    ROW_U_MAX,
    MagnetConstants,
)
from .magnet_fine import FineConstants, iron_h, pole_network
from .mechanics import CSRMatrix, MechanicsCSR


class RhsOutputs(NamedTuple):
    """Arrays :func:`rhs` writes (n = n_dof, n_hm half magnets).

    Attributes
    ----------
    qdd : (n,) q̈ [m/s², rad/s²]
    phid : (n_hm,) dΦ/dt [Wb/s]
    F : (n_f,) magnet forces at the force application points (FAPs or poles) [N]
    s, sd : (n_f,) air gap at the force points [m] and its rate [m/s]
    cur : (n_hm,) coil currents [A] if ``u_current`` has n_hm entries, else not written (may be
        empty)
    """

    qdd: np.ndarray
    phid: np.ndarray
    F: np.ndarray
    s: np.ndarray
    sd: np.ndarray
    cur: np.ndarray


class PointOutputs(NamedTuple):
    """Arrays :func:`output` writes besides :class:`RhsOutputs` (n_hm half magnets, n_pts rail
    points: the FAPs, the GMUs and, with the fine model, the poles).

    Attributes
    ----------
    wdot : (n_pts,) rail rate along the moving train, w_t + v w_x [m/s]
    z_fap, zd_fap : (n_hm,) magnet position [m, down] and velocity [m/s] at the FAPs
    gap_fap, gap_rate_fap : (n_hm,) air gap at the FAPs [m] and its rate [m/s]
    z_gmu, zd_gmu, zdd_gmu : (n_hm,) magnet position, velocity, acceleration at the GMUs
    gap_gmu, gap_rate_gmu : (n_hm,) air gap at the GMUs [m] and its rate [m/s]
    """

    wdot: np.ndarray
    z_fap: np.ndarray
    zd_fap: np.ndarray
    gap_fap: np.ndarray
    gap_rate_fap: np.ndarray
    z_gmu: np.ndarray
    zd_gmu: np.ndarray
    zdd_gmu: np.ndarray
    gap_gmu: np.ndarray
    gap_rate_gmu: np.ndarray


def plain(struct) -> tuple:
    """``struct`` (a NamedTuple, maybe of NamedTuples) as plain nested tuples, for the kernels."""
    return tuple(plain(v) if isinstance(v, tuple) else v for v in struct)


@njit(cache=True, error_model="numpy")
def _mechanics(m):
    """:class:`MechanicsCSR` from itself or from its plain nested tuple."""
    return MechanicsCSR(CSRMatrix(*m[0]), CSRMatrix(*m[1]), CSRMatrix(*m[2]), m[3], m[4])


@njit(cache=True, error_model="numpy")
def _coil(j, H, u, u_current, i_max, pm, eddy, want_i, phid, cur):
    """The coil of half magnet j driven to the static MMF ``H`` [A]: flux rate ``phid[j]`` and
    (if ``want_i``) current ``cur[j]``, with the chopper's voltage and current limits.
    """
    uj = u[j]
    if i_max >= 0.0:
        i_s = H / pm[ROW_TURNS, j]
        hold = pm[ROW_R, j] * min(max(i_s, 0.0), i_max)
        if i_s <= 0.0:
            uj = max(uj, hold)
        if i_s >= i_max:
            uj = min(uj, hold)
    umax = pm[ROW_U_MAX, j]
    uc = min(max(uj, -umax), umax)
    phid[j] = (pm[ROW_TURNS, j] * uc - pm[ROW_R, j] * H) / pm[ROW_DEN, j]
    if want_i:
        if eddy:
            ucc = min(max(u_current[j], -umax), umax)
            cur[j] = (pm[ROW_TURNS, j] * H + pm[ROW_EDDY_G, j] * ucc) / pm[ROW_DEN, j]
        else:
            cur[j] = H / pm[ROW_TURNS, j]


@njit(cache=True, error_model="numpy")
def magnets(phi, s, u, i_max, mag, u_current, F, phid, cur):
    """Force ``F``, flux rate ``phid`` and (if ``u_current`` has n entries) current ``cur``.

    phi, s, u : (n,) flux [Wb], gap [m], voltage asked for [V]; ``mag`` : MagnetConstants
    (rows of ``per_magnet`` by the ``ROW_*`` constants of ``magnet.py``).
    ``i_max`` < 0 means no chopper current limit; where the static current H/N is at 0 or at
    ``i_max`` the chopper applies at most the voltage that holds it (R i).  ``u_current`` is the
    voltage of the eddy-current term of the current.  Outputs are written into F, phid, cur (n,).
    """
    n = phi.shape[0]
    want_i = u_current.shape[0] == n
    pm = mag.per_magnet
    s_lo, s_hi, b_max = mag.gap_min_m, mag.gap_max_m, mag.b_mu_max_t
    c_a, c_b, mu_i1, n1 = mag.c_a, mag.c_b, mag.mu_i_minus_1, mag.n_exp_minus_1
    for j in range(n):
        x_s = min(max(s[j], s_lo), s_hi)
        mu0A, pir = pm[ROW_MU0_AREA, j], pm[ROW_PI_REACH, j]
        ppar = (
            0.5 * (mu0A / x_s + pm[ROW_MU0_FRINGE_PI, j] * np.log1p(pir / x_s))
            + pm[ROW_LEAKAGE, j]
        )
        dp = 0.5 * (-mu0A / x_s**2 - pm[ROW_MU0_FRINGE_REACH, j] / (x_s * (x_s + pir)))
        ph = phi[j]
        F[j] = -ph * ph * dp / (2.0 * ppar * ppar)
        H = ph / ppar
        if mag.saturation:
            h = iron_h(ph / pm[ROW_IRON_AREA, j], b_max, c_a, c_b, mu_i1, n1)[0]
            H = H + pm[ROW_IRON_LENGTH, j] * h
        _coil(j, H, u, u_current, i_max, pm, mag.eddy, want_i, phid, cur)


@njit(cache=True, error_model="numpy")
def magnets_fine(phi, s, u, i_max, mag, fine, u_current, F, phid, cur, diag):
    """The fine model (:mod:`maglev_vehicle.magnet_fine`): pole forces ``F`` (n_poles,) from
    the pole gaps ``s`` (n_poles,), and per half magnet ``phid``, ``cur`` as :func:`magnets`.

    ``diag`` (2,) accumulates the half magnets whose pole network did not converge (``diag[0]``)
    and keeps the most Newton iterations of one solve (``diag[1]``).  A half magnet that did not
    converge gets non-finite forces and flux rate, which the run policy reports as divergence
    (only far outside the operating range: no failure in 3000 random states with gaps 0.5–45 mm
    and fluxes up to 6x nominal, test_vehicle_magnet_fine.py).
    """
    n = phi.shape[0]
    n_p = s.shape[0]
    want_i = u_current.shape[0] == n
    bh = np.array([mag.b_mu_max_t, mag.c_a, mag.c_b, mag.mu_i_minus_1, mag.n_exp_minus_1])
    flux, V = np.empty(n_p), np.empty(n_p)
    i_m, iters = np.empty(n), np.empty(n, dtype=np.int64)
    pole_network(
        phi, s, fine, mag.gap_min_m, mag.gap_max_m, mag.saturation, bh, F, flux, V, i_m, iters
    )
    pm = mag.per_magnet
    for j in range(n):
        diag[1] = max(diag[1], float(iters[j]))
        _coil(j, pm[ROW_TURNS, j] * i_m[j], u, u_current, i_max, pm, mag.eddy, want_i, phid, cur)
        if iters[j] < 0:
            diag[0] += 1.0
            phid[j] = np.nan
            for k in range(fine.pole_start[j], fine.pole_start[j + 1]):
                F[k] = np.nan


@njit(cache=True, error_model="numpy")
def rhs(y2, phi, u, w_fap, wdot_fap, acc_ext, u_current, i_max, mech, mag, fine, diag, out):
    """Vehicle + magnet right-hand side for y2 = [q; q'] (2 n,); writes ``out`` (RhsOutputs).

    The magnet forces act at the mechanics' force application points (``mech.C_fap``, n_f
    rows): the FAPs (coarse model, n_f = n_hm) or the poles (fine model, ``fine`` not empty).
    phi : (n_hm,) flux [Wb]; u : (n_hm,) voltages [V]; w_fap, wdot_fap : (n_f,) rail deflection
    [m] and its rate at the force points [m/s]; acc_ext : (n,) external accelerations M⁻¹ f_ext,
    or empty for none; u_current : voltage of the returned current (see :func:`magnets`), or
    empty; i_max : chopper current limit [A] (< 0: none); mech : MechanicsCSR; mag :
    MagnetConstants; fine : FineConstants (empty pole_start: coarse); diag : (2,) see
    :func:`magnets_fine`.
    """
    mech = _mechanics(mech)
    mag = MagnetConstants(*mag)
    fine = FineConstants(*fine)
    out = RhsOutputs(*out)
    C, B, KD, F0 = mech.C_fap, mech.force_to_acc, mech.stiffness_damping, mech.F0_n
    s, sd, F, qdd = out.s, out.sd, out.F, out.qdd
    n_f = C.indptr.shape[0] - 1
    n = y2.shape[0] // 2
    for j in range(n_f):
        a = 0.0
        b = 0.0
        for p in range(C.indptr[j], C.indptr[j + 1]):
            a += C.data[p] * y2[C.indices[p]]
            b += C.data[p] * y2[n + C.indices[p]]
        s[j] = mech.s_des_m + a - w_fap[j]
        sd[j] = b - wdot_fap[j]
    if fine.pole_start.shape[0] > 0:
        magnets_fine(phi, s, u, i_max, mag, fine, u_current, F, out.phid, out.cur, diag)
    else:
        magnets(phi, s, u, i_max, mag, u_current, F, out.phid, out.cur)
    have_ext = acc_ext.shape[0] == n
    for i in range(n):
        a = 0.0
        for p in range(B.indptr[i], B.indptr[i + 1]):
            a += B.data[p] * (F0[B.indices[p]] - F[B.indices[p]])
        for p in range(KD.indptr[i], KD.indptr[i + 1]):
            a -= KD.data[p] * y2[KD.indices[p]]
        if have_ext:
            a += acc_ext[i]
        qdd[i] = a


@njit(cache=True, error_model="numpy")
def rk4(y, u, w0, wdot, dt, substeps, acc_ext, i_max, mech, mag, fine, diag):  # noqa: C901 - one compiled loop nest: a call per iteration costs time (measured)
    """``substeps`` RK4 steps of the stacked state y = [q, q', Phi], written in place (and
    returned).

    The rail at the FAPs moves linearly from ``w0`` with rate ``wdot`` (the coupling's
    extrapolation).  ``acc_ext`` is (3 * substeps, n) external accelerations at the stage times
    (t, t + dt/2, t + dt of each substep), or (0, 0) for none.  The voltages ``u`` are held
    (zero-order hold); ``i_max``, ``mech``, ``mag``, ``fine``, ``diag`` as in :func:`rhs`; the
    rail ``w0``, ``wdot`` is that at the force points.
    """
    mech = _mechanics(mech)
    n_f = mech.C_fap.indptr.shape[0] - 1
    n = mech.force_to_acc.indptr.shape[0] - 1
    m = y.shape[0]
    n_hm = m - 2 * n
    none = np.empty(0)
    have_ext = acc_ext.shape[0] > 0
    out = RhsOutputs(
        np.empty(n), np.empty(n_hm), np.empty(n_f), np.empty(n_f), np.empty(n_f), none
    )
    w = np.empty(n_f)
    ks = np.empty((4, m))
    ys = np.empty(m)
    for j in range(substeps):
        for st in range(4):
            c = 1.0 if st == 3 else 0.5
            if st == 0:
                for i in range(m):
                    ys[i] = y[i]
            else:
                for i in range(m):
                    ys[i] = y[i] + c * dt * ks[st - 1, i]
            # the rail of the stage: w0 + wdot (stage time - t_k)
            for i in range(n_f):
                wa = w0[i] + wdot[i] * (j * dt)
                if st == 0:
                    w[i] = wa
                elif st == 3:
                    w[i] = wa + wdot[i] * dt
                else:
                    w[i] = wa + wdot[i] * (0.5 * dt)
            ext = none
            if have_ext:
                ext = acc_ext[3 * j + (0 if st == 0 else (2 if st == 3 else 1))]
            rhs(ys[: 2 * n], ys[2 * n :], u, w, wdot, ext, none, i_max, mech, mag, fine, diag, out)
            for i in range(n):
                ks[st, i] = ys[n + i]
                ks[st, n + i] = out.qdd[i]
            for i in range(n_hm):
                ks[st, 2 * n + i] = out.phid[i]
        h6 = dt / 6.0
        for i in range(m):
            y[i] = y[i] + h6 * (ks[0, i] + 2.0 * ks[1, i] + 2.0 * ks[2, i] + ks[3, i])
    return y


@njit(cache=True, error_model="numpy")
def _points(C, y2, qdd, s_des, w, wdot, z, zd, zdd, gap, gap_rate):
    """Kinematics of the points with rows ``C`` (CSR, z = s_des + C q) and their air gaps to
    the rail ``w`` moving at ``wdot``; ``zdd`` empty: accelerations not wanted.
    """
    n = y2.shape[0] // 2
    want_acc = zdd.shape[0] > 0
    for j in range(C.indptr.shape[0] - 1):
        a = 0.0
        b = 0.0
        c = 0.0
        for p in range(C.indptr[j], C.indptr[j + 1]):
            a += C.data[p] * y2[C.indices[p]]
            b += C.data[p] * y2[n + C.indices[p]]
            if want_acc:
                c += C.data[p] * qdd[C.indices[p]]
        z[j] = s_des + a
        zd[j] = b
        if want_acc:
            zdd[j] = c
        gap[j] = z[j] - w[j]
        gap_rate[j] = b - wdot[j]


@njit(cache=True, error_model="numpy")
def _sum(a):
    t = 0.0
    for x in a.flat:
        t += x
    return t


@njit(cache=True, error_model="numpy")
def output(
    y2, phi, u, w, w_x, w_t, v, acc_ext, i_max, mech, mag, fine, diag, c_hm, c_gmu, rhs_out, out
):
    """The vehicle's outputs at t_k in one call: :func:`rhs` at the force points, then the
    kinematics and air gaps at the FAPs and GMUs (``c_hm``, ``c_gmu``: their rows, CSR).

    ``w``, ``w_x``, ``w_t`` (n_pts,) are the rail's deflection [m], slope and rate at fixed x
    [m/s] at the FAPs, the GMUs and (fine model) the poles, in this order; ``v`` the speed
    [m/s]; the force points are the FAPs (coarse) or the poles.  The current is that of the
    voltages ``u``.  Writes ``rhs_out`` (:class:`RhsOutputs`) and ``out``
    (:class:`PointOutputs`).

    Returns True if the state and every array written is finite (their sum is); False: some
    value is not, or the sum overflowed, and the caller checks the elements.
    """
    ro = RhsOutputs(*rhs_out)
    po = PointOutputs(*out)
    n_hm = phi.shape[0]
    for i in range(w.shape[0]):
        po.wdot[i] = w_t[i] + v * w_x[i]
    f0 = 0 if FineConstants(*fine).pole_start.shape[0] == 0 else 2 * n_hm
    rhs(y2, phi, u, w[f0:], po.wdot[f0:], acc_ext, u, i_max, mech, mag, fine, diag, rhs_out)
    s_des = _mechanics(mech).s_des_m
    h, g = CSRMatrix(*c_hm), CSRMatrix(*c_gmu)
    none = np.empty(0)
    _points(h, y2, ro.qdd, s_des, w, po.wdot, po.z_fap, po.zd_fap, none, po.gap_fap,
            po.gap_rate_fap)  # fmt: skip
    _points(g, y2, ro.qdd, s_des, w[n_hm:], po.wdot[n_hm:], po.z_gmu, po.zd_gmu, po.zdd_gmu,
            po.gap_gmu, po.gap_rate_gmu)  # fmt: skip
    total = _sum(y2) + _sum(phi) + _sum(ro.qdd) + _sum(ro.F) + _sum(ro.s) + _sum(ro.sd)
    total += _sum(ro.cur) + _sum(po.wdot)
    for a in (po.z_fap, po.zd_fap, po.gap_fap, po.gap_rate_fap, po.z_gmu, po.zd_gmu):
        total += _sum(a)
    for a in (po.zdd_gmu, po.gap_gmu, po.gap_rate_gmu):
        total += _sum(a)
    return np.isfinite(total)
