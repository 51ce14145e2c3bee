"""controller_node: the offset-free MPC of one half-magnet group on the bus (thin wiring).

One node per group (``--group g``), named ``controller_node_<g>``.  Phase of step k:
  control (/vehicle/magnet_sensors @ k) -> /control/group<g>/voltage @ k
"""

from __future__ import annotations

import sys

from maglev_cosim.bringup import RunModels
from maglev_cosim.roles import ControllerRole
from maglev_interfaces.topics import CONTROLLER_NODE, controller_node_name
from maglev_nodes.node_main import run_node
from maglev_nodes.role_node import RoleNode
from maglev_runtime.bus.base import Bus

NODE_NAME = CONTROLLER_NODE


class ControllerNode(RoleNode):
    """Controller group ``group`` (:class:`maglev_cosim.roles.ControllerRole`) on ``bus``."""

    def __init__(self, bus: Bus, models: RunModels, group: int, linger_s: float = 10.0) -> None:
        super().__init__(
            bus,
            ControllerRole(models, group),
            controller_node_name(group),
            models,
            linger_s,
            diag_extra=self._stats,
        )

    def _stats(self) -> dict:
        """The MPC's counters (QP solves, failures, solver time) for /diagnostics."""
        return {f"mpc_{k}": v for k, v in self.role.mpc.stats.items()}


def main(argv: list[str] | None = None) -> int:
    group_arg = ("--group", dict(type=int, required=True, help="controller group index"))
    return run_node(
        NODE_NAME,
        lambda bus, models, args: ControllerNode(bus, models, args.group, args.linger_s),
        argv,
        extra_args=[group_arg],
    )


if __name__ == "__main__":
    sys.exit(main())
