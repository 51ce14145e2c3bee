"""Vehicle mechanics + magnets as a co-simulation subsystem (paper Fig. 6, yellow + green).

Step protocol for step k (see docs/cosim.md):

1. ``output(k, rail)`` consumes the guideway state stamped k, interpolates the rail at the
   FAPs and GMUs, and returns :class:`VehicleOutputs` at t_k: FAP positions (signal 2),
   magnet positions/velocities at FAPs and GMUs (3), accelerations at GMUs (4), air gaps
   at FAPs (5) and GMUs (6), currents (8), magnet forces (9), front position (11);
2. ``advance(k, voltages)`` consumes the voltages stamped k (7), holds them over the step
   (the chopper's zero-order hold), extrapolates the rail linearly from its state at t_k,
   and integrates mechanics and magnet ODEs to t_{k+1} with fixed-step RK4.

``set_state(k, q, qd, phi, u_prev)`` replaces step 2 when something else has integrated the
vehicle (e.g. a tightly coupled reference integration).  The right-hand side and the RK4 step
are the compiled kernels of ``kernels.py``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from . import kernels
from .magnet_fine import no_fine_constants
from .mechanics import CSRMatrix

G = 9.81


@dataclass
class VehicleOutputs:
    k: int
    t_s: float
    x_front_m: float
    speed_m_s: float
    x_fap_m: np.ndarray
    x_gmu_m: np.ndarray
    z_fap_m: np.ndarray
    zd_fap_m_s: np.ndarray
    z_gmu_m: np.ndarray
    zdd_gmu_m_s2: np.ndarray
    gap_fap_m: np.ndarray
    gap_rate_fap_m_s: np.ndarray
    gap_gmu_m: np.ndarray
    gap_rate_gmu_m_s: np.ndarray
    current_a: np.ndarray
    force_n: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    flux: np.ndarray
    qdd: np.ndarray
    carbody_acc_m_s2: np.ndarray = field(default_factory=lambda: np.zeros(0))
    #: the magnet forces where they act: x [m] and force [N] of every force application point,
    #: the FAPs (coarse magnet model: = x_fap_m, force_n) or the poles (fine model), (n_f,)
    x_force_m: np.ndarray = field(default_factory=lambda: np.zeros(0))
    force_point_n: np.ndarray = field(default_factory=lambda: np.zeros(0))
    #: the air gap at every force application point [m], (n_f,)
    gap_force_m: np.ndarray = field(default_factory=lambda: np.zeros(0))
    #: (n_hm,) vertical magnet velocity at the GMUs [m/s]
    zd_gmu_m_s: np.ndarray = field(default_factory=lambda: np.zeros(0))
    #: True: q, qd, flux and every array the output kernel wrote (all the arrays above but the
    #: positions x_*) are finite, as it made them; None: not known (whoever changes an array
    #: afterwards must set None)
    finite: bool | None = None


class VehicleSubsystem:
    """Integrates ``M q̈ + D q̇ + K q = C_fapᵀ (F0 − F) + f_ext`` with the magnet ODEs.

    Parameters
    ----------
    mech : VehicleMechanics
    magnets : MagnetModel (one state per half magnet); a FineMagnetModel puts the forces at
        its poles (``magnets.model == 'fine'``), else they act at the FAPs
    speed_m_s : constant train speed [m/s]
    h_s : macro step [s]; ``substeps`` RK4 steps per macro step
    x_front0_m : x of the train's front end at t = 0
    initial_gap_offset_m : every body starts this much lower (rigid translation), flux at its
        nominal equilibrium value
    section_loads : iterable of (section, fraction, t_s): extra downward car-body force of
        ``fraction`` × section weight from t_s on
    current_max_a : chopper current limit [A]; None: no limit.  The two-quadrant chopper cannot
        drive the current below 0 or above the limit: there it applies at most the voltage that
        holds the current (R·i), whatever the controller asks.
    """

    def __init__(
        self,
        mech,
        magnets,
        speed_m_s: float,
        h_s: float,
        substeps: int = 1,
        x_front0_m: float = 0.0,
        initial_gap_offset_m: float = 0.0,
        section_loads=(),
        current_max_a: float | None = None,
    ) -> None:
        self.mech, self.mag = mech, magnets
        self.i_max = None if current_max_a is None else float(current_max_a)
        self.v = float(speed_m_s)
        self.h = float(h_s)
        self.substeps = int(substeps)
        self.x_front0 = float(x_front0_m)
        self.s_des = float(mech.s_des_m)
        n = mech.n_dof
        self.q = np.zeros(n)
        self.qd = np.zeros(n)
        heave = np.array([name.endswith(".z") or name.endswith("_z") for name in mech.dof_names])
        self.q[heave] = initial_gap_offset_m
        eq = magnets.equilibrium(np.full(mech.n_hm, self.s_des), mech.F0)
        self.phi = np.array(eq["state"], dtype=float)
        self.u_prev = np.array(eq["voltage_v"], dtype=float)
        self.u_eq = self.u_prev.copy()
        self.k = 0
        #: the car bodies' heave DOFs (the comfort signal's indices, every output)
        self._heave_dofs = mech.carbody_heave_dofs()
        self._loads = self._section_load_vectors(section_loads)
        self._rail_k = None  # (w, wdot) at the force points at t_k, from the last output()
        self._init_force_points()
        # load (or compile) the step's kernels now rather than in the first step (no state
        # changes); the right-hand side alone (derivatives(), ~10 ms to load) at its first use
        zero = np.zeros(len(self.force_x_m))
        rail = np.zeros(2 * mech.n_hm + (len(zero) if self.fine else 0))
        self._outputs_at(0.0, rail, rail, rail)
        self._rk4(np.concatenate((self.q, self.qd, self.phi)), self.u_prev, zero, zero, 0.0, 0.0)

    # ------------------------------------------------------------------ helpers
    def _init_force_points(self) -> None:
        """Where the magnet forces act (FAPs, or the fine model's poles: x rel. to the nose
        ``force_x_m`` (n_f,)) and the kernels' model arguments, formed once: chopper limit
        (< 0: none), mechanics on those points, magnet constants, pole constants.
        """
        mech, mag = self.mech, self.mag
        self.fine = getattr(mag, "model", "coarse") == "fine"
        C_pts = F0_pts = None
        fine = no_fine_constants()
        self.force_x_m = mech.fap_x_m
        self._pole_start = None
        if self.fine:
            owner, off = mag.pole_owner, mag.pole_offset_m
            self.force_x_m = mech.fap_x_m[owner] + off
            C_pts = mech.point_rows(owner, off)
            F0_pts = mech.F0[owner] / mag.poles_per_half_magnet[owner]
            fine = mag.fine_constants()
            self._pole_start = mag.pole_start[:-1]
        self._C_force = mech.C_fap if C_pts is None else C_pts
        #: the rows of the FAPs and the GMUs (z = s_des + C q) for the output kernel
        self._point_rows = (
            kernels.plain(CSRMatrix.from_dense(mech.C_fap)),
            kernels.plain(CSRMatrix.from_dense(mech.C_gmu)),
        )
        #: (2,) pole networks not converged (their forces are NaN: the run policy stops the
        #: run), most Newton iterations of one solve (fine model)
        self.newton = np.zeros(2)
        self._kernel_model = (
            -1.0 if self.i_max is None else self.i_max,
            kernels.plain(mech.kernel_matrices(C_pts, F0_pts)),
            kernels.plain(mag.kernel_constants()),
            kernels.plain(fine),
        )

    def _section_load_vectors(self, section_loads):
        out = []
        mech = self.mech
        for sec, frac, t_s in section_loads:
            f = np.zeros(mech.n_dof)
            idx = mech.carbody_heave_dof(int(sec))
            f[idx] = frac * mech.section_mass_kg(int(sec)) * G
            out.append((float(t_s), f))
        return out

    def _f_ext(self, t: float) -> np.ndarray | None:
        f = None
        for t0, vec in self._loads:
            if t >= t0 - 1e-12:
                f = vec if f is None else f + vec
        return f

    def x_front(self, k: int) -> float:
        return self.x_front0 + self.v * k * self.h

    def derivatives(self, t, q, qd, phi, u, w_fap, wdot_fap):
        """Right-hand side of the vehicle + magnet ODEs for a given rail at the force points
        (``force_x_m``: the FAPs, or the poles of the fine model); F, s, ṡ are there.

        Returns (q̇, q̈, Φ̇, F, s, ṡ), each an array.
        """
        qdd, phid, F, s, sd, _ = self._rhs(t, q, qd, phi, u, w_fap, wdot_fap)
        return qd, qdd, phid, F, s, sd

    def _acc_ext(self, t: float, full: bool = False) -> np.ndarray:
        """External acceleration M⁻¹ f_ext(t) (n_dof,); without loads at t: empty (``full``:
        zeros).
        """
        fe = self._f_ext(t) if self._loads else None
        if fe is None:
            return np.zeros(self.mech.n_dof) if full else np.empty(0)
        return self.mech.solve_mass(fe)

    def _outputs_at(self, t: float, w, w_x, w_t):
        """``kernels.output`` at time t [s] for the rail (w, w_x, w_t) at the FAPs, GMUs (and
        poles): ([q; q̇] (2 n,), all finite?, RhsOutputs tuple, PointOutputs).
        """
        n_hm = self.mech.n_hm
        y2 = np.concatenate((self.q, self.qd))  # fresh: q, qd of the outputs are views of it
        rhs_out = self._rhs_buffers(current=True)
        e = np.empty
        po = (e(len(w)), e(n_hm), e(n_hm), e(n_hm), e(n_hm), e(n_hm), e(n_hm), e(n_hm), e(n_hm),
              e(n_hm))  # fmt: skip
        i_max, model, mag, fine = self._kernel_model
        finite = kernels.output(
            y2, self.phi, self.u_prev, _f64(w), _f64(w_x), _f64(w_t), self.v, self._acc_ext(t),
            i_max, model, mag, fine, self.newton, *self._point_rows, rhs_out, po,
        )  # fmt: skip
        return y2, finite, rhs_out, kernels.PointOutputs(*po)

    def _rhs_buffers(self, current: bool) -> tuple:
        """Fresh arrays for the kernels' :class:`kernels.RhsOutputs` (plain tuple): q̈ (n_dof,),
        Φ̇ (n_hm,), F, s, ṡ at the force points (n_f,), the coil currents (n_hm,; empty unless
        ``current``).
        """
        n_hm, n, n_f = self.mech.n_hm, self.mech.n_dof, len(self.force_x_m)
        e = np.empty
        return e(n), e(n_hm), e(n_f), e(n_f), e(n_f), e(n_hm if current else 0)

    def _rhs(self, t, q, qd, phi, u, w_fap, wdot_fap, u_current=None):
        """(q̈, Φ̇, F, s, ṡ, i) through ``kernels.rhs``; ``i`` is the coil current for
        ``u_current`` (None: not computed).
        """
        out = self._rhs_buffers(current=u_current is not None)
        i_max, mech, mag, fine = self._kernel_model
        u_cur = np.empty(0) if u_current is None else _f64(u_current)
        kernels.rhs(  # reads its inputs only: no copies of arrays that are C float64 already
            np.concatenate((q, qd)),
            _f64(phi),
            _f64(u),
            _f64(w_fap),
            _f64(wdot_fap),
            self._acc_ext(t),
            u_cur,
            i_max,
            mech,
            mag,
            fine,
            self.newton,
            out,
        )
        qdd, phid, F, s, sd, cur = out
        return qdd, phid, F, s, sd, (cur if u_current is not None else None)

    def _rk4(self, y, u, w0, wdot, t0, dt):
        """``substeps`` RK4 steps of y = [q, q̇, Φ] (advanced in place) from t0 [s] through
        ``kernels.rk4``, rail extrapolated linearly from ``w0`` with rate ``wdot`` (the
        coupling's only approximation here).
        """
        acc = np.empty((0, 0))
        if (
            self._loads
        ):  # external accelerations at the stage times t, t + dt/2, t + dt of each substep
            acc = np.array(
                [
                    self._acc_ext(t0 + (j + c) * dt, full=True)
                    for j in range(self.substeps)
                    for c in (0.0, 0.5, 1.0)
                ]
            )
        i_max, mech, mag, fine = self._kernel_model
        y = kernels.rk4(
            y,
            _f64(u),
            _f64(w0),
            _f64(wdot),
            dt,
            self.substeps,
            acc,
            i_max,
            mech,
            mag,
            fine,
            self.newton,
        )
        return y

    # ------------------------------------------------------------------ protocol
    def output(self, k: int, rail) -> VehicleOutputs:
        """Outputs at t_k for the rail state ``rail`` stamped k (anything with ``rail_at(x)``,
        e.g. a :class:`maglev_guideway.state.GuidewayState`); remembers the rail for
        :meth:`advance`.
        """
        if k != self.k:
            raise RuntimeError(f"vehicle: output for step {k} requested at step {self.k}")
        mech = self.mech
        t = k * self.h
        xf = self.x_front(k)
        x_fap = xf + mech.fap_x_m
        x_gmu = xf + mech.gmu_x_m
        n_hm, n, n_f = mech.n_hm, mech.n_dof, len(self.force_x_m)
        # FAPs, GMUs (and poles) in one interpolation (pointwise: the same numbers as 2-3 calls)
        x_all = (x_fap, x_gmu, xf + self.force_x_m) if self.fine else (x_fap, x_gmu)
        w, w_x, w_t = rail.rail_at(np.concatenate(x_all))
        y2, finite, rhs_out, p = self._outputs_at(t, w, w_x, w_t)
        qdd, _phid, F_points, s_points, _sd, current = rhs_out
        f0 = 2 * n_hm if self.fine else 0
        self._rail_k = (w[f0 : f0 + n_f], p.wdot[f0 : f0 + n_f])
        # one force per half magnet: the sum of its poles' (fine model); a finite sum of the
        # sums shows them finite
        F = F_points
        if self.fine:
            F = np.add.reduceat(F_points, self._pole_start)
            finite = finite and math.isfinite(np.add.reduce(F))
        return VehicleOutputs(
            k=k,
            t_s=t,
            x_front_m=xf,
            speed_m_s=self.v,
            x_fap_m=x_fap,
            x_gmu_m=x_gmu,
            z_fap_m=p.z_fap,
            zd_fap_m_s=p.zd_fap,
            z_gmu_m=p.z_gmu,
            zdd_gmu_m_s2=p.zdd_gmu,
            gap_fap_m=p.gap_fap,
            gap_rate_fap_m_s=p.gap_rate_fap,
            gap_gmu_m=p.gap_gmu,
            gap_rate_gmu_m_s=p.gap_rate_gmu,
            current_a=current,
            force_n=F,
            q=y2[:n],
            qd=y2[n:],
            flux=self.phi.copy(),
            qdd=qdd,
            carbody_acc_m_s2=qdd[self._heave_dofs],
            x_force_m=xf + self.force_x_m if self.fine else x_fap,
            force_point_n=F_points,
            gap_force_m=s_points,
            zd_gmu_m_s=p.zd_gmu,
            finite=bool(finite) or None,
        )

    def advance(self, k: int, voltages: np.ndarray) -> None:
        """Integrate from t_k to t_{k+1}, the voltages stamped k (signal 7) held; after output."""
        if k != self.k or self._rail_k is None:
            raise RuntimeError(f"vehicle: advance for step {k} at step {self.k} (output first)")
        u = np.array(voltages, dtype=float)  # the caller's array may change: a copy
        w0, wdot = self._rail_k
        n = self.mech.n_dof
        # a fresh y, advanced in place: the new q, q̇, Φ are views of it that nothing else holds
        y = np.concatenate((self.q, self.qd, self.phi))
        y = self._rk4(y, u, w0, wdot, k * self.h, self.h / self.substeps)
        self.q, self.qd, self.phi = y[:n], y[n : 2 * n], y[2 * n :]
        self.u_prev = u
        self._rail_k = None
        self.k += 1

    def set_state(
        self, k: int, q: np.ndarray, qd: np.ndarray, phi: np.ndarray, u_prev: np.ndarray
    ) -> None:
        """Jump to step ``k`` with the given state, e.g. after an external integrator advanced it.

        Parameters
        ----------
        k : step the vehicle is at now; ``output(k, rail)`` is expected next
        q, qd : (n_dof,) generalised coordinates [m, rad] and rates [m/s, rad/s] at t_k
        phi : (n_hm,) core fluxes [Wb] at t_k
        u_prev : (n_hm,) voltages [V] applied over the last step (the eddy-current term of the
            current at t_k depends on them)

        The arrays are copied.  Raises ValueError for a wrong shape.
        """
        n, n_hm = self.mech.n_dof, self.mech.n_hm
        new = {}
        for name, a, size in (
            ("q", q, n),
            ("qd", qd, n),
            ("phi", phi, n_hm),
            ("u_prev", u_prev, n_hm),
        ):
            a = np.array(a, dtype=float)
            if a.shape != (size,):
                raise ValueError(f"{name}: shape {a.shape}, expected ({size},)")
            new[name] = a
        self.q, self.qd, self.phi, self.u_prev = new["q"], new["qd"], new["phi"], new["u_prev"]
        self._rail_k = None
        self.k = int(k)


def _f64(a) -> np.ndarray:
    """``a`` as a C-contiguous float64 array (itself if it is one)."""
    return np.ascontiguousarray(a, dtype=np.float64)
