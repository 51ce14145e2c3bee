"""The garbage collector in a process that runs a node or a command.

A node's process holds ~90 000 objects after its imports and ~135 000 once its models are built
and compiled, and none of them becomes garbage before the process ends.  CPython's full
collections traverse all of them anyway:

- while the process starts (model building, numba's cache loading): two full collections of
  40-140 ms each per node process, measured in a ``--mode processes`` run (seven processes
  starting on two cores), one once the imports are frozen;
- at the end, the interpreter's final collections: in a partitioned run across network
  namespaces the clock took 0.9-1.3 s from its main's last statement to its exit, almost all in
  ``gc_collect_main``, and 3.1 s under load (the run then missed its 5 s stop bound).

:func:`process_main` leaves what exists when a process's first main starts (its imports) to the
collector's permanent generation, and the process's objects to the operating system at its
exit: its files and sessions are closed by then (a main closes them on every path, not in a
finaliser).  Reference counting frees everything that is not in a cycle, as before, and cycles
made while a main runs are collected as before.
"""

from __future__ import annotations

import atexit
import gc
from functools import cache, wraps
from typing import Callable, ParamSpec, TypeVar

P = ParamSpec("P")
R = TypeVar("R")


@cache  # once per process, however many mains run in it (the tests, a sweep's worker)
def _settle() -> None:
    # what exists now (the imports) lives as long as the process: collections skip it, and at
    # the end the final collections skip everything
    gc.freeze()
    atexit.register(gc.freeze)


def process_main(main: Callable[P, R]) -> Callable[P, R]:
    """Decorate the main of a process (a node executable, the ``maglev`` command).

    At its first call in a process, the objects that exist then (the imports) move to the
    collector's permanent generation (``gc.freeze``), and the interpreter's final collections
    at the process's end are skipped (``gc.freeze`` in an atexit handler; every atexit
    handler still runs, as do the ``__del__`` methods of objects that reference counting
    frees; a process forked by ``maglev run`` ends with ``os._exit`` after its main and runs
    none of them).  Nothing is frozen at later calls: what a run leaves behind, cycles included, is
    collected as before, so a process that calls mains repeatedly (the tests, a sweep's warm
    worker) holds no run's garbage through the next.
    """

    @wraps(main)
    def wrapped(*args: P.args, **kwargs: P.kwargs) -> R:
        _settle()
        return main(*args, **kwargs)

    return wrapped
