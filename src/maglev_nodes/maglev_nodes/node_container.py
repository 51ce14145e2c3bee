"""node_container: several nodes of a run in one process (a composed layout).

As a ROS 2 component container hosts components, this executable hosts the nodes it is given
(``--node guideway_node --node vehicle_node``, or ``--node controller_node_0 ...``) on one Zenoh
session with intra-process delivery: a message between two hosted nodes is handed over inside
the process, one to a node of another process goes over Zenoh.  The nodes are the same classes
as in their own executables and run under one executor, so every layout gives the same bytes.

The sim clock hosts nodes the same way (``sim_clock --compose NODE``), which is how a composed
layout keeps the clock, its recorder and the nodes whose topics it records in one process.

Exit codes as the node executables (:mod:`maglev_nodes.node_main`), for the worst hosted node.
"""

from __future__ import annotations

import sys

from maglev_cosim.bringup import RunModels
from maglev_interfaces.topics import CONTROLLER_NODE, GUIDEWAY_NODE, VEHICLE_NODE
from maglev_nodes.controller_node import ControllerNode
from maglev_nodes.guideway_node import GuidewayNode
from maglev_nodes.node_main import run_node
from maglev_nodes.role_node import RoleNode
from maglev_nodes.vehicle_node import VehicleNode
from maglev_runtime.bus.base import Bus

NODE_NAME = "node_container"


def build_node(name: str, bus: Bus, models: RunModels, linger_s: float = 10.0) -> RoleNode:
    """The node of this run named ``name`` on ``bus``; ValueError naming the allowed names."""
    check_names([name], models.shape.node_names)
    if name == GUIDEWAY_NODE:
        return GuidewayNode(bus, models, linger_s)
    if name == VEHICLE_NODE:
        return VehicleNode(bus, models, linger_s)
    group = int(name.removeprefix(f"{CONTROLLER_NODE}_"))
    return ControllerNode(bus, models, group, linger_s)


def check_names(names: list[str], allowed: list[str], option: str = "--node") -> None:
    """ValueError naming ``option`` when a name is none of the run's nodes ``allowed`` or is
    given twice.
    """
    bad = sorted(set(names) - set(allowed))
    if bad:
        raise ValueError(
            f"{option} {', '.join(bad)}: not a node of this run; allowed: {sorted(allowed)}"
        )
    repeated = sorted({n for n in names if names.count(n) > 1})
    if repeated:
        raise ValueError(f"{option} {', '.join(repeated)}: given more than once")


def build_nodes(
    names: list[str], bus: Bus, models: RunModels, linger_s: float = 10.0
) -> list[RoleNode]:
    """The hosted nodes in ``names`` order (their order in the executor's round); ValueError
    on an unknown or repeated name, before any node declares itself on the bus.
    """
    check_names(names, models.shape.node_names)
    return [build_node(n, bus, models, linger_s) for n in names]


def main(argv: list[str] | None = None) -> int:
    node_arg = (
        "--node",
        dict(
            action="append",
            required=True,
            metavar="NAME",
            help="a node to host (repeatable): guideway_node, vehicle_node, controller_node_<g>",
        ),
    )
    return run_node(
        NODE_NAME,
        lambda bus, models, args: build_nodes(args.node, bus, models, args.linger_s),
        argv,
        extra_args=[node_arg],
        intra_process=True,
        check=lambda models, args: check_names(args.node, models.shape.node_names),
    )


if __name__ == "__main__":
    sys.exit(main())
