"""``maglev``: the one command-line entry point.

Each subcommand group lives in its own module of this folder (``run.py``, ``guideway.py``, ...)
exposing ``register(subparsers)``; this file only assembles them and maps errors to exit
codes: a bad parameter or option prints one line naming the field and exits 2.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import sys

from maglev_app.cli.errors import CliError
from maglev_runtime.heap import process_main

#: (module, help) in the order ``maglev --help`` lists them
GROUPS = [
    ("run", "run a scenario: the train at constant speed over the infinite guideway"),
    ("guideway", "guideway analysis: beam data, moving-load studies"),
    ("vehicle", "vehicle data: topology, equilibrium, suspension frequencies"),
    ("topic", "inspect the live bus: list, echo, hz"),
    ("bag", "recorded runs: info, play"),
    ("foxglove", "a live Foxglove WebSocket bridge onto the run's bus (like foxglove_bridge)"),
    ("router", "the Zenoh router in its own process (like rmw_zenohd); runs use it as it is"),
    ("sweep", "speed x stiffness sweeps"),
    ("design", "the design question: the girder stiffness a speed needs, the speed it allows"),
    ("plot", "figures from recorded runs (fig7, fig8, fig9)"),
]


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The parser; only the module of ``command`` (every module if None) is imported.

    A subcommand's module imports what it runs (numba kernels, Zenoh, matplotlib): loading just
    the one asked for keeps ``maglev --help`` and every other command's start-up short.
    """
    parser = argparse.ArgumentParser(
        prog="maglev",
        description="Co-simulation of a high-speed maglev vehicle on an elastic guideway of "
        "infinite length.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for modname, help_text in GROUPS:
        if command is None or modname == command:
            importlib.import_module(f"maglev_app.cli.{modname}").register(sub)
        else:
            sub.add_parser(modname, help=help_text)
    return parser


def _command_of(argv: list[str]) -> str | None:
    """The subcommand named on the command line, if it is one of ours."""
    names = {m for m, _ in GROUPS}
    first = next((a for a in argv if not a.startswith("-")), None)
    return first if first in names else None


class _OneLine(logging.Handler):
    """What the libraries log reaches the user as ``maglev: warning: <message>``, one line each,
    on the stderr of the moment.
    """

    def emit(self, record: logging.LogRecord) -> None:
        print(
            f"maglev: {record.levelname.lower()}: {' '.join(record.getMessage().split())}",
            file=sys.stderr,
        )


def _log_to_stderr() -> None:
    root = logging.getLogger("maglev_app")
    if not any(isinstance(h, _OneLine) for h in root.handlers):
        root.addHandler(_OneLine())
        root.setLevel(logging.INFO)
        root.propagate = False


@process_main
def main(argv: list[str] | None = None) -> int:
    _log_to_stderr()
    argv = list(sys.argv[1:] if argv is None else argv)
    cmd = _command_of(argv)
    # `maglev --help` lists the commands from GROUPS; `maglev CMD ...` loads CMD's module only
    parser = build_parser(cmd) if cmd is not None else build_parser("")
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
