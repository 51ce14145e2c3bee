"""Compiled (numba) right-hand side and RK4 step of vehicle mechanics + magnets.

The same equations as :meth:`MagnetModel.evaluate` and
:meth:`VehicleMechanics.accelerations`, written as loops so that one vehicle step is one call
instead of ~150 small numpy operations, with the sparse mechanics matrices in CSR form (measured for 76 DOF and
48 half magnets: RK4 step 265 us with numpy, see bench/README.md for the compiled figure).  :class:`MagnetKernelData` gathers the per-half-magnet constants once; the
numpy path stays the reference (``VehicleSubsystem(compiled=False)``) and the tests compare the
two.

Equations (per half magnet j, paper Sec. 2.2 / docs of ``magnet.py``):

    s_c   = clip(s, s_lo, s_hi)
    P_par = (mu0 A / s_c + mu0 w/pi ln(1 + pi r / s_c)) / 2 + P_sigma
    F     = -Phi^2 P_par' / (2 P_par^2)
    H     = Phi / P_par + l_fe B / (mu0 mu_r(B)),       B = Phi / A_fe   (saturation on)
    u_c   = chopper(u) clipped to +-u_max
    dPhi  = (N u_c - R H) / (N^2 + G_e R)
    q''   = M^-1 (C_fap' (F0 - F) - D q' - K q) + f_ext
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from .magnet import MU0

#: rows of :attr:`MagnetKernelData.per_magnet`
_ROWS = ("mu0A", "mu0w_pi", "pir", "mu0wr", "leak", "iron_area", "iron_len", "turns", "R", "den",
         "Ge", "umax")


@dataclass
class MagnetKernelData:
    """Constants of the compiled magnet model.

    per_magnet : (12, n) rows as in ``_ROWS``
    scalars : (7,) s_lo, s_hi, b_max, c_a, c_b, mu_i - 1, n_exp - 1
    saturation, eddy : model switches
    """

    per_magnet: np.ndarray
    scalars: np.ndarray
    saturation: bool
    eddy: bool

    @classmethod
    def from_model(cls, mag) -> "MagnetKernelData":
        c = mag._hot
        rows = [c["mu0A"], c["mu0w_pi"], c["pir"], c["mu0wr"], mag.leakage_permeance_h, mag.iron_area_m2,
                mag.iron_path_length_m, mag.turns, mag.resistance_ohm, mag._den, mag.eddy_conductance_s,
                mag.u_max_v]
        per = np.ascontiguousarray(np.vstack([np.broadcast_to(np.asarray(r, float), (mag.n,)) for r in rows]))
        sc = np.array([c["s_lo"], c["s_hi"], c["b_max"], c["c_a"], c["c_b"], c["mu_i1"], c["n1"]], float)
        return cls(per, sc, bool(c["saturation"]), bool(c["eddy"]))


@njit(cache=True)
def magnets(phi, s, u, i_max, pm, sc, saturation, eddy, u_current, F, phid, cur):
    """Force ``F``, flux rate ``phid`` and (if ``u_current`` has n entries) current ``cur``.

    ``i_max`` < 0 means no chopper current limit.  Outputs are written into F, phid, cur (n,).
    """
    n = phi.shape[0]
    want_i = u_current.shape[0] == n
    s_lo, s_hi, b_max, c_a, c_b, mu_i1, n1 = sc[0], sc[1], sc[2], sc[3], sc[4], sc[5], sc[6]
    for j in range(n):
        x_s = min(max(s[j], s_lo), s_hi)
        ppar = 0.5 * (pm[0, j] / x_s + pm[1, j] * np.log1p(pm[2, j] / x_s)) + pm[4, j]
        dp = 0.5 * (-pm[0, j] / x_s ** 2 - pm[3, j] / (x_s * (x_s + pm[2, j])))
        ph = phi[j]
        F[j] = -ph * ph * dp / (2.0 * ppar * ppar)
        H = ph / ppar
        if saturation:
            b = ph / pm[5, j]
            x = abs(b) / b_max
            den = 1.0 + c_b * x + x ** n1 * x
            mur = 1.0 + (mu_i1 + c_a * x) / den
            H = H + pm[6, j] * (b / (MU0 * mur))
        uj = u[j]
        if i_max >= 0.0:
            i_s = H / pm[7, j]
            hold = pm[8, j] * min(max(i_s, 0.0), i_max)
            if i_s <= 0.0:
                uj = max(uj, hold)
            if i_s >= i_max:
                uj = min(uj, hold)
        uc = min(max(uj, -pm[11, j]), pm[11, j])
        phid[j] = (pm[7, j] * uc - pm[8, j] * H) / pm[9, j]
        if want_i:
            if eddy:
                ucc = min(max(u_current[j], -pm[11, j]), pm[11, j])
                cur[j] = (pm[7, j] * H + pm[10, j] * ucc) / pm[9, j]
            else:
                cur[j] = H / pm[7, j]


@dataclass
class MechanicsKernelData:
    """Sparse (CSR) matrices of the mechanics: each is (indptr, indices, data).

    C : C_fap (n_hm, n);  B : M^-1 C_fap' (n, n_hm);  KD : M^-1 [K | D] (n, 2 n) acting on [q; q'].
    The matrices are sparse (a FAP sees the 2-3 DOFs of its magnet body), so the loops touch only
    the nonzeros.
    """

    C: tuple
    B: tuple
    KD: tuple
    F0: np.ndarray

    @staticmethod
    def _csr(A: np.ndarray) -> tuple:
        import scipy.sparse as sp
        m = sp.csr_matrix(np.asarray(A, float))
        return (m.indptr.astype(np.int64), m.indices.astype(np.int64), m.data.astype(float))

    @classmethod
    def from_mechanics(cls, mech) -> "MechanicsKernelData":
        return cls(cls._csr(mech.C_fap), cls._csr(mech._B), cls._csr(np.hstack([mech._A_K, mech._A_D])),
                   np.ascontiguousarray(mech.F0, dtype=float))

    def args(self) -> tuple:
        return (*self.C, *self.B, *self.KD, self.F0)


@njit(cache=True)
def rhs(y2, phi, u, w_fap, wdot_fap, s_des, C_p, C_i, C_x, B_p, B_i, B_x, KD_p, KD_i, KD_x, F0, acc_ext,
        i_max, pm, sc, saturation, eddy, u_current, qdd, phid, F, s, sd, cur):
    """Vehicle + magnet right-hand side for y2 = [q; q'] (2 n,); writes q'', Phi', F, s, s', i."""
    n_hm = C_p.shape[0] - 1
    n = y2.shape[0] // 2
    for j in range(n_hm):
        a = 0.0
        b = 0.0
        for p in range(C_p[j], C_p[j + 1]):
            a += C_x[p] * y2[C_i[p]]
            b += C_x[p] * y2[n + C_i[p]]
        s[j] = s_des + a - w_fap[j]
        sd[j] = b - wdot_fap[j]
    magnets(phi, s, u, i_max, pm, sc, saturation, eddy, u_current, F, phid, cur)
    have_ext = acc_ext.shape[0] == n
    for i in range(n):
        a = 0.0
        for p in range(B_p[i], B_p[i + 1]):
            a += B_x[p] * (F0[B_i[p]] - F[B_i[p]])
        for p in range(KD_p[i], KD_p[i + 1]):
            a -= KD_x[p] * y2[KD_i[p]]
        if have_ext:
            a += acc_ext[i]
        qdd[i] = a


@njit(cache=True)
def rk4(y, u, w0, wdot, dt, substeps, s_des, C_p, C_i, C_x, B_p, B_i, B_x, KD_p, KD_i, KD_x, F0, acc_ext, i_max,
        pm, sc, saturation, eddy):
    """``substeps`` RK4 steps of the stacked state y = [q, q', Phi] (returns the new y).

    The rail at the FAPs moves linearly from ``w0`` with rate ``wdot`` (the coupling's
    extrapolation).  ``acc_ext`` is (3 * substeps, n) external accelerations at the stage times
    (t, t + dt/2, t + dt of each substep), or (0, 0) for none.
    """
    n_hm = C_p.shape[0] - 1
    n = B_p.shape[0] - 1
    m = y.shape[0]
    none = np.empty(0)
    have_ext = acc_ext.shape[0] > 0
    qdd = np.empty(n)
    phid = np.empty(n_hm)
    F = np.empty(n_hm)
    s = np.empty(n_hm)
    sd = np.empty(n_hm)
    w = np.empty(n_hm)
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
            # the rail of the stage: w0 + wdot (stage time - t_k), formed as in the numpy path
            for i in range(n_hm):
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
            rhs(ys[:2 * n], ys[2 * n:], u, w, wdot, s_des, C_p, C_i, C_x, B_p, B_i, B_x, KD_p, KD_i, KD_x, F0,
                ext, i_max, pm, sc, saturation, eddy, none, qdd, phid, F, s, sd, none)
            for i in range(n):
                ks[st, i] = ys[n + i]
                ks[st, n + i] = qdd[i]
            for i in range(n_hm):
                ks[st, 2 * n + i] = phid[i]
        h6 = dt / 6.0
        for i in range(m):
            y[i] = y[i] + h6 * (ks[0, i] + 2.0 * ks[1, i] + 2.0 * ks[2, i] + ks[3, i])
    return y
