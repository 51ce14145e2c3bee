"""The garbage collector in a process that runs a node or a command.

A node's process holds ~90 000 objects after its imports and ~135 000 once its models are built
and compiled, and none of them becomes garbage before the process ends.  CPython's full
collections traverse all of them anyway:

- while the process starts (model building, numba's cache loading), two full collections of
  40-140 ms each per node process, measured in a ``--mode processes`` run (seven processes
  starting on two cores);
- at the end, the interpreter's final collections: in a partitioned run across network
  namespaces the clock took 0.9-1.3 s from its main's last statement to its exit, almost all in
  ``gc_collect_main``, and 3.1 s under load (the run then missed its 5 s stop bound).

:func:`process_main` leaves what exists when a main starts to the collector's permanent
generation while it runs, and the process's objects to the operating system at its exit (its
files and sessions are closed by then).  Reference counting frees everything that is not in a
cycle, as before, and cycles made while the main runs are collected as before.
"""

from __future__ import annotations

import atexit
import gc
from functools import cache, wraps
from typing import Callable, ParamSpec, TypeVar

P = ParamSpec("P")
R = TypeVar("R")


@cache  # once per process, however many mains run in it (the tests)
def no_collection_at_exit() -> None:
    """The interpreter's final collections skip every object of this process (``gc.freeze``
    at exit; every atexit handler still runs, as do the ``__del__`` methods of objects freed by
    reference counting).
    """
    atexit.register(gc.freeze)


def process_main(main: Callable[P, R]) -> Callable[P, R]:
    """Decorate the main of a process (a node executable, the ``maglev`` command).

    While ``main`` runs, the objects that existed when it was called are not traversed by the
    collector (``gc.freeze``; ``gc.unfreeze`` when it returns, so a process that calls mains
    repeatedly, as the tests do, does not keep cycles among them); at the process's end the
    final collections are skipped (:func:`no_collection_at_exit`).
    """

    @wraps(main)
    def wrapped(*args: P.args, **kwargs: P.kwargs) -> R:
        no_collection_at_exit()
        gc.freeze()
        try:
            return main(*args, **kwargs)
        finally:
            gc.unfreeze()

    return wrapped
