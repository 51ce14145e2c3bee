"""The guideway's output signal: nodal coordinates of the ring beams (paper Fig. 6, signal 1).

The vehicle side interpolates the rail deflection at its force application
points (FAPs) and gap measurement units (GMUs) from these nodal values with the
cubic Hermite polynomials of eq. (2)-(3).  Both the single-process and the
distributed run use exactly this path, so they give bit-identical numbers.  The path is one
compiled loop (:func:`_rail_kernel`, numba); its numpy formulation is the oracle of the
package's tests (``test/guideway_oracles.py``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numba import njit

from maglev_guideway.irregularity import RailGeometry


class NodalRing(NamedTuple):
    """What the rail kernel reads of a :class:`GuidewayState` (eq. 2-3).

    The kernel takes it as this NamedTuple or as the plain tuple of its fields: numba types a
    plain tuple in its compiled dispatcher, a NamedTuple in Python (about 1 us more per call,
    measured), so the per-step caller passes ``tuple(...)`` and the kernel re-wraps it.

    Attributes
    ----------
    beam_ids : ndarray of int64, shape (n_b,)
        Global beam index held by each ring slot (beam b spans [b L, (b+1) L)).
    span_m : float
        Beam length L [m].
    n_elements : int
        Finite elements per beam.
    nodal : ndarray, shape (n_b, n_nodes, 4)
        [w, φ, ẇ, φ̇] per node [m, rad, m/s, rad/s], w positive down, φ = −∂w/∂x.
    """

    beam_ids: np.ndarray
    span_m: float
    n_elements: int
    nodal: np.ndarray


@dataclass
class GuidewayState:
    """Nodal coordinates and velocities of every beam in the ring at one instant.

    Attributes
    ----------
    beam_ids : (n_b,) int, global beam index held by each ring slot (beam b spans [bL, (b+1)L))
    span_m : beam length L [m]
    n_elements : finite elements per beam
    nodal : (n_b, n_nodes, 4) [w, φ, ẇ, φ̇] per node [m, rad, m/s, rad/s], w positive down
    rigid : True for a rigid guideway (all zero)
    geometry : the rail's built shape (:class:`maglev_guideway.irregularity.RailGeometry`),
        added to the elastic deflection; None: the paper's plane beams
    """

    beam_ids: np.ndarray
    span_m: float
    n_elements: int
    nodal: np.ndarray
    rigid: bool = False
    geometry: RailGeometry | None = None

    def rail_at(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Rail deflection w, slope ∂w/∂x and rate ∂w/∂t at global positions x (eq. 3).

        Parameters
        ----------
        x : array_like, any shape
            Global positions [m].

        Returns
        -------
        w, w_x, w_t : ndarray, each of the shape of ``x``
            Rail position [m, down], slope [-] and rate at fixed x [m/s]: the elastic deflection
            plus the built geometry (static: no rate).  Positions on beams that are not in the
            ring are on beams at rest (ahead of the vehicle, or recycled behind it): no
            deflection.
        """
        x = np.asarray(x, dtype=float)
        w, wx, wt = self._elastic_at(x)
        if self.geometry is not None:
            g, gx = self.geometry.rail_at(x)
            w, wx = w + g, wx + gx
        return w, wx, wt

    def _elastic_at(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        if self.rigid:
            z = np.zeros_like(x)
            return z, z.copy(), z.copy()
        ring = (
            _kernel_array(self.beam_ids, np.int64),
            float(self.span_m),
            int(self.n_elements),
            _kernel_array(self.nodal, np.float64),
        )
        w, wx, wt = _rail_kernel(_kernel_array(x.ravel(), np.float64), ring)
        if x.ndim == 1:
            return w, wx, wt
        return w.reshape(x.shape), wx.reshape(x.shape), wt.reshape(x.shape)


def _kernel_array(a: np.ndarray, dtype) -> np.ndarray:
    """``a`` if it is a writeable C-contiguous array of ``dtype``, else such a copy.

    One kernel signature for every caller: decoded messages are read-only views, which numba
    would type (and compile) separately.
    """
    if a.dtype == dtype and a.flags.c_contiguous and a.flags.writeable:
        return a
    return np.array(a, dtype=dtype)


@njit(cache=True, error_model="numpy")
def _rail_kernel(x, ring):
    """w, ∂w/∂x, ∂w/∂t at positions ``x`` (m,) from the ring's nodal values (eq. 2-3).

    ``ring`` is a :class:`NodalRing` (or the plain tuple of its fields).  The weights are the
    Hermite polynomials g_H of eq. (2) with the −L_i factors of φ = −∂w/∂x (eq. 3).
    """
    ring = NodalRing(*ring)
    beam_ids, L, n_el, nodal = ring.beam_ids, ring.span_m, ring.n_elements, ring.nodal
    m = x.shape[0]
    w = np.zeros(m)
    wx = np.zeros(m)
    wt = np.zeros(m)
    le = L / n_el
    for a in range(m):
        b = np.floor(x[a] / L)
        slot = -1
        for k in range(beam_ids.shape[0]):
            if beam_ids[k] == b:
                slot = k
                break
        if slot < 0:
            continue  # a beam at rest
        xl = x[a] - b * L
        e = min(int(np.floor(xl / le)), n_el - 1)
        xi = xl / le - e
        xi2 = xi * xi
        xi3 = xi2 * xi
        g0 = 1 - 3 * xi2 + 2 * xi3
        g1 = -le * (xi - 2 * xi2 + xi3)
        g2 = 3 * xi2 - 2 * xi3
        g3 = -le * (-xi2 + xi3)
        d0 = (-6 * xi + 6 * xi2) / le
        d1 = -(1 - 4 * xi + 3 * xi2)
        d2 = (6 * xi - 6 * xi2) / le
        d3 = -(-2 * xi + 3 * xi2)
        ni = nodal[slot, e]
        nj = nodal[slot, e + 1]
        w[a] = g0 * ni[0] + g1 * ni[1] + g2 * nj[0] + g3 * nj[1]
        wx[a] = d0 * ni[0] + d1 * ni[1] + d2 * nj[0] + d3 * nj[1]
        wt[a] = g0 * ni[2] + g1 * ni[3] + g2 * nj[2] + g3 * nj[3]
    return w, wx, wt
