"""Numpy formulations of the vehicle's compiled kernels (``kernels.py``): the oracles of the tests.

The package integrates mechanics + magnets with compiled loops only.  Here the same equations
are written with numpy arrays: the magnet model fused in one pass (:func:`evaluate`), the
chopper's current limit (:func:`chopper`), and a :class:`NumpyVehicle` whose right-hand side,
RK4 step and outputs are numpy, so that a test can run it next to :class:`VehicleSubsystem` and
compare.
"""

from __future__ import annotations

import numpy as np

from maglev_vehicle import kernels
from maglev_vehicle.magnet import MU0, MagnetModel
from maglev_vehicle.subsystem import VehicleSubsystem


def evaluate(
    mag: MagnetModel,
    phi: np.ndarray,
    s: np.ndarray,
    u: np.ndarray,
    i_max: float | None = None,
    u_current: np.ndarray | None = None,
):
    """Force, flux rate and (optionally) the coil current at one state, in one pass.

    Parameters
    ----------
    phi : (n,) core flux [Wb];  s : (n,) air gap [m] (clipped);  u : (n,) voltage asked for [V]
    i_max : chopper current limit [A], or None.  Where the static current ``H/N`` is at 0 or at
        ``i_max`` the chopper applies at most the voltage that holds it (``R i``).
    u_current : (n,) voltage [V] of the eddy-current term of the returned current, or None

    Returns
    -------
    F : (n,) force [N];  phid : (n,) dΦ/dt [Wb/s];  i : (n,) current [A] or None
    """
    c = mag.kernel_constants()
    row = c.row
    phi = np.asarray(phi, dtype=float)
    sc = np.minimum(np.maximum(s, c.gap_min_m), c.gap_max_m)
    mu0A, pir = row("mu0_area"), row("pi_reach")
    ppar = 0.5 * (mu0A / sc + row("mu0_fringe_pi") * np.log1p(pir / sc)) + row("leakage_h")
    dp = 0.5 * (-mu0A / sc**2 - row("mu0_fringe_reach") / (sc * (sc + pir)))
    F = -(phi**2) * dp / (2.0 * ppar**2)
    H = phi / ppar
    if c.saturation:
        b = phi / row("iron_area_m2")
        x = np.abs(b) / c.b_mu_max_t
        den = 1.0 + c.c_b * x + x**c.n_exp_minus_1 * x
        mur = 1.0 + (c.mu_i_minus_1 + c.c_a * x) / den
        H = H + row("iron_length_m") * (b / (MU0 * mur))
    N, R, D, umax = row("turns"), row("resistance_ohm"), row("den"), row("u_max_v")
    if i_max is not None:
        i_s = H / N
        hold = R * np.minimum(np.maximum(i_s, 0.0), i_max)
        u = np.where(i_s <= 0.0, np.maximum(u, hold), u)
        u = np.where(i_s >= i_max, np.minimum(u, hold), u)
    phid = (N * np.clip(u, -umax, umax) - R * H) / D
    i = None
    if u_current is not None:
        ucc = np.clip(u_current, -umax, umax)
        i = (N * H + row("eddy_conductance_s") * ucc) / D if c.eddy else H / N
    return F, phid, i


def chopper(
    mag: MagnetModel, i_max: float, phi: np.ndarray, s: np.ndarray, u: np.ndarray
) -> np.ndarray:
    """Voltage [V] the chopper applies: ``u`` except where the static current is at a limit (0 or
    i_max [A]), from the public :meth:`MagnetModel.current`.
    """
    i = mag.current(phi, s)
    hold = mag.resistance_ohm * np.clip(i, 0.0, i_max)
    u = np.where(i <= 0.0, np.maximum(u, hold), u)
    return np.where(i >= i_max, np.minimum(u, hold), u)


class NumpyVehicle(VehicleSubsystem):
    """:class:`VehicleSubsystem` with its kernel call sites (right-hand side, RK4, outputs) in
    numpy.
    """

    def _rhs(self, t, q, qd, phi, u, w_fap, wdot_fap, u_current=None):
        mech = self.mech
        s = self.s_des + mech.C_fap @ q - w_fap
        sd = mech.C_fap @ qd - wdot_fap
        F, phid, i = evaluate(self.mag, phi, s, u, self.i_max, u_current)
        qdd = mech.accelerations(q, qd, F)
        acc = self._acc_ext(t)
        if acc.size:
            qdd = qdd + acc
        return qdd, phid, F, s, sd, i

    def _outputs_at(self, t, w, w_x, w_t):
        """``kernels.output`` in numpy: the right-hand side at the FAPs, the FAPs' and GMUs'
        kinematics and gaps as matrix products (coarse model).
        """
        mech, n_hm = self.mech, self.mech.n_hm
        wdot = w_t + self.v * w_x
        fap, gmu = slice(0, n_hm), slice(n_hm, 2 * n_hm)
        rhs_out = self._rhs(
            t, self.q, self.qd, self.phi, self.u_prev, w[fap], wdot[fap], u_current=self.u_prev
        )
        z_fap, zd_fap = self.s_des + mech.C_fap @ self.q, mech.C_fap @ self.qd
        z_gmu, zd_gmu = self.s_des + mech.C_gmu @ self.q, mech.C_gmu @ self.qd
        points = kernels.PointOutputs(
            wdot,
            z_fap,
            zd_fap,
            z_fap - w[fap],
            zd_fap - wdot[fap],
            z_gmu,
            zd_gmu,
            mech.C_gmu @ rhs_out[0],
            z_gmu - w[gmu],
            zd_gmu - wdot[gmu],
        )
        return np.concatenate((self.q, self.qd)), None, rhs_out, points

    def _stacked(self, t, y, u, w_fap, wdot_fap):
        """d/dt of the stacked state ``y = [q, q̇, Φ]``."""
        n = self.mech.n_dof
        qdd, phid, *_ = self._rhs(t, y[:n], y[n : 2 * n], y[2 * n :], u, w_fap, wdot_fap)
        return np.concatenate((y[n : 2 * n], qdd, phid))

    def _rk4(self, y, u, w0, wdot, t0, dt):
        f = self._stacked
        for j in range(self.substeps):
            ta = t0 + j * dt
            # rail extrapolated linearly from t_k: the coupling's only approximation here
            wa = w0 + wdot * (ta - t0)
            wm = wa + wdot * (0.5 * dt)
            wb = wa + wdot * dt
            k1 = f(ta, y, u, wa, wdot)
            k2 = f(ta + 0.5 * dt, y + 0.5 * dt * k1, u, wm, wdot)
            k3 = f(ta + 0.5 * dt, y + 0.5 * dt * k2, u, wm, wdot)
            k4 = f(ta + dt, y + dt * k3, u, wb, wdot)
            y = y + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        return y
