"""The per-sample arithmetic of :class:`maglev_control.mpc.MPCGroup`, compiled with numba.

One controller sample of a group of n half magnets, before and after the QP (``mpc.py``):

* :func:`step_pre` — the Kalman filter's measurement update (``observer.py``:
  x+ = x- + L (y - C x-)), the target (x_s, u_s) = T_0 + T_d d_hat (``mpc.target_maps``), the
  deviation e0 = x - x_s, with a computation delay of D samples its prediction D samples ahead
  over the queued voltages, e0 <- A^D e0 + sum_j A^(D-1-j) B (q_j - u0 - u_s)
  (``model.delay_prediction``), the stacked fast-path product r = W e0 (V* = the LQR sequence,
  the free response of the constrained outputs and their response to V*), the bounds
  lo <= A V <= hi of the sample and whether V* satisfies them;
* :func:`step_post` — the computed voltage u = clip(u0 + u_s + V_0, +-u_max) and the filter's
  time update x- = Aa x + Ba (u_a - u0) with the voltage u_a applied over the coming sample: u
  itself without delay, else the head q_0 of the queue.

These loops are the controller's only implementation of that arithmetic; the numpy formulation
is the oracle of the package's tests (``test/control_oracles.py``).

Inputs are grouped in :class:`FilterGains`, :class:`FilterPrediction`, :class:`OperatingPoint`,
:class:`SampleMaps`, :class:`DelayPrediction` and :class:`Sample`.  The kernels take each as the
NamedTuple or as the plain tuple of its fields and re-wrap it first: numba types a plain tuple in
its compiled dispatcher but a NamedTuple in Python (about 1 us more per structure and call,
measured), so the per-sample caller passes plain tuples.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit


class FilterGains(NamedTuple):
    """Measurement update of a group's steady-state Kalman filter (``observer.KalmanObserver``).

    Attributes
    ----------
    C : (n, ny, 4) measurement matrix of xa = [ds, ds_dot, di, d]; y = [ds, di(, z_ddot)]
    L : (n, 4, ny) filter gain
    use_acceleration : bool, the accelerometer is the third measurement (ny = 3, else 2)
    """

    C: np.ndarray
    L: np.ndarray
    use_acceleration: bool


class FilterPrediction(NamedTuple):
    """Time update of a group's Kalman filter: xa' = Aa xa + Ba du.

    Attributes
    ----------
    Aa : (n, 4, 4) augmented state transition
    Ba : (n, 4) augmented voltage input [per V]
    """

    Aa: np.ndarray
    Ba: np.ndarray


class OperatingPoint(NamedTuple):
    """Operating point and voltage bound of every half magnet of a group, each (n,).

    Attributes
    ----------
    s0 : gap [m]; i0 : current [A]; u0 : voltage [V]; u_max : |u| <= u_max [V]
    """

    s0: np.ndarray
    i0: np.ndarray
    u0: np.ndarray
    u_max: np.ndarray


class SampleMaps(NamedTuple):
    """The fixed linear maps of a sample (formed at setup by ``MPCGroup``), N moves, nc rows.

    Attributes
    ----------
    T_0 : (n, 4) target [x_s; u_s] at d = 0, the set-point part [m, m/s, A, V]
    T_d : (n, 4) target per unit disturbance d [per m/s^2]
    W : (n, N + 2 (nc - N), 3) stacked map from e0: V* (N rows), free response of the
        constrained outputs (nc - N), their response to V* (nc - N)
    c_lo, c_hi : (n, nc) absolute bounds of the rows of A V (voltage moves, then each output
        over the horizon) [V, A, m], may be +-inf
    base : (n_out, n) absolute operating value of each constrained output (i0, then s0) [A, m]
    xs_idx : (n_out,) int64, component of x_s under each constrained output
    horizon : int, N
    """

    T_0: np.ndarray
    T_d: np.ndarray
    W: np.ndarray
    c_lo: np.ndarray
    c_hi: np.ndarray
    base: np.ndarray
    xs_idx: np.ndarray
    horizon: int


class DelayPrediction(NamedTuple):
    """The computation delay of a group: D samples between a voltage's measurement and its use.

    Attributes
    ----------
    A_d : (n, 3, 3) A^D (``model.delay_prediction``)
    G_q : (n, D, 3) A^(D-1-j) B: response at t_{k+D} to queued voltage j [per V]
    queue : (D, n) the voltages computed but not yet applied, absolute [V]: row 0 is applied over
        the coming sample, row D-1 was computed at the previous sample.  D = 0: no delay (the
        computed voltage is applied at once, nothing is predicted).
    """

    A_d: np.ndarray
    G_q: np.ndarray
    queue: np.ndarray


class Sample(NamedTuple):
    """What :func:`step_pre` forms for the QP of one sample (written in place).

    Attributes
    ----------
    e0 : (n, 3) state minus target, [ds, ds_dot, di] [m, m/s, A]
    u_s : (n,) target voltage deviation [V]
    V_star : (n, N) unconstrained optimum = the LQR sequence of moves [V]
    lo, hi : (n, nc) bounds on the rows A V
    z : (n, nc) A V*
    feasible : (n,) bool, lo <= z <= hi in every row (V* is the block's optimum)
    """

    e0: np.ndarray
    u_s: np.ndarray
    V_star: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    z: np.ndarray
    feasible: np.ndarray

    @classmethod
    def empty(cls, n: int, N: int, nc: int) -> "Sample":
        """Uninitialised arrays for :func:`step_pre` to fill."""
        return cls(
            np.empty((n, 3)),
            np.empty(n),
            np.empty((n, N)),
            np.empty((n, nc)),
            np.empty((n, nc)),
            np.empty((n, nc)),
            np.empty(n, dtype=np.bool_),
        )


@njit(cache=True, error_model="numpy")
def step_pre(s_meas, a_meas, i_meas, x_pred, obs, op, maps, delay, x_filt, out):
    """Observer correction, target, delay prediction, LQR sequence and constraint bounds.

    s_meas, a_meas, i_meas : (n,) gap [m], acceleration [m/s^2] (read only if
    ``obs.use_acceleration``) and current [A]; x_pred : (n, 4) a-priori estimate; obs :
    FilterGains; op : OperatingPoint; maps : SampleMaps; delay : DelayPrediction; writes x_filt
    (n, 4), the a-posteriori estimate, and ``out`` (:class:`Sample`; its e0 is the deviation at
    the first sample the new voltage acts on, t_{k+D}).
    """
    obs, op, maps, out = FilterGains(*obs), OperatingPoint(*op), SampleMaps(*maps), Sample(*out)
    delay = DelayPrediction(*delay)
    # three loops over the half magnets rather than helpers per half magnet: a call of a compiled
    # function with these structures costs about 40 ns (measured); 3 per half magnet add ~2 us
    r = np.empty((s_meas.shape[0], maps.W.shape[1]))
    _correct_and_target(s_meas, a_meas, i_meas, x_pred, obs, op, maps, x_filt, out)
    _predict_and_map(op, maps, delay, out, r)
    _bounds(x_filt, r, op, maps, out)


@njit(cache=True, error_model="numpy")
def _correct_and_target(s_meas, a_meas, i_meas, x_pred, obs, op, maps, x_filt, out):
    """Per half magnet j: x_filt = x_pred + L (y - C x_pred) and the target for d = x_filt[j, 3]
    (e0 = x - x_s and u_s into ``out``).
    """
    C, L, T_0, T_d = obs.C, obs.L, maps.T_0, maps.T_d
    e0, u_s = out.e0, out.u_s
    ny = C.shape[1]
    y = np.empty(ny)
    for j in range(s_meas.shape[0]):
        y[0] = s_meas[j] - op.s0[j]
        y[1] = i_meas[j] - op.i0[j]
        if obs.use_acceleration:
            y[2] = a_meas[j]
        for a in range(ny):
            v = y[a]
            for b in range(4):
                v -= C[j, a, b] * x_pred[j, b]
            y[a] = v  # innovation
        for b in range(4):
            v = x_pred[j, b]
            for a in range(ny):
                v += L[j, b, a] * y[a]
            x_filt[j, b] = v
        d = x_filt[j, 3]
        for b in range(3):
            e0[j, b] = x_filt[j, b] - (T_0[j, b] + T_d[j, b] * d)
        u_s[j] = T_0[j, 3] + T_d[j, 3] * d


@njit(cache=True, error_model="numpy")
def _predict_and_map(op, maps, delay, out, r):
    """Per half magnet j: with a delay (D > 0) e0 <- A^D e0 + sum_t G_q[t] (q_t - u0 - u_s), the
    deviation D samples ahead over the queued voltages; then r[j] = W e0 (V*, free and forced
    responses).
    """
    W, A_d, G_q, queue, e0 = maps.W, delay.A_d, delay.G_q, delay.queue, out.e0
    nq = queue.shape[0]
    e = np.empty(3)
    for j in range(e0.shape[0]):
        if nq > 0:
            for a in range(3):
                v = 0.0
                for b in range(3):
                    v += A_d[j, a, b] * e0[j, b]
                e[a] = v
            for t in range(nq):
                dv = queue[t, j] - op.u0[j] - out.u_s[j]
                for a in range(3):
                    e[a] += G_q[j, t, a] * dv
            e0[j, :] = e
        for a in range(W.shape[1]):
            v = 0.0
            for b in range(3):
                v += W[j, a, b] * e0[j, b]
            r[j, a] = v


@njit(cache=True, error_model="numpy")
def _bounds(x_filt, r, op, maps, out):
    """Per half magnet j: V* = r[j, :N], the bounds lo <= A V <= hi (absolute bounds minus the
    rows' offsets), z = A V* and whether V* is feasible, into ``out``.
    """
    N, T_0, T_d, base, xs_idx = maps.horizon, maps.T_0, maps.T_d, maps.base, maps.xs_idx
    c_lo, c_hi = maps.c_lo, maps.c_hi
    V_star, lo, hi, z = out.V_star, out.lo, out.hi, out.z
    nc = c_lo.shape[1]
    nr = nc - N
    for j in range(r.shape[0]):
        d = x_filt[j, 3]
        off = op.u0[j] + out.u_s[j]
        for t in range(N):
            V_star[j, t] = r[j, t]
            lo[j, t] = c_lo[j, t] - off
            hi[j, t] = c_hi[j, t] - off
            z[j, t] = r[j, t]
        for g in range(xs_idx.shape[0]):
            xs = T_0[j, xs_idx[g]] + T_d[j, xs_idx[g]] * d
            for t in range(N):
                c = N * (g + 1) + t
                off = base[g, j] + xs + r[j, N + N * g + t]
                lo[j, c] = c_lo[j, c] - off
                hi[j, c] = c_hi[j, c] - off
                z[j, c] = r[j, N + nr + N * g + t]
        ok = True
        for c in range(nc):
            if not (z[j, c] >= lo[j, c] and z[j, c] <= hi[j, c]):
                ok = False
                break
        out.feasible[j] = ok


@njit(cache=True, error_model="numpy")
def step_post(V0, u_s, op, pred, x_filt, delay, x_pred, u):
    """Computed voltage u = clip(u0 + u_s + V_0) and the observer's time update
    x- = Aa x + Ba (u_a - u0), u_a the voltage applied over the coming sample.

    V0, u_s : (n,) first move and target voltage deviation [V]; op : OperatingPoint; pred :
    FilterPrediction; x_filt : (n, 4) a-posteriori estimate; delay : DelayPrediction (u_a = its
    queue's head if it has one, else u); writes x_pred (n, 4) and u (n,) [V].
    """
    op, pred, delay = OperatingPoint(*op), FilterPrediction(*pred), DelayPrediction(*delay)
    queued = delay.queue.shape[0] > 0
    for j in range(op.u0.shape[0]):
        uj = min(max(op.u0[j] + (u_s[j] + V0[j]), -op.u_max[j]), op.u_max[j])
        u[j] = uj
        du = (delay.queue[0, j] if queued else uj) - op.u0[j]
        for a in range(4):
            v = 0.0
            for b in range(4):
                v += pred.Aa[j, a, b] * x_filt[j, b]
            x_pred[j, a] = v + pred.Ba[j, a] * du


def compile_now(
    n: int,
    N: int,
    nc: int,
    obs: tuple,
    pred: tuple,
    op: tuple,
    maps: tuple,
    delay: tuple,
    x_pred: np.ndarray,
    pre: bool = True,
) -> None:
    """Load (or compile) :func:`step_pre` (unless ``pre`` is false: a group whose samples are
    one compiled call never calls it on its own) and :func:`step_post` for a group's plain
    tuples.

    Outputs go to scratch arrays; nothing of the group changes.
    """
    step_post(np.zeros(n), np.zeros(n), op, pred, x_pred, delay, np.empty((n, 4)), np.empty(n))
    if not pre:
        return
    s0 = np.array(op[0], float)
    step_pre(
        s0,
        s0.copy(),
        np.array(op[1], float),
        x_pred,
        obs,
        op,
        maps,
        delay,
        np.empty((n, 4)),
        tuple(Sample.empty(n, N, nc)),
    )
