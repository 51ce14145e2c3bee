"""Coarse physical magnet model: one ODE per half magnet, vectorised over all half magnets.

Paper, section IV: the coarse variant of the magnet model of ref. [12] — one concentrated force and
one ODE per half magnet, with magnetic reluctances, fringing and leakage flux, saturation and eddy
currents.  Here it is a lumped reluctance network per half magnet (the equivalent two-gap circuit,
see :mod:`maglev_vehicle.magnet_params` for how poles, turns and both vehicle sides are lumped)::

        N i  ──[ R_fe(Φ) ]──[ G_e dΦ/dt ]──┬──────────────┬──
       (coil)   iron, saturating   eddy     │ P_σ leakage  │ P_g/2: two gaps in series,
                                            │              │ P_g = μ0 A/s + fringing edges
        ────────────────────────────────────┴──────────────┴──

State: the core flux ``Φ`` [Wb] that the coil links (flux linkage ``ψ = N Φ``).  With the flux as
state every relation is explicit — the B-H law is evaluated as μ_r(B), so the static MMF
``H(Φ, s) = l_fe h_fe(Φ/A_fe) + Φ/P_par(s)`` needs no iteration, and the two circuit equations

    u = R i + N dΦ/dt                       (electric)
    N i = H(Φ, s) + G_e dΦ/dt               (magnetic, eddy current as a shorted turn)

give ``dΦ/dt = (N u − R H) / (N² + G_e R)`` and ``i = (N H + G_e u) / (N² + G_e R)``.  Only the
inverse map current → flux (used for calibration against currents and in tests) needs a vectorised,
safeguarded Newton iteration (:meth:`MagnetModel.flux_from_current`).

Force from the magnetic energy at constant flux, ``W(Φ, s) = W_fe(Φ) + Φ²/(2 P_par(s))``:
``F = ∂W/∂s|_Φ = Φ² (−P_par') / (2 P_par²) ≥ 0`` (attractive).  Ideal gap:
``F = Φ²/(μ0 A) = μ0 N² A i² / (4 s²)``.

Gap clipping: ``s`` is clipped to ``[gap_clip_min_m, gap_clip_max_m]`` (default 1–40 mm) so that
everything stays finite at contact or far away; derivatives with respect to ``s`` are 0 outside.
Voltages are clipped to ``±u_max_v`` (the chopper cannot deliver more).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, NamedTuple, Sequence

import numpy as np
from scipy.constants import mu_0 as MU0

from .magnet_params import KINDS, MagnetKindParams, MagnetParams

__all__ = [
    "MAGNET_ROWS",
    "MagnetConstants",
    "MagnetModel",
    "MagnetParams",
    "MagnetKindParams",
    "design_summary",
]

# Gauss-Legendre nodes on [0, 1] for the iron energy ∫ h(b) db (smooth integrand: 24 nodes ~ 1e-13)
_GL_X, _GL_W = np.polynomial.legendre.leggauss(24)
_GL_X = 0.5 * (_GL_X + 1.0)
_GL_W = 0.5 * _GL_W


#: rows of :attr:`MagnetConstants.per_magnet`, in order (see there for meaning and units)
MAGNET_ROWS = (
    "mu0_area",
    "mu0_fringe_pi",
    "pi_reach",
    "mu0_fringe_reach",
    "leakage_h",
    "iron_area_m2",
    "iron_length_m",
    "turns",
    "resistance_ohm",
    "den",
    "eddy_conductance_s",
    "u_max_v",
)
(
    ROW_MU0_AREA,
    ROW_MU0_FRINGE_PI,
    ROW_PI_REACH,
    ROW_MU0_FRINGE_REACH,
    ROW_LEAKAGE,
    ROW_IRON_AREA,
    ROW_IRON_LENGTH,
    ROW_TURNS,
    ROW_R,
    ROW_DEN,
    ROW_EDDY_G,
    ROW_U_MAX,
) = range(len(MAGNET_ROWS))


class MagnetConstants(NamedTuple):
    """Constants of the magnet model as the compiled vehicle step reads them (``kernels.py``).

    Made by :meth:`MagnetModel.kernel_constants`.  Each product is the left part of an
    expression of :meth:`MagnetModel._permeance` / :meth:`MagnetModel._mmf` as Python evaluates
    it left to right (``MU0 * A / s`` is ``(MU0 * A) / s``), so the compiled loop forms the same
    numbers as the public methods.  The per-half-magnet values are the rows of one array, indexed
    by the ``ROW_*`` constants of this module, because numba's dispatcher types every array
    argument on every call (about 70 ns each, measured): one block instead of twelve arrays.

    Attributes
    ----------
    per_magnet : ndarray, shape (12, n), C order; rows (:data:`MAGNET_ROWS`):

        ==========================  ======================================================
        ``ROW_MU0_AREA``            μ0 A [H m], A the area of one of the two gap faces in series
        ``ROW_MU0_FRINGE_PI``       μ0 w / π [H], w the fringing edge length of a gap face
        ``ROW_PI_REACH``            π r [m], r the fringing reach
        ``ROW_MU0_FRINGE_REACH``    μ0 w r [H m]
        ``ROW_LEAKAGE``             leakage permeance P_σ [H]
        ``ROW_IRON_AREA``           iron cross-section A_fe [m^2]
        ``ROW_IRON_LENGTH``         iron path length l_fe [m]
        ``ROW_TURNS``               N [-]
        ``ROW_R``                   coil resistance R [Ohm]
        ``ROW_DEN``                 N² + G_e R [-], denominator of dΦ/dt and of the current
        ``ROW_EDDY_G``              eddy conductance G_e [S]
        ``ROW_U_MAX``               voltage bound [V]
        ==========================  ======================================================

    gap_min_m, gap_max_m : float
        Gap clipping window [m].
    b_mu_max_t : float
        Flux density of maximal permeability of the B-H law [T].
    c_a, c_b : float
        B-H law coefficients [-].
    mu_i_minus_1 : float
        μ_i − 1 [-].
    n_exp_minus_1 : float
        n − 1 [-], n the B-H law exponent.
    saturation, eddy : bool
        Effect switches: iron saturation, eddy currents.
    """

    per_magnet: np.ndarray
    gap_min_m: float
    gap_max_m: float
    b_mu_max_t: float
    c_a: float
    c_b: float
    mu_i_minus_1: float
    n_exp_minus_1: float
    saturation: bool
    eddy: bool

    def row(self, name: str) -> np.ndarray:
        """The per-half-magnet values named ``name`` (one of :data:`MAGNET_ROWS`), shape (n,)."""
        return self.per_magnet[MAGNET_ROWS.index(name)]


class MagnetModel:
    """Vectorised coarse magnet model of ``n`` half magnets.

    Parameters
    ----------
    params : MagnetParams
        Parameters of all kinds and the effect switches.
    kinds : list of str
        Kind of each half magnet (``'standard'`` or ``'bow'``), front to rear, length ``n``.

    Notes
    -----
    All per-half-magnet inputs ``state, u, s, s_dot`` are arrays of shape ``(n,)`` (scalars
    broadcast); outputs are ``(n,)`` arrays.  The state is the core flux ``Φ`` [Wb].
    """

    #: the scenario's name of this model (field ``magnet_model``)
    model = "coarse"

    def __init__(self, params: MagnetParams, kinds: Sequence[str]):
        kinds = list(kinds)
        if not kinds:
            raise ValueError("magnet kinds: need at least one half magnet")
        for k in kinds:
            if k not in KINDS:
                raise ValueError(f"magnet kind = {k!r}: allowed {list(KINDS)}")
        self.params = params
        self.kinds = kinds
        self.n = len(kinds)
        self.n_states = self.n

        def col(fn) -> np.ndarray:
            table = {k: float(fn(params.kind(k))) for k in KINDS}
            return np.array([table[k] for k in kinds])

        p = params
        self.turns = col(lambda kp: kp.turns)  # N [-]
        self.gap_area_m2 = col(lambda kp: kp.gap_area_m2)  # A [m^2]
        self._half_poles = col(lambda kp: kp.poles / 2)
        self.resistance_ohm = col(lambda kp: kp.resistance_ohm)  # R [Ohm]
        self.u_max_v = col(lambda kp: kp.u_max_v)  # [V]
        self.iron_path_length_m = col(lambda kp: kp.iron_path_length_m)
        self.iron_area_m2 = col(lambda kp: kp.iron_area_ratio * kp.gap_area_m2)
        # fringing: per gap face poles/2 poles, each with edge permeance (μ0 w/π) ln(1 + π r/s)
        self._fr_w = col(lambda kp: kp.fringe_edge_length_m) * self._half_poles * p.fringing
        self._fr_r = col(lambda kp: kp.fringe_reach_m)
        # leakage permeance in parallel to the gap branch, constant (pole flanks do not see s)
        self.leakage_permeance_h = (
            MU0 * self._half_poles * col(lambda kp: kp.leakage_length_m) * p.leakage
        )
        # eddy conductance G_e = τ_e R_m(s_ref), R_m = 2 s_ref/(μ0 A) the ideal two-gap reluctance,
        # so that R_m Φ + G_e dΦ/dt = N i has the time constant τ_e at the reference gap
        s_ref = p.eddy_reference_gap_m
        self.eddy_conductance_s = (
            col(lambda kp: kp.eddy_time_constant_s) * 2.0 * s_ref / (MU0 * self.gap_area_m2)
        ) * p.eddy_currents
        self._den = self.turns**2 + self.eddy_conductance_s * self.resistance_ohm

    def kernel_constants(self) -> MagnetConstants:
        """The model's constants for the compiled vehicle step, see :class:`MagnetConstants`.

        ``per_magnet`` is a fresh C-contiguous float array (12, n); scalars are Python floats and
        bools.
        """
        p = self.params
        A, w, r = self.gap_area_m2, self._fr_w, self._fr_r
        rows = (
            MU0 * A,
            MU0 * w / np.pi,
            np.pi * r,
            MU0 * w * r,
            self.leakage_permeance_h,
            self.iron_area_m2,
            self.iron_path_length_m,
            self.turns,
            self.resistance_ohm,
            self._den,
            self.eddy_conductance_s,
            self.u_max_v,
        )
        per = np.vstack([np.broadcast_to(np.asarray(v, dtype=float), (self.n,)) for v in rows])
        return MagnetConstants(
            np.ascontiguousarray(per),
            gap_min_m=float(p.gap_clip_min_m),
            gap_max_m=float(p.gap_clip_max_m),
            b_mu_max_t=float(p.b_mu_max_t),
            c_a=float(p.c_a),
            c_b=float(p.c_b),
            mu_i_minus_1=float(p.mu_i - 1.0),
            n_exp_minus_1=float(p.n_exp - 1.0),
            saturation=bool(p.saturation),
            eddy=bool(p.eddy_currents),
        )

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_params(
        cls, kinds: Sequence[str], path: str | Path | None = None, **overrides: Any
    ) -> "MagnetModel":
        """Model of the half magnets ``kinds`` with parameters from ``path`` (default file)."""
        return cls(MagnetParams.from_yaml(path, **overrides), kinds)

    # ------------------------------------------------------------------ helpers
    def _vec(self, x: Any) -> np.ndarray:
        """Broadcast ``x`` to a float array of shape ``(n,)``."""
        return np.broadcast_to(np.asarray(x, dtype=float), (self.n,)).astype(float, copy=True)

    def _gap(self, s: Any) -> tuple[np.ndarray, np.ndarray]:
        """Clipped gap [m] and the indicator (1 inside the window, 0 where clipped)."""
        s = self._vec(s)
        lo, hi = self.params.gap_clip_min_m, self.params.gap_clip_max_m
        sc = np.clip(s, lo, hi)
        return sc, ((s >= lo) & (s <= hi)).astype(float)

    def _permeance(self, s: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``P_par = P_g/2 + P_σ`` and its first two derivatives [H, H/m, H/m^2] at the clipped
        gap, and the indicator (0 where clipped: there quantities do not change with ``s``).
        """
        sc, ind = self._gap(s)
        A, w, r = self.gap_area_m2, self._fr_w, self._fr_r
        pg = MU0 * A / sc + (MU0 * w / np.pi) * np.log1p(np.pi * r / sc)
        q = sc * (sc + np.pi * r)
        dpg = -MU0 * A / sc**2 - MU0 * w * r / q
        d2pg = 2.0 * MU0 * A / sc**3 + MU0 * w * r * (2.0 * sc + np.pi * r) / q**2
        return 0.5 * pg + self.leakage_permeance_h, 0.5 * dpg, 0.5 * d2pg, ind

    # --- iron B-H law (Modelica FluxTubes approximation) ---
    def mu_r(self, b: Any) -> np.ndarray:
        """Relative permeability μ_r(B) of the iron, any shape [-]."""
        return 1.0 + self._g(np.abs(np.asarray(b, dtype=float)) / self.params.b_mu_max_t)[0]

    def _g(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``g(x) = (μ_i − 1 + c_a x)/(1 + c_b x + x^n)`` and ``g'(x)`` for ``x = |B|/B_μmax >=
        0``.
        """
        p = self.params
        num = p.mu_i - 1.0 + p.c_a * x
        xn1 = x ** (p.n_exp - 1.0)
        den = 1.0 + p.c_b * x + xn1 * x
        dg = (p.c_a * den - num * (p.c_b + p.n_exp * xn1)) / den**2
        return num / den, dg

    def h_iron(self, b: Any) -> tuple[np.ndarray, np.ndarray]:
        """Iron field strength ``h(B) = B/(μ0 μ_r(B))`` [A/m] and ``dh/dB`` [A/(m T)], any
        shape.
        """
        b = np.asarray(b, dtype=float)
        x = np.abs(b) / self.params.b_mu_max_t
        g, dg = self._g(x)
        mur = 1.0 + g
        return b / (MU0 * mur), (mur - x * dg) / (MU0 * mur**2)

    def _mmf(self, phi: np.ndarray, s: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Static MMF ``H(Φ, s)`` [A] with ``∂H/∂Φ`` [A/Wb] and ``∂H/∂s`` [A/m]."""
        ppar, dppar, _, ind = self._permeance(s)
        H = phi / ppar
        H_phi = 1.0 / ppar
        H_s = -phi * dppar / ppar**2 * ind
        if self.params.saturation:
            h, dh = self.h_iron(phi / self.iron_area_m2)
            H = H + self.iron_path_length_m * h
            H_phi = H_phi + self.iron_path_length_m * dh / self.iron_area_m2
        return H, H_phi, H_s

    def _force_parts(self, phi: np.ndarray, s: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Force ``F`` [N], ``∂F/∂Φ`` [N/Wb] and ``∂F/∂s`` at constant Φ [N/m]."""
        ppar, dp, d2p, ind = self._permeance(s)
        F = -(phi**2) * dp / (2.0 * ppar**2)
        F_phi = -phi * dp / ppar**2
        F_s = 0.5 * phi**2 * (-d2p / ppar**2 + 2.0 * dp**2 / ppar**3) * ind
        return F, F_phi, F_s

    def _clip_u(self, u: Any) -> np.ndarray:
        return np.clip(self._vec(u), -self.u_max_v, self.u_max_v)

    # ------------------------------------------------------------------ public API
    def rhs(self, state: Any, u: Any, s: Any, s_dot: Any = 0.0) -> np.ndarray:
        """Time derivative of the state, ``dΦ/dt = (N u − R H(Φ, s)) / (N² + G_e R)`` [Wb/s], (n,).

        ``u`` [V] is clipped to ``±u_max_v``.  ``s_dot`` [m/s] is accepted for the common
        interface;
        with the flux as state the motional EMF is contained in ``i(Φ, s)``, so it does not enter.
        """
        phi = self._vec(state)
        H, _, _ = self._mmf(phi, s)
        return (self.turns * self._clip_u(u) - self.resistance_ohm * H) / self._den

    def force(self, state: Any, s: Any) -> np.ndarray:
        """Attractive force per half magnet [N], ``>= 0``, (n,)."""
        return self._force_parts(self._vec(state), s)[0]

    def current(self, state: Any, s: Any, s_dot: Any = None, u: Any = None) -> np.ndarray:
        """Coil current [A], (n,).

        ``i = (N H + G_e u)/(N² + G_e R)``: with eddy currents the current depends on ``dΦ/dt`` and
        hence on the voltage ``u`` [V].  If ``u`` is None, the static current ``H/N`` (dΦ/dt = 0,
        exact at equilibrium and without eddy currents) is returned.  ``s_dot`` is not needed.
        """
        H, _, _ = self._mmf(self._vec(state), s)
        if u is None or not self.params.eddy_currents:
            return H / self.turns
        return (self.turns * H + self.eddy_conductance_s * self._clip_u(u)) / self._den

    def flux_linkage(self, state: Any, s: Any = None) -> np.ndarray:
        """Flux linkage ``ψ = N Φ`` [Wb] of the coil, (n,)."""
        return self.turns * self._vec(state)

    def flux_density(self, state: Any, s: Any) -> dict[str, np.ndarray]:
        """Flux densities [T]: ``'gap'`` at the pole face ``μ0 V_gap/s``, ``'iron'`` ``Φ/A_fe``;
        and
        ``'leakage_share'`` = leakage flux / gap flux ``P_σ/(P_g/2)`` [-] (grows with the gap).
        """
        phi = self._vec(state)
        sc, _ = self._gap(s)
        ppar = self._permeance(s)[0]
        v_gap = 0.5 * phi / ppar  # magnetic voltage across one gap
        return {
            "gap": MU0 * v_gap / sc,
            "iron": phi / self.iron_area_m2,
            "leakage_share": self.leakage_permeance_h / (ppar - self.leakage_permeance_h),
        }

    def stored_energy(self, state: Any, s: Any) -> np.ndarray:
        """Magnetic energy ``W(Φ, s) = A_fe l_fe ∫_0^B h db + Φ²/(2 P_par)`` [J], (n,)."""
        phi = self._vec(state)
        ppar = self._permeance(s)[0]
        W = 0.5 * phi**2 / ppar
        if self.params.saturation:
            b = phi / self.iron_area_m2
            h, _ = self.h_iron(b[:, None] * _GL_X[None, :])
            W = W + self.iron_area_m2 * self.iron_path_length_m * b * (h @ _GL_W)
        return W

    def flux_from_current(
        self,
        i: Any,
        s: Any,
        tol: float = 1e-13,
        max_iter: int = 100,
        return_iterations: bool = False,
    ):
        """Static flux [Wb] that carries current ``i`` [A] at gap ``s``: solves ``H(Φ, s) = N i``.

        Safeguarded Newton iteration, vectorised over all half magnets; ``H`` is odd and strictly
        increasing in ``Φ``, and ``Φ ∈ [0, N|i| P_par]`` (iron only lowers the flux) brackets the
        root.
        Raises ``RuntimeError`` if it does not converge to ``tol`` (relative MMF residual).
        """
        i = self._vec(i)
        target = self.turns * np.abs(i)
        ppar = self._permeance(s)[0]
        lo = np.zeros(self.n)
        hi = target * ppar * (1.0 + 1e-12)
        phi = hi.copy()
        done = target == 0.0
        it = 0
        for it in range(1, max_iter + 1):  # noqa: B007 - the count is returned
            H, H_phi, _ = self._mmf(phi, s)
            res = np.where(done, 0.0, H - target)
            done |= (
                np.abs(res) <= tol * target
            )  # freeze converged entries (no round-off ping-pong)
            if np.all(done):
                break
            hi = np.where(res > 0, phi, hi)
            lo = np.where(res < 0, phi, lo)
            step = phi - res / H_phi
            bad = (step <= lo) | (step >= hi)
            phi = np.where(done, phi, np.where(bad, 0.5 * (lo + hi), step))
        else:
            raise RuntimeError(
                f"flux_from_current: no convergence in {max_iter} iterations "
                f"(max MMF residual {np.max(np.abs(res)):.2e} A)"
            )
        phi = np.sign(i) * phi
        return (phi, it) if return_iterations else phi

    def equilibrium(self, s: Any, F: Any) -> dict[str, np.ndarray]:
        """Static operating point giving force ``F`` [N] at gap ``s`` [m] per half magnet.

        Explicit: ``Φ = 2 P_par sqrt(F / (−2 P_par'))`` inverts the force law, ``i = H(Φ, s)/N``,
        ``u = R i`` (dΦ/dt = 0, so no eddy current).

        Returns
        -------
        dict of (n,) arrays
            ``'state'``, ``'flux_wb'`` (= state, core flux), ``'current_a'``, ``'voltage_v'``,
            ``'flux_linkage_wb'``, ``'flux_density_t'`` (pole face), ``'flux_density_iron_t'``.
        """
        F = self._vec(F)
        if np.any(F < 0):
            raise ValueError(f"equilibrium force = {F.min()!r} N: must be >= 0")
        ppar, dp, _, ind = self._permeance(s)
        if np.any(ind == 0):
            raise ValueError(
                f"equilibrium gap = {np.asarray(s)!r} m: outside the clipping window "
                f"[{self.params.gap_clip_min_m}, {self.params.gap_clip_max_m}] m"
            )
        phi = ppar * np.sqrt(2.0 * F / (-dp))
        H, _, _ = self._mmf(phi, s)
        i = H / self.turns
        bd = self.flux_density(phi, s)
        return {
            "state": phi,
            "flux_wb": phi.copy(),
            "current_a": i,
            "voltage_v": self.resistance_ohm * i,
            "flux_linkage_wb": self.turns * phi,
            "flux_density_t": bd["gap"],
            "flux_density_iron_t": bd["iron"],
        }

    def linearize(self, s0: Any, F0: Any) -> dict[str, np.ndarray]:
        """Jacobians at the equilibrium ``(s0, F0)``, per half magnet, (n,) arrays.

        Flux-state model ``Φ̇ = f(Φ, u, s, ṡ)``, ``F(Φ, s)``: ``'dF_ds'`` (const Φ),
        ``'dF_dstate'``,
        ``'dstatedot_dstate'``, ``'dstatedot_du'``, ``'dstatedot_ds'``, ``'dstatedot_dsdot'`` (=
        0),
        ``'dcurrent_dstate'``, ``'dcurrent_ds'``, ``'dcurrent_du'``.

        Current-based static model for a controller with ``x = [s, ṡ, i]``
        (``u = R i + L_d di/dt + dpsi_ds ṡ``, ``F(i, s)``; eddy currents neglected there, their
        time constant is given as ``'eddy_time_constant_s'``): ``'dF_di'`` (const s),
        ``'dF_ds_i'`` (const i), ``'L_d'`` = ∂ψ/∂i, ``'dpsi_ds'`` = ∂ψ/∂s, ``'R'``.
        Also ``'state'``, ``'current_a'``, ``'voltage_v'``, ``'force_n'``.
        """
        eq = self.equilibrium(s0, F0)
        phi = eq["state"]
        N, R, Ge, D = self.turns, self.resistance_ohm, self.eddy_conductance_s, self._den
        _, H_phi, H_s = self._mmf(phi, s0)
        F, F_phi, F_s = self._force_parts(phi, s0)
        dphi_di = N / H_phi  # static, const s
        dphi_ds_i = -H_s / H_phi  # static, const i
        return {
            "state": phi,
            "current_a": eq["current_a"],
            "voltage_v": eq["voltage_v"],
            "force_n": F,
            "dF_ds": F_s,
            "dF_dstate": F_phi,
            "dstatedot_dstate": -R * H_phi / D,
            "dstatedot_du": N / D + 0.0 * phi,
            "dstatedot_ds": -R * H_s / D,
            "dstatedot_dsdot": np.zeros(self.n),
            "dcurrent_dstate": N * H_phi / D,
            "dcurrent_ds": N * H_s / D,
            "dcurrent_du": Ge / D,
            "dF_di": F_phi * dphi_di,
            "dF_ds_i": F_s + F_phi * dphi_ds_i,
            "L_d": N * dphi_di,
            "dpsi_ds": N * dphi_ds_i,
            "R": R.copy(),
            "eddy_time_constant_s": Ge / H_phi,  # small-signal G_e/(∂H/∂Φ)
        }

    def point_mass_poles(self, s0: Any, F0: Any, g: float = 9.81) -> dict[str, np.ndarray]:
        """Open-loop poles of each half magnet carrying a point mass ``m = F0/g`` under a rigid
        rail.

        Voltage held at ``u0``: linear system in ``[Δs, Δṡ, ΔΦ]`` with ``m s̈ = m g − F(Φ, s)``
        (z down, F up); returns ``'voltage_driven'`` eigenvalues, shape (n, 3) [1/s], and the
        ``'current_driven'`` unstable pole ``sqrt(−(∂F/∂s)_i / m)``, (n,) [1/s].
        """
        lin = self.linearize(s0, F0)
        m = self._vec(F0) / g
        A = np.zeros((self.n, 3, 3))
        A[:, 0, 1] = 1.0
        A[:, 1, 0] = -lin["dF_ds"] / m
        A[:, 1, 2] = -lin["dF_dstate"] / m
        A[:, 2, 0] = lin["dstatedot_ds"]
        A[:, 2, 1] = lin["dstatedot_dsdot"]
        A[:, 2, 2] = lin["dstatedot_dstate"]
        return {
            "voltage_driven": np.linalg.eigvals(A),
            "current_driven": np.sqrt(-lin["dF_ds_i"] / m),
        }

    def slew_rates(self, s0: Any, F0: Any) -> dict[str, np.ndarray]:
        """Control authority at the equilibrium ``(s0, F0)`` with ``u = ±u_max_v``, (n,) arrays.

        ``'L_over_R_s'`` (``L_d/R``), ``'dpsi_dt_up'`` / ``'dpsi_dt_down'`` [Wb/s],
        ``'dflux_dt_up'`` [Wb/s], ``'dF_dt_up'`` / ``'dF_dt_down'`` [N/s], ``'t_force_f0_s'``
        (time to add ``F0`` at the initial rate).
        """
        lin = self.linearize(s0, F0)
        phi = lin["state"]
        up = self.rhs(phi, self.u_max_v, s0)
        down = self.rhs(phi, -self.u_max_v, s0)
        return {
            "L_over_R_s": lin["L_d"] / lin["R"],
            "dflux_dt_up": up,
            "dpsi_dt_up": self.turns * up,
            "dpsi_dt_down": self.turns * down,
            "dF_dt_up": lin["dF_dstate"] * up,
            "dF_dt_down": lin["dF_dstate"] * down,
            "t_force_f0_s": lin["force_n"] / (lin["dF_dstate"] * up),
        }

    @staticmethod
    def ideal_force(i: Any, s: Any, turns: Any, pole_area: Any) -> np.ndarray:
        """Ideal two-gap force ``μ0 N² A i² / (4 s²)`` [N]; ``pole_area`` is the area A of one of
        the
        two gap faces in series [m^2] (``MagnetKindParams.gap_area_m2``).
        """
        i, s, turns, pole_area = (np.asarray(v, dtype=float) for v in (i, s, turns, pole_area))
        return MU0 * turns**2 * pole_area * i**2 / (4.0 * s**2)

    @staticmethod
    def ideal_inductance(s: Any, turns: Any, pole_area: Any) -> np.ndarray:
        """Ideal two-gap inductance ``μ0 N² A / (2 s)`` [H]."""
        s, turns, pole_area = (np.asarray(v, dtype=float) for v in (s, turns, pole_area))
        return MU0 * turns**2 * pole_area / (2.0 * s)


def design_summary(
    model: MagnetModel, s0: float = 0.010, loads_n: Sequence[float] = (30e3, 37e3), g: float = 9.81
) -> list[dict[str, Any]]:
    """Nominal-point figures per kind present and load: current, voltage, B, L/R, slew rates,
    poles.
    """
    out = []
    for kind in dict.fromkeys(model.kinds):
        one = MagnetModel(model.params, [kind])
        for F0 in loads_n:
            eq = one.equilibrium(s0, F0)
            lin = one.linearize(s0, F0)
            sl = one.slew_rates(s0, F0)
            poles = one.point_mass_poles(s0, F0, g)
            vd = poles["voltage_driven"][0]
            out.append(
                {
                    "kind": kind,
                    "gap_m": s0,
                    "force_n": F0,
                    "current_a": float(eq["current_a"][0]),
                    "voltage_v": float(eq["voltage_v"][0]),
                    "flux_wb": float(eq["flux_wb"][0]),
                    "flux_linkage_wb": float(eq["flux_linkage_wb"][0]),
                    "b_gap_t": float(eq["flux_density_t"][0]),
                    "b_iron_t": float(eq["flux_density_iron_t"][0]),
                    "L_d_h": float(lin["L_d"][0]),
                    "L_over_R_s": float(sl["L_over_R_s"][0]),
                    "eddy_time_constant_s": float(lin["eddy_time_constant_s"][0]),
                    "u_max_v": float(one.u_max_v[0]),
                    "dpsi_dt_up_wb_s": float(sl["dpsi_dt_up"][0]),
                    "dF_dt_up_n_s": float(sl["dF_dt_up"][0]),
                    "dF_dt_down_n_s": float(sl["dF_dt_down"][0]),
                    "t_force_f0_s": float(sl["t_force_f0_s"][0]),
                    "dF_di_n_a": float(lin["dF_di"][0]),
                    "dF_ds_i_n_m": float(lin["dF_ds_i"][0]),
                    "unstable_pole_voltage_driven_1_s": float(np.max(vd.real)),
                    "unstable_pole_current_driven_1_s": float(poles["current_driven"][0]),
                }
            )
    return out
