"""vehicle_node: vehicle mechanics + magnets on the bus (thin wiring, no physics here).

Phases of step k (the step plan, :mod:`maglev_cosim.plan`):
  output  (/guideway/nodal_state, /guideway/beam_ring @ k) -> gaps, motion, currents, forces,
                                                              rail, state, flux
  advance (/control/group<g>/voltage @ k for every group)  -> vehicle and magnets to t_{k+1}

The output phase applies the run policy (:mod:`maglev_cosim.policy`) before anything of step k is
published: an unsafe step is not published, the node reports a *physical* failure naming the
cause and the run ends as unstable with steps 0..k-1 recorded.
"""

from __future__ import annotations

import sys

from maglev_cosim.bringup import RunModels
from maglev_cosim.roles import VehicleRole
from maglev_interfaces.topics import VEHICLE_NODE
from maglev_nodes.node_main import run_node
from maglev_nodes.role_node import RoleNode
from maglev_runtime.bus.base import Bus

NODE_NAME = VEHICLE_NODE


class VehicleNode(RoleNode):
    """The vehicle role (:class:`maglev_cosim.roles.VehicleRole`) on ``bus``."""

    def __init__(self, bus: Bus, models: RunModels, linger_s: float = 10.0) -> None:
        super().__init__(
            bus, VehicleRole(models), NODE_NAME, models, linger_s, diag_extra=self._diag
        )

    def _diag(self) -> dict:
        """The first unsafe step of a run that goes on past it (``stop_on_unsafe: false``)."""
        cause = self.role.monitor.first_unsafe
        out = {} if cause is None else {"first_unsafe": cause}
        if self.role.sub.fine:  # the fine magnet model's pole networks (Newton)
            failed, most = self.role.sub.newton
            out.update({"newton_not_converged": int(failed), "newton_max_iterations": int(most)})
        return out


def main(argv: list[str] | None = None) -> int:
    return run_node(
        NODE_NAME, lambda bus, models, args: VehicleNode(bus, models, args.linger_s), argv
    )


if __name__ == "__main__":
    sys.exit(main())
