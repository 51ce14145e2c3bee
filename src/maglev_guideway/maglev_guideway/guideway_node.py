"""guideway_node: the infinite elastic guideway on the bus (thin wiring, no physics here).

Phases of step k:
  output  (no inputs)                       -> /guideway/nodal_state, /guideway/beam_ring, /guideway/midspan_deflection
  advance (/vehicle/magnet_force_fap @ k)   -> /guideway/nodal_loads; beams to t_{k+1}
"""
from __future__ import annotations

import sys

import numpy as np

from maglev_sim import msgs, topics as T
from maglev_sim.bus.base import QOS_LOCKSTEP
from maglev_sim.runtime import LockstepNode, Phase, check_finite

NODE_NAME = "guideway_node"


class GuidewayNode:
    def __init__(self, bus, sc, h_s: float, n_steps: int, models=None) -> None:
        from maglev_guideway.subsystem import GuidewayForces, GuidewaySubsystem
        from maglev_sim import bringup
        from maglev_sim.runtime import h_ns_of

        self._Forces = GuidewayForces
        if models is None:
            mech, _ = bringup.build_vehicle(sc)
            beam, gw = bringup.build_guideway(sc, mech.length_m)
            hm_names = list(mech.half_magnet_names)
        else:
            gw = models.guideway
            hm_names = list(models.mech.half_magnet_names)
        self.sub = GuidewaySubsystem(gw, h_s, rigid=(sc.guideway == "rigid"),
                                     rigid_before_m=0.0 if sc.approach == "rigid" else None)
        self.h_ns = h_ns_of(h_s)
        n_slots = len(gw.beam_ids)
        n_nodes = gw.beam.params.n_elements + 1
        self.names = T.nodal_names(n_slots, n_nodes)
        self.ring_names = T.slot_names(n_slots)
        self.load_names = T.load_names(n_slots, n_nodes)
        self.span = float(gw.beam.params.span_m)
        self.c_nodal = T.codec(T.T_NODAL, self.names)
        self.c_ring = T.codec(T.T_RING, self.ring_names)
        self.c_mid = T.codec(T.T_MIDSPAN, self.ring_names)
        self.c_loads = T.codec(T.T_NODAL_LOADS, self.load_names)
        self.ls = LockstepNode(
            bus, NODE_NAME, self.h_ns, n_steps, {T.T_FORCE: T.codec(T.T_FORCE, hm_names)},
            [Phase("output", (), self._output), Phase("advance", (T.T_FORCE,), self._advance)],
            validators={T.T_FORCE: check_finite(T.T_FORCE, ("position", "velocity", "effort"))},
        )
        self.p_nodal = self.ls.create_publisher(T.T_NODAL, msgs.JOINT_STATE, QOS_LOCKSTEP)
        self.p_ring = self.ls.create_publisher(T.T_RING, msgs.JOINT_STATE, QOS_LOCKSTEP)
        self.p_mid = self.ls.create_publisher(T.T_MIDSPAN, msgs.JOINT_STATE, QOS_LOCKSTEP)
        self.p_loads = self.ls.create_publisher(T.T_NODAL_LOADS, msgs.JOINT_STATE, QOS_LOCKSTEP)
        self.ls.declare_ready()

    def _output(self, k: int, _inputs) -> None:
        t_ns = k * self.h_ns
        st = self.sub.output(k)
        b_nodal, b_ring = T.encode_guideway_state(t_ns, st, self.c_nodal, self.c_ring, self.span)
        _, mid, mid_rate = self.sub.midspan_with_rate()
        self.p_nodal.publish_cdr(b_nodal)
        self.p_ring.publish_cdr(b_ring)
        self.p_mid.publish_cdr(self.c_mid.encode(t_ns, mid, mid_rate))

    def _advance(self, k: int, inputs) -> None:
        m = inputs[T.T_FORCE]
        x = np.asarray(m.position)
        F = np.asarray(m.effort)
        v = float(m.velocity[0]) if len(m.velocity) else 0.0
        loads = self.sub.nodal_loads(x, F)
        self.p_loads.publish_cdr(self.c_loads.encode(k * self.h_ns, loads.reshape(-1)))
        self.sub.advance(k, self._Forces(k, x, v, F))


def main(argv: list[str] | None = None) -> int:
    from maglev_sim.node_main import run_node

    return run_node(NODE_NAME, lambda bus, sc, h, n, args: GuidewayNode(bus, sc, h, n), argv)


if __name__ == "__main__":
    sys.exit(main())
