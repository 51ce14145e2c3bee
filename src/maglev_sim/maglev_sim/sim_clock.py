"""The sim clock: discovery barrier, step grants, /clock, stall and failure detection.

It never lets a run "continue after a timeout": a node that stops acknowledging steps,
or whose liveliness token vanishes (killed process), stops the run with an error naming
the node and the step.
"""
from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from typing import Callable

from maglev_sim import msgs
from maglev_sim.bus.base import QOS_CLOCK, QOS_LOCKSTEP, Bus
from maglev_sim.runtime import (HEADER, STRING, TOPIC_CLOCK, TOPIC_CONTROL, TOPIC_DONE, TOPIC_GRANT,
                                step_of)


class RunFailed(RuntimeError):
    pass


@dataclass
class ClockResult:
    completed_steps: int
    error: str | None
    wall_time_s: float
    discovery_s: float = 0.0
    per_node_last_step: dict = field(default_factory=dict)


class SimClock:
    """Coordinates one run.

    Parameters
    ----------
    bus : the run's bus
    h_ns, n_steps : step length [ns] and number of steps
    expected_nodes : node names (without namespace) that must take part
    window : how many steps a node may run ahead of the slowest acknowledgement
    stall_timeout_s : no acknowledgement for this long = failure naming the missing nodes
    discovery_timeout_s : how long to wait for every expected node at start
    on_step : called with k after every node acknowledged step k (the recorder flushes here)
    pump : extra work run in the clock's loop (e.g. in single mode: the other nodes' polls)
    """

    def __init__(self, bus: Bus, h_ns: int, n_steps: int, expected_nodes: list[str], window: int = 8,
                 stall_timeout_s: float = 5.0, discovery_timeout_s: float = 30.0,
                 on_step: Callable[[int], None] | None = None, pump: Callable[[], None] | None = None,
                 name: str = "sim_clock", interrupted: Callable[[], str | None] | None = None) -> None:
        self.interrupted = interrupted
        self.bus = bus
        self.h_ns, self.n_steps = int(h_ns), int(n_steps)
        self.expected = list(expected_nodes)
        self.window = max(1, int(window))
        self.stall_timeout_s = float(stall_timeout_s)
        self.discovery_timeout_s = float(discovery_timeout_s)
        self.on_step = on_step
        self.pump = pump
        self.node = bus.create_node(name)
        self.last_done = {n: -1 for n in self.expected}
        self.vanished: list[str] = []
        self.violations: list[str] = []
        self.completed = -1
        self.node.create_subscription(TOPIC_DONE, HEADER, self._on_done, QOS_LOCKSTEP)
        self.node.create_subscription(TOPIC_CONTROL, STRING, self._on_control, QOS_LOCKSTEP)
        self._grant = self.node.create_publisher(TOPIC_GRANT, msgs.CLOCK, QOS_LOCKSTEP)
        self._clock = self.node.create_publisher(TOPIC_CLOCK, msgs.CLOCK, QOS_CLOCK)
        self._control = self.node.create_publisher(TOPIC_CONTROL, STRING, QOS_LOCKSTEP)
        self._String = msgs.msg_class(STRING)
        self._discovered = False
        if hasattr(bus, "watch_nodes"):
            bus.watch_nodes(self._on_node_event)

    # ------------------------------------------------------------- callbacks
    def _on_done(self, msg) -> None:
        name = msg.frame_id
        if name not in self.last_done:
            return  # a tool or a node of no concern
        k = step_of(msgs.stamp_ns(msg.stamp), self.h_ns)
        if k != self.last_done[name] + 1:
            self.violations.append(f"node {name} acknowledged step {k} after step {self.last_done[name]}")
            return
        self.last_done[name] = k

    def _on_control(self, msg) -> None:
        try:
            cmd = json.loads(msg.data)
        except ValueError:
            return
        if cmd.get("cmd") == "stop" and cmd.get("from"):
            self.violations.append(f"node {cmd['from']} failed: {cmd.get('reason', '?')}")

    def _on_node_event(self, event: str, fqn: str) -> None:
        name = fqn.rsplit("/", 1)[-1]
        if event == "down" and name in self.last_done and self._discovered:
            if self.last_done[name] < self.n_steps - 1:
                self.vanished.append(name)

    # ---------------------------------------------------------------- helpers
    def _present(self) -> set[str]:
        if hasattr(self.bus, "graph"):
            g = self.bus.graph()
            ready = set()
            for e in g.subscribers(TOPIC_CONTROL):
                ready.add(e.node_fqn.rsplit("/", 1)[-1])
            return ready
        return {n.rsplit("/", 1)[-1] for n in self.bus.node_names()}

    def _publish_grant(self, k: int) -> None:
        self._grant.publish(msgs.clock(k * self.h_ns))

    def stop(self, reason: str) -> None:
        self._control.publish(self._String(data=json.dumps({"cmd": "stop", "reason": reason})))

    # -------------------------------------------------------------------- run
    def wait_for_nodes(self) -> float:
        t0 = time.monotonic()
        deadline = t0 + self.discovery_timeout_s
        while True:
            missing = [n for n in self.expected if n not in self._present()]
            if not missing:
                break
            if time.monotonic() > deadline:
                raise RunFailed(f"discovery timeout after {self.discovery_timeout_s:g} s: missing node(s) "
                                f"{', '.join(missing)}")
            self.bus.spin_once(0.02)
            if self.interrupted is not None and (sig := self.interrupted()):
                raise RunFailed(f"interrupted by {sig} during discovery")
            if self.pump:
                self.pump()
        self._discovered = True
        return time.monotonic() - t0

    def run(self) -> ClockResult:
        t_start = time.perf_counter()
        disc = 0.0
        error = None
        try:
            disc = self.wait_for_nodes()
            granted = min(self.window, self.n_steps) - 1
            self._publish_grant(granted)
            last_progress = time.monotonic()
            while self.completed < self.n_steps - 1:
                if self.pump:
                    self.pump()
                n = self.bus.spin_once(0.0 if self.pump else 0.05)
                if self.interrupted is not None and (sig := self.interrupted()):
                    raise RunFailed(f"interrupted by {sig} at step {self.completed + 1}")
                if self.vanished:
                    k = self.completed + 1
                    raise RunFailed(f"node {self.vanished[0]} vanished (process died?) at step {k} "
                                    f"(t = {k * self.h_ns / 1e9:.4f} s)")
                if self.violations:
                    raise RunFailed(self.violations[0])
                done = min(self.last_done.values())
                if done > self.completed:
                    for k in range(self.completed + 1, done + 1):
                        self._clock.publish(msgs.clock(k * self.h_ns))
                        if self.on_step:
                            self.on_step(k)
                    self.completed = done
                    last_progress = time.monotonic()
                    new_grant = min(self.completed + self.window, self.n_steps - 1)
                    if new_grant > granted:
                        granted = new_grant
                        self._publish_grant(granted)
                elif time.monotonic() - last_progress > self.stall_timeout_s:
                    k = self.completed + 1
                    stalled = [m for m, d in self.last_done.items() if d < k]
                    raise RunFailed(f"node(s) {', '.join(stalled)} stalled at step {k} "
                                    f"(t = {k * self.h_ns / 1e9:.4f} s): no acknowledgement for "
                                    f"{self.stall_timeout_s:g} s")
                elif n == 0 and self.pump is None:
                    pass
            self.stop("completed")
        except RunFailed as exc:
            error = str(exc)
            self.stop(error)
        except KeyboardInterrupt:
            error = "interrupted"
            self.stop(error)
        return ClockResult(self.completed + 1, error, time.perf_counter() - t_start, disc, dict(self.last_done))
