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

While a main runs, a young-generation collection comes every :data:`YOUNG_THRESHOLD` net
allocations instead of CPython's 700.  Starting a run allocates ~10^5 objects that all stay
(the subcommand's imports, the models, numba's typing context and cached kernels), which with
the default triggered ~270 young, ~25 middle and 2 full collections per short direct run
(~0.1 s of its ~1 s, measured); a step allocates almost nothing that outlives it, so the
threshold changes nothing while the run steps, except that the young generations hold
start-up's survivors (up to ~2·10^5 objects) until a collection moves them on: the first one of
a long run would take 20-40 ms mid-run.  :func:`collect_young` does it before the run steps, where
a process waits anyway (each process of a processes run, during discovery; a real-time run).
"""

from __future__ import annotations

import atexit
import gc
from functools import cache, wraps
from typing import Callable, ParamSpec, TypeVar

P = ParamSpec("P")
R = TypeVar("R")

#: net allocations between two young-generation collections while a main runs (CPython: 700)
YOUNG_THRESHOLD = 20_000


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
    none of them).  While the main runs, young collections wait for :data:`YOUNG_THRESHOLD`
    net allocations (the earlier threshold is back when it returns).  Nothing is frozen at
    later calls: what a run leaves behind, cycles included, is
    collected as before, so a process that calls mains repeatedly (the tests, a sweep's warm
    worker) holds no run's garbage through the next.
    """

    @wraps(main)
    def wrapped(*args: P.args, **kwargs: P.kwargs) -> R:
        _settle()
        before = gc.get_threshold()
        gc.set_threshold(YOUNG_THRESHOLD, *before[1:])
        try:
            return main(*args, **kwargs)
        finally:
            gc.set_threshold(*before)

    return wrapped


def collect_young() -> None:
    """Collect the young and middle generations now (start-up's survivors move on to the oldest,
    which only a full collection visits): 19 ms after a direct run's roles are built here, up to
    ~40 ms on a loaded machine, before stepping rather than once in the middle of a long run.
    """
    gc.collect(1)
