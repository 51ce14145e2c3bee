"""A warm worker of ``maglev sweep``: one process that runs ``maglev run`` many times.

A fresh ``maglev run`` spends ~1.5 s before its first step (imports, compiled kernels loaded
from numba's cache), as long as a 2 s direct run computes; a sweep of short runs was mostly
start-up.  The sweep starts one worker per job; each imports and warms once, then runs the runs
it is sent, one after the other, each exactly as ``maglev run`` on the command line (the same
``main``, its own signal handlers, its output in the run's log), so a run is the same pure
function of its scenario whether it is a worker's first or tenth (tested byte for byte).

Protocol (one JSON object per line): the sweep writes ``{"argv": [...], "log": PATH}`` to the
worker's stdin; the worker answers ``{"rc": N}`` on its stdout once the run ended.  EOF on stdin
ends the worker; so does a run that was interrupted (exit code 130), and SIGINT/SIGTERM
outside a run (the worker exits 130).
"""

from __future__ import annotations

import json
import os
import signal
import sys


def _warm() -> None:
    """Import what every run needs and load the compiled kernels (numba cache) once."""
    # `maglev run` and what its modes import where they need it (the launcher, the recorder)
    from maglev_app import launch as _launch  # noqa: F401
    from maglev_app import recorded_direct as _recorded  # noqa: F401
    from maglev_app import results as _results  # noqa: F401
    from maglev_app.cli import run as _run  # noqa: F401
    from maglev_cosim.scenario import Scenario
    from maglev_cosim.scheduler import run_single
    from maglev_interfaces.msgs import typestore

    typestore()

    run_single(Scenario(speed_kmh=100.0, duration_s=0.002), keep_series=False)


def run_one(argv: list[str], log: str) -> int:
    """``maglev <argv>`` in this process with stdout and stderr (also native ones) in ``log``."""
    from maglev_app.cli.main import main

    sys.stdout.flush()
    sys.stderr.flush()
    saved = os.dup(1), os.dup(2)
    with open(log, "ab") as fh:
        os.dup2(fh.fileno(), 1)
        os.dup2(fh.fileno(), 2)
        try:
            rc = main(argv)
        except SystemExit as exc:  # argparse and friends
            rc = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
        except KeyboardInterrupt:  # Ctrl-C before the run's own handlers were installed
            rc = 130
        except BaseException:  # noqa: BLE001 - a crash of one run is that run's failure
            import traceback

            traceback.print_exc()
            rc = 1
        finally:
            sys.stdout.flush()
            sys.stderr.flush()
            os.dup2(saved[0], 1)
            os.dup2(saved[1], 2)
            for fd in saved:
                os.close(fd)
    return int(rc or 0)


def _interrupt(_signum: int, _frame: object) -> None:
    raise KeyboardInterrupt


def main() -> int:
    # SIGTERM outside a run's own handlers (while warming, between runs, before a run installed
    # them) ends the worker as Ctrl-C does: the run counts as interrupted (130), never as a
    # worker killed by the default action with nothing in its log
    signal.signal(signal.SIGTERM, _interrupt)
    try:
        _warm()
        for line in sys.stdin:
            req = json.loads(line)
            rc = run_one(req["argv"], req["log"])
            print(json.dumps({"rc": rc}), flush=True)
            if rc == 130:  # interrupted: the sweep is stopping
                break
    except KeyboardInterrupt:  # Ctrl-C reaches the whole process group: end quietly
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
