"""The garbage collector at a process's end.

A node's process holds ~90 000 objects after its imports and ~135 000 once its models are built
and compiled.  At the process's end the interpreter's final collections traverse all of them
(CPython's finalization collects every generation, several times): measured in a partitioned
run across network namespaces, the clock took 0.9-1.3 s from its main's last statement to its
exit, almost all in ``gc_collect_main``, and under load 3 s (the run then missed its 5 s stop
bound).  None of those objects is garbage that matters then: the files and sessions are closed,
and the operating system takes the memory back.
"""

from __future__ import annotations

import atexit
import gc
from functools import cache


@cache  # once per process, however many mains run in it (the tests)
def no_collection_at_exit() -> None:
    """The interpreter's final collections skip every object of this process (``gc.freeze``
    at exit; every atexit handler still runs, as do the ``__del__`` methods of objects freed by
    reference counting).  For the main of a process whose files and sessions are closed when it
    returns.
    """
    atexit.register(gc.freeze)
