"""The sim clock: discovery barrier, step grants, /clock, stall and failure detection,
and the lock-step recorder.

It never lets a run "continue after a timeout": a node that stops acknowledging steps,
whose liveliness token vanishes (killed process), or that reports a failure stops the run
with an error naming the node and the step.  A *physical* failure (a node reports the
simulated system left its safe envelope) ends the run as ``unstable``: a result, not an error.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable

from maglev_sim import msgs
from maglev_sim.bus.base import QOS_CLOCK, QOS_LOCKSTEP, Bus
from maglev_sim.recording.mcap_writer import McapRunWriter
from maglev_sim.recording.recorder import Recorder, stamp_ns_from_cdr
from maglev_sim.runtime import (CLOCK_NODE, HEADER, STRING, TOPIC_CLOCK, TOPIC_CONTROL, TOPIC_DIAGNOSTICS,
                                TOPIC_DONE, TOPIC_GRANT, control_msg, parse_control, step_of)

#: status of a finished run
COMPLETED, UNSTABLE, FAILED, INTERRUPTED = "completed", "unstable", "failed", "interrupted"


class RunFailed(RuntimeError):
    pass


@dataclass
class ClockResult:
    """Outcome of a run as the clock saw it (also the JSON of the final stop command)."""

    status: str
    completed_steps: int
    n_steps: int
    error: str | None
    wall_time_s: float
    discovery_s: float = 0.0
    unstable_cause: str | None = None
    failed_node: str | None = None
    per_node_last_step: dict = field(default_factory=dict)
    #: wall time [ns since the Unix epoch] at which the clock ended the run
    stopped_unix_ns: int = 0
    #: CPU time of the clock's process during the run [s] (all threads: router, recorder)
    cpu_s: float = 0.0
    #: wall time the recorder spent writing steps to the MCAP file during the run [s]
    record_s: float = 0.0

    @property
    def ok(self) -> bool:
        return self.status in (COMPLETED, UNSTABLE)

    def as_dict(self) -> dict:
        return {"status": self.status, "completed_steps": self.completed_steps, "n_steps": self.n_steps,
                "error": self.error, "unstable_cause": self.unstable_cause, "failed_node": self.failed_node,
                "wall_time_s": self.wall_time_s, "discovery_s": self.discovery_s, "cpu_s": self.cpu_s,
                "record_s": self.record_s,
                "last_done": dict(self.per_node_last_step), "stopped_unix_ns": self.stopped_unix_ns}


class LockstepRecorder(Recorder):
    """Records a lock-stepped run step by step, deterministically.

    Messages of the per-step topics are buffered by their stamp and written when the clock
    has completed the step and every per-step topic has its message for it, topic by topic
    in a fixed order, followed by ``/clock``.  So the file holds exactly the steps every node
    completed, in the same order whatever order the bus delivered them in, and a run's
    files from ``--mode single`` and ``--mode processes`` carry the same messages.
    ``/clock`` is written by the clock itself (its bus topic is best effort and may drop).
    Other topics (``/diagnostics``) are written in stamp order with the step they belong to,
    or at once if they arrive later.
    """

    def __init__(self, bus: Bus, writer: McapRunWriter, step_topics: list[tuple[str, str]],
                 other_topics: list[tuple[str, str]], h_ns: int) -> None:
        self.h_ns = int(h_ns)
        self.step_topics = [t for t, _ in step_topics]
        self._types = dict(step_topics + other_topics)
        self._step_set = set(self.step_topics)
        self._buf: dict[int, dict[str, bytes]] = {}
        self._other: dict[int, list[tuple[str, str, bytes]]] = {}
        self.flushed = -1
        self.discarded = 0
        self.duplicates: list[str] = []
        self.diag_from: set[str] = set()
        #: wall time spent writing completed steps to the MCAP file [s]
        self.write_s = 0.0
        super().__init__(bus, writer, topics=step_topics + other_topics)
        writer.add_topic(TOPIC_CLOCK, msgs.CLOCK, QOS_CLOCK)
        writer.add_topic(TOPIC_CONTROL, STRING, QOS_LOCKSTEP)

    def record_cdr(self, topic: str, msg_type: str, data: bytes) -> None:
        t = stamp_ns_from_cdr(data)
        k = t // self.h_ns
        if topic == TOPIC_DIAGNOSTICS:
            self._note_diag(data)
        if topic not in self._step_set:
            if k <= self.flushed:
                Recorder.record_cdr(self, topic, msg_type, data)
            else:
                self._other.setdefault(k, []).append((topic, msg_type, bytes(data)))
            return
        if k <= self.flushed:
            self.duplicates.append(f"{topic} for step {k} arrived after that step was written")
            return
        box = self._buf.setdefault(k, {})
        if topic in box:
            self.duplicates.append(f"second message on {topic} for step {k}")
            return
        box[topic] = bytes(data)

    def _note_diag(self, data: bytes) -> None:
        try:
            m = msgs.deserialize(data, msgs.DIAGNOSTIC_ARRAY)
        except Exception:
            return
        for st in m.status:
            if any(kv.key == "final" and kv.value == "True" for kv in st.values):
                self.diag_from.add(st.name)

    def step_complete(self, k: int) -> bool:
        box = self._buf.get(k)
        return box is not None and len(box) == len(self.step_topics)

    def _write_step(self, k: int) -> None:
        box = self._buf.pop(k, {})
        t = k * self.h_ns
        items = [(topic, self._types[topic], box[topic]) for topic in self.step_topics if topic in box]
        items += self._other.pop(k, [])
        self.record_many(items)
        self.record(TOPIC_CLOCK, msgs.CLOCK, msgs.clock_cdr(t), t)
        self.flushed = k

    def flush(self, completed: int) -> int:
        """Write every complete step up to ``completed`` (in order); returns the last written."""
        t0 = time.perf_counter()
        while self.flushed < completed and self.step_complete(self.flushed + 1):
            self._write_step(self.flushed + 1)
        self.write_s += time.perf_counter() - t0
        return self.flushed

    def finish(self, completed: int, result: dict | None = None) -> list[str]:
        """Write what is left of the steps up to ``completed`` (even if incomplete), drop later
        steps, write the final run-control message; returns the problems found."""
        problems = list(self.duplicates)
        while self.flushed < completed:
            k = self.flushed + 1
            missing = [t for t in self.step_topics if t not in self._buf.get(k, {})]
            if missing:
                problems.append(f"step {k}: no message on {', '.join(missing)}")
            self._write_step(k)
        for k in sorted(self._buf):
            self.discarded += len(self._buf[k])
        self._buf.clear()
        for k in sorted(self._other):
            for topic, mt, data in self._other[k]:
                Recorder.record_cdr(self, topic, mt, data)
        self._other.clear()
        if result is not None:
            t = max(completed, 0) * self.h_ns
            self.record(TOPIC_CONTROL, STRING, msgs.serialize(control_msg(**result), STRING), t)
        return problems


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
    recorder : optional :class:`LockstepRecorder` fed as steps complete
    pump : extra work run in the clock's loop (in single mode: the other nodes' polls)
    interrupted : returns a signal name once the run must stop (SIGINT/SIGTERM), else None
    drain_s : after the end, how long to wait for in-flight messages of completed steps
    """

    def __init__(self, bus: Bus, h_ns: int, n_steps: int, expected_nodes: list[str], window: int = 8,
                 stall_timeout_s: float = 5.0, discovery_timeout_s: float = 30.0,
                 recorder: LockstepRecorder | None = None, pump: Callable[[], None] | None = None,
                 name: str = CLOCK_NODE, interrupted: Callable[[], str | None] | None = None,
                 drain_s: float = 3.0) -> None:
        self.interrupted = interrupted
        self.bus = bus
        self.h_ns, self.n_steps = int(h_ns), int(n_steps)
        self.expected = list(expected_nodes)
        self.window = max(1, int(window))
        self.stall_timeout_s = float(stall_timeout_s)
        self.discovery_timeout_s = float(discovery_timeout_s)
        self.recorder = recorder
        self.pump = pump
        self.drain_s = float(drain_s)
        self.node = bus.create_node(name)
        self.last_done = {n: -1 for n in self.expected}
        self.vanished: list[str] = []
        self.failures: list[dict] = []
        self.violations: list[str] = []
        self.completed = -1
        #: expected nodes never discovered (a discovery timeout)
        self.missing: list[str] = []
        self.node.create_subscription(TOPIC_DONE, HEADER, self._on_done, QOS_LOCKSTEP, raw=True)
        self.node.create_subscription(TOPIC_CONTROL, STRING, self._on_control, QOS_LOCKSTEP)
        self._grant = self.node.create_publisher(TOPIC_GRANT, msgs.CLOCK, QOS_LOCKSTEP)
        self._clock = self.node.create_publisher(TOPIC_CLOCK, msgs.CLOCK, QOS_CLOCK)
        self._control = self.node.create_publisher(TOPIC_CONTROL, STRING, QOS_LOCKSTEP)
        self._discovered = False
        if hasattr(bus, "watch_nodes"):
            bus.watch_nodes(self._on_node_event)

    # ------------------------------------------------------------- callbacks
    def _on_done(self, data: bytes) -> None:
        try:
            t_ns, name = msgs.header_from_cdr(data)
        except ValueError:
            return  # not an acknowledgement of ours (a tool's message)
        if name not in self.last_done:
            return  # a tool or a node of no concern
        try:
            k = step_of(t_ns, self.h_ns)
        except Exception as exc:
            self.violations.append(f"node {name}: bad acknowledgement: {exc}")
            return
        if k != self.last_done[name] + 1:
            self.violations.append(f"node {name} acknowledged step {k} after step {self.last_done[name]} "
                                   f"(two nodes claiming the role {name}?)")
            return
        self.last_done[name] = k

    def _on_control(self, msg) -> None:
        cmd = parse_control(msg)
        if cmd is not None and cmd.get("cmd") == "fail" and cmd.get("from") in self.last_done:
            self.failures.append(cmd)

    def _on_node_event(self, event: str, fqn: str) -> None:
        name = fqn.rsplit("/", 1)[-1]
        if event == "down" and name in self.last_done and self._discovered:
            if self.last_done[name] < self.n_steps - 1 and name not in self.vanished:
                self.vanished.append(name)

    # ---------------------------------------------------------------- helpers
    def _present(self) -> set[str]:
        if hasattr(self.bus, "graph"):
            # a node counts once its control subscription is visible: it declares that last
            return {e.node_fqn.rsplit("/", 1)[-1] for e in self.bus.graph().subscribers(TOPIC_CONTROL)}
        return {n.rsplit("/", 1)[-1] for n in self.bus.node_names()}

    def duplicate_roles(self) -> dict[str, int]:
        """{role: number of distinct nodes} for every expected role claimed by more than one node.

        A role (node name) is held by one node; two processes claiming it (two guideway_node, two
        controller_node --group 0) would both compute and publish its steps."""
        if not hasattr(self.bus, "graph"):
            return {}
        holders: dict[str, set] = {}
        for e in self.bus.graph().subscribers(TOPIC_CONTROL):
            name = e.node_fqn.rsplit("/", 1)[-1]
            if name in self.last_done:
                holders.setdefault(name, set()).add(e.node_key)
        return {n: len(h) for n, h in sorted(holders.items()) if len(h) > 1}

    def _check_duplicates(self) -> None:
        dup = self.duplicate_roles()
        if dup:
            name, n = next(iter(dup.items()))
            k = self.completed + 1
            raise RunFailed(f"role {name} is claimed by {n} nodes (at step {k}): only one node may take a role "
                            f"in a run; stop the extra {name} process or give it another group", name)

    def _publish_grant(self, k: int) -> None:
        self._grant.publish_cdr(msgs.clock_cdr(k * self.h_ns))

    def _check_interrupt(self, where: str) -> None:
        if self.interrupted is not None and (sig := self.interrupted()):
            raise _Interrupted(f"interrupted by {sig} {where}")

    # -------------------------------------------------------------------- run
    def wait_for_nodes(self) -> float:
        """Block until every expected node is discovered; RunFailed naming the missing ones."""
        t0 = time.monotonic()
        deadline = t0 + self.discovery_timeout_s
        while True:
            missing = [n for n in self.expected if n not in self._present()]
            self._check_duplicates()
            if not missing:
                break
            if time.monotonic() > deadline:
                self.missing = missing
                raise RunFailed(f"discovery timeout after {self.discovery_timeout_s:g} s: missing node(s) "
                                f"{', '.join(missing)}")
            self.bus.spin_once(0.02)
            self._check_interrupt("during discovery")
            if self.pump:
                self.pump()
        self._discovered = True
        return time.monotonic() - t0

    def _check_failures(self, target: int) -> int:
        """Raise for a non-physical failure; for a physical one return the last step to complete."""
        if self.violations or self.failures or self.vanished:
            # a duplicated role shows up as repeated acknowledgements or messages: name the cause
            self._check_duplicates()
        if self.violations:
            raise RunFailed(self.violations[0])
        for f in self.failures:
            if f.get("kind") != "physical":
                raise RunFailed(f"node {f['from']} failed at step {f.get('step')} "
                                f"(t = {int(f.get('step', 0)) * self.h_ns / 1e9:.4f} s): {f.get('reason')}",
                                f["from"])
        phys = [f for f in self.failures if f.get("kind") == "physical"]
        if phys:
            # the node did not publish the unsafe step's outputs: everything up to the step before completes
            return min(target, min(int(f.get("step", 0)) for f in phys) - 1)
        if self.vanished:
            k = self.completed + 1
            raise RunFailed(f"node {self.vanished[0]} vanished (process died?) at step {k} "
                            f"(t = {k * self.h_ns / 1e9:.4f} s)", self.vanished[0])
        return target

    def run(self) -> ClockResult:
        t_start = time.perf_counter()
        disc = 0.0
        status, error, cause, failed_node = COMPLETED, None, None, None
        t_run = t_start
        cpu_run = time.process_time()
        try:
            disc = self.wait_for_nodes()
            t_run = time.perf_counter()
            cpu_run = time.process_time()
            granted = min(self.window, self.n_steps) - 1
            self._publish_grant(granted)
            last_progress = time.monotonic()
            next_dup_check = last_progress
            target = self.n_steps - 1
            while self.completed < target:
                if self.pump:
                    self.pump()
                self.bus.spin_once(0.0 if self.pump else 0.05)
                self._check_interrupt(f"at step {self.completed + 1}")
                # count acknowledgements before failures: steps acknowledged with a failure report
                # in the same batch were completed (and are recorded)
                done = min(min(self.last_done.values()), target)
                if done > self.completed:
                    for k in range(self.completed + 1, done + 1):
                        self._clock.publish_cdr(msgs.clock_cdr(k * self.h_ns))
                    self.completed = done
                    if self.recorder is not None:
                        self.recorder.flush(self.completed)
                    last_progress = time.monotonic()
                    new_grant = min(self.completed + self.window, target)
                    # renew in strides of half the window (every node keeps >= window/2 steps of
                    # slack): a quarter of the grant messages of renewing at every step
                    if new_grant > granted and (new_grant - granted >= max(1, self.window // 2)
                                                or new_grant == target):
                        granted = new_grant
                        self._publish_grant(granted)
                elif self.recorder is not None and self.recorder.flushed < self.completed:
                    self.recorder.flush(self.completed)
                target = self._check_failures(target)
                if time.monotonic() > next_dup_check:
                    self._check_duplicates()
                    next_dup_check = time.monotonic() + 0.2
                if self.completed < target and time.monotonic() - last_progress > self.stall_timeout_s:
                    k = self.completed + 1
                    stalled = [m for m, d in self.last_done.items() if d < k]
                    raise RunFailed(f"node(s) {', '.join(stalled)} stalled at step {k} "
                                    f"(t = {k * self.h_ns / 1e9:.4f} s): no acknowledgement for "
                                    f"{self.stall_timeout_s:g} s", stalled[0] if stalled else None)
            if target < self.n_steps - 1:
                phys = sorted((f for f in self.failures if f.get("kind") == "physical"), key=lambda f: f["step"])
                status, cause = UNSTABLE, str(phys[0].get("reason"))
        except _Interrupted as exc:
            status, error = INTERRUPTED, str(exc)
        except RunFailed as exc:
            status, error = FAILED, str(exc.args[0])
            failed_node = exc.args[1] if len(exc.args) > 1 else None
        except KeyboardInterrupt:
            status, error = INTERRUPTED, f"interrupted (SIGINT) at step {self.completed + 1}"
        res = ClockResult(status, self.completed + 1, self.n_steps, error, time.perf_counter() - t_run, disc,
                          cause, failed_node, dict(self.last_done), time.time_ns(), time.process_time() - cpu_run,
                          self.recorder.write_s if self.recorder is not None else 0.0)
        self._control.publish(control_msg(cmd="stop", **{"from": self.node.name}, **res.as_dict()))
        self._drain()
        return res

    def _drain(self) -> None:
        """After the end: collect in-flight messages of completed steps and the nodes' final diagnostics."""
        if self.recorder is None:
            if self.pump:  # deliver the stop to in-process nodes
                try:
                    self.pump()
                except RunFailed:
                    pass
            return
        deadline = time.monotonic() + self.drain_s
        alive = [n for n in self.expected if n not in self.vanished and n not in self.missing]
        while time.monotonic() < deadline:
            if self.pump:
                try:
                    self.pump()
                except RunFailed:
                    pass
            self.bus.spin_once(0.0 if self.pump else 0.02)
            self.recorder.flush(self.completed)
            if self.recorder.flushed >= self.completed and all(n in self.recorder.diag_from for n in alive):
                break


class _Interrupted(Exception):
    pass
