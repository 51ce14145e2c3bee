"""The executor: the one loop that drives nodes, in every mode (as rclpy's executors do).

A node is anything with the :class:`ExecutableNode` interface: a lock-stepped node
(:class:`~maglev_runtime.lockstep.LockstepNode`), the sim clock
(:class:`~maglev_runtime.clock.SimClock`).  Nodes never block and never spin the bus; the
executor delivers the bus's messages (callbacks run on its thread, in arrival order) and lets
every node do what is ready, until every node is done.  One process may hold one node (one
process per node) or several (single-process runs, composed layouts): the loop is the same.
"""

from __future__ import annotations

import time
from typing import Callable, Iterable, Protocol

from maglev_runtime.bus.base import Bus
from maglev_runtime.heap import collect_young


class ExecutableNode(Protocol):
    """What an executor needs of a node."""

    name: str

    @property
    def done(self) -> bool:
        """Nothing more to do (the executor stops once every node is done)."""

    def work(self) -> bool:
        """Do whatever is ready without blocking; True if anything was done."""

    def interrupt(self, signal_name: str) -> None:
        """The process received SIGINT/SIGTERM: end in order."""

    def note_wait(self, dt_s: float) -> None:
        """The executor spent ``dt_s`` in the bus's delivery while this node was active."""


class Executor:
    """Drives nodes on one bus until every node is done.

    Parameters
    ----------
    bus : the bus the nodes live on
    nodes : the nodes, in the order they get to work within one round (deterministic)
    idle_wait_s : when no node could do anything, wait this long [s] for the next message
    interrupted : returns a signal name once the process must stop (SIGINT/SIGTERM), else None
    after_round : called after every round, once each node has worked (e.g. a process's
        acknowledgements sent together: :class:`~maglev_runtime.lockstep.AckBatch`)
    settle_heap : collect what start-up left in the young generations before the first round
        (:func:`maglev_runtime.heap.collect_young`): for a process that waits for discovery
        anyway, or a real-time run
    """

    def __init__(
        self,
        bus: Bus,
        nodes: Iterable[ExecutableNode] = (),
        idle_wait_s: float = 0.05,
        interrupted: Callable[[], str | None] | None = None,
        after_round: Iterable[Callable[[], None]] = (),
        settle_heap: bool = False,
    ) -> None:
        self.bus = bus
        self.settle_heap = bool(settle_heap)
        self.nodes: list[ExecutableNode] = list(nodes)
        self.idle_wait_s = float(idle_wait_s)
        self.interrupted = interrupted
        self.after_round = list(after_round)
        #: the signal that interrupted the run, once one did
        self.signal: str | None = None

    def add(self, node: ExecutableNode) -> None:
        self.nodes.append(node)

    def _deliver(self, timeout_s: float, active: list[ExecutableNode]) -> None:
        t0 = time.perf_counter()
        self.bus.spin_once(timeout_s)
        dt = time.perf_counter() - t0
        for n in active:
            n.note_wait(dt)

    def spin_once(self) -> bool:
        """One round: deliver, let each active node work, wait if none could.  False once every
        node is done.
        """
        active = [n for n in self.nodes if not n.done]
        if not active:
            return False
        if self.signal is None and self.interrupted is not None and (sig := self.interrupted()):
            self.signal = sig
            for n in active:
                n.interrupt(sig)
        progressed = False
        for n in active:
            if n.done:  # e.g. ended by the interrupt just now
                continue
            # deliver before each node: what the previous one published reaches it in this round
            self._deliver(0.0, active)
            progressed = n.work() or progressed
        for fn in self.after_round:
            fn()
        if not progressed:
            self._deliver(self.idle_wait_s, active)
        return True

    def spin(self) -> None:
        """Run until every node is done."""
        if self.settle_heap:
            collect_young()
        while self.spin_once():
            pass
