"""The sim clock node: discovery barrier, step grants, /clock, stall and failure detection.

It never lets a run "continue after a timeout": a node that stops acknowledging steps, whose
liveliness token vanishes (killed process), or that reports a failure stops the run with an error
naming the node and the step.  A *physical* failure (a node reports the simulated system left its
safe envelope) ends the run as ``unstable``: a result, not an error.

The clock is a node like the others: an executor calls :meth:`SimClock.work`.  Its life:
``discovering`` (until every expected node is seen) -> ``running`` (grants, acknowledgements,
/clock, the recorder fed step by step) -> ``draining`` (the stop is published; in-flight messages
of
completed steps and the nodes' final diagnostics are collected) -> done, with
:attr:`SimClock.result`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

from maglev_interfaces import msgs
from maglev_interfaces.lockstep import (
    CLOCK_NODE,
    HEADER,
    STRING,
    TOPIC_CLOCK,
    TOPIC_CONTROL,
    TOPIC_DONE,
    TOPIC_GRANT,
    control_msg,
    parse_control,
    step_of,
)
from maglev_interfaces.qos import QOS_CLOCK, QOS_LOCKSTEP
from maglev_interfaces.record_feed import TOPIC_RECORD_FEED, UINT8_MULTI_ARRAY, FeedReader
from maglev_runtime.bus.base import Bus
from maglev_runtime.recording.lockstep_recorder import LockstepRecorder, MissingFeed

#: status of a finished run
COMPLETED, UNSTABLE, FAILED, INTERRUPTED = "completed", "unstable", "failed", "interrupted"
DISCOVERING, RUNNING, DRAINING, DONE = "discovering", "running", "draining", "done"
#: how often the clock looks for two nodes claiming one role while running [s]
DUPLICATE_CHECK_S = 0.2
#: steps granted ahead of the slowest node: 32 (16 of slack at every renewal) ran the container
#: layout at RTF 0.87-1.02 against 0.76-0.82 with 8 (4 pairs; per-node: no difference), as its
#: nodes waited for grants less
DEFAULT_WINDOW = 32


class RunFailed(RuntimeError):
    """The run failed: ``args`` = (message, failed node or None)."""


class Stalled(RunFailed):
    """No acknowledgement of step ``step`` within the stall timeout (``args`` as RunFailed)."""

    def __init__(self, message: str, node: str | None, step: int) -> None:
        super().__init__(message, node)
        self.step = int(step)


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
    #: a real-time run's deadline report (:class:`Deadlines`), None otherwise
    realtime: dict | None = None
    #: the step no acknowledgement came for, when the run failed by a stall (else None)
    stalled_step: int | None = None

    @property
    def ok(self) -> bool:
        return self.status in (COMPLETED, UNSTABLE)

    def as_dict(self) -> dict:
        return {
            "status": self.status,
            "completed_steps": self.completed_steps,
            "n_steps": self.n_steps,
            "error": self.error,
            "unstable_cause": self.unstable_cause,
            "failed_node": self.failed_node,
            "wall_time_s": self.wall_time_s,
            "discovery_s": self.discovery_s,
            "cpu_s": self.cpu_s,
            "record_s": self.record_s,
            "last_done": dict(self.per_node_last_step),
            "stopped_unix_ns": self.stopped_unix_ns,
            "realtime": self.realtime,
            "stalled_step": self.stalled_step,
        }


class Deadlines:
    """A real-time run's deadlines: step k is granted at ``t0 + k h`` and due, acknowledged by
    every node, at ``t0 + (k + 1) h`` (wall time, as the clock receives the acknowledgement).
    """

    def __init__(self, h_s: float, nodes: list[str]) -> None:
        self.h_s = h_s
        self.t0 = time.monotonic()
        self.misses = {n: 0 for n in nodes}
        self.max_late_s = {n: 0.0 for n in nodes}

    def start(self) -> None:
        self.t0 = time.monotonic()

    def due(self, now: float) -> int:
        """The last step that may have started by ``now``."""
        return int((now - self.t0) / self.h_s)

    def note(self, node: str, k: int, now: float) -> None:
        late = now - (self.t0 + (k + 1) * self.h_s)
        if late > 0.0:
            self.misses[node] += 1
            self.max_late_s[node] = max(self.max_late_s[node], late)

    def report(self, completed: int, wall_s: float) -> dict:
        return {
            "period_s": self.h_s,
            "completed_steps": completed,
            "rtf": completed * self.h_s / wall_s if wall_s > 0 else None,
            "deadline_misses": dict(self.misses),
            "max_late_s": dict(self.max_late_s),
        }


class SimClock:
    """Coordinates one run (a node: drive it with an :class:`~maglev_runtime.executor.Executor`).

    Parameters
    ----------
    bus : the run's bus
    h_ns, n_steps : step length [ns] and number of steps
    expected_nodes : node names (without namespace) that must take part
    window : how many steps a node may run ahead of the slowest acknowledgement
    stall_timeout_s : no acknowledgement for this long = failure naming the missing nodes
    discovery_timeout_s : how long to wait for every expected node at start
    recorder : optional :class:`LockstepRecorder` fed as steps complete
    drain_s : after the end, how long to wait for in-flight messages of completed steps
    realtime : pace the run to wall time (step k granted at t0 + k h, RTF held at 1 where the
        nodes keep up) and report every node's deadline misses (:class:`Deadlines`); the
        executor should then wake at least every h/4 (``idle_wait_s``)
    """

    def __init__(
        self,
        bus: Bus,
        h_ns: int,
        n_steps: int,
        expected_nodes: list[str],
        window: int = DEFAULT_WINDOW,
        stall_timeout_s: float = 5.0,
        discovery_timeout_s: float = 30.0,
        recorder: LockstepRecorder | None = None,
        name: str = CLOCK_NODE,
        drain_s: float = 3.0,
        realtime: bool = False,
    ) -> None:
        self.bus = bus
        self.name = name
        self.h_ns, self.n_steps = int(h_ns), int(n_steps)
        self.expected = list(expected_nodes)
        self.window = max(1, int(window))
        self.stall_timeout_s = float(stall_timeout_s)
        self.discovery_timeout_s = float(discovery_timeout_s)
        self.recorder = recorder
        #: why the recorder stopped writing (the run failed), else None
        self.recording_error: str | None = None
        self.drain_s = float(drain_s)
        self.deadlines = Deadlines(self.h_ns / 1e9, self.expected) if realtime else None
        self.node = bus.create_node(name)
        self.last_done = {n: -1 for n in self.expected}
        self.vanished: list[str] = []
        self.failures: list[dict] = []
        self.violations: list[str] = []
        self.completed = -1
        #: expected nodes never discovered (a discovery timeout)
        self.missing: list[str] = []
        self.state = DISCOVERING
        #: the outcome, once the run ended (available from ``draining`` on)
        self.result: ClockResult | None = None
        self.node.create_subscription(TOPIC_DONE, HEADER, self._on_done, QOS_LOCKSTEP, raw=True)
        #: the last record feed message the clock could not read itself (a stall names it)
        self.feed_problem: str | None = None
        # a record feed carries its process's acknowledgements: through the recorder where it
        # reads the feeds, else (nothing of a feeding process recorded, no recorder) on its own
        if recorder is not None and recorder.reads_feed:
            recorder.on_step_done = self._on_done
        else:
            self._feed = FeedReader()
            self.node.create_subscription(
                TOPIC_RECORD_FEED, UINT8_MULTI_ARRAY, self._on_feed, QOS_LOCKSTEP, raw=True
            )
        self.node.create_subscription(TOPIC_CONTROL, STRING, self._on_control, QOS_LOCKSTEP)
        self._grant = self.node.create_publisher(TOPIC_GRANT, msgs.CLOCK, QOS_LOCKSTEP)
        self._clock = self.node.create_publisher(TOPIC_CLOCK, msgs.CLOCK, QOS_CLOCK)
        self._control = self.node.create_publisher(TOPIC_CONTROL, STRING, QOS_LOCKSTEP)
        self._t_start = time.perf_counter()
        self._t_mono = time.monotonic()
        self._t_run = self._t_start
        self._cpu_run = time.process_time()
        self._disc_s = 0.0
        self._granted = -1
        self._target = self.n_steps - 1
        self._last_progress = self._t_mono
        self._next_dup_check = self._t_mono
        self._drain_deadline = 0.0
        self._interrupt: str | None = None
        bus.watch_nodes(self._on_node_event)

    # ------------------------------------------------------------- callbacks
    def _on_done(self, data: bytes) -> None:
        try:
            t_ns, names = msgs.header_from_cdr(data)
        except ValueError:
            return  # not an acknowledgement of ours (a tool's message)
        for name in names.split(","):  # the nodes of one process acknowledge together
            self._acknowledged(name, t_ns)

    def _on_feed(self, data: bytes) -> None:
        """A record feed message: its acknowledgement item (the recorder takes none of it)."""
        try:
            items = self._feed.unpack(data)
        except ValueError as exc:  # not a feed of ours (a tool's?): noted, as the recorder does
            self.feed_problem = f"{TOPIC_RECORD_FEED}: {exc}"
            return
        for topic, cdr in items:
            if topic == TOPIC_DONE:
                self._on_done(cdr)

    def _acknowledged(self, name: str, t_ns: int) -> None:
        if name not in self.last_done:
            return  # a tool or a node of no concern
        try:
            k = step_of(t_ns, self.h_ns)
        except Exception as exc:
            self.violations.append(f"node {name}: bad acknowledgement: {exc}")
            return
        if k != self.last_done[name] + 1:
            self.violations.append(
                f"node {name} acknowledged step {k} after step {self.last_done[name]} "
                f"(two nodes claiming the role {name}? or a node relayed by another's record "
                "feed, --relay, that acknowledges on its own: start it with --relayed-by)"
            )
            return
        self.last_done[name] = k
        if self.deadlines is not None:
            self.deadlines.note(name, k, time.monotonic())

    def _on_control(self, msg) -> None:
        cmd = parse_control(msg)
        if cmd is not None and cmd.get("cmd") == "fail" and cmd.get("from") in self.last_done:
            self.failures.append(cmd)

    def _on_node_event(self, event: str, fqn: str) -> None:
        name = fqn.rsplit("/", 1)[-1]
        if event == "down" and name in self.last_done and self.state == RUNNING:
            if self.last_done[name] < self.n_steps - 1 and name not in self.vanished:
                self.vanished.append(name)

    # ---------------------------------------------------------------- helpers
    def _present(self) -> set[str]:
        # a node counts once its control subscription is visible: it declares that last
        return {e.node_fqn.rsplit("/", 1)[-1] for e in self.bus.graph().subscribers(TOPIC_CONTROL)}

    def duplicate_roles(self) -> dict[str, int]:
        """{role: number of distinct nodes} for every expected role claimed by more than one node.

        A role (node name) is held by one node; two processes claiming it (two guideway_node, two
        controller_node --group 0) would both compute and publish its steps.
        """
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
            raise RunFailed(
                f"role {name} is claimed by {n} nodes (at step {k}): only one node may take a "
                "role "
                f"in a run; stop the extra {name} process or give it another group",
                name,
            )

    def _publish_grant(self, k: int) -> None:
        self._grant.publish_cdr(msgs.clock_cdr(k * self.h_ns))

    # ------------------------------------------------------------- executor
    @property
    def done(self) -> bool:
        return self.state == DONE

    def interrupt(self, signal_name: str) -> None:
        """The process received ``signal_name``: the run ends as interrupted at the next round."""
        self._interrupt = signal_name

    def note_wait(self, dt_s: float) -> None:
        pass

    def work(self) -> bool:
        """Advance the clock's state machine by whatever is ready; True if anything changed."""
        if self.state == DONE:
            return False
        if self.state == DRAINING:
            return self._drain_step()
        try:
            if self._interrupt is not None:
                where = (
                    "during discovery"
                    if self.state == DISCOVERING
                    else f"at step {self.completed + 1}"
                )
                raise _Interrupted(f"interrupted by {self._interrupt} {where}")
            if self.state == DISCOVERING:
                return self._discover_step()
            return self._run_step()
        except _Interrupted as exc:
            self._end(INTERRUPTED, str(exc))
        except RunFailed as exc:
            self._end(
                FAILED,
                str(exc.args[0]),
                failed_node=exc.args[1] if len(exc.args) > 1 else None,
                stalled_step=exc.step if isinstance(exc, Stalled) else None,
            )
        return True

    def _discover_step(self) -> bool:
        missing = [n for n in self.expected if n not in self._present()]
        self._check_duplicates()
        if missing:
            if time.monotonic() - self._t_mono > self.discovery_timeout_s:
                self.missing = missing
                raise RunFailed(
                    f"discovery timeout after {self.discovery_timeout_s:g} s: missing node(s) "
                    f"{', '.join(missing)}"
                )
            return False
        self._disc_s = time.monotonic() - self._t_mono
        self._t_run, self._cpu_run = time.perf_counter(), time.process_time()
        self.state = RUNNING
        self._granted = min(self.window, self.n_steps) - 1
        if self.deadlines is not None:
            self.deadlines.start()
            self._granted = 0
        self._publish_grant(self._granted)
        self._last_progress = self._next_dup_check = time.monotonic()
        return True

    def _run_step(self) -> bool:
        progressed = self._advance_completed()
        if self.deadlines is not None:
            progressed = self._pace() or progressed
        self._target = self._check_failures(self._target)
        now = time.monotonic()
        if now > self._next_dup_check:
            self._check_duplicates()
            self._next_dup_check = now + DUPLICATE_CHECK_S
        if self.completed < self._target and now - self._last_progress > self.stall_timeout_s:
            k = self.completed + 1
            stalled = [m for m, d in self.last_done.items() if d < k]
            unread = (
                f" (an unreadable feed message: {self.feed_problem})" if self.feed_problem else ""
            )
            raise Stalled(
                f"node(s) {', '.join(stalled)} stalled at step {k} "
                f"(t = {k * self.h_ns / 1e9:.4f} s): no acknowledgement for "
                f"{self.stall_timeout_s:g} s{unread}",
                stalled[0] if stalled else None,
                k,
            )
        if self.completed >= self._target:
            if self.deadlines is not None and self.deadlines.due(now) < self._target + 1:
                return progressed  # real time: the last step's period has not ended yet
            if self._target < self.n_steps - 1:
                phys = sorted(
                    (f for f in self.failures if f.get("kind") == "physical"),
                    key=lambda f: f["step"],
                )
                self._end(UNSTABLE, None, cause=str(phys[0].get("reason")))
            else:
                self._end(COMPLETED, None)
            return True
        return progressed

    def _advance_completed(self) -> bool:
        """Publish /clock for newly completed steps, feed the recorder, renew the grant."""
        # acknowledgements before failures: steps acknowledged with a failure report in the same
        # batch were completed (and are recorded)
        done = min(min(self.last_done.values()), self._target)
        if done <= self.completed:
            if self.recorder is not None and self.recorder.flushed < self.completed:
                self._record()
            return False
        for k in range(self.completed + 1, done + 1):
            self._clock.publish_cdr(msgs.clock_cdr(k * self.h_ns))
        self.completed = done
        self._record()
        self._last_progress = time.monotonic()
        if self.deadlines is not None:
            return True  # grants follow wall time (_pace)
        new_grant = min(self.completed + self.window, self._target)
        # renew in strides of half the window (every node keeps >= window/2 steps of slack):
        # a quarter of the grant messages of renewing at every step
        if new_grant > self._granted and (
            new_grant - self._granted >= max(1, self.window // 2) or new_grant == self._target
        ):
            self._granted = new_grant
            self._publish_grant(self._granted)
        return True

    def _pace(self) -> bool:
        """Real time: grant the steps whose start time has come (within the window).

        Ahead of wall time every due step is granted as it comes (the pacing); behind it the
        window binds, and the grant is renewed in strides of half the window as without pacing
        (one grant per completed step cost a run behind wall time ~25 % of its RTF).
        """
        cap = min(self.deadlines.due(time.monotonic()), self._target)
        by_window = self.completed + self.window
        new_grant = min(by_window, cap)
        if new_grant <= self._granted:
            return False
        if new_grant == by_window < cap and new_grant - self._granted < max(1, self.window // 2):
            return False
        self._granted = new_grant
        self._publish_grant(self._granted)
        return True

    def _check_failures(self, target: int) -> int:
        """Raise for a non-physical failure; for a physical one return the last step to
        complete.
        """
        if self.violations or self.failures or self.vanished:
            # a duplicated role shows up as repeated acknowledgements or messages: name the cause
            self._check_duplicates()
        if self.violations:
            raise RunFailed(self.violations[0])
        for f in self.failures:
            if f.get("kind") != "physical":
                raise RunFailed(
                    f"node {f['from']} failed at step {f.get('step')} "
                    f"(t = {int(f.get('step', 0)) * self.h_ns / 1e9:.4f} s): {f.get('reason')}",
                    f["from"],
                )
        phys = [f for f in self.failures if f.get("kind") == "physical"]
        if phys:
            # the node did not publish the unsafe step's outputs: everything up to the step before
            # completes
            return min(target, min(int(f.get("step", 0)) for f in phys) - 1)
        if self.vanished:
            k = self.completed + 1
            raise RunFailed(
                f"node {self.vanished[0]} vanished (its process died or its link is down) at "
                f"step {k} (t = {k * self.h_ns / 1e9:.4f} s)",
                self.vanished[0],
            )
        return target

    def abort(self, status: str, error: str) -> None:
        """End the run now (e.g. the executor was torn down by an exception), unless it ended."""
        if self.result is None:
            self._end(status, error)

    def _end(
        self,
        status: str,
        error: str | None,
        cause: str | None = None,
        failed_node: str | None = None,
        stalled_step: int | None = None,
    ) -> None:
        """The run is over: the result, the stop to every node, then drain."""
        started = self.state != DISCOVERING
        wall = time.perf_counter() - (self._t_run if started else self._t_start)
        cpu = time.process_time() - self._cpu_run
        self.result = ClockResult(
            status,
            self.completed + 1,
            self.n_steps,
            error,
            wall,
            self._disc_s,
            cause,
            failed_node,
            dict(self.last_done),
            time.time_ns(),
            cpu,
            self.recorder.write_s if self.recorder is not None else 0.0,
            self.deadlines.report(self.completed + 1, wall) if self.deadlines else None,
            stalled_step,
        )
        self._control.publish(
            control_msg(cmd="stop", **{"from": self.name}, **self.result.as_dict())
        )
        self.state = DRAINING
        self._drain_deadline = time.monotonic() + self.drain_s

    def _record(self) -> None:
        """Hand the recorder the completed steps; a recorder that cannot write (its file, its
        writer process) fails the run, and is not fed again.
        """
        if self.recorder is None or self.recording_error is not None:
            return
        try:
            self.recorder.flush(self.completed)
        except MissingFeed as exc:  # the writer is fine: the bag is closed with what it has
            raise RunFailed(f"recording failed: {exc}") from exc
        except (OSError, RuntimeError) as exc:
            self.recording_error = str(exc)
            raise RunFailed(f"recording failed: {exc}") from exc

    def _drain_step(self) -> bool:
        """Collect in-flight messages of completed steps and the nodes' final diagnostics."""
        if self.recorder is None or self.recording_error is not None:
            self.state = DONE
            return True
        try:
            self._record()
        except RunFailed:  # the run has ended already: it keeps its status, the bag what it has
            self.state = DONE
            return True
        alive = [n for n in self.expected if n not in self.vanished and n not in self.missing]
        if (
            self.recorder.flushed >= self.completed
            and all(n in self.recorder.diag_from for n in alive)
        ) or time.monotonic() > self._drain_deadline:
            self.state = DONE
            return True
        return False


class _Interrupted(Exception):
    pass
