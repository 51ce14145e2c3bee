"""The guideway as a co-simulation subsystem (paper Fig. 6, the beam blocks).

Step protocol for step k (see docs/cosim.md):

1. ``output(k)`` -> :class:`GuidewayState` at t_k (nodal coordinates and velocities, signal 1);
2. ``advance(k, forces)`` consumes the magnet forces stamped k (signal 9) with their
   x-positions at t_k (signal 2), holds each force's magnitude over the step while it
   moves at the train speed, and advances the modal states to t_{k+1}; then recycles
   beams the rearmost force has left (moving system boundaries, eq. 6-7).

``set_state(k, q, qd, x_rear_m)`` replaces step 2 when something else has integrated the
ring (e.g. a tightly coupled reference integration): the subsystem jumps to step k with that
modal state.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from maglev_guideway.irregularity import RailGeometry
from maglev_guideway.state import GuidewayState


@dataclass
class GuidewayForces:
    """Magnet forces acting on the guideway during step k."""

    k: int
    x_fap_m: np.ndarray  # (n,) FAP x-positions at t_k [m]
    speed_m_s: float  # all forces move at the train speed during the step
    force_n: np.ndarray  # (n,) >= 0, downward on the beam [N]


class GuidewaySubsystem:
    """Wraps a :class:`maglev_guideway.guideway.Guideway` (or a rigid track) in the step
    protocol.
    """

    def __init__(
        self,
        guideway,
        h_s: float,
        rigid: bool = False,
        rigid_before_m: float | None = None,
        geometry: RailGeometry | None = None,
    ) -> None:
        """``rigid_before_m``: the track before this x is rigid ground (an approach section):
        forces there do not load the beams, and the rail there does not move.  ``geometry``: the
        rail's built shape, which every output carries (None: plane beams).
        """
        self.gw = guideway
        self.geometry = geometry
        self.rigid_before = rigid_before_m
        self.h = float(h_s)
        self.rigid = bool(rigid)
        self.k = 0
        self.recycled = 0

    @property
    def span_m(self) -> float:
        return float(self.gw.beam.params.span_m)

    def output(self, k: int) -> GuidewayState:
        """The ring's nodal coordinates and velocities at t_k (signal 1); k: the current step."""
        if k != self.k:
            raise RuntimeError(f"guideway: output for step {k} requested at step {self.k}")
        gw = self.gw
        nodal = (
            gw.nodal_state()
            if not self.rigid
            else np.zeros((len(gw.beam_ids), gw.beam.params.n_elements + 1, 4))
        )
        return GuidewayState(
            beam_ids=np.array(gw.beam_ids, dtype=np.int64),
            span_m=self.span_m,
            n_elements=int(gw.beam.params.n_elements),
            nodal=nodal,
            rigid=self.rigid,
            geometry=self.geometry,
        )

    def midspan(self) -> tuple[np.ndarray, np.ndarray]:
        """(beam_ids, mid-span deflection [m]) of every ring beam at the current step."""
        ids = np.array(self.gw.beam_ids, dtype=np.int64)
        if self.rigid:
            return ids, np.zeros(len(ids))
        return ids, self.gw.ring_midspan_deflections()

    def midspan_with_rate(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(beam_ids, mid-span deflection [m], its rate [m/s]) of every ring beam."""
        ids = np.array(self.gw.beam_ids, dtype=np.int64)
        if self.rigid:
            z = np.zeros(len(ids))
            return ids, z, z.copy()
        gw = self.gw
        return ids, gw.ring_midspan_deflections(), gw.ring_midspan_rates()

    def nodal_loads(self, x: np.ndarray, F: np.ndarray) -> np.ndarray:
        """Equivalent nodal forces and torques (eq. 5) of forces F at x per ring slot, (n_slots,
        n_nodes, 2).
        """
        if self.rigid:
            return np.zeros((len(self.gw.beam_ids), self.gw.beam.params.n_elements + 1, 2))
        x, F = np.asarray(x, float), np.asarray(F, float)
        if self.rigid_before is not None:
            on = x >= self.rigid_before
            x, F = x[on], F[on]
        return np.asarray(self.gw.nodal_loads(x, F))

    def advance(self, k: int, forces: GuidewayForces) -> None:
        """Advance the ring from t_k to t_{k+1} under the forces stamped ``k`` (signals 2, 9)."""
        if k != self.k or forces.k != k:
            raise RuntimeError(
                f"guideway: advance for step {k} with forces stamped {forces.k} at step {self.k}"
            )
        x0 = np.asarray(forces.x_fap_m, dtype=float)
        x1 = x0 + forces.speed_m_s * self.h
        if not self.rigid:
            F = np.asarray(forces.force_n, dtype=float)
            x_rear = float(x1.min())
            if self.rigid_before is not None and x0.min() < self.rigid_before:
                # a force entering the first beam during the step starts at its support,
                # where every mode shape is zero: clipping x0 there is exact for the modal load
                on = x1 >= self.rigid_before
                x0, x1, F = np.maximum(x0[on], self.rigid_before), x1[on], F[on]
                x_rear = max(x_rear, self.rigid_before)
            self.gw.step(self.h, x0, x1, F)
            self._moved(x_rear)
        self.k += 1

    def set_state(self, k: int, q: np.ndarray, qd: np.ndarray, x_rear_m: float) -> None:
        """Jump to step ``k`` with the ring's modal state ``q``, ``qd`` (the end of step k - 1).

        For a ring integrated elsewhere: ``q``, ``qd`` (n_beams, n_modes), the modal coordinates
        (w = ψ q, ψ in m per unit) and their rates [1/s], replace the state of every ring slot, in
        the slot order of the ring as it is before this call (``gw.q``); then, as at the end of
        :meth:`advance`, beams the rearmost force at ``x_rear_m`` [m] has left are recycled
        (eq. 6-7).  Afterwards ``output(k)`` is expected.  On a rigid track only the step counter
        changes (the beams never move).

        Raises
        ------
        ValueError
            If ``q`` or ``qd`` does not have the ring's shape, or ``x_rear_m`` is not finite.
        """
        gw = self.gw
        if not self.rigid:
            q, qd = np.asarray(q, dtype=float), np.asarray(qd, dtype=float)
            for name, a in (("q", q), ("qd", qd)):
                if a.shape != gw.q.shape:
                    raise ValueError(
                        f"{name}: shape {a.shape} differs from the ring's {gw.q.shape}"
                    )
            x_rear = float(x_rear_m)
            if not np.isfinite(x_rear):
                raise ValueError(f"x_rear_m: {x_rear_m!r} must be finite")
            if self.rigid_before is not None:  # as advance: forces on the approach load no beam
                x_rear = max(x_rear, self.rigid_before)
            gw.q[...] = q
            gw.qd[...] = qd
            self._moved(x_rear)
        self.k = int(k)

    def _moved(self, x_rear: float) -> None:
        """After the ring's state moved on: recycle the beams behind ``x_rear`` [m]."""
        self.recycled += len(self.gw.update_boundaries(x_rear))
