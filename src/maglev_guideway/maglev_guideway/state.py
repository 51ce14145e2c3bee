"""The guideway's output signal: nodal coordinates of the ring beams (paper Fig. 6, signal 1).

The vehicle side interpolates the rail deflection at its force application
points (FAPs) and gap measurement units (GMUs) from these nodal values with the
cubic Hermite polynomials of eq. (2)-(3).  Both the single-process and the
distributed run use exactly this path, so they give bit-identical numbers.  The path is a
compiled loop (:func:`_rail_kernel`, numba); :meth:`GuidewayState.rail_at_numpy` is the same
formula in numpy, kept as the reference the tests compare against.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit


def hermite_weights(xi: np.ndarray, le: float) -> tuple[np.ndarray, np.ndarray]:
    """Hermite shape functions of eq. (2) and their x-derivatives, paper sign convention.

    Parameters
    ----------
    xi : (m,) local coordinate in the element, 0..1
    le : element length [m]

    Returns
    -------
    g : (m, 4) weights for the element's nodal vector [w_i, φ_i, w_{i+1}, φ_{i+1}] so that
        ``w = g @ nodal`` (eq. 3 with φ = −∂w/∂x, hence the −L_i factors)
    dg : (m, 4) the same for ∂w/∂x [1/m]
    """
    xi = np.asarray(xi, dtype=float)
    xi2 = xi * xi
    xi3 = xi2 * xi
    g = np.stack(
        [1 - 3 * xi2 + 2 * xi3, -le * (xi - 2 * xi2 + xi3), 3 * xi2 - 2 * xi3, -le * (-xi2 + xi3)], axis=-1
    )
    dg = np.stack(
        [(-6 * xi + 6 * xi2) / le, -(1 - 4 * xi + 3 * xi2), (6 * xi - 6 * xi2) / le, -(-2 * xi + 3 * xi2)], axis=-1
    )
    return g, dg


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
    """

    beam_ids: np.ndarray
    span_m: float
    n_elements: int
    nodal: np.ndarray
    rigid: bool = False

    def rail_at(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Rail deflection w, slope ∂w/∂x and rate ∂w/∂t at global positions x (eq. 3).

        Positions on beams that are not in the ring are on beams at rest (ahead of the
        vehicle, or recycled behind it): zero.  Each returned array has the shape of ``x``.
        """
        x = np.asarray(x, dtype=float)
        if self.rigid:
            z = np.zeros_like(x)
            return z, z.copy(), z.copy()
        # writeable contiguous inputs (decoded messages are read-only views): one kernel signature
        w, wx, wt = _rail_kernel(np.array(x.ravel()), np.require(self.beam_ids, np.int64, ["C", "W"]),
                                 float(self.span_m), int(self.n_elements), np.require(self.nodal, float, ["C", "W"]))
        return w.reshape(x.shape), wx.reshape(x.shape), wt.reshape(x.shape)

    def rail_at_numpy(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`rail_at` in numpy (the reference of the compiled kernel)."""
        x = np.asarray(x, dtype=float)
        if self.rigid:
            z = np.zeros_like(x)
            return z, z.copy(), z.copy()
        L = self.span_m
        b = np.floor(x / L).astype(np.int64)
        # slot of each beam id; ids in the ring are contiguous but stored in ring order
        order = np.argsort(self.beam_ids)
        ids_sorted = self.beam_ids[order]
        pos = np.searchsorted(ids_sorted, b)
        pos_c = np.minimum(pos, len(ids_sorted) - 1)
        present = ids_sorted[pos_c] == b
        slot = order[pos_c]
        le = L / self.n_elements
        xl = x - b * L
        e = np.minimum(np.floor(xl / le).astype(np.int64), self.n_elements - 1)
        xi = xl / le - e
        g, dg = hermite_weights(xi, le)
        nod_i = self.nodal[slot, e]  # (m, 4): w, φ, ẇ, φ̇ at node i
        nod_j = self.nodal[slot, e + 1]
        vec_pos = np.stack([nod_i[:, 0], nod_i[:, 1], nod_j[:, 0], nod_j[:, 1]], axis=-1)
        vec_vel = np.stack([nod_i[:, 2], nod_i[:, 3], nod_j[:, 2], nod_j[:, 3]], axis=-1)
        w = np.einsum("mk,mk->m", g, vec_pos)
        wx = np.einsum("mk,mk->m", dg, vec_pos)
        wt = np.einsum("mk,mk->m", g, vec_vel)
        mask = present.astype(float)
        return w * mask, wx * mask, wt * mask


@njit(cache=True)
def _rail_kernel(x, beam_ids, L, n_el, nodal):
    """w, ∂w/∂x, ∂w/∂t at positions ``x`` (m,) from the ring's nodal values (eq. 2-3)."""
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
            continue                       # a beam at rest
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
