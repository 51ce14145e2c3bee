"""``maglev_runtime.heap.process_main``: the imports frozen once, no final collections, and a
run's garbage collected as before.  Each case runs in a child process (the freeze is once per
process).
"""

from __future__ import annotations

import subprocess
import sys
import textwrap

# a reference cycle whose finaliser reports itself: only a collection can free it
PRELUDE = textwrap.dedent(
    """
    import atexit, gc, sys, weakref
    from maglev_runtime.heap import process_main

    class Cycle:
        def __init__(self, tag):
            self.me, self.tag = self, tag
        def __del__(self):
            sys.stdout.write(f"collected {self.tag}\\n")
            sys.stdout.flush()
    """
)


def _child(body: str, *args: str) -> list[str]:
    code = PRELUDE + textwrap.dedent(body)
    cp = subprocess.run(
        [sys.executable, "-c", code, *args], capture_output=True, text=True, timeout=60
    )
    assert cp.returncode == 0, cp.stderr
    return cp.stdout.split("\n")


EXIT = """
    gc.disable()  # the cycle must not go in a collection during the run
    atexit.register(lambda: print("atexit before"))
    n = atexit._ncallbacks()

    @process_main
    def main():
        return 0

    if sys.argv[1] == "main":
        main()
        main()
        print("handlers added:", atexit._ncallbacks() - n)  # once per process
    atexit.register(lambda: print("atexit after"))
    Cycle("at exit")
"""


def test_after_a_main_the_final_collections_skip_the_process_and_atexit_still_runs():
    plain = _child(EXIT, "plain")
    assert "collected at exit" in plain  # the control: the interpreter collects the cycle
    skipped = _child(EXIT, "main")
    assert "collected at exit" not in skipped
    assert "atexit before" in skipped and "atexit after" in skipped
    assert "handlers added: 1" in skipped


REPEATED = """
    @process_main
    def main(tag, fail=False):
        '''Doc.'''
        print("frozen in", tag, gc.get_freeze_count() > 1000)
        Cycle(tag)  # garbage of this run
        if fail:
            raise ValueError(tag)
        return tag

    assert main.__doc__ == "Doc."
    before = Cycle("before")  # exists at the first call: frozen with the imports
    ref = weakref.ref(before)
    del before
    frozen = gc.get_freeze_count()
    main("run 1")
    frozen_1 = gc.get_freeze_count()
    gc.collect()
    print("after run 1 collected")
    try:
        main("run 2", fail=True)
    except ValueError:
        pass
    gc.collect()
    print("frozen grew only at the first call:", frozen == 0 < frozen_1 == gc.get_freeze_count())
    print("the object frozen at the first call is alive:", ref() is not None)
"""


def test_imports_are_frozen_once_and_every_run_s_garbage_is_collected():
    out = _child(REPEATED)
    assert "frozen in run 1 True" in out and "frozen in run 2 True" in out
    i = out.index("after run 1 collected")
    assert out.index("collected run 1") < i  # run 1's cycle went in the first collection
    assert out.index("collected run 2") > i  # ... run 2's (a failed run) in the next
    assert "frozen grew only at the first call: True" in out
    assert "the object frozen at the first call is alive: True" in out


THRESHOLD = """
    from maglev_runtime.heap import YOUNG_THRESHOLD

    @process_main
    def main(fail):
        print("inside", gc.get_threshold()[0] == YOUNG_THRESHOLD)
        # cycles made while a main runs are still collected by the collector itself
        for i in range(3 * YOUNG_THRESHOLD):
            Cycle(f"c{i}")
        if fail:
            raise ValueError("failed")

    default = gc.get_threshold()
    main(False)
    try:
        main(True)
    except ValueError:
        pass
    print("restored", gc.get_threshold() == default)
"""


def test_a_main_runs_with_rarer_young_collections_that_still_collect_its_cycles():
    out = _child(THRESHOLD)
    assert out.count("inside True") == 2 and "restored True" in out
    # the run's cycles went in the collections during the runs (not only at a final one)
    from maglev_runtime.heap import YOUNG_THRESHOLD

    assert sum(line.startswith("collected c") for line in out) > 3 * YOUNG_THRESHOLD


def test_an_executor_that_settles_the_heap_collects_the_young_generations_first():
    """``Executor(settle_heap=True)``: start-up's leftovers in the young generations are
    collected before the first round (a cycle made just before is gone), not mid-run.
    """
    import gc
    import weakref

    from maglev_runtime.bus.inproc import InprocBus
    from maglev_runtime.executor import Executor

    class Node:
        pass

    def cycle():
        n = Node()
        n.me = n
        return weakref.ref(n)

    enabled = gc.isenabled()
    gc.disable()  # no automatic collection may interfere
    try:
        kept = cycle()
        Executor(InprocBus(), []).spin()
        assert kept() is not None
        gone = cycle()
        Executor(InprocBus(), [], settle_heap=True).spin()
        assert gone() is None and kept() is None
    finally:
        if enabled:
            gc.enable()
