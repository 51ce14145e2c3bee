"""``maglev``: the one command-line entry point.

Each subcommand group lives in its own module ``cli_<group>.py`` exposing
``register(subparsers)``; this file only assembles them and maps errors to exit
codes: a bad parameter or option prints one line naming the field and exits 2.
"""
from __future__ import annotations

import argparse
import importlib
import sys

#: (module, help) in the order ``maglev --help`` lists them
GROUPS = [
    ("cli_run", "run a scenario: the train at constant speed over the infinite guideway"),
    ("cli_guideway", "guideway analysis: beam data, moving-load studies"),
    ("cli_vehicle", "vehicle data: topology, equilibrium, suspension frequencies"),
    ("cli_topic", "inspect the live bus: list, echo, hz"),
    ("cli_bag", "recorded runs: info, play"),
    ("cli_sweep", "speed x stiffness sweeps"),
    ("cli_plot", "figures from recorded runs (fig7, fig8, fig9)"),
]


class CliError(Exception):
    """A user error: printed as one line, exit code 2."""


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="maglev",
        description="Co-simulation of a high-speed maglev vehicle on an elastic guideway of infinite length.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for modname, _help in GROUPS:
        try:
            mod = importlib.import_module(f"maglev_sim.{modname}")
        except ModuleNotFoundError as exc:
            if exc.name == f"maglev_sim.{modname}":
                continue  # group not built yet
            raise
        mod.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        rc = args.func(args)
    except (CliError, ValueError) as exc:
        # ValueError: the cores' parameter validation names field and range
        print(f"maglev: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("maglev: interrupted", file=sys.stderr)
        return 130
    return int(rc or 0)


if __name__ == "__main__":
    sys.exit(main())
