"""The guideway as a co-simulation subsystem (paper Fig. 6, the beam blocks).

Step protocol for step k (see docs/cosim.md):

1. ``output(k)`` -> :class:`GuidewayState` at t_k (nodal coordinates and velocities, signal 1);
2. ``advance(k, forces)`` consumes the magnet forces stamped k (signal 9) with their
   x-positions at t_k (signal 2), holds each force's magnitude over the step while it
   moves at the train speed, and advances the modal states to t_{k+1}; then recycles
   beams the rearmost force has left (moving system boundaries, eq. 6-7).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from maglev_guideway.state import GuidewayState


@dataclass
class GuidewayForces:
    """Magnet forces acting on the guideway during step k."""

    k: int
    x_fap_m: np.ndarray  # (n,) FAP x-positions at t_k [m]
    speed_m_s: float  # all forces move at the train speed during the step
    force_n: np.ndarray  # (n,) >= 0, downward on the beam [N]


class GuidewaySubsystem:
    """Wraps a :class:`maglev_guideway.guideway.Guideway` (or a rigid track) in the step protocol."""

    def __init__(self, guideway, h_s: float, rigid: bool = False, rigid_before_m: float | None = None) -> None:
        """``rigid_before_m``: the track before this x is rigid ground (an approach section):
        forces there do not load the beams, and the rail there does not move."""
        self.gw = guideway
        self.rigid_before = rigid_before_m
        self.h = float(h_s)
        self.rigid = bool(rigid)
        self.k = 0
        self.midspan_max_m = 0.0
        self.recycled = 0

    @property
    def span_m(self) -> float:
        return float(self.gw.beam.params.span_m)

    def output(self, k: int) -> GuidewayState:
        if k != self.k:
            raise RuntimeError(f"guideway: output for step {k} requested at step {self.k}")
        gw = self.gw
        nodal = gw.nodal_state() if not self.rigid else np.zeros((len(gw.beam_ids), gw.beam.params.n_elements + 1, 4))
        return GuidewayState(
            beam_ids=np.array(gw.beam_ids, dtype=np.int64),
            span_m=self.span_m,
            n_elements=int(gw.beam.params.n_elements),
            nodal=nodal,
            rigid=self.rigid,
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
        return ids, gw.ring_midspan_deflections(), gw.qd @ gw._psi_mid

    def nodal_loads(self, x: np.ndarray, F: np.ndarray) -> np.ndarray:
        """Equivalent nodal forces and torques (eq. 5) of forces F at x per ring slot, (n_slots, n_nodes, 2)."""
        if self.rigid:
            return np.zeros((len(self.gw.beam_ids), self.gw.beam.params.n_elements + 1, 2))
        x, F = np.asarray(x, float), np.asarray(F, float)
        if self.rigid_before is not None:
            on = x >= self.rigid_before
            x, F = x[on], F[on]
        return np.asarray(self.gw.nodal_loads(x, F))

    def advance(self, k: int, forces: GuidewayForces) -> None:
        if k != self.k or forces.k != k:
            raise RuntimeError(f"guideway: advance for step {k} with forces stamped {forces.k} at step {self.k}")
        x0 = np.asarray(forces.x_fap_m, dtype=float)
        x1 = x0 + forces.speed_m_s * self.h
        if not self.rigid:
            F = np.asarray(forces.force_n, dtype=float)
            x_rear = float(np.min(x1))
            if self.rigid_before is not None and x0.min() < self.rigid_before:
                # a force entering the first beam during the step starts at its support,
                # where every mode shape is zero: clipping x0 there is exact for the modal load
                on = x1 >= self.rigid_before
                x0, x1, F = np.maximum(x0[on], self.rigid_before), x1[on], F[on]
                x_rear = max(x_rear, self.rigid_before)
            self.gw.step(self.h, x0, x1, F)
            self.recycled += len(self.gw.update_boundaries(x_rear))
            mid = self.gw.ring_midspan_deflections()
            self.midspan_max_m = max(self.midspan_max_m, float(np.abs(mid).max()))
        self.k += 1

