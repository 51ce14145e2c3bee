"""Fine, pole-resolved magnet model: one force at every pole (paper section III, first variant).

The coarse model (:mod:`maglev_vehicle.magnet`) lumps the ``m`` poles of a half magnet into one
two-gap circuit with one force at the FAP.  This model keeps the poles: pole ``k`` of a half
magnet sits at ``x_k = x_FAP + (m − 1 − 2k) p / 2`` (``p`` the pole pitch, front to rear), has
its own air gap ``s_k`` (the rail interpolated at ``x_k``, eq. 2–3, as for the FAP and GMU), its
own gap permeance with fringing, iron core with saturation, and leakage to its neighbours.  The
half magnet's coil — one current through all its poles, alternating polarity ``σ_k = ±1`` — is
the same as in the coarse model, and so is the eddy-current path (a shorted turn linking the coil
flux).  The reluctance network of one half magnet::

        yoke (potential V_y, ideal iron)
     ┌────┴─────┬──────────┬──── … ──┐
   σ_0 n_p i  σ_1 n_p i  σ_2 n_p i          pole coils (n_p turns each) and pole cores,
   ℓ h(Φ_0/a)  …                            iron drop ℓ h(B), B = Φ_k / a
     │          │          │
    V_0 ─P_l─  V_1 ──P_l── V_2 … ─ 2 P_l to 0 at both ends       leakage between pole faces
     │          │          │
    P_0(s_0)   P_1(s_1)   P_2(s_2)                               gaps to the stator (potential 0)

Index-1 DAE (state: the coil flux ``Φ_c = ψ/N``, the coarse model's state).  Given ``Φ_c`` and
the pole gaps, the network is algebraic: the ``m`` pole fluxes, ``V_y`` and the magnetising
current ``i_m`` solve ``m + 2`` equations — the flux balance at every pole face, the yoke's
``Σ Φ_k = 0`` and the coil's flux linkage ``Σ σ_k Φ_k = 2 Φ_c`` (``ψ = n_p Σ σ_k Φ_k``,
``N = 2 n_p``).  The coil is differential, exactly as in the coarse model with ``H = N i_m``::

    dΦ_c/dt = (N u − R N i_m) / (N² + G_e R),      i = (N² i_m + G_e u) / (N² + G_e R).

The algebraic part is solved by Newton's method with backtracking at every evaluation of the
right-hand side, started from the uniform-gap solution.  The start depends on ``(Φ_c, s)`` only,
not on the previous step, so the right-hand side is a function (as RK4 needs) and every mode
and every process computes the same numbers.  Without saturation the network is linear and one
Newton step is exact.

Pole force from the co-energy at constant magnetic potentials: ``F_k = V_k² (−P_k'(s_k)) / 2``
(attractive).  It equals ``∂W/∂s_k`` of the network's stored energy at constant ``Φ_c`` (virtual
work), which the package's tests check.

Calibration: the parameters are the coarse model's (``magnet.*`` of vehicle_node) with one
addition, the pole pitch, and are mapped so that on a uniform gap the fine network *is* the
coarse circuit.  A pole has ``1/m`` of the half magnet's face area ``m/2 · a`` per gap face,
its own fringing edge, an iron core of area ``A_fe/(m/2)`` and length ``l_fe/2`` (a pole pair is
one coarse iron path); the leakage link ``P_l = μ0 ℓ_σ / 2`` gives the coarse leakage
``P_σ = μ0 (m/2) ℓ_σ`` (every pole face leaks ``4 P_l V``; the ends' links to the next half
magnet, whose coil is another, end at the mid potential 0, exact when that neighbour mirrors).
So on a flat rail the force, the current–gap characteristic and the small-signal dynamics are
the coarse model's to round-off, and the per-half-magnet methods inherited from
:class:`~maglev_vehicle.magnet.MagnetModel` (equilibrium, linearisation for the controller
design) are those of the uniform gap.
"""

from __future__ import annotations

from typing import Any, NamedTuple, Sequence

import numpy as np
from numba import njit

from .magnet import _GL_W, _GL_X, MU0, MagnetModel, MagnetParams

__all__ = ["FINE_ROWS", "FineConstants", "FineMagnetModel", "MAGNET_MODELS", "magnet_model"]

#: the scenario's choices (field ``magnet_model``)
MAGNET_MODELS = ("coarse", "fine")
#: Newton's stopping rule: every residual [Wb] below this times (|Φ_c| + 1e-6 Wb)
NEWTON_RTOL = 1e-12
NEWTON_MAX_ITER = 40

FINE_ROWS = (
    "mu0_area",
    "mu0_fringe_pi",
    "pi_reach",
    "mu0_fringe_reach",
    "link_permeance",
    "iron_area_m2",
    "iron_length_m",
    "turns",
)
(
    F_MU0_AREA,
    F_MU0_FRINGE_PI,
    F_PI_REACH,
    F_MU0_FRINGE_REACH,
    F_LINK,
    F_IRON_AREA,
    F_IRON_LENGTH,
    F_TURNS,
) = range(len(FINE_ROWS))


class FineConstants(NamedTuple):
    """Pole-level constants of the fine model for the compiled kernels.

    Attributes
    ----------
    per_magnet : ndarray, shape (8, n_hm), C order; rows (:data:`FINE_ROWS`), per pole of the
        half magnet: μ0 a [H m] (a one pole's face), μ0 w/π [H], π r [m], μ0 w r [H m],
        leakage link P_l [H], iron area [m²], iron length [m], turns n_p [-]
    pole_start : ndarray of int64, shape (n_hm + 1,)
        Poles of half magnet j are ``pole_start[j]:pole_start[j + 1]``; empty: coarse model.
    pole_sign : ndarray, shape (n_poles,)
        Polarity σ_k = ±1 of every pole.
    """

    per_magnet: np.ndarray
    pole_start: np.ndarray
    pole_sign: np.ndarray


def no_fine_constants() -> FineConstants:
    """The empty constants the kernels take for the coarse model."""
    return FineConstants(np.zeros((len(FINE_ROWS), 0)), np.zeros(0, np.int64), np.zeros(0))


@njit(cache=True, error_model="numpy")
def iron_h(b, b_max, c_a, c_b, mu_i1, n1):
    """Iron field strength h(B) [A/m] and dh/dB [A/(m T)] of the FluxTubes B-H law."""
    x = abs(b) / b_max
    xn1 = x**n1
    den = 1.0 + c_b * x + xn1 * x
    num = mu_i1 + c_a * x
    mur = 1.0 + num / den
    dg = (c_a * den - num * (c_b + (n1 + 1.0) * xn1)) / (den * den)
    return b / (MU0 * mur), (mur - x * dg) / (MU0 * mur * mur)


@njit(cache=True, error_model="numpy")
def _solve_small(J, r, dx, n):  # noqa: C901 - compiled loops: a helper call per row costs time
    """Newton step dx = −J⁻¹ r for the leading n×n block, Gaussian elimination with partial
    pivoting (J and r are overwritten).
    """
    for c in range(n):
        p = c
        for i in range(c + 1, n):
            if abs(J[i, c]) > abs(J[p, c]):
                p = i
        if p != c:
            for k in range(n):
                J[c, k], J[p, k] = J[p, k], J[c, k]
            r[c], r[p] = r[p], r[c]
        piv = J[c, c]
        for i in range(c + 1, n):
            f = J[i, c] / piv
            if f != 0.0:
                for k in range(c, n):
                    J[i, k] -= f * J[c, k]
                r[i] -= f * r[c]
    for i in range(n - 1, -1, -1):
        a = r[i]
        for k in range(i + 1, n):
            a += J[i, k] * dx[k]  # dx[k] = −y[k] of J y = r
        dx[i] = -a / J[i, i]


@njit(cache=True, error_model="numpy")
def _network(x, m, phi_c, P, sg, pl, a_fe, ell, n_p, sat, bh, V, r, J, want_j):  # noqa: C901 - one compiled pass over the poles
    """Residuals r (m + 2) of the pole network at x = [Φ_0..Φ_{m−1}, V_y, i_m], the face
    potentials V (m) and, if ``want_j``, the Jacobian J; returns max |r| [Wb] (inf when a
    residual is not finite: ``max`` would drop a NaN).
    """
    e = np.empty(m)
    for k in range(m):
        h, dh = 0.0, 0.0
        if sat:
            h, dh = iron_h(x[k] / a_fe, bh[0], bh[1], bh[2], bh[3], bh[4])
        V[k] = x[m] + sg[k] * n_p * x[m + 1] - ell * h
        e[k] = -ell * dh / a_fe
    worst = 0.0
    ysum = 0.0
    lsum = -2.0 * phi_c
    for k in range(m):
        nb = (1 if k > 0 else 0) + (1 if k < m - 1 else 0)
        g = P[k] + pl * (2.0 if nb == 2 else 3.0)
        rk = x[k] - g * V[k]
        if k > 0:
            rk += pl * V[k - 1]
        if k < m - 1:
            rk += pl * V[k + 1]
        r[k] = rk
        worst = max(worst, abs(rk))
        ysum += x[k]
        lsum += sg[k] * x[k]
        if want_j:
            for c in range(m + 2):
                J[k, c] = 0.0
            J[k, k] = 1.0 - g * e[k]
            nsig = 0.0
            if k > 0:
                J[k, k - 1] = pl * e[k - 1]
                nsig += sg[k - 1]
            if k < m - 1:
                J[k, k + 1] = pl * e[k + 1]
                nsig += sg[k + 1]
            J[k, m] = -g + pl * nb
            J[k, m + 1] = n_p * (-g * sg[k] + pl * nsig)
    r[m] = ysum
    r[m + 1] = lsum
    if want_j:
        for c in range(m):
            J[m, c] = 1.0
            J[m + 1, c] = sg[c]
        J[m, m] = J[m, m + 1] = J[m + 1, m] = J[m + 1, m + 1] = 0.0
    worst = max(worst, abs(ysum), abs(lsum))
    return worst if np.isfinite(worst + ysum + lsum) and np.isfinite(np.sum(r[:m])) else np.inf


@njit(cache=True, error_model="numpy")
def _half_magnet(phi_c, P, m, pm, j, sg, sat, bh, x, xp, dx, V, r, J):
    """Newton solve of one half magnet's network with gap permeances ``P`` (m,) [H]; ``x`` holds
    the solution and ``V`` the face potentials on return.  Returns the iterations, −1 if not
    converged.
    """
    pl, a_fe, ell, n_p = pm[F_LINK, j], pm[F_IRON_AREA, j], pm[F_IRON_LENGTH, j], pm[F_TURNS, j]
    pmean = 0.0
    for k in range(m):
        pmean += P[k]
    pmean /= m
    # start: the uniform-gap solution at the mean permeance
    b = 2.0 * phi_c / (m * a_fe)
    h = iron_h(b, bh[0], bh[1], bh[2], bh[3], bh[4])[0] if sat else 0.0
    v = (2.0 * phi_c / m) / (pmean + 4.0 * pl)
    for k in range(m):
        x[k] = sg[k] * 2.0 * phi_c / m
    x[m] = 0.0
    x[m + 1] = (v + ell * h) / n_p
    tol = NEWTON_RTOL * (abs(phi_c) + 1e-6)
    n = m + 2
    best = np.inf
    t = 1.0
    for it in range(NEWTON_MAX_ITER + 1):
        nr = _network(x, m, phi_c, P, sg, pl, a_fe, ell, n_p, sat, bh, V, r, J, True)
        if not np.isfinite(np.sum(x[:n])):
            # a singular Newton step (kernels divide without a zero check) or a non-finite
            # input: not converged, whatever the residual's max() made of the NaNs
            return -1
        if nr <= tol:
            return it
        if it > 0 and nr >= best and t > 1e-3:  # backtrack along the last Newton step
            t *= 0.5
            for k in range(n):
                x[k] = xp[k] + t * dx[k]
            continue
        best = nr
        for k in range(n):
            xp[k] = x[k]
        _solve_small(J, r, dx, n)
        t = 1.0
        for k in range(n):
            x[k] = xp[k] + dx[k]
    return -1


@njit(cache=True, error_model="numpy")
def pole_network(phi, s, fine, s_lo, s_hi, sat, bh, F, flux, V, i_m, iters):
    """Solve every half magnet's pole network; write the pole forces ``F`` [N], pole fluxes
    ``flux`` [Wb] and face potentials ``V`` [A] (n_poles,), the magnetising currents ``i_m`` [A]
    and Newton iterations ``iters`` (−1: not converged) (n_hm,).

    phi : (n_hm,) coil fluxes Φ_c [Wb]; s : (n_poles,) pole gaps [m], clipped to [s_lo, s_hi];
    fine : :class:`FineConstants`; sat : iron saturation on; bh : (5,) B-H law constants
    (B_μmax, c_a, c_b, μ_i − 1, n − 1).
    """
    pm, start, sign = fine.per_magnet, fine.pole_start, fine.pole_sign
    n_hm = start.shape[0] - 1
    mmax = 0
    for j in range(n_hm):
        mmax = max(mmax, start[j + 1] - start[j])
    x, xp, dx, r = np.empty(mmax + 2), np.empty(mmax + 2), np.empty(mmax + 2), np.empty(mmax + 2)
    J = np.empty((mmax + 2, mmax + 2))
    P, dP, Vj = np.empty(mmax), np.empty(mmax), np.empty(mmax)
    for j in range(n_hm):
        a0, m = start[j], start[j + 1] - start[j]
        mu0a, fpi, pir, fwr = (
            pm[F_MU0_AREA, j],
            pm[F_MU0_FRINGE_PI, j],
            pm[F_PI_REACH, j],
            pm[F_MU0_FRINGE_REACH, j],
        )
        for k in range(m):
            sc = min(max(s[a0 + k], s_lo), s_hi)
            P[k] = mu0a / sc + fpi * np.log1p(pir / sc)
            dP[k] = -mu0a / (sc * sc) - fwr / (sc * (sc + pir))
        sg = sign[a0 : a0 + m]
        iters[j] = _half_magnet(phi[j], P, m, pm, j, sg, sat, bh, x, xp, dx, Vj, r, J)
        for k in range(m):
            F[a0 + k] = 0.5 * Vj[k] * Vj[k] * (-dP[k])
            flux[a0 + k] = x[k]
            V[a0 + k] = Vj[k]
        i_m[j] = x[m + 1]


def magnet_model(name: str, params: MagnetParams, kinds: Sequence[str]) -> MagnetModel:
    """The magnet model ``name`` (one of :data:`MAGNET_MODELS`) of the half magnets ``kinds``."""
    if name not in MAGNET_MODELS:
        raise ValueError(f"magnet_model = {name!r}; allowed: {list(MAGNET_MODELS)}")
    return FineMagnetModel(params, kinds) if name == "fine" else MagnetModel(params, kinds)


class FineMagnetModel(MagnetModel):
    """Pole-resolved magnet model of ``n`` half magnets (see the module docstring).

    The per-half-magnet methods of :class:`MagnetModel` (``equilibrium``, ``linearize``,
    ``force(state, s)`` …) are the uniform-gap values, which this model equals; the ``*_poles``
    methods take one gap per pole, shape (n_poles,), ordered by half magnet and front to rear.
    """

    model = "fine"

    def __init__(self, params: MagnetParams, kinds: Sequence[str]):
        super().__init__(params, kinds)
        kps = [params.kind(k) for k in self.kinds]
        poles = np.array([kp.poles for kp in kps], dtype=np.int64)
        self.poles_per_half_magnet = poles
        self.pole_start = np.concatenate(([0], np.cumsum(poles))).astype(np.int64)
        self.n_poles = int(self.pole_start[-1])
        #: half magnet of every pole, (n_poles,)
        self.pole_owner = np.repeat(np.arange(self.n), poles)
        offsets, signs = [], []
        for kp in kps:
            k = np.arange(kp.poles)
            offsets.append(0.5 * (kp.poles - 1 - 2 * k) * kp.pole_pitch_m)
            signs.append(np.where(k % 2 == 0, 1.0, -1.0))
        #: x of every pole relative to its half magnet's FAP [m], front to rear, (n_poles,)
        self.pole_offset_m = np.concatenate(offsets)
        self.pole_sign = np.concatenate(signs)
        p = params
        col = np.array
        self._pole_rows = np.vstack(
            [
                col([MU0 * kp.pole_area_m2 for kp in kps]),
                col([MU0 * kp.fringe_edge_length_m * p.fringing / np.pi for kp in kps]),
                col([np.pi * kp.fringe_reach_m for kp in kps]),
                col(
                    [MU0 * kp.fringe_edge_length_m * p.fringing * kp.fringe_reach_m for kp in kps]
                ),
                col([0.5 * MU0 * kp.leakage_length_m * p.leakage for kp in kps]),
                col([kp.iron_area_ratio * kp.pole_area_m2 for kp in kps]),
                col([0.5 * kp.iron_path_length_m for kp in kps]),
                col([float(kp.turns_per_pole) for kp in kps]),
            ]
        )

    def fine_constants(self) -> FineConstants:
        """The pole-level constants for the compiled kernels (:class:`FineConstants`)."""
        return FineConstants(
            np.ascontiguousarray(self._pole_rows, dtype=float),
            self.pole_start.copy(),
            self.pole_sign.copy(),
        )

    def _bh(self) -> np.ndarray:
        p = self.params
        return np.array([p.b_mu_max_t, p.c_a, p.c_b, p.mu_i - 1.0, p.n_exp - 1.0])

    def uniform_gaps(self, s: Any) -> np.ndarray:
        """Per-half-magnet gaps ``s`` (n,) [m] as pole gaps (n_poles,)."""
        return self._vec(s)[self.pole_owner]

    def pole_solution(self, state: Any, s_pole: Any) -> dict[str, np.ndarray]:
        """The pole network at coil fluxes ``state`` (n,) [Wb] and pole gaps ``s_pole`` (n_poles,)
        [m]: ``'force_n'``, ``'flux_wb'`` (pole core fluxes), ``'potential_a'`` (face potentials)
        (n_poles,), ``'magnetising_current_a'``, ``'iterations'`` (n,).

        Raises RuntimeError if Newton's method does not converge for some half magnet.
        """
        phi = self._vec(state)
        s = np.broadcast_to(np.asarray(s_pole, dtype=float), (self.n_poles,)).copy()
        out = {k: np.empty(self.n_poles) for k in ("force_n", "flux_wb", "potential_a")}
        i_m, iters = np.empty(self.n), np.empty(self.n, dtype=np.int64)
        p = self.params
        pole_network(
            phi,
            s,
            self.fine_constants(),
            float(p.gap_clip_min_m),
            float(p.gap_clip_max_m),
            bool(p.saturation),
            self._bh(),
            out["force_n"],
            out["flux_wb"],
            out["potential_a"],
            i_m,
            iters,
        )
        if np.any(iters < 0):
            j = int(np.flatnonzero(iters < 0)[0])
            raise RuntimeError(
                f"fine magnet model: pole network of half magnet {j} did not converge"
            )
        out["magnetising_current_a"] = i_m
        out["iterations"] = iters
        return out

    def force_poles(self, state: Any, s_pole: Any) -> np.ndarray:
        """Attractive force of every pole [N], (n_poles,)."""
        return self.pole_solution(state, s_pole)["force_n"]

    def force_per_half_magnet(self, state: Any, s_pole: Any) -> np.ndarray:
        """Sum of each half magnet's pole forces [N], (n,)."""
        return np.add.reduceat(self.force_poles(state, s_pole), self.pole_start[:-1])

    def rhs_poles(self, state: Any, u: Any, s_pole: Any) -> np.ndarray:
        """``dΦ_c/dt = (N u − R N i_m)/(N² + G_e R)`` [Wb/s], (n,); ``u`` clipped to ±u_max."""
        i_m = self.pole_solution(state, s_pole)["magnetising_current_a"]
        return (self.turns * self._clip_u(u) - self.resistance_ohm * self.turns * i_m) / self._den

    def current_poles(self, state: Any, s_pole: Any, u: Any = None) -> np.ndarray:
        """Coil current [A], (n,): ``i_m`` if ``u`` is None or without eddy currents, else
        ``(N² i_m + G_e u)/(N² + G_e R)``.
        """
        i_m = self.pole_solution(state, s_pole)["magnetising_current_a"]
        if u is None or not self.params.eddy_currents:
            return i_m
        return (self.turns**2 * i_m + self.eddy_conductance_s * self._clip_u(u)) / self._den

    def stored_energy_poles(self, state: Any, s_pole: Any) -> np.ndarray:
        """Magnetic energy of each half magnet's network [J], (n,): gaps ``Σ P_k V_k²/2``,
        leakage links ``Σ P_l ΔV²/2`` (end links 2 P_l to potential 0) and iron
        ``Σ a ℓ ∫_0^B h db``.
        """
        sol = self.pole_solution(state, s_pole)
        V, flux = sol["potential_a"], sol["flux_wb"]
        s = np.clip(
            np.broadcast_to(np.asarray(s_pole, float), (self.n_poles,)),
            self.params.gap_clip_min_m,
            self.params.gap_clip_max_m,
        )
        rows = self._pole_rows[:, self.pole_owner]
        P = rows[F_MU0_AREA] / s + rows[F_MU0_FRINGE_PI] * np.log1p(rows[F_PI_REACH] / s)
        W = 0.5 * P * V**2
        pl = rows[F_LINK]
        last = np.zeros(self.n_poles, bool)
        last[self.pole_start[1:] - 1] = True
        first = np.zeros(self.n_poles, bool)
        first[self.pole_start[:-1]] = True
        link = np.zeros(self.n_poles)
        link[:-1] = np.where(last[:-1], 0.0, 0.5 * pl[:-1] * (V[:-1] - V[1:]) ** 2)
        W = W + link + np.where(first | last, pl * V**2, 0.0)
        if self.params.saturation:
            b = flux / rows[F_IRON_AREA]
            h, _ = self.h_iron(b[:, None] * _GL_X[None, :])
            W = W + rows[F_IRON_AREA] * rows[F_IRON_LENGTH] * b * (h @ _GL_W)
        return np.add.reduceat(W, self.pole_start[:-1])
