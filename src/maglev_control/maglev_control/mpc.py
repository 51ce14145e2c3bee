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
5. Fast path (``qp_mode: auto``): V* = -H^-1 F e_0 (= the LQR sequence). If V* satisfies every
constraint it is the
   optimum of the convex QP (it minimises the objective over a superset of the feasible set), so
   it is used without calling OSQP. The group's QP is block diagonal (one independent block per
   half magnet, no coupling in cost or constraints), so its optimum is the set of the blocks'
   optima: half magnets whose own V* is feasible keep V* (their exact optimum), and only the
   others' blocks are solved, each as its own small OSQP problem (sparsity fixed at setup; only
   q, l, u change; warm-started from that block's shifted previous solution).  At 600 km/h on
   the elastic guideway ~2 of 16 blocks need a solve on a constrained step; one OSQP problem
   over all 16 converged at the pace of the slowest block (~6x the solve time).
   Before OSQP, a block first tries active sets (``active_set_tries``; the first guess is the
   block's active set of the previous step shifted by one sample, else the rows that V*
   violates). A try solves the equality-constrained QP of that set by its Schur complement
   (precomputed H^-1, A H^-1 A'), and is used only if it passes the KKT test: every row inside
   its bounds and every multiplier of the right sign (stationarity and complementarity hold by
   construction). For a convex QP with H > 0 that point is the unique optimum, so the move is the
   one OSQP would converge to, to rounding (~1e-12 V instead of OSQP's polished ~1e-9 V). A try
   that fails moves one row (``active_set.py``); after the last try the block goes to OSQP as
   before.
6. Solver failure of a block (status not solved / solved inaccurate, or non-finite solution):
   fallback is that half magnet's saturated LQR move u = clip(u0 + u_s - K e_0, -u_max, u_max).
   It needs no history, is always defined and is the MPC's own unconstrained first move, so it
   only differs from the QP where the voltage bound is active. ``stats['failures']`` counts the
   steps with a failed block, ``stats['fallback_moves']`` the half magnets that fell back.

The applied voltage is finally clipped to [-u_max, u_max] (OSQP's solution may exceed a bound by
its tolerance), and the observer is propagated with the voltage actually applied.

Computation delay (``delay`` = D samples; a digital control unit acts at the earliest one sample
after it samples).  The voltage computed from the samples at t_k acts over [t_{k+D}, t_{k+D+1});
the D voltages computed before it, q_0 .. q_{D-1}, are queued (``subsystem.ControllerSubsystem``
keeps the queue; q_0 acts over [t_k, t_{k+1})).  The plant seen by the controller is the
standard input-delay augmentation (the computation delay as extra states, as in Franklin,
Powell & Workman, "Digital Control of Dynamic Systems", 3rd ed., 1998), state
xi_k = [x_k; q_0; ..; q_{D-1}]:

    x_{k+1} = A x_k + B q_0 + E d,   q_j <- q_{j+1},   q_{D-1} <- u_k.

Of the two equivalent designs — the MPC on xi with a DARE of the augmented system, or the
delay-free MPC started from the state predicted D samples ahead over the known queue — this
module implements the second, because it keeps every structure of the offset-free design above
(disturbance model, observer and target calculation as in Pannocchia & Rawlings, "Disturbance
models for offset-free model-predictive control", AIChE J. 49(2), 2003, and Pannocchia,
Gabiccini & Artoni, "Offset-free MPC explained: novelties, subtleties, and applications",
IFAC-PapersOnLine 48(23), 2015), the QP's size and its compiled kernels:

* With cost on x only (zero weight on the queued inputs), the cost of x_{k+1} .. x_{k+D} does
  not depend on u_k, u_{k+1}, ..: the augmented problem is the delay-free one from x_{k+D|k}.
  The augmented DARE's value is xi' P_xi xi = sum_{t<D} x_{k+t}' Q x_{k+t} + x_{k+D}' P x_{k+D}
  (x_{k+t}, t <= D, fixed by xi), so its LQR is exactly u_k - u_s = -K e_{k+D|k} with the
  delay-free K, P (tested against scipy's DARE of the augmented system, 1e-10 V).  For the
  same reason the augmented N-move MPC with terminal cost P_xi has, up to a constant, the
  objective used here — stages e_{k+D} .. e_{k+D+N-1}, terminal e_{k+D+N}' P e_{k+D+N}, the
  same N moves — so the terminal cost stays the delay-free DARE solution P and the
  unconstrained MPC equals its (augmented) LQR for every horizon.
* The prediction, in deviation variables (the disturbance cancels, e+ = A e + B v):
      e_{k+D|k} = A^D e_k + sum_{j=0}^{D-1} A^(D-1-j) B (q_j - u0 - u_s)
  (``model.delay_prediction``, computed in the compiled sample), then the same condensed QP
  in the moves V = [v_k .. v_{k+N-1}] as they will be applied (over [t_{k+D}, t_{k+D+N})): the
  voltage bound on each of them and the current bounds on x_{k+D+1} .. x_{k+D+N}, the states
  the moves act on.  The currents during the delay, x_{k+1} .. x_{k+D}, are already decided
  by the queue; a bound on them could only make the QP infeasible, never change its optimum.
  The active-set tries, OSQP fallback and saturated-LQR failure move are unchanged.
* Offset-free target: (x_s, u_s) from d_hat as without delay (at a steady state the queue
  holds u_s, so the augmented target is [x_s; u_s; ..; u_s]).
* The observer's time update uses the voltage applied over the coming sample, q_0 (the queue
  head), not the one just computed.

``delay = 0`` is today's design bit for bit (nothing is predicted, the computed voltage is
applied and fed to the observer).  A delay-free design on a delayed loop (the scenario's
``control_delay_aware: false``) is a group with ``delay = 0`` whose output the subsystem
delays: it predicts from x_k and takes its own move as applied (for comparison only).

The per-sample arithmetic before and after the QP (observer, target, bounds, observer update) is
the compiled loop of ``sample.py``, the active-set tries that of ``active_set.py``.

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

from . import active_set, sample
from .active_set import BlockQPs, BlockSolutions, solve_blocks
from .model import IDX_CURRENT, IDX_GAP, NX, DiscreteModel, HalfMagnetLinearModel, delay_prediction
from .observer import IDX_DIST, NA, KalmanObserver, ObserverNoise
from .params import MPCParams
from .sample import (
    DelayPrediction,
    FilterGains,
    FilterPrediction,
    OperatingPoint,
    Sample,
    SampleMaps,
    step_post,
    step_pre,
)

_OK_STATUSES = (osqp.SolverStatus.OSQP_SOLVED, osqp.SolverStatus.OSQP_SOLVED_INACCURATE)


def dlqr(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: float) -> tuple[np.ndarray, np.ndarray]:
    """Discrete LQR for one half magnet: ``K`` (3,) with v = -K e, and DARE solution ``P``
    (3,3).
    """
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
    return CondensedQP(Phi=Phi, Gamma=Gamma, H=H, F=F, K_N=K_N, K=K, P=P)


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
    return np.linalg.solve(M, rhs_d[..., None])[..., 0], np.linalg.solve(M, rhs_r[..., None])[
        ..., 0
    ]


class MPCGroup:
    """Offset-free MPC of one group of ``n`` half magnets, one batched QP per step.

    Parameters
    ----------
    params : controller parameters
    model : linear models of the group's half magnets (arrays of shape (n,))
    s_des_m : desired gap [m], scalar or (n,)
    integral : (n,) bool, optional: False = this half magnet has no integral action of its own
        (its disturbance estimate is frozen).  Used for the middle half magnet of a bow magnet:
        three integrating gap loops on a rigid 2-DOF body would fight over the force split.
    delay : int >= 0, the computation delay [samples] the design accounts for: the voltage
        computed from the samples at t_k acts from t_{k+delay}.  0 (default): today's delay-free
        design.  With delay > 0, :meth:`step` needs the queued voltages and returns the voltage
        that will act ``delay`` samples later (see the module docstring, "Computation delay").

    Attributes
    ----------
    operating_point, filter_gains, filter_prediction, sample_maps : sample.OperatingPoint,
        sample.FilterGains, sample.FilterPrediction, sample.SampleMaps
        What the compiled sample (``sample.py``) computes from; read only.
    delay : int, the design's computation delay [samples]
    delay_prediction : sample.DelayPrediction
        A^D, the queued inputs' responses and the queue as the last :meth:`step` saw it
        (``model.delay_prediction``); read only.
    block_qps : active_set.BlockQPs
        The fixed part of every half magnet's QP block (active-set tries); read only.
    """

    def __init__(
        self,
        params: MPCParams,
        model: HalfMagnetLinearModel,
        s_des_m,
        integral=None,
        delay: int = 0,
    ) -> None:
        self.params = params
        self.model = model
        self.n = model.n
        n, N = self.n, params.horizon
        self.N = N
        self.s_des = np.broadcast_to(np.asarray(s_des_m, dtype=float), (n,)).copy()
        if not np.all((self.s_des > 0) & np.isfinite(self.s_des)):
            raise ValueError(f"s_des_m: {s_des_m!r} is out of range; allowed range (0, inf)")
        self.dm = model.discretize(params.Ts_s)
        A_d, G_q = delay_prediction(self.dm, delay)  # checks the delay
        self.delay = int(delay)
        self.delay_prediction = DelayPrediction(A_d, G_q, np.tile(model.u0, (self.delay, 1)))
        self.Q = np.diag([params.q_gap, params.q_gap_rate, params.q_current])
        self.qp = condense(self.dm, self.Q, params.r_voltage, N)
        self.observer = KalmanObserver(
            self.dm,
            ObserverNoise(
                params.obs_sigma_gap_m,
                params.obs_sigma_current_a,
                params.obs_sigma_accel_mps2,
                params.obs_proc_sigma_gap_rate_mps,
                params.obs_proc_sigma_current_a,
                params.obs_proc_sigma_disturbance_mps2,
            ),
            params.obs_use_acceleration,
            integral,
        )
        T_d, T_r = target_maps(self.dm)
        r = self.s_des - model.s0
        self._T_d = T_d  # (n, 4): per unit d (closed_loop.py reads it)
        self._T_0 = T_r * r[:, None]  # (n, 4): fixed set-point part
        self._build_constraints()
        self._setup_osqp()
        self._setup_fast_path()
        self._setup_kernels()
        self._forget_solutions()
        self.last_V = np.zeros((n, N))
        self.stats = dict(
            steps=0,
            qp_solves=0,
            block_solves=0,
            active_set_solves=0,
            refined=0,
            unconstrained_steps=0,
            failures=0,
            inaccurate=0,
            fallback_moves=0,
            solve_time_s=0.0,
            step_time_s=0.0,
            max_iter=0,
            last_status="none",
        )

    # ---------------------------------------------------------------- setup
    def _build_constraints(self) -> None:
        """Rows of the per-magnet constraint matrix Ac (n, nc, N) on V and their absolute
        bounds.
        """
        p, m, N, n = self.params, self.model, self.N, self.n
        rows = [np.broadcast_to(np.eye(N), (n, N, N)), self.qp.Gamma[:, :, IDX_CURRENT, :]]
        lo = [np.broadcast_to(-m.u_max[:, None], (n, N)), np.full((n, N), p.current_min_a)]
        hi = [
            np.broadcast_to(m.u_max[:, None], (n, N)),
            np.full((n, N), np.inf if p.current_max_a >= 1e9 else p.current_max_a),
        ]
        if p.gap_window_enable:
            rows.append(self.qp.Gamma[:, :, IDX_GAP, :])
            lo.append(np.full((n, N), p.gap_min_m))
            hi.append(np.full((n, N), p.gap_max_m))
        self.Ac = np.concatenate(rows, axis=1)
        self.c_lo = np.concatenate(lo, axis=1)
        self.c_hi = np.concatenate(hi, axis=1)
        self.nc = self.Ac.shape[1]

    def _setup_osqp(self) -> None:
        """Per-block OSQP problems (created on first use: most blocks rarely need one)."""
        # Per-block cost scaling leaves each (independent) block's optimum unchanged and brings
        # the Hessian to O(1) for OSQP's termination criteria.
        self._scale = 1.0 / np.mean(np.diagonal(self.qp.H, axis1=1, axis2=2), axis=1)
        self._solvers: list = [None] * self.n
        self._polish_set = np.zeros(self.n, dtype=bool)
        # constraint rows of V that are not the identity (the first N rows are the voltage moves)
        self._Ac_rest = np.ascontiguousarray(self.Ac[:, self.N :, :])
        # active-set tries (unscaled problem): V = V* - H^-1 A_W' y_W, A V = A V* - G[:, W] y_W
        Hinv = np.linalg.inv(self.qp.H)
        self._HA = np.ascontiguousarray(Hinv @ np.swapaxes(self.Ac, 1, 2))  # (n, N, nc)
        G = self.Ac @ self._HA  # (n, nc, nc)
        self._G = np.ascontiguousarray(0.5 * (G + np.swapaxes(G, 1, 2)))
        # row r of sample t takes its next-step guess from sample t + 1 (the last one repeats)
        t = np.arange(self.nc) % self.N
        self._shift = np.arange(self.nc) + (t < self.N - 1)
        self.block_qps = BlockQPs(self._G, self._HA, self._shift, self._scale)

    def _setup_fast_path(self) -> None:
        """One stacked linear map from ``e0`` (n, NX) to everything a step needs.

        Rows (per half magnet): V* (N), the free response of the constrained outputs (current,
        and the gap if the window is on; (nc - N)), and those outputs' response to V*
        (``Ac_rest V*``; (nc - N)).  One batched matmul replaces five einsums.
        """
        qp, N = self.qp, self.N
        K_aug = qp.K_N  # (n, N, NX)
        free = [qp.Phi[:, :, IDX_CURRENT, :]]
        base = [self.model.i0]
        if self.params.gap_window_enable:
            free.append(qp.Phi[:, :, IDX_GAP, :])
            base.append(self.model.s0)
        free = np.concatenate(free, axis=1)  # (n, nc-N, NX)
        pred = -np.matmul(self._Ac_rest, K_aug)  # (n, nc-N, NX)
        self._W_step = np.ascontiguousarray(np.concatenate([-K_aug, free, pred], axis=1))
        # absolute offset of the constrained outputs (i0, s0: repeated over the horizon) and the
        # target component under each (current, gap)
        base_rows = np.array([np.broadcast_to(b, (self.n,)) for b in base], float)
        xs_idx = [IDX_CURRENT] + ([IDX_GAP] if self.params.gap_window_enable else [])
        self.sample_maps = SampleMaps(
            self._T_0,
            self._T_d,
            self._W_step,
            self.c_lo,
            self.c_hi,
            np.ascontiguousarray(base_rows),
            np.array(xs_idx, np.int64),
            N,
        )

    def _setup_kernels(self) -> None:
        """The compiled kernels' structures and scratch arrays; the kernels loaded (or compiled).

        The kernels are called with plain tuples (see ``sample.py``).  The sample's arrays and the
        two estimates are written in place every step rather than allocated (the step's own
        intermediate results; nothing outside the step keeps them).  The warm-up writes scratch
        arrays only, so no state changes.
        """
        m, ob, n = self.model, self.observer, self.n
        # public: what the kernels compute from (read only)
        self.operating_point = OperatingPoint(m.s0, m.i0, m.u0, m.u_max)
        self.filter_gains = FilterGains(ob.C, ob.L, ob.use_acceleration)
        self.filter_prediction = FilterPrediction(ob.Aa, ob.Ba)
        # the same as the plain tuples the kernels are called with
        self._gains_t, self._pred_t = tuple(self.filter_gains), tuple(self.filter_prediction)
        self._op_t, self._maps_t = tuple(self.operating_point), tuple(self.sample_maps)
        self._qps_t = tuple(self.block_qps)
        self._delay_t = tuple(self.delay_prediction)
        self._scratch = Sample.empty(n, self.N, self.nc)
        self._scratch_t = tuple(self._scratch)
        self._x_filt, self._x_pred = np.empty((n, NA)), np.empty((n, NA))
        #: qp_mode 'auto' with active-set tries: the QP part of a sample is one compiled call
        self._one_call = self.params.qp_mode == "auto" and self.params.active_set_tries > 0
        # the kernels this group calls from here (~10 ms each to load): step_post after OSQP;
        # step_pre and the block solver only where a sample is not one call
        sample.compile_now(
            n,
            self.N,
            self.nc,
            self._gains_t,
            self._pred_t,
            self._op_t,
            self._maps_t,
            self._delay_t,
            ob.x_pred,
            pre=not self._one_call,
        )
        if not self._one_call:
            active_set.compile_now()
        else:
            pre = (self._gains_t, self._op_t, self._maps_t, self._delay_t)
            active_set.compile_sample_now(
                n, self.N, self.nc, pre, self._qps_t, self._pred_t, ob.x_pred
            )

    def _block_solver(self, j: int):
        """OSQP problem of half magnet ``j``'s block (same settings as one joint problem)."""
        s = self._solvers[j]
        if s is None:
            p = self.params
            s = osqp.OSQP()
            s.setup(
                sp.csc_matrix(np.triu(self.qp.H[j] * self._scale[j])),
                np.zeros(self.N),
                sp.csc_matrix(self.Ac[j]),
                np.full(self.nc, -1.0),
                np.full(self.nc, 1.0),
                warm_starting=True,
                polishing=p.osqp_polishing,
                verbose=False,
                eps_abs=p.osqp_eps_abs,
                eps_rel=p.osqp_eps_rel,
                max_iter=p.osqp_max_iter,
                rho=p.osqp_rho,
                adaptive_rho_interval=25,
            )
            self._solvers[j] = s
            self._polish_set[j] = p.osqp_polishing
        return s

    # ---------------------------------------------------------------- public API
    def lqr_gain(self) -> np.ndarray:
        """LQR gains (n, NX): du - u_s = -K (x - x_s), x = [ds, ds_dot, di] (SI units)."""
        return self.qp.K.copy()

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
        self._forget_solutions()
        self.last_V = np.zeros((self.n, self.N))

    def step(self, s_meas, a_meas, i_meas, queued=None) -> np.ndarray:
        """One controller sample.

        Parameters
        ----------
        s_meas : (n,) gap at the GMUs [m]
        a_meas : (n,) vertical magnet acceleration z_ddot at the GMUs [m/s^2] (ignored if
            ``obs_use_acceleration`` is false)
        i_meas : (n,) coil currents [A]
        queued : (delay, n) the voltages computed at the previous ``delay`` samples and not yet
            applied, absolute [V]; row 0 acts over the coming sample (the observer is propagated
            with it), row delay-1 was computed at the previous sample.  Required if
            ``delay > 0``, ignored otherwise (a delay-free design does not know the queue).

        Returns
        -------
        (n,) absolute coil voltages [V] to apply over one Ts (ZOH) ``delay`` samples from now
        (at once if ``delay`` is 0), within [-u_max, u_max].
        """
        t0 = time.perf_counter()
        if self.delay:
            self._set_queue(queued)
        if self._one_call:
            V, u = self._solve_sample(s_meas, a_meas, i_meas)
        else:
            smp = self._sample(s_meas, a_meas, i_meas)
            if self.params.qp_mode == "auto" and smp.feasible.all():
                V = smp.V_star.copy()  # the sample's arrays are reused next step
                self.stats["unconstrained_steps"] += 1
            else:
                V = self._solve_qp(smp)
            u = self._apply(V[:, 0], smp.u_s)
        self.last_V = V
        self.stats["steps"] += 1
        self.stats["step_time_s"] += time.perf_counter() - t0
        return u

    # ---------------------------------------------------------------- internals
    def _set_queue(self, queued) -> None:
        """Copy the queued voltages (delay, n) [V] into the kernels' queue (checked)."""
        q = np.asarray(queued, dtype=float) if queued is not None else None
        if q is None or q.shape != (self.delay, self.n):
            got = None if q is None else q.shape
            raise ValueError(
                f"queued: shape {got} is not allowed; allowed voltages of shape "
                f"(delay, n) = ({self.delay}, {self.n})"
            )
        self.delay_prediction.queue[...] = q

    def _forget_solutions(self) -> None:
        """Drop the previous step's block solutions (warm starts and active-set guesses)."""
        self._prev = BlockSolutions.empty(self.n, self.N, self.nc)
        #: the buffer the next solved step writes its block solutions to (then swapped)
        self._next = BlockSolutions.empty(self.n, self.N, self.nc)

    def _sample(self, s_meas, a_meas, i_meas) -> Sample:
        """Observer correction, target, LQR sequence V*, bounds of a sample (``sample.step_pre``).

        Returns the group's scratch :class:`Sample`, valid until the next sample.
        """
        ob = self.observer
        s_meas = np.array(s_meas, float)
        i_meas = np.array(i_meas, float)
        a_meas = np.array(a_meas, float) if ob.use_acceleration else s_meas
        step_pre(
            s_meas,
            a_meas,
            i_meas,
            ob.x_pred,
            self._gains_t,
            self._op_t,
            self._maps_t,
            self._delay_t,
            self._x_filt,
            self._scratch_t,
        )
        ob.x_filt = self._x_filt
        return self._scratch

    def _apply(self, V0, u_s) -> np.ndarray:
        """Applied voltage [V] for the first move ``V0`` (n,); observer time update (step_post)."""
        ob = self.observer
        u = np.empty(self.n)
        step_post(
            np.ascontiguousarray(V0),
            u_s,
            self._op_t,
            self._pred_t,
            ob.x_filt,
            self._delay_t,
            self._x_pred,
            u,
        )
        ob.x_pred = self._x_pred
        return u

    def _refine(self, s, res):
        """Re-solve a block whose polishing failed, 1000x tighter, warm-started from ``res``.

        A lone block stops at OSQP's tolerance on its own residuals (in the joint problem the
        other blocks kept it iterating far beyond): without a polished active set the first move
        can then be off by ~1e-2 V; ADMM at 1e-3 of the tolerance brings it to < 1e-6 V.
        """
        p = self.params
        self.stats["refined"] += 1
        s.update_settings(eps_abs=p.osqp_eps_abs * 1e-3, eps_rel=p.osqp_eps_rel * 1e-3)
        s.warm_start(x=res.x, y=res.y)
        res2 = s.solve(raise_error=False)
        s.update_settings(eps_abs=p.osqp_eps_abs, eps_rel=p.osqp_eps_rel)
        return res2 if res2.info.status_val in _OK_STATUSES and res2.x is not None else res

    def _solve_sample(self, s_meas, a_meas, i_meas) -> tuple[np.ndarray, np.ndarray]:
        """(V, u) of the sample: ``active_set.sample_step`` (the observer, V*, the active-set
        solves, the observer update in one compiled call), OSQP for the blocks it leaves, as
        :meth:`_sample` + :meth:`_solve_qp` + :meth:`_apply` would (the same numbers; qp_mode
        'auto' only).  ``solve_time_s`` counts the compiled call of the samples that solved a QP
        (their observer arithmetic included, ~2 us) and their OSQP solves.
        """
        st, new, ob, smp = self.stats, self._next, self.observer, self._scratch
        s_meas = np.ascontiguousarray(s_meas, dtype=float)  # read only: no copy needed
        i_meas = np.ascontiguousarray(i_meas, dtype=float)
        a_meas = np.ascontiguousarray(a_meas, dtype=float) if ob.use_acceleration else s_meas
        V, u = np.empty((self.n, self.N)), np.empty(self.n)
        t0 = time.perf_counter()
        n_todo, n_cert, done = active_set.sample_step(
            s_meas, a_meas, i_meas, ob.x_pred, self._gains_t, self._op_t, self._maps_t,
            self._delay_t, self._x_filt, self._scratch_t, self._qps_t,
            self.params.active_set_tries, tuple(self._prev), V, tuple(new), self._pred_t,
            self._x_pred, u,
        )  # fmt: skip
        ob.x_filt = self._x_filt
        if not n_todo:
            st["unconstrained_steps"] += 1
        else:
            st["active_set_solves"] += n_cert
            failed, worst_status, status_txt = 0, None, "solved"
            if not done:
                todo = np.flatnonzero(~smp.feasible & ~new.ok)
                failed, worst_status, status_txt = self._osqp_blocks(todo, smp, V, new)
            self._qp_done(time.perf_counter() - t0, failed, worst_status, status_txt)
            self._prev, self._next = new, self._prev
            if not done:  # step_post in Python, after the OSQP blocks (writes self._x_pred)
                u = self._apply(V[:, 0], smp.u_s)
        ob.x_pred = self._x_pred
        return V, u

    def _qp_done(self, solve_s: float, failed: int, worst_status, status_txt: str) -> None:
        """The statistics of one solved QP step."""
        st = self.stats
        st["solve_time_s"] += solve_s
        st["qp_solves"] += 1
        st["last_status"] = worst_status if worst_status is not None else status_txt
        if failed:
            st["failures"] += 1
            st["fallback_moves"] += failed

    def _solve_qp(self, smp: Sample) -> np.ndarray:
        """Solve the blocks that need it; a failed block gets its (saturated) LQR sequence."""
        auto = self.params.qp_mode == "auto"
        todo = np.flatnonzero(~smp.feasible) if auto else np.arange(self.n)
        V = smp.V_star.copy()
        # this step's solved blocks: the next step's warm starts and first active-set guesses
        new = BlockSolutions.empty(self.n, self.N, self.nc)
        st = self.stats
        t0 = time.perf_counter()
        if auto and self.params.active_set_tries and todo.size:
            n_cert = solve_blocks(
                todo,
                self._qps_t,
                tuple(smp),
                self.params.active_set_tries,
                tuple(self._prev),
                V,
                tuple(new),
            )
            st["active_set_solves"] += n_cert
            if n_cert:
                todo = todo[~new.ok[todo]]
        failed, worst_status, status_txt = self._osqp_blocks(todo, smp, V, new)
        self._qp_done(time.perf_counter() - t0, failed, worst_status, status_txt)
        self._prev = new
        return V

    def _osqp_blocks(self, todo: np.ndarray, smp: Sample, V: np.ndarray, new: BlockSolutions):
        """OSQP solves of the blocks ``todo``: optima into ``V`` and ``new``.

        Returns (failed blocks, status of the first failure or None, status text of the solves).
        A failed block keeps V*; its first move is clipped to the voltage bounds by step().
        """
        prev, st = self._prev, self.stats
        failed, worst_status, status_txt = 0, None, "solved"
        q = None
        for j in todo.tolist():
            if q is None:
                q = np.einsum("nki,ni->nk", self.qp.F, smp.e0) * self._scale[:, None]
            st["block_solves"] += 1
            s = self._block_solver(j)
            s.update(q=q[j], l=smp.lo[j], u=smp.hi[j])
            # With V* feasible (qp_mode 'always') the optimum has no active set, so polishing
            # has nothing to do (and OSQP 1.1 would print a notice on every solve).
            polish = self.params.osqp_polishing and not smp.feasible[j]
            if polish != self._polish_set[j]:
                s.update_settings(polishing=polish)
                self._polish_set[j] = polish
            if prev.ok[j]:  # shifted previous solution, last move repeated
                Vp = prev.V[j]
                s.warm_start(x=np.concatenate([Vp[1:], Vp[-1:]]), y=prev.y[j])
            else:
                s.warm_start(x=smp.V_star[j], y=np.zeros(self.nc))
            res = s.solve(raise_error=False)
            if (
                polish
                and res.info.status_val == osqp.SolverStatus.OSQP_SOLVED
                and res.info.status_polish != 1
            ):
                res = self._refine(s, res)
            st["max_iter"] = max(st["max_iter"], int(res.info.iter))
            status = res.info.status_val
            x = None if res.x is None else np.asarray(res.x)
            if status in _OK_STATUSES and x is not None and np.all(np.isfinite(x)):
                if status == osqp.SolverStatus.OSQP_SOLVED_INACCURATE:
                    st["inaccurate"] += 1
                    status_txt = res.info.status
                V[j] = x
                y = np.asarray(res.y)
                tol_y = 1e-9 * max(np.abs(y).max(), 1e-300)
                new.ok[j] = True
                new.V[j], new.y[j], new.up[j], new.dn[j] = x, y, y > tol_y, y < -tol_y
            else:
                failed += 1
                if worst_status is None:
                    worst_status = res.info.status
        return failed, worst_status, status_txt
