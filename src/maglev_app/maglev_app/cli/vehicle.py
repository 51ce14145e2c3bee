"""``maglev vehicle``: the vehicle model's data (topology, equilibrium, frequencies, open-loop
poles).
"""

from __future__ import annotations

import argparse
import json

from maglev_params.ros_params import DEFAULT, NodeParams
from maglev_vehicle.info import format_text, vehicle_info
from maglev_vehicle.magnet_fine import magnet_model
from maglev_vehicle.magnet_params import MagnetParams
from maglev_vehicle.mechanics import VehicleMechanics, read_node_params

#: CLI option for each parameter, so that messages and ``sources`` name the option
_OPTION_OF_FIELD = {"vehicle_file": "--vehicle", "payload_factor": "--payload-factor"}


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "vehicle",
        help="vehicle data: topology, equilibrium, suspension frequencies",
        description="Vehicle multibody model and magnet model data.",
    )
    vsub = p.add_subparsers(dest="vehicle_command", metavar="SUBCOMMAND")
    vsub.required = True
    info = vsub.add_parser(
        "info",
        help="counts, masses, levitated equilibrium, suspension frequencies, "
        "open-loop unstable poles",
        description="Print the vehicle model's data. --json prints one JSON object.",
    )
    info.add_argument("--json", action="store_true", help="print JSON")
    info.add_argument(
        "--vehicle",
        metavar="FILE",
        help="topology file: a path or a name in maglev_vehicle/config/vehicles/ "
        "(default: vehicle_node.yaml's vehicle_file)",
    )
    info.add_argument(
        "--payload-factor",
        type=float,
        metavar="F",
        help="payload as a fraction of the empty mass (default: vehicle_node.yaml)",
    )
    info.add_argument(
        "--params-file",
        action="append",
        default=[],
        metavar="FILE",
        help="ROS 2 parameter file with a vehicle_node (or /**) section naming any subset of the "
        "mechanics', the node's and the magnet model's (magnet.*) parameters; repeatable, "
        "applied in order over the packaged vehicle_node.yaml and magnet.yaml (a later file "
        "wins); --vehicle and --payload-factor apply last",
    )
    info.add_argument(
        "--brief", action="store_true", help="omit the per-half-magnet arrays from the JSON"
    )
    info.add_argument(
        "--magnet-model",
        choices=["coarse", "fine"],
        default="coarse",
        help="the magnet model to describe (default coarse; fine: its poles, docs/magnet.md)",
    )
    info.set_defaults(func=_info)


def _info(args) -> int:
    """``maglev vehicle info``: the model's data and the effective vehicle_node parameters with
    their sources (JSON ``parameters`` and ``sources``: name -> file, option or ``"default"``).
    """
    over = {"vehicle_file": args.vehicle, "payload_factor": args.payload_factor}
    params = read_node_params(args.params_file, over, overrides_label=_OPTION_OF_FIELD)
    if params.wildcard_unused:
        # imported only when needed: bring-up loads the controller (start-up time of `info`)
        from maglev_cosim.bringup import check_wildcard_names

        check_wildcard_names(params)
    mech = VehicleMechanics.from_node_params(params)
    magnets = magnet_model(
        args.magnet_model, MagnetParams.from_node_params(params), list(mech.half_magnet_kind)
    )
    data = vehicle_info(mech, magnets, per_half_magnet=not args.brief)
    data["parameters"], data["sources"] = dict(params.values), dict(params.sources)
    if args.json:
        print(json.dumps(data, indent=2))
    else:
        print(format_text(data))
        print("\n".join(_source_lines(params)))
    return 0


def _source_lines(params: NodeParams) -> list[str]:
    """Every parameter a file or an option set, with where from; the count of the rest."""
    lines = [
        f"{'parameter' if i == 0 else '':<17} {params.node}.{name} = {params.values[name]!r}  "
        f"({src})"
        for i, (name, src) in enumerate((n, s) for n, s in params.sources.items() if s != DEFAULT)
    ]
    n_default = sum(src == DEFAULT for src in params.sources.values())
    return lines + [f"{'parameters':<17} {n_default} of {len(params.sources)} packaged defaults"]
