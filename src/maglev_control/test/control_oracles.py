"""Numpy formulations of the controller's compiled per-sample arithmetic (``sample.py``): the
oracles of the tests.

:func:`target` is the target calculation (x_s, u_s) = T_0 + T_d d; :class:`NumpyMPC` is an
:class:`MPCGroup` whose two compiled call sites (``_sample``: observer correction, target, LQR
sequence, bounds; ``_apply``: applied voltage and observer prediction) are numpy, batched over
the half magnets.  With a computation delay (``delay`` > 0) the deviation is predicted over the
queued voltages by iterating the model sample by sample, e+ = A e + B v (not the compiled
closed form A^D e + sum G_q v), and the observer takes the queue's head.  Only the group's public
structures are read.
"""

from __future__ import annotations

import numpy as np

from maglev_control.model import NX
from maglev_control.mpc import MPCGroup
from maglev_control.observer import IDX_DIST
from maglev_control.sample import Sample


def target(g: MPCGroup, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Target (x_s (n, 3), u_s (n,)) in deviation variables for disturbance ``d`` (n,) [m/s^2]."""
    maps = g.sample_maps
    t = maps.T_0 + maps.T_d * np.asarray(d, dtype=float)[:, None]
    return t[:, :NX], t[:, NX]


class NumpyMPC(MPCGroup):
    """:class:`MPCGroup` with the per-sample arithmetic before and after the QP in numpy."""

    def _setup_kernels(self) -> None:
        super()._setup_kernels()
        # the QP and step_post in one compiled call would bypass the numpy _apply
        self._one_call = False

    def _sample(self, s_meas, a_meas, i_meas) -> Sample:
        gains, op, ob = self.filter_gains, self.operating_point, self.observer
        y = np.empty((self.n, 3 if gains.use_acceleration else 2))
        y[:, 0] = np.asarray(s_meas, float) - op.s0
        y[:, 1] = np.asarray(i_meas, float) - op.i0
        if gains.use_acceleration:
            y[:, 2] = a_meas
        # measurement update x+ = x- + L (y - C x-), batched matmuls
        innov = y - np.matmul(gains.C, ob.x_pred[:, :, None])[:, :, 0]
        ob.x_filt = ob.x_pred + np.matmul(gains.L, innov[:, :, None])[:, :, 0]
        x_s, u_s = target(self, ob.x_filt[:, IDX_DIST])
        e0 = self._numpy_predict(ob.x_filt[:, :NX] - x_s, u_s)
        r = np.matmul(self.sample_maps.W, e0[:, :, None])[:, :, 0]
        N, nr = self.N, self.nc - self.N
        V_star = r[:, :N]  # = the LQR sequence
        lo, hi = self._numpy_bounds(x_s, u_s, r[:, N : N + nr])
        z = np.concatenate([V_star, r[:, N + nr :]], axis=1)  # Ac V*
        return Sample(e0, u_s, V_star, lo, hi, z, np.all((z >= lo) & (z <= hi), axis=1))

    def _numpy_predict(self, e, u_s):
        """e_{k+D|k} (n, 3): D samples of e+ = A e + B (q_t - u0 - u_s) over the queue."""
        for q in self.delay_prediction.queue:
            v = q - self.operating_point.u0 - u_s
            e = np.matmul(self.dm.A, e[:, :, None])[:, :, 0] + self.dm.B * v[:, None]
        return e

    def _numpy_bounds(self, x_s, u_s, free_rest):
        """Bounds (n, nc) on Ac V from the target and the free response of the rest rows."""
        maps, N = self.sample_maps, self.N
        off = np.empty((self.n, self.nc))
        off[:, :N] = (self.operating_point.u0 + u_s)[:, None]
        for r, (ix, base) in enumerate(zip(maps.xs_idx, maps.base)):
            free = free_rest[:, N * r : N * (r + 1)]
            off[:, N * (r + 1) : N * (r + 2)] = (base + x_s[:, ix])[:, None] + free
        return maps.c_lo - off, maps.c_hi - off

    def _apply(self, V0, u_s) -> np.ndarray:
        op, pred, ob = self.operating_point, self.filter_prediction, self.observer
        u = np.minimum(np.maximum(op.u0 + (u_s + V0), -op.u_max), op.u_max)
        # time update x- = Aa x+ + Ba du, du the voltage applied next (the queue's head)
        queue = self.delay_prediction.queue
        du = ((queue[0] if self.delay else u) - op.u0)[:, None]
        ob.x_pred = np.matmul(pred.Aa, ob.x_filt[:, :, None])[:, :, 0] + pred.Ba * du
        return u
