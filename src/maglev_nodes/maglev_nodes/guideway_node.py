"""guideway_node: the infinite elastic guideway on the bus (thin wiring, no physics here).

Phases of step k (the step plan, :mod:`maglev_cosim.plan`):
  output  (no inputs)                       -> /guideway/nodal_state, /guideway/beam_ring,
                                               /guideway/midspan_deflection
  advance (/vehicle/magnet_force_fap @ k, or /vehicle/pole_forces with the fine magnet model)
                                           -> /guideway/nodal_loads; beams to t_{k+1}
"""

from __future__ import annotations

import sys

from maglev_cosim.bringup import RunModels
from maglev_cosim.roles import GuidewayRole
from maglev_interfaces.topics import GUIDEWAY_NODE
from maglev_nodes.node_main import run_node
from maglev_nodes.role_node import RoleNode
from maglev_runtime.bus.base import Bus

NODE_NAME = GUIDEWAY_NODE


class GuidewayNode(RoleNode):
    """The guideway role (:class:`maglev_cosim.roles.GuidewayRole`) on ``bus``."""

    def __init__(self, bus: Bus, models: RunModels, linger_s: float = 10.0) -> None:
        super().__init__(bus, GuidewayRole(models), NODE_NAME, models, linger_s)


def main(argv: list[str] | None = None) -> int:
    return run_node(
        NODE_NAME, lambda bus, models, args: GuidewayNode(bus, models, args.linger_s), argv
    )


if __name__ == "__main__":
    sys.exit(main())
