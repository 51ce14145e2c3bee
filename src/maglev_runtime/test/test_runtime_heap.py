"""``maglev_runtime.heap``: a process's end without the interpreter's final collections."""

from __future__ import annotations

import gc
import subprocess
import sys
import textwrap

import pytest

from maglev_runtime.heap import process_main

# a reference cycle whose finaliser reports itself: only a collection can free it, and the
# interpreter's final collections do unless they skip it; an atexit handler registered before
# and one after must both still run
CHILD = textwrap.dedent(
    """
    import atexit, gc, sys
    from maglev_runtime.heap import no_collection_at_exit

    class Cycle:
        def __init__(self):
            self.me = self
        def __del__(self):
            sys.stdout.write("collected\\n")
            sys.stdout.flush()

    gc.disable()  # the cycle must not go in a collection during the run
    atexit.register(lambda: print("atexit before"))
    if sys.argv[1] == "skip":
        n = atexit._ncallbacks()
        no_collection_at_exit()
        no_collection_at_exit()  # registered once per process
        print("handlers added:", atexit._ncallbacks() - n)
    atexit.register(lambda: print("atexit after"))
    Cycle()
    """
)


def _child(mode: str) -> list[str]:
    cp = subprocess.run(
        [sys.executable, "-c", CHILD, mode], capture_output=True, text=True, timeout=60
    )
    assert cp.returncode == 0, cp.stderr
    return cp.stdout.split("\n")


def test_the_final_collections_skip_the_process_objects_and_atexit_still_runs():
    plain = _child("plain")
    assert "collected" in plain  # the control: without it, the interpreter collects the cycle
    skipped = _child("skip")
    assert "collected" not in skipped
    assert "atexit before" in skipped and "atexit after" in skipped
    assert "handlers added: 1" in skipped


def test_a_process_main_runs_with_what_existed_frozen_and_unfreezes_after():
    seen = {}

    @process_main
    def main(x: int) -> int:
        """Doc."""
        seen["frozen"] = gc.get_freeze_count()
        if x < 0:
            raise ValueError("x")
        return 2 * x

    assert gc.get_freeze_count() == 0
    assert main(3) == 6 and main.__doc__ == "Doc."
    assert seen["frozen"] > 1000  # at least the imports of this process
    assert gc.get_freeze_count() == 0  # a process calling mains again keeps no cycles frozen
    with pytest.raises(ValueError):
        main(-1)
    assert gc.get_freeze_count() == 0
