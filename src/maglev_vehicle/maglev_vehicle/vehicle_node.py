"""vehicle_node: vehicle mechanics + magnets on the bus (thin wiring, no physics here).

Phases of step k:
  output  (/guideway/nodal_state, /guideway/beam_ring @ k) -> gaps, motion, currents, forces, rail, state
  advance (/control/group<g>/voltage @ k for every group)  -> vehicle and magnets to t_{k+1}

Safety: before publishing step k the node checks the safe gap window and finiteness
(``cosim.scheduler.safety_check``, the direct scheduler's check); an unsafe step is not
published, the node reports a *physical* failure naming the cause and the run ends as
unstable with steps 0..k-1 recorded.  With ``stop_on_unsafe: false`` only non-finite values
stop the run (they cannot be sent on), and the summary flags the window violations.
"""
from __future__ import annotations

import sys

import numpy as np

from maglev_sim import msgs, topics as T
from maglev_sim.bus.base import QOS_LOCKSTEP
from maglev_sim.runtime import LockstepNode, Phase, PhysicalFailure, all_finite, check_finite

NODE_NAME = "vehicle_node"


class VehicleNode:
    def __init__(self, bus, sc, h_s: float, n_steps: int, models=None) -> None:
        from maglev_sim import bringup
        from maglev_sim.runtime import h_ns_of
        from maglev_vehicle.subsystem import VehicleSubsystem

        if models is None:
            mech, magnets = bringup.build_vehicle(sc)
            gw_params = bringup.build_guideway(sc, mech.length_m)[1]
            groups = bringup.build_groups(sc, mech)
        else:
            mech, magnets, gw_params, groups = models.mech, models.magnets, models.guideway, models.groups
        self.mech = mech
        self.sc = sc
        self.groups = [np.asarray(g, dtype=np.int64) for g in groups]
        loads = [(s.section, s.fraction, s.t_s) for s in sc.section_loads]
        self.sub = VehicleSubsystem(mech, magnets, sc.speed_m_s, h_s, substeps=sc.vehicle_substeps or 1,
                                    x_front0_m=sc.x_front_start_m, initial_gap_offset_m=sc.initial_gap_offset_m,
                                    section_loads=loads,
                            current_max_a=bringup.chopper_current_max_a(sc))
        self.h_ns = h_ns_of(h_s)
        self.span = float(gw_params.beam.params.span_m)
        self.n_el = int(gw_params.beam.params.n_elements)
        self.rigid = sc.guideway == "rigid"
        self.hm = list(mech.half_magnet_names)
        self.state_names = list(mech.dof_names) + ["x_front"]
        n_slots = len(gw_params.beam_ids)
        vtopics = [T.t_voltage(g) for g in range(len(self.groups))]
        subs = {T.T_NODAL: T.codec(T.T_NODAL, T.nodal_names(n_slots, self.n_el + 1)),
                T.T_RING: T.codec(T.T_RING, T.slot_names(n_slots))}
        subs.update({t: T.codec(t, [self.hm[i] for i in self.groups[g]]) for g, t in enumerate(vtopics)})
        validators = {T.T_NODAL: check_finite(T.T_NODAL, ("position", "velocity")),
                      T.T_RING: check_finite(T.T_RING, ("position",))}
        validators.update({t: check_finite(t, ("position",)) for t in vtopics})
        self.vtopics = vtopics
        self.h_s = float(h_s)
        # actuator-limit watch (Scenario.actuator_limit_hold_s): steps each half magnet has spent
        # with its current at the chopper limit or its voltage at u_max
        self.i_max = bringup.chopper_current_max_a(sc)
        self.u_max = np.asarray(magnets.u_max_v, dtype=float) * np.ones(len(mech.half_magnet_names))
        self._u_at_limit = np.zeros(len(mech.half_magnet_names), dtype=bool)
        self._limit_steps = np.zeros(len(mech.half_magnet_names), dtype=np.int64)
        self.ls = LockstepNode(bus, NODE_NAME, self.h_ns, n_steps, subs,
                               [Phase("output", (T.T_NODAL, T.T_RING), self._output),
                                Phase("advance", tuple(vtopics), self._advance)], validators)
        out_topics = (T.T_GAP_GMU, T.T_MOTION_GMU, T.T_CURRENT, T.T_FORCE, T.T_GAP_FAP, T.T_MOTION_FAP,
                      T.T_RAIL_GMU, T.T_RAIL_FAP, T.T_STATE, T.T_FLUX)
        self.pubs = {t: self.ls.create_publisher(t, msgs.JOINT_STATE, QOS_LOCKSTEP) for t in out_topics}
        self.codecs = {t: T.codec(t, self.state_names if t == T.T_STATE else self.hm) for t in out_topics}
        self.ls.declare_ready()

    def _output(self, k: int, inputs) -> None:
        st = T.decode_guideway_state(inputs[T.T_NODAL], inputs[T.T_RING], self.span, self.n_el, self.rigid)
        vo = self.sub.output(k, st)
        self._check_safe(vo)
        t = k * self.h_ns
        n = len(self.hm)
        w_g = vo.z_gmu_m - vo.gap_gmu_m
        w_f = vo.z_fap_m - vo.gap_fap_m
        zd_g = self.mech.C_gmu @ vo.qd
        values = {
            T.T_GAP_GMU: (vo.gap_gmu_m, vo.gap_rate_gmu_m_s),
            T.T_MOTION_GMU: (vo.z_gmu_m, zd_g, vo.zdd_gmu_m_s2),
            T.T_CURRENT: (vo.current_a,),
            T.T_FORCE: (vo.x_fap_m, np.full(n, vo.speed_m_s), vo.force_n),
            T.T_GAP_FAP: (vo.gap_fap_m, vo.gap_rate_fap_m_s),
            T.T_MOTION_FAP: (vo.z_fap_m, vo.zd_fap_m_s),
            T.T_RAIL_GMU: (w_g, vo.x_gmu_m),
            T.T_RAIL_FAP: (w_f, vo.zd_fap_m_s - vo.gap_rate_fap_m_s),
            T.T_STATE: (np.append(vo.q, vo.x_front_m), np.append(vo.qd, vo.speed_m_s), np.append(vo.qdd, 0.0)),
            T.T_FLUX: (vo.flux,),
        }
        for topic, arrays in values.items():
            self.pubs[topic].publish_cdr(self.codecs[topic].encode(t, *arrays))
        self.last_outputs = vo

    def _check_safe(self, vo) -> None:
        from maglev_sim.cosim.scheduler import safety_check

        arrays = (vo.gap_gmu_m, vo.gap_rate_gmu_m_s, vo.gap_fap_m, vo.z_gmu_m, vo.zdd_gmu_m_s2, vo.current_a,
                  vo.force_n, vo.q, vo.qd, vo.qdd, vo.flux)
        nonfinite = not all_finite(*arrays)
        cause = safety_check(self.sc, vo, self.mech)
        if cause is None and nonfinite:
            bad = [n for n, a in zip(("gap", "gap rate", "gap FAP", "z", "z acc", "current", "force", "q", "qd",
                                      "qdd", "flux"), arrays) if not np.all(np.isfinite(a))]
            cause = (f"numerical divergence (non-finite {', '.join(bad)}) at step {vo.k} "
                     f"(t = {vo.t_s:.4f} s), v = {self.sc.speed_kmh:g} km/h")
        # contact is the mechanical limit: it ends the run whatever stop_on_unsafe says
        contact = cause is not None and cause.startswith("contact at")
        if cause is not None and (self.sc.stop_on_unsafe or nonfinite or contact):
            raise PhysicalFailure(cause)
        self._check_actuator_limits(vo)

    def _check_actuator_limits(self, vo) -> None:
        """PhysicalFailure once a half magnet's current or voltage sat at its limit for longer than
        ``Scenario.actuator_limit_hold_s`` (the magnet can no longer be controlled)."""
        hold = self.sc.actuator_limit_hold_s
        if hold is None:
            return
        at_i = np.zeros_like(self._u_at_limit) if self.i_max is None else vo.current_a >= (1 - 1e-6) * self.i_max
        at = at_i | self._u_at_limit
        self._limit_steps = np.where(at, self._limit_steps + 1, 0)
        i = int(np.argmax(self._limit_steps))
        held_s = self._limit_steps[i] * self.h_s
        if held_s > hold:
            what = (f"current {vo.current_a[i]:.1f} A at the chopper limit {self.i_max:g} A" if at_i[i]
                    else f"voltage at its limit {self.u_max[i]:g} V")
            raise PhysicalFailure(
                f"actuator limit held at half magnet {self.hm[i]} (section {int(self.mech.half_magnet_section[i])}, "
                f"x = {vo.x_gmu_m[i]:.2f} m) at t = {vo.t_s:.4f} s, v = {self.sc.speed_kmh:g} km/h: {what} "
                f"for {held_s:.4f} s > {hold:g} s")

    def _advance(self, k: int, inputs) -> None:
        u = np.empty(len(self.hm))
        for g, t in enumerate(self.vtopics):
            u[self.groups[g]] = inputs[t].position
        if self.sc.actuator_limit_hold_s is not None:
            self._u_at_limit = np.abs(u) >= (1 - 1e-6) * self.u_max
        self.sub.advance(k, u)


def main(argv: list[str] | None = None) -> int:
    from maglev_sim.node_main import run_node

    return run_node(NODE_NAME, lambda bus, sc, h, n, args: VehicleNode(bus, sc, h, n), argv)


if __name__ == "__main__":
    sys.exit(main())
