"""Infinite guideway: a ring of identical beams with moving system boundaries.

Paper section II-B, eq. (6)-(7). Beam ``b`` (global index, may be negative)
spans ``b L <= x < (b+1) L`` (half-open: a force on a pillar belongs to the beam
it enters). The ring always holds the contiguous beams ``b_lo ... b_lo+n-1``;
which ring slot holds which beam is arbitrary and only kept in ``beam_ids``.
When the rearmost force has left beam ``b_lo`` and ``b_lo`` is more than
``extra_behind`` beams behind that force's beam, the slot is reset (plane, at
rest: q = q' = 0) and re-used as beam ``b_lo + n`` ahead. The state size never
depends on the distance travelled.

Each beam's modal coordinates obey q'' + 2 zeta omega q' + omega^2 q = Phi^T p(t).
``step`` integrates them exactly for a modal load that varies linearly over the
step (first-order hold between the force positions at step start and end),
with discretisation matrices cached per step size.  The modal loads and the update are one
compiled loop (:func:`_step_kernel`), the equivalent nodal loads another
(:func:`_nodal_loads_kernel`); their numpy formulations are the oracles of the package's tests
(``test/guideway_oracles.py``).

The kernels take their inputs grouped in :class:`RingGeometry` and :class:`FohDiscretisation`,
each as the NamedTuple or as the plain tuple of its fields: numba types a plain tuple in its
compiled dispatcher but a NamedTuple in Python (about 1 us more per call, measured), so the
per-step callers keep plain tuples and the kernels re-wrap them.
"""

from __future__ import annotations

import math
from collections import OrderedDict
from typing import NamedTuple

import numpy as np
from numba import njit
from scipy.linalg import expm

from .beam import Beam
from .state import _rail_kernel

#: discretisations kept per Guideway (one per distinct step size); bounded so memory stays constant
_MAX_CACHED_STEPS = 8


class RingGeometry(NamedTuple):
    """Where the ring's beams lie: what the compiled kernels need to place a global position.

    Attributes
    ----------
    b_lo : int
        Global index of the rearmost beam held by the ring.
    slot_by_offset : ndarray of intp, shape (n_beams,)
        Ring slot holding beam ``b_lo + k``.
    span_m : float
        Beam length L [m].
    element_m : float
        Finite-element length L_i [m].
    n_elements : int
        Finite elements per beam.
    """

    b_lo: int
    slot_by_offset: np.ndarray
    span_m: float
    element_m: float
    n_elements: int


class FohDiscretisation(NamedTuple):
    """Exact step s(h) = Ad s(0) + B0 f0 + B1 f1 of unit-mass modal oscillators, s = [q, q'].

    Attributes
    ----------
    Ad : ndarray, shape (n_modes, 2, 2)
        State transition per mode [-, s; 1/s, -].
    B0, B1 : ndarray, shape (n_modes, 2)
        Input maps of the modal load at step start and end [s^2, s] (per N of modal load).
    """

    Ad: np.ndarray
    B0: np.ndarray
    B1: np.ndarray


def n_required(train_length_m: float, span_m: float) -> int:
    """Beams in the ring for a train, eq. (6)-(7): ceil(l_vehicle / l_beam) + 1 + 2.

    Parameters
    ----------
    train_length_m : float
        Distance from the first to the last force (or vehicle length) [m], >= 0.
    span_m : float
        Beam length [m], > 0.
    """
    if not (math.isfinite(train_length_m) and train_length_m >= 0.0):
        raise ValueError(f"train_length_m: {train_length_m!r} out of range; allowed [0, inf)")
    if not (math.isfinite(span_m) and span_m > 0.0):
        raise ValueError(f"span_m: {span_m!r} out of range; allowed (0, inf)")
    return int(math.ceil(train_length_m / span_m)) + 1 + 2


def foh_discretisation(omega: np.ndarray, zeta: float, h: float) -> FohDiscretisation:
    """Exact discretisation of damped modal oscillators under a first-order-hold load.

    For q'' + 2 zeta omega q' + omega^2 q = f(t), f linear from f0 to f1 over
    [0, h], the state s = [q, q'] advances exactly as

        s(h) = Ad s(0) + B0 f0 + B1 f1.

    Parameters
    ----------
    omega : ndarray, shape (n,)
        Natural circular frequencies [rad/s].
    zeta : float
        Damping ratio [-].
    h : float
        Step [s].

    Returns
    -------
    FohDiscretisation
        ``Ad`` (n, 2, 2), ``B0``, ``B1`` (n, 2): per mode [s^2, s^2 / s] input maps (for unit
        modal mass); unpacks as ``Ad, B0, B1``.
    """
    n = omega.size
    Ad = np.empty((n, 2, 2))
    B0 = np.empty((n, 2))
    B1 = np.empty((n, 2))
    for k, w in enumerate(omega):  # once per (mode, h), then cached
        # augmented exponential: x' = A x + B u, u' = v / h, v' = 0 gives [Ad, Gamma_a, Gamma_b]
        Mx = np.zeros((4, 4))
        Mx[0:2, 0:2] = np.array([[0.0, 1.0], [-w * w, -2.0 * zeta * w]]) * h
        Mx[1, 2] = h
        Mx[2, 3] = 1.0
        E = expm(Mx)
        Ad[k] = E[0:2, 0:2]
        ga, gb = E[0:2, 2], E[0:2, 3]
        B0[k] = ga - gb
        B1[k] = gb
    return FohDiscretisation(Ad, B0, B1)


def _nodal_state_map(mode_nodes: np.ndarray) -> np.ndarray:
    """The matrix (2 n_modes, 4 n_nodes) that maps a slot's [q, q̇] to its nodal [w, φ, ẇ, φ̇]
    at every node, node-major (one matrix product gives :meth:`Guideway.nodal_state`).

    ``mode_nodes`` : (n_nodes, 2, n_modes) the modes' nodal [w, φ] (``Beam.mode_nodes``).
    """
    n_nodes, _, n_modes = mode_nodes.shape
    out = np.zeros((2 * n_modes, n_nodes, 4))
    out[:n_modes, :, 0:2] = mode_nodes.transpose(2, 0, 1)
    out[n_modes:, :, 2:4] = mode_nodes.transpose(2, 0, 1)
    return out.reshape(2 * n_modes, 4 * n_nodes)


class Guideway:
    """Ring of ``n_beams`` identical beams realising an infinite pillared guideway.

    Parameters
    ----------
    beam : Beam
        The span model shared by all beams.
    n_beams : int
        Ring size (>= 1); see :meth:`for_train` for eq. (6)-(7).
    first_beam : int
        Global index of the rearmost beam held initially.
    extra_behind : int
        Beams kept behind the beam of the rearmost force before recycling.

    Attributes
    ----------
    beam_ids : ndarray of int, shape (n_beams,)
        Global beam index held by each ring slot.
    q, qd : ndarray, shape (n_beams, n_modes)
        Modal coordinates and their rates of every slot.
    """

    def __init__(self, beam: Beam, n_beams: int, first_beam: int = 0, extra_behind: int = 0):
        if isinstance(n_beams, bool) or int(n_beams) != n_beams or n_beams < 1:
            raise ValueError(f"n_beams: {n_beams!r} out of range; allowed integer >= 1")
        if isinstance(extra_behind, bool) or int(extra_behind) != extra_behind or extra_behind < 0:
            raise ValueError(f"extra_behind: {extra_behind!r} out of range; allowed integer >= 0")
        self.beam = beam
        self.n_beams = int(n_beams)
        self.n_modes = beam.n_modes
        self.extra_behind = int(extra_behind)
        self.L = beam.L
        self._b_lo = int(first_beam)
        self.beam_ids = self._b_lo + np.arange(self.n_beams, dtype=np.int64)
        # slot holding beam b_lo + k, for vectorised look-up
        self._slot_by_offset = np.arange(self.n_beams, dtype=np.intp)
        self.q = np.zeros((self.n_beams, self.n_modes))
        self.qd = np.zeros((self.n_beams, self.n_modes))
        self._psi_mid = beam.modal_shapes(np.array([0.5 * beam.L]))[0][0]
        self._state_map = _nodal_state_map(beam.mode_nodes)
        self._slots = np.arange(self.n_beams, dtype=np.intp)
        self._ring = self._ring_tuple()
        compile_kernels()
        self._disc: OrderedDict[float, tuple] = OrderedDict()

    @classmethod
    def for_train(
        cls, beam: Beam, train_length_m: float, extra_behind: int = 0, first_beam: int = 0
    ) -> "Guideway":
        """Ring sized by eq. (6)-(7) for a train of the given length, plus ``extra_behind``
        beams.
        """
        return cls(
            beam,
            n_required(train_length_m, beam.L) + int(extra_behind),
            first_beam=first_beam,
            extra_behind=extra_behind,
        )

    # -------------------------------------------------------------- bookkeeping
    @property
    def n_states(self) -> int:
        """Number of first-order states (2 n_beams n_modes)."""
        return self.q.size + self.qd.size

    @property
    def beam_range(self) -> tuple[int, int]:
        """(first, last) global beam index held by the ring."""
        return self._b_lo, self._b_lo + self.n_beams - 1

    @property
    def nbytes(self) -> int:
        """Bytes held by the ring's state and bookkeeping arrays."""
        return self.q.nbytes + self.qd.nbytes + self.beam_ids.nbytes + self._slot_by_offset.nbytes

    def _ring_tuple(self) -> tuple:
        """:class:`RingGeometry` of the ring now, as the plain tuple the kernels are called with.

        ``slot_by_offset`` is the ring's own array (updated in place), so only a move of
        ``b_lo`` needs a new tuple.
        """
        return (
            self._b_lo,
            self._slot_by_offset,
            float(self.L),
            float(self.beam.le),
            int(self.beam.n_elements),
        )

    def slot_of(self, beam_id: int) -> int | None:
        """Ring slot holding global beam ``beam_id``, or None if not in the ring."""
        off = int(beam_id) - self._b_lo
        return int(self._slot_by_offset[off]) if 0 <= off < self.n_beams else None

    def beam_index(self, x: np.ndarray) -> np.ndarray:
        """Global beam index of positions x [m]: b L <= x < (b+1) L, shape as x (int64).

        Pillar positions are the floats ``b * L``; x / L can round across them, so
        the floor is corrected by comparing with those products.
        """
        x = np.asarray(x, dtype=float)
        b = np.floor(x / self.L).astype(np.int64)
        return b + (x >= (b + 1) * self.L).astype(np.int64) - (x < b * self.L).astype(np.int64)

    def _reject_position(self, x: np.ndarray, bad: int, name: str) -> None:
        """Raise the ValueError for positions ``x`` of which a kernel found ``x[bad]`` off ring.

        The message names the first problem among all of them: a position that is not finite,
        one behind the ring (its beam's state has been recycled) or one ahead of it.
        """
        x = np.atleast_1d(np.asarray(x, dtype=float))
        if not np.all(np.isfinite(x)):
            raise ValueError(f"{name}: positions must be finite")
        b = self.beam_index(x)
        off = b - self._b_lo
        if x.size and off.min() < 0:
            raise ValueError(
                f"{name}: position {x[off.argmin()]:g} m lies on beam {b.min()} behind the ring "
                f"(beams {self.beam_range[0]}..{self.beam_range[1]}); its state has been recycled"
            )
        inside = off < self.n_beams
        if not np.all(inside):
            raise ValueError(
                f"{name}: position {x[~inside].max():g} m lies ahead of the ring "
                f"(beams {self.beam_range[0]}..{self.beam_range[1]}); call update_boundaries or "
                "enlarge the ring"
            )
        raise ValueError(f"{name}: position {x[bad]!r} m is not on a beam of the ring")

    # ------------------------------------------------------------- observation
    def midspan_deflection(self, beam_id: int) -> float | None:
        """Mid-span deflection of global beam ``beam_id`` [m, down].

        0.0 for beams ahead of the ring (plane, at rest); None for beams behind it
        (recycled, no longer known).
        """
        off = int(beam_id) - self._b_lo
        if off < 0:
            return None
        if off >= self.n_beams:
            return 0.0
        return float(self._psi_mid @ self.q[self._slot_by_offset[off]])

    def ring_midspan_deflections(self) -> np.ndarray:
        """Mid-span deflection [m, down] of the beam in every ring slot, shape (n_beams,), slot
        order.
        """
        return self.q @ self._psi_mid

    def ring_midspan_rates(self) -> np.ndarray:
        """Rate of the mid-span deflection [m/s] of every ring slot, (n_beams,), slot order."""
        return self.qd @ self._psi_mid

    def nodal_coordinates(self) -> np.ndarray:
        """Nodal [w, phi] of every node of every ring slot, shape (n_beams, n_nodes, 2) [m,
        rad].
        """
        return self._nodal(self.q)

    def _nodal(self, q: np.ndarray) -> np.ndarray:
        """ψ q at every node, (n_beams, n_nodes, 2), from modal coordinates ``q`` (n_beams,
        n_modes): one matrix product (an einsum costs ~3x as much on the step's hot path).
        """
        modes = self.beam.mode_nodes  # (n_nodes, 2, n_modes)
        flat = modes.reshape(-1, modes.shape[2])
        return (q @ flat.T).reshape(q.shape[0], modes.shape[0], 2)

    def nodal_state(self) -> np.ndarray:
        """Nodal [w, phi, dw/dt, dphi/dt] of every node of every ring slot, shape (n_beams,
        n_nodes, 4).

        Units [m, rad, m/s, rad/s]; what the vehicle side needs to interpolate
        deflection and rate at its own points with eq. (2)-(3).
        """
        qq = np.concatenate((self.q, self.qd), axis=1)
        return (qq @ self._state_map).reshape(self.n_beams, self.beam.n_nodes, 4)

    def nodal_loads(self, x: np.ndarray, F: np.ndarray) -> np.ndarray:
        """Equivalent nodal forces/torques per ring slot, eq. (4)-(5).

        Parameters
        ----------
        x, F : array_like, shape (m,)
            Global force positions [m] (inside the ring) and forces [N, down].

        Returns
        -------
        ndarray, shape (n_beams, n_nodes, 2)
            [F_z, M_y] [N, N m] at every node of every slot.
        """
        x = np.array(np.atleast_1d(np.asarray(x, dtype=float)))
        F = _force_array(F, x.shape)
        out = np.zeros((self.n_beams, self.beam.n_nodes, 2))
        bad = _nodal_loads_kernel(x, F, self._ring, out)
        if bad >= 0:
            self._reject_position(x, bad, "x")
        return out

    # -------------------------------------------------------------- dynamics
    def discretisation(self, h: float) -> FohDiscretisation:
        """Cached :func:`foh_discretisation` for step ``h`` [s]."""
        return FohDiscretisation(*self._discretisation_tuple(h))

    def _discretisation_tuple(self, h: float) -> tuple:
        """:meth:`discretisation` as the plain tuple the step kernel is called with (cached)."""
        key = float(h)
        d = self._disc.get(key)
        if d is None:
            d = tuple(foh_discretisation(self.beam.omega, self.beam.damping_ratio, key))
            self._disc[key] = d
            if len(self._disc) > _MAX_CACHED_STEPS:
                self._disc.popitem(last=False)
        return d

    def step(self, h: float, x0: np.ndarray, x1: np.ndarray, F: np.ndarray) -> None:
        """Advance every ring beam by ``h`` seconds under moving point forces.

        Parameters
        ----------
        h : float
            Step [s], > 0.
        x0, x1 : array_like, shape (m,)
            Global force positions at step start and end [m]; both inside the ring.
        F : array_like, shape (m,) or scalar
            Force magnitudes held over the step [N, downward on the beam].

        Notes
        -----
        The modal load of every beam is taken linear in time between its values
        for the positions x0 and x1 (first-order hold); the oscillators are then
        advanced exactly. A force crossing a pillar in the step contributes
        to the beam behind at step start and to the beam ahead at step end, where
        its shape functions vanish.
        """
        if not (math.isfinite(h) and h > 0.0):
            raise ValueError(f"h: {h!r} out of range; allowed (0, inf) s")
        x0 = np.atleast_1d(np.asarray(x0, dtype=float))
        x1 = np.atleast_1d(np.asarray(x1, dtype=float))
        F = _force_array(F, x0.shape)
        if x1.shape != x0.shape:
            raise ValueError(f"x1: shape {x1.shape} differs from x0 shape {x0.shape}")
        if not np.isfinite(F).all():
            raise ValueError("F: forces must be finite")
        x01 = np.concatenate([x0, x1])
        bad = _step_kernel(
            x01,
            F,
            self._ring,
            self.beam.mode_polynomials,
            self._discretisation_tuple(h),
            self.q,
            self.qd,
        )
        if bad >= 0:  # nothing was changed
            self._reject_position(x01, bad, "x0/x1")

    def update_boundaries(self, x_rear: float) -> list[tuple[int, int]]:
        """Recycle beams the rearmost force has left, eq. (6)-(7) / Fig. 4.

        Parameters
        ----------
        x_rear : float
            Global position of the rearmost force [m].

        Returns
        -------
        list of (old_id, new_id)
            Beams reset to plane and at rest and re-used ahead, in order.
        """
        if not math.isfinite(x_rear):
            raise ValueError(f"x_rear: {x_rear!r} must be finite")
        x_rear, L = float(x_rear), float(self.L)
        b = math.floor(x_rear / L)  # beam_index for one float, without numpy
        b += int(x_rear >= (b + 1) * L) - int(x_rear < b * L)
        target = b - self.extra_behind
        if target <= self._b_lo:
            return []
        n = self.n_beams
        old_hi = self._b_lo + n  # first id not held
        old_ids = np.arange(self._b_lo, min(target, old_hi), dtype=np.int64)
        new_ids = np.arange(max(old_hi, target), target + n, dtype=np.int64)
        slots = self._slot_by_offset[old_ids - self._b_lo]
        self.beam_ids[slots] = new_ids
        self.q[slots] = 0.0
        self.qd[slots] = 0.0
        self._b_lo = target
        self._slot_by_offset[self.beam_ids - target] = self._slots
        self._ring = self._ring_tuple()
        return [(int(a), int(b)) for a, b in zip(old_ids, new_ids)]


def _force_array(F, shape: tuple) -> np.ndarray:
    """Forces [N] as a writeable contiguous float copy of ``shape`` (a scalar is broadcast).

    A copy: the compiled kernels have one signature for every caller (read-only or strided
    inputs would be typed, and compiled, separately).  Broadcasting only when needed, because
    ``np.broadcast_to`` costs ~2 us per call (measured), more than the copy.
    """
    F = np.asarray(F, dtype=float)
    return np.array(F if F.shape == shape else np.broadcast_to(F, shape))


@njit(cache=True, error_model="numpy")
def _ring_coords(x, ring):
    """(slot, element, xi) of a global position on the :class:`RingGeometry` ``ring``, or slot -1
    if it is not finite or not on a ring beam.
    """
    L, le, n_el = ring.span_m, ring.element_m, ring.n_elements
    n_beams = ring.slot_by_offset.shape[0]
    if not np.isfinite(x):
        return -1, 0, 0.0
    b = np.floor(x / L)
    if x >= (b + 1) * L:  # x / L rounded across a pillar: the products decide, as beam_index
        b += 1
    elif x < b * L:
        b -= 1
    off = int(b) - ring.b_lo
    if off < 0 or off >= n_beams:
        return -1, 0, 0.0
    xl = min(max(x - b * L, 0.0), L)
    sx = xl * (1.0 / le)
    e = min(int(sx), n_el - 1)
    return ring.slot_by_offset[off], e, sx - e


@njit(cache=True, error_model="numpy")
def _nodal_loads_kernel(x, F, ring, out):
    """Equivalent nodal [F_z, M_y] of point forces per ring slot, eq. (4)-(5), summed into ``out``.

    x, F : (m,) force positions [m] and forces [N, down]; ring : :class:`RingGeometry` (or its
    plain tuple); out : (n_beams, n_nodes, 2) [N, N m].  The weights are eq. (5): p = F N^T with
    N = [g1, -L_i g2, g3, -L_i g4].  Returns -1, or the index of the first position that is not on
    a ring beam.
    """
    ring = RingGeometry(*ring)
    le = ring.element_m
    for a in range(x.shape[0]):
        slot, e, xi = _ring_coords(x[a], ring)
        if slot < 0:
            return a
        xi2 = xi * xi
        xi3 = xi2 * xi
        Fa = F[a]
        out[slot, e, 0] += Fa * (1.0 - 3.0 * xi2 + 2.0 * xi3)
        out[slot, e, 1] += Fa * (xi - 2.0 * xi2 + xi3) * -le
        out[slot, e + 1, 0] += Fa * (3.0 * xi2 - 2.0 * xi3)
        out[slot, e + 1, 1] += Fa * (xi3 - xi2) * -le
    return -1


@njit(cache=True, error_model="numpy")
def _step_kernel(x01, F, ring, mode_poly, disc, q, qd):
    """One exact FOH step of every ring beam under point forces (see :meth:`Guideway.step`).

    x01 : (2 m,) force positions at step start then end [m]; F : (m,) forces [N];
    ring : :class:`RingGeometry`; mode_poly : (n_elements, 4, n_modes) power-basis coefficients
    of the mode shapes in xi (:attr:`Beam.mode_polynomials`); disc : :class:`FohDiscretisation`
    (each structure also as the plain tuple of its fields); q, qd : (n_beams, n_modes).
    The modal load of a force is F psi(x) (eq. 5 projected on the modes).
    Returns -1 after updating ``q``, ``qd`` in place, or the index of the first position that is
    not finite or not on a ring beam (then nothing is changed).
    """
    ring = RingGeometry(*ring)
    disc = FohDiscretisation(*disc)
    Ad, B0, B1 = disc.Ad, disc.B0, disc.B1
    n_beams, n_modes = q.shape
    m = F.shape[0]
    f = np.zeros((2, n_beams, n_modes))
    for a in range(2 * m):
        slot, e, xi = _ring_coords(x01[a], ring)
        if slot < 0:
            return a
        end = 1 if a >= m else 0
        Fa = F[a - m * end]
        for k in range(n_modes):
            c0, c1, c2, c3 = (
                mode_poly[e, 0, k],
                mode_poly[e, 1, k],
                mode_poly[e, 2, k],
                mode_poly[e, 3, k],
            )
            f[end, slot, k] += (c0 + xi * (c1 + xi * (c2 + xi * c3))) * Fa
    for s in range(n_beams):
        for k in range(n_modes):
            f0, f1 = f[0, s, k], f[1, s, k]
            qk, qdk = q[s, k], qd[s, k]
            q[s, k] = Ad[k, 0, 0] * qk + Ad[k, 0, 1] * qdk + B0[k, 0] * f0 + B1[k, 0] * f1
            qd[s, k] = Ad[k, 1, 0] * qk + Ad[k, 1, 1] * qdk + B0[k, 1] * f0 + B1[k, 1] * f1
    return -1


def compile_kernels() -> None:
    """Load (or compile) the guideway's kernels now rather than in the first step.

    The arguments have the types of the per-step calls (plain tuples, C-contiguous float64 and
    intp arrays), so no call compiles again.
    """
    ring = (0, np.zeros(1, np.intp), 1.0, 1.0, 1)
    disc = (np.zeros((1, 2, 2)), np.zeros((1, 2)), np.zeros((1, 2)))
    _step_kernel(
        np.zeros(0),
        np.zeros(0),
        ring,
        np.zeros((1, 4, 1)),
        disc,
        np.zeros((1, 1)),
        np.zeros((1, 1)),
    )
    _rail_kernel(np.zeros(1), (np.zeros(1, np.int64), 1.0, 1, np.zeros((1, 2, 4))))
    _nodal_loads_kernel(np.zeros(0), np.zeros(0), ring, np.zeros((1, 2, 2)))
