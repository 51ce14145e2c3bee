"""controller_node: the offset-free MPC of one half-magnet group on the bus (thin wiring).

One process per group (``--group g``).  Phase of step k:
  control (/vehicle/air_gap_gmu, /vehicle/magnet_motion_gmu, /vehicle/magnet_current @ k)
          -> /control/group<g>/voltage @ k
"""
from __future__ import annotations

import sys

import numpy as np

from maglev_sim import msgs, topics as T
from maglev_sim.bus.base import QOS_LOCKSTEP
from maglev_sim.runtime import LockstepNode, Phase, check_finite

NODE_NAME = "controller_node"


def node_name(group: int) -> str:
    return f"{NODE_NAME}_{group}"


class ControllerNode:
    def __init__(self, bus, sc, h_s: float, n_steps: int, group: int, models=None) -> None:
        from maglev_control.subsystem import ControllerSubsystem
        from maglev_sim import bringup
        from maglev_sim.runtime import h_ns_of

        if models is None:
            mech, magnets = bringup.build_vehicle(sc)
            groups = bringup.build_groups(sc, mech)
            mpc_params = bringup.build_controller_params(sc)
        else:
            mech, magnets, groups, mpc_params = models.mech, models.magnets, models.groups, models.mpc_params
        if not 0 <= group < len(groups):
            raise ValueError(f"--group {group} is out of range [0, {len(groups) - 1}] for groups={sc.groups!r}")
        idx = np.asarray(groups[group], dtype=np.int64)
        mpc = bringup.build_mpc_group(sc, mech, magnets, mpc_params, idx, h_s)
        mpc.reset()
        self.sub = ControllerSubsystem(group, idx, mpc, bringup.control_every(mpc_params, h_s))
        self.h_ns = h_ns_of(h_s)
        hm = list(mech.half_magnet_names)
        self.names = [hm[i] for i in idx]
        ins = (T.T_GAP_GMU, T.T_MOTION_GMU, T.T_CURRENT)
        val = {T.T_GAP_GMU: check_finite(T.T_GAP_GMU, ("position",)),
               T.T_MOTION_GMU: check_finite(T.T_MOTION_GMU, ("position", "effort")),
               T.T_CURRENT: check_finite(T.T_CURRENT, ("position",))}
        self.ls = LockstepNode(bus, node_name(group), self.h_ns, n_steps, {t: T.codec(t, hm) for t in ins},
                               [Phase("control", ins, self._control)], val, diag_extra=self._stats)
        self.pub = self.ls.create_publisher(T.t_voltage(group), msgs.JOINT_STATE, QOS_LOCKSTEP)
        self.codec = T.codec(T.t_voltage(group), self.names)
        self.ls.declare_ready()

    def _stats(self) -> dict:
        """The MPC's counters (QP solves, failures, solver time) for /diagnostics."""
        return {f"mpc_{k}": v for k, v in self.sub.mpc.stats.items()}

    def _control(self, k: int, inputs) -> None:
        co = self.sub.output(k, np.asarray(inputs[T.T_GAP_GMU].position),
                             np.asarray(inputs[T.T_MOTION_GMU].effort),
                             np.asarray(inputs[T.T_CURRENT].position))
        self.pub.publish_cdr(self.codec.encode(k * self.h_ns, co.voltage_v))


def main(argv: list[str] | None = None) -> int:
    from maglev_sim.node_main import run_node

    def build(bus, sc, h, n, args):
        return ControllerNode(bus, sc, h, n, int(args.group))

    return run_node(NODE_NAME, build, argv, extra_args=[("--group", dict(type=int, required=True,
                                                                            help="controller group index"))])


if __name__ == "__main__":
    sys.exit(main())
