"""Offset-free MPC for a group of half magnets: target calculation, condensed QP, batched OSQP.

Design (Pannocchia et al., offset-free MPC tutorial; Maeder & Morari 2007):

1. Kalman filter on [x; d] (``observer.py``) gives x_hat, d_hat.
2. Target calculation: the steady state (x_s, u_s) of the discrete model with the constant
   disturbance d_hat and the gap at its set point,
       x_s = A x_s + B u_s + E d_hat,   ds_s = s_des - s0.
3. Regulation around the target in deviation variables e = x - x_s, v = du - u_s, for which the
   model is e+ = A e + B v exactly (d cancels):
       min  sum_{k=0}^{N-1} e_k' Q e_k + v_k' R v_k + e_N' P e_N,   P = DARE(A, B, Q, R)
   With P from the DARE the unconstrained solution is the LQR sequence v_k = -K (A - B K)^k e_0
   for every horizon N, so the first move equals the LQR feedback exactly.
4. Condensed in V = [v_0 .. v_{N-1}]: e = Phi e_0 + Gamma V,
       J = V' H V + 2 e_0' F' V + const,  H = Gamma' Qbar Gamma + R I,  F = Gamma' Qbar Phi.
   (A closed-loop parametrisation v = -K e + c, with diagonal Hessian, was tried and needed
   ~3x more OSQP iterations here: the conditioning moves into the constraint matrix.)
5. Fast path (``qp_mode: auto``): V* = -H^-1 F e_0 (= the LQR sequence). If V* satisfies every constraint it is the
   optimum of the convex QP (it minimises the objective over a superset of the feasible set), so
   it is used without calling OSQP. Otherwise the group's QPs are solved as one block-diagonal
   OSQP problem (sparsity fixed at setup; only q, l, u change); half magnets whose own V* was
   feasible keep V* (the blocks are independent, so V* is their exact optimum).
6. Solver failure (status not solved / solved inaccurate, or non-finite solution): fallback is the
   saturated LQR move u = clip(u0 + u_s - K e_0, -u_max, u_max) for the whole group. It needs no
   history, is always defined and is the MPC's own unconstrained first move, so it only differs
   from the QP where the voltage bound is active. Failures are counted in ``stats``.

The applied voltage is finally clipped to [-u_max, u_max] (OSQP's solution may exceed a bound by
its tolerance), and the observer is propagated with the voltage actually applied.

Determinism: OSQP's ``adaptive_rho_interval`` is fixed (the default 0 adapts on measured setup
time, which is not reproducible); warm starts are a deterministic function of the history.
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import osqp
import scipy.linalg
import scipy.sparse as sp

from .model import IDX_CURRENT, IDX_GAP, NX, DiscreteModel, HalfMagnetLinearModel
from .observer import IDX_DIST, NA, KalmanObserver, ObserverNoise
from .params import MPCParams

_OK_STATUSES = (osqp.SolverStatus.OSQP_SOLVED, osqp.SolverStatus.OSQP_SOLVED_INACCURATE)


def dlqr(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: float) -> tuple[np.ndarray, np.ndarray]:
    """Discrete LQR for one half magnet: ``K`` (3,) with v = -K e, and DARE solution ``P`` (3,3)."""
    Bm = B.reshape(-1, 1)
    Rm = np.array([[R]])
    P = scipy.linalg.solve_discrete_are(A, Bm, Q, Rm)
    K = np.linalg.solve(Rm + Bm.T @ P @ Bm, Bm.T @ P @ A).ravel()
    return K, P


@dataclass(frozen=True)
class CondensedQP:
    """Condensed prediction and cost matrices of a group (n half magnets, horizon N).

    Phi (n, N, 3, 3): e_{k+1} = Phi[k] e_0 + Gamma[k] V for k = 0..N-1
    Gamma (n, N, 3, N); H (n, N, N); F (n, N, 3); K_N (n, N, 3) with V* = -K_N e_0;
    K (n, NX) LQR gain; P (n, NX, NX) terminal weight (DARE).
    """

    Phi: np.ndarray
    Gamma: np.ndarray
    H: np.ndarray
    F: np.ndarray
    K_N: np.ndarray
    K: np.ndarray
    P: np.ndarray
    #: (n, N, NX): e_{k+1} response to a disturbance mismatch δ held over the horizon
    Lam: np.ndarray = None
    #: (n, N): cost gradient per unit δ; V* = -K_N e0 - K_Nd δ
    F_d: np.ndarray = None
    K_Nd: np.ndarray = None


def condense(dm: DiscreteModel, Q: np.ndarray, R: float, N: int) -> CondensedQP:
    """Build the condensed QP matrices for every half magnet of ``dm`` (setup only)."""
    n = dm.A.shape[0]
    K = np.empty((n, NX))
    P = np.empty((n, NX, NX))
    cache: dict[bytes, tuple] = {}
    for j in range(n):
        key = dm.A[j].tobytes() + dm.B[j].tobytes()
        if key not in cache:
            cache[key] = dlqr(dm.A[j], dm.B[j], Q, R)
        K[j], P[j] = cache[key]
    Phi = np.empty((n, N, NX, NX))
    Gamma = np.zeros((n, N, NX, N))
    Ak = np.broadcast_to(np.eye(NX), (n, NX, NX)).copy()
    AkB = [dm.B]  # A^k B, k = 0..N-1
    for k in range(N):
        Ak = np.einsum("nij,njk->nik", dm.A, Ak)
        Phi[:, k] = Ak
        if k > 0:
            AkB.append(np.einsum("nij,nj->ni", dm.A, AkB[-1]))
    for k in range(N):
        for j in range(k + 1):
            Gamma[:, k, :, j] = AkB[k - j]
    W = np.broadcast_to(Q, (n, N, NX, NX)).copy()
    W[:, N - 1] = P
    GW = np.einsum("nkim,nkij->nmkj", Gamma, W)  # Gamma' Qbar  (n, N, N, 3)
    H = np.einsum("nmkj,nkjl->nml", GW, Gamma) + R * np.eye(N)
    F = np.einsum("nmkj,nkjl->nml", GW, Phi)
    H = 0.5 * (H + np.swapaxes(H, 1, 2))
    K_N = np.linalg.solve(H, F)
    # a constant disturbance mismatch δ (estimate minus the slowly filtered one the target uses)
    Lam = np.empty((n, N, NX))
    acc = np.zeros((n, NX))
    Akj = dm.E.copy()
    for k in range(N):
        acc = acc + Akj
        Lam[:, k] = acc
        Akj = np.einsum("nij,nj->ni", dm.A, Akj)
    F_d = np.einsum("nmkj,nkj->nm", GW, Lam)
    K_Nd = np.linalg.solve(H, F_d[..., None])[..., 0]
    return CondensedQP(Phi=Phi, Gamma=Gamma, H=H, F=F, K_N=K_N, K=K, P=P, Lam=Lam, F_d=F_d, K_Nd=K_Nd)


def target_maps(dm: DiscreteModel) -> tuple[np.ndarray, np.ndarray]:
    """Linear maps of the target calculation: [x_s; u_s] = T_d d + T_r r, each (n, 4).

    Solves [[I - A, -B], [e_gap', 0]] [x_s; u_s] = [E d; r] (r = s_des - s0 [m], d [m/s^2]).
    """
    n = dm.A.shape[0]
    M = np.zeros((n, NX + 1, NX + 1))
    M[:, :NX, :NX] = np.eye(NX) - dm.A
    M[:, :NX, NX] = -dm.B
    M[:, NX, IDX_GAP] = 1.0
    rhs_d = np.zeros((n, NX + 1))
    rhs_d[:, :NX] = dm.E
    rhs_r = np.zeros((n, NX + 1))
    rhs_r[:, NX] = 1.0
    return np.linalg.solve(M, rhs_d[..., None])[..., 0], np.linalg.solve(M, rhs_r[..., None])[..., 0]


class MPCGroup:
    """Offset-free MPC of one group of ``n`` half magnets, one batched QP per step.

    Parameters
    ----------
    params : controller parameters
    model : linear models of the group's half magnets (arrays of shape (n,))
    s_des_m : desired gap [m], scalar or (n,)
    """

    def __init__(self, params: MPCParams, model: HalfMagnetLinearModel, s_des_m) -> None:
        self.params = params
        self.model = model
        self.n = model.n
        n, N = self.n, params.horizon
        self.N = N
        self.s_des = np.broadcast_to(np.asarray(s_des_m, dtype=float), (n,)).copy()
        if not np.all((self.s_des > 0) & np.isfinite(self.s_des)):
            raise ValueError(f"s_des_m: {s_des_m!r} is out of range; allowed range (0, inf)")
        self.dm = model.discretize(params.Ts_s)
        self.Q = np.diag([params.q_gap, params.q_gap_rate, params.q_current])
        self.qp = condense(self.dm, self.Q, params.r_voltage, N)
        self.observer = KalmanObserver(self.dm, ObserverNoise(
            params.obs_sigma_gap_m, params.obs_sigma_current_a, params.obs_sigma_accel_mps2,
            params.obs_proc_sigma_gap_rate_mps, params.obs_proc_sigma_current_a,
            params.obs_proc_sigma_disturbance_mps2), params.obs_use_acceleration)
        T_d, T_r = target_maps(self.dm)
        r = self.s_des - model.s0
        self._T_d = T_d                       # (n, 4): per unit d
        self._T_0 = T_r * r[:, None]          # (n, 4): fixed set-point part
        self._build_constraints()
        self._setup_osqp()
        # first-order low-pass of the disturbance estimate used by the target calculation
        # (0 = no filter): the state estimate still uses the fast d, but the steady-state target
        # only follows slow disturbances, so the magnet does not cancel the primary-spring force
        # at the chassis modes' frequencies (an integrating loop would feed them negative damping)
        fc = params.target_filter_hz
        self._alpha_d = 1.0 if fc <= 0 else 1.0 - float(np.exp(-2 * np.pi * fc * params.Ts_s))
        self.d_target = np.zeros(n)
        self._last = None  # (V, y) of the previous successful QP solve, for the warm start
        self.last_V = np.zeros((n, N))
        self.stats = dict(steps=0, qp_solves=0, unconstrained_steps=0, failures=0,
                          inaccurate=0, fallback_moves=0, solve_time_s=0.0, step_time_s=0.0,
                          max_iter=0, last_status="none")

    # ---------------------------------------------------------------- setup
    def _build_constraints(self) -> None:
        """Rows of the per-magnet constraint matrix Ac (n, nc, N) on V and their absolute bounds."""
        p, m, N, n = self.params, self.model, self.N, self.n
        rows = [np.broadcast_to(np.eye(N), (n, N, N)), self.qp.Gamma[:, :, IDX_CURRENT, :]]
        lo = [np.broadcast_to(-m.u_max[:, None], (n, N)),
              np.full((n, N), p.current_min_a)]
        hi = [np.broadcast_to(m.u_max[:, None], (n, N)),
              np.full((n, N), np.inf if p.current_max_a >= 1e9 else p.current_max_a)]
        if p.gap_window_enable:
            rows.append(self.qp.Gamma[:, :, IDX_GAP, :])
            lo.append(np.full((n, N), p.gap_min_m))
            hi.append(np.full((n, N), p.gap_max_m))
        self.Ac = np.concatenate(rows, axis=1)
        self.c_lo = np.concatenate(lo, axis=1)
        self.c_hi = np.concatenate(hi, axis=1)
        self.nc = self.Ac.shape[1]

    def _setup_osqp(self) -> None:
        """One block-diagonal OSQP problem for the group (fixed sparsity)."""
        p = self.params
        # Per-block cost scaling leaves each (independent) block's optimum unchanged and brings
        # the Hessian to O(1) for OSQP's termination criteria.
        self._scale = 1.0 / np.mean(np.diagonal(self.qp.H, axis1=1, axis2=2), axis=1)
        Pblk = sp.block_diag([sp.csc_matrix(np.triu(self.qp.H[j] * self._scale[j]))
                              for j in range(self.n)], format="csc")
        Ablk = sp.block_diag([sp.csc_matrix(self.Ac[j]) for j in range(self.n)], format="csc")
        self._solver = osqp.OSQP()
        nv = self.n * self.N
        lo = np.full(self.n * self.nc, -1.0)
        hi = np.full(self.n * self.nc, 1.0)
        self._solver.setup(Pblk, np.zeros(nv), Ablk, lo, hi, warm_starting=True,
                           polishing=p.osqp_polishing, verbose=False, eps_abs=p.osqp_eps_abs,
                           eps_rel=p.osqp_eps_rel, max_iter=p.osqp_max_iter, rho=p.osqp_rho,
                           adaptive_rho_interval=25)
        self._polishing = p.osqp_polishing

    # ---------------------------------------------------------------- public API
    def lqr_gain(self) -> np.ndarray:
        """LQR gains (n, NX): du - u_s = -K (x - x_s), x = [ds, ds_dot, di] (SI units)."""
        return self.qp.K.copy()

    def target(self, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Target (x_s (n,3), u_s (n,)) in deviation variables for disturbance ``d`` (n,) [m/s^2]."""
        t = self._T_0 + self._T_d * np.asarray(d, dtype=float)[:, None]
        return t[:, :NX], t[:, NX]

    def closed_loop_poles(self) -> np.ndarray:
        """Eigenvalues (n, 3) of the discrete LQR loop A - B K (state feedback, true state)."""
        return np.linalg.eigvals(self.dm.A - np.einsum("ni,nj->nij", self.dm.B, self.qp.K))

    def reset(self, s_meas=None, i_meas=None) -> None:
        """Start the observer at the operating point, or at rest at the measured gap/current.

        With measurements the magnet is assumed at rest (ds_dot = 0, ds_ddot = 0), so the
        disturbance starts at the value that balances the measured state:
        d0 = (F_s ds + F_i di) / m.
        """
        m = self.model
        xa = np.zeros((self.n, NA))
        if s_meas is not None:
            xa[:, IDX_GAP] = np.broadcast_to(np.asarray(s_meas, float), (self.n,)) - m.s0
        if i_meas is not None:
            xa[:, IDX_CURRENT] = np.broadcast_to(np.asarray(i_meas, float), (self.n,)) - m.i0
        xa[:, IDX_DIST] = -np.einsum("ni,ni->n", self.dm.C_acc, xa[:, :NX])
        self.observer.reset(xa)
        self.d_target = xa[:, IDX_DIST].copy()
        self._last = None
        self.last_V = np.zeros((self.n, self.N))

    def step(self, s_meas, a_meas, i_meas) -> np.ndarray:
        """One controller sample.

        Parameters
        ----------
        s_meas : (n,) gap at the GMUs [m]
        a_meas : (n,) vertical magnet acceleration z_ddot at the GMUs [m/s^2] (ignored if
            ``obs_use_acceleration`` is false)
        i_meas : (n,) coil currents [A]

        Returns
        -------
        (n,) absolute coil voltages [V] to apply over the next Ts (ZOH), within [-u_max, u_max].
        """
        t0 = time.perf_counter()
        m, n = self.model, self.n
        cols = [np.asarray(s_meas, float) - m.s0, np.asarray(i_meas, float) - m.i0]
        if self.observer.use_acceleration:
            cols.append(np.broadcast_to(np.asarray(a_meas, float), (n,)))
        xa = self.observer.correct(np.stack(cols, axis=1))
        self.d_target += self._alpha_d * (xa[:, IDX_DIST] - self.d_target)
        x_s, u_s = self.target(self.d_target)
        e0 = xa[:, :NX] - x_s
        # the plant keeps the fast estimate d over the horizon; the target follows it slowly
        delta = xa[:, IDX_DIST] - self.d_target
        # = the LQR sequence when delta = 0 (no target filter)
        V_star = -np.einsum("nki,ni->nk", self.qp.K_N, e0) - self.qp.K_Nd * delta[:, None]
        lo, hi = self._bounds(e0, x_s, u_s, delta)
        z = np.einsum("nck,nk->nc", self.Ac, V_star)
        feasible = np.all((z >= lo) & (z <= hi), axis=1)
        if self.params.qp_mode == "auto" and feasible.all():
            V = V_star
            self.stats["unconstrained_steps"] += 1
        else:
            V = self._solve_qp(e0, lo, hi, V_star, feasible, delta)
        du = u_s + V[:, 0]
        u = np.clip(m.u0 + du, -m.u_max, m.u_max)
        self.observer.predict(u - m.u0)
        self.last_V = V
        self.stats["steps"] += 1
        self.stats["step_time_s"] += time.perf_counter() - t0
        return u

    # ---------------------------------------------------------------- internals
    def _bounds(self, e0, x_s, u_s, delta=None):
        """Bounds (n, nc) on Ac V for the current state: absolute bounds minus the free response."""
        m, N = self.model, self.N
        free_i = np.einsum("nki,ni->nk", self.qp.Phi[:, :, IDX_CURRENT, :], e0)
        if delta is not None:
            free_i = free_i + self.qp.Lam[:, :, IDX_CURRENT] * delta[:, None]
        off = [np.broadcast_to((m.u0 + u_s)[:, None], (self.n, N)),
               (m.i0 + x_s[:, IDX_CURRENT])[:, None] + free_i]
        if self.params.gap_window_enable:
            free_s = np.einsum("nki,ni->nk", self.qp.Phi[:, :, IDX_GAP, :], e0)
            if delta is not None:
                free_s = free_s + self.qp.Lam[:, :, IDX_GAP] * delta[:, None]
            off.append((m.s0 + x_s[:, IDX_GAP])[:, None] + free_s)
        off = np.concatenate(off, axis=1)
        return self.c_lo - off, self.c_hi - off

    def _solve_qp(self, e0, lo, hi, V_star, feasible, delta=None) -> np.ndarray:
        """Solve the group's block-diagonal QP; on failure return the (saturated) LQR sequence."""
        grad = np.einsum("nki,ni->nk", self.qp.F, e0)
        if delta is not None:
            grad = grad + self.qp.F_d * delta[:, None]
        q = (grad * self._scale[:, None]).ravel()
        s = self._solver
        s.update(q=q, l=lo.ravel(), u=hi.ravel())
        # With every V* feasible (qp_mode 'always') the optimum has no active set, so polishing
        # has nothing to do (and OSQP 1.1 would print a notice on every solve).
        polish = self.params.osqp_polishing and not feasible.all()
        if polish != self._polishing:
            s.update_settings(polishing=polish)
            self._polishing = polish
        if self._last is not None:  # shifted previous solution, last move repeated
            V_prev, y_prev = self._last
            x0 = np.concatenate([V_prev[:, 1:], V_prev[:, -1:]], axis=1).ravel()
            s.warm_start(x=x0, y=y_prev)
        else:
            s.warm_start(x=V_star.ravel(), y=np.zeros(self.n * self.nc))
        t0 = time.perf_counter()
        res = s.solve(raise_error=False)
        self.stats["solve_time_s"] += time.perf_counter() - t0
        self.stats["qp_solves"] += 1
        self.stats["max_iter"] = max(self.stats["max_iter"], int(res.info.iter))
        status = res.info.status_val
        self.stats["last_status"] = res.info.status
        x = None if res.x is None else np.asarray(res.x)
        if status in _OK_STATUSES and x is not None and np.all(np.isfinite(x)):
            if status == osqp.SolverStatus.OSQP_SOLVED_INACCURATE:
                self.stats["inaccurate"] += 1
            V = x.reshape(self.n, self.N).copy()
            self._last = (V.copy(), np.asarray(res.y).copy())
            if self.params.qp_mode == "auto":
                V[feasible] = V_star[feasible]
            return V
        self.stats["failures"] += 1
        self.stats["fallback_moves"] += int(np.count_nonzero(~feasible))
        self._last = None
        return V_star  # first move is clipped to the voltage bounds by step(): saturated LQR
