"""A node's phases driven in lock step (the protocol: :mod:`maglev_interfaces.lockstep`).

* The sim clock grants steps on ``/maglev/step_grant``; a node's step consists of ordered
  *phases*; a phase of step k runs once the step is granted and a message stamped t_k has
  arrived on each of the phase's input topics.
* Messages stamped for another step wait in the inbox of their step; a second message for the
  same topic and step, or one for a step already done, is a contract violation that stops the run.
* After its last phase of step k a node publishes ``/maglev/step_done``.
* A failure is reported once on ``/maglev/run_control`` (kind physical, contract or error);
  the clock's ``stop`` ends the node.

A :class:`LockstepNode` never blocks: an :class:`~maglev_runtime.executor.Executor` delivers its
messages and calls :meth:`LockstepNode.work`.
"""

from __future__ import annotations

import time
import traceback
from dataclasses import asdict, dataclass, field
from typing import Any, Callable, Protocol

from maglev_interfaces import msgs
from maglev_interfaces.lockstep import (
    CLOCK_NODE,
    FAIL_KINDS,
    HEADER,
    STRING,
    TOPIC_CONTROL,
    TOPIC_DIAGNOSTICS,
    TOPIC_DONE,
    TOPIC_GRANT,
    AcknowledgementLost,
    ContractViolation,
    PhysicalFailure,
    control_msg,
    diagnostic_array,
    parse_control,
    step_of,
)
from maglev_interfaces.qos import QOS_DEFAULT, QOS_LOCKSTEP, QoS
from maglev_runtime.bus.base import Bus, Node, Publisher

#: a node without its router for this long [s] (after the run started) fails
ROUTER_LOSS_S = 1.0
#: how often a node asks its bus whether the router is still there [s]
ROUTER_CHECK_S = 0.25


@dataclass
class Phase:
    """One part of a node's step: runs when all ``inputs`` stamped k are there."""

    name: str
    inputs: tuple[str, ...]
    run: Callable[[int, dict[str, Any]], None]


@dataclass
class NodeCounters:
    """Where a node's wall time went [s]: ``compute_s`` inside phases (numerics, encoding,
    publishing) and acknowledging steps (a record feed's publish with it; a container's
    :class:`AckBatch` is sent by the executor, untimed), ``wait_s`` in the bus's delivery
    (waiting for messages or grants, and running the input callbacks that decode and check
    them); ``process_cpu_s`` (in :meth:`as_values`) is the process's CPU time since the first
    grant.
    """

    steps: int = 0
    compute_s: float = 0.0
    #: part of compute_s spent in publish calls (serialisation is in the phase, transport here)
    publish_s: float = 0.0
    #: part of compute_s spent encoding outputs into messages (a node's own count, 0 if none)
    encode_s: float = 0.0
    wait_s: float = 0.0
    #: part of wait_s spent in the input callbacks (decoding and checking messages)
    decode_s: float = 0.0
    messages_in: int = 0
    phase_s: dict = field(default_factory=dict)
    started_wall_s: float = 0.0
    first_grant_wall_s: float | None = None
    first_grant_cpu_s: float | None = None

    def as_values(self) -> dict[str, Any]:
        hidden = ("phase_s", "started_wall_s", "first_grant_wall_s", "first_grant_cpu_s")
        d = {k: v for k, v in asdict(self).items() if k not in hidden}
        d.update({f"phase_{k}_s": v for k, v in self.phase_s.items()})
        if self.first_grant_wall_s is not None:
            d["running_s"] = time.perf_counter() - self.first_grant_wall_s
            # CPU of the whole process (all threads: Zenoh's too) since the run started; in the
            # single-process mode every node reports the same process
            d["process_cpu_s"] = time.process_time() - self.first_grant_cpu_s
        return d


class TimedPublisher:
    """A publisher whose publish time is counted in a node's ``counters.publish_s``."""

    def __init__(self, pub: Publisher, counters: NodeCounters) -> None:
        self.pub, self.counters = pub, counters
        self.topic, self.msg_type = pub.topic, pub.msg_type

    def publish_cdr(self, data: bytes) -> None:
        t0 = time.perf_counter()
        self.pub.publish_cdr(data)
        self.counters.publish_s += time.perf_counter() - t0

    def publish(self, msg: Any) -> None:
        self.publish_cdr(msgs.serialize(msg, self.msg_type))


class LockstepNode:
    """One node's phases in lock step; driven by an executor (:meth:`work`, never blocks).

    Parameters
    ----------
    bus, name : the bus and this node's name (namespace "/")
    h_ns : step length [ns]
    n_steps : steps of the run
    subscriptions : {topic: JointStateCodec} of the data inputs (raw CDR, decoded and checked
        against the topic's fixed layout by the codec)
    phases : the ordered phases of one step
    validators : optional {topic: callable(msg, k)} raising ContractViolation
    diag_every : publish /diagnostics every this many steps (and at the end); 0: only at the end
    diag_extra : optional callable returning extra key/values for /diagnostics (e.g. solver stats)
    linger_s : once its run ended, how long the node waits for the clock's stop [s]
    """

    def __init__(
        self,
        bus: Bus,
        name: str,
        h_ns: int,
        n_steps: int,
        subscriptions: dict[str, Any],
        phases: list[Phase],
        validators: dict[str, Callable[[Any, int], None]] | None = None,
        diag_every: int = 1000,
        diag_extra: Callable[[], dict] | None = None,
        linger_s: float = 10.0,
    ) -> None:
        self.bus = bus
        self.name = name
        self.h_ns = int(h_ns)
        self.n_steps = int(n_steps)
        self.phases = phases
        self.validators = validators or {}
        self.diag_every = int(diag_every)
        self.diag_extra = diag_extra
        self.linger_s = float(linger_s)
        self.node: Node = bus.create_node(name)
        self.inbox: dict[str, dict[int, Any]] = {t: {} for t in subscriptions}
        self.k = 0
        self.phase_idx = 0
        self.granted = -1
        #: the clock's stop command (dict) once received
        self.stop_cmd: dict | None = None
        #: this node's failure {"kind", "reason", "step"} once one happened
        self.failure: dict | None = None
        #: the signal that interrupted this node (SIGINT/SIGTERM), if any
        self.interrupted_by: str | None = None
        self.counters = NodeCounters(started_wall_s=time.perf_counter())
        self._clock_seen = False
        #: the clock (or the router) disappeared: no stop command will come
        self.clock_lost = False
        self._next_router_check = 0.0
        self._router_lost_since: float | None = None
        self._final_diag_sent = False
        self._ended_at: float | None = None
        #: where this node's acknowledgements go (:meth:`acknowledge_with`), else None: sent at
        #: once on ``/maglev/step_done``
        self._acks: Acks | None = None
        #: {topic: fn(t_ns, topic, data)} called with every accepted input message (:meth:`tap`)
        self._taps: dict[str, Callable[[int, str, bytes], None]] = {}
        # data subscriptions first, the control subscription last: the clock's discovery
        # barrier looks for the control subscription, so once it sees it every input is routed
        for topic, codec in subscriptions.items():
            self.node.create_subscription(
                topic, msgs.JOINT_STATE, self._make_cb(topic, codec), QOS_LOCKSTEP, raw=True
            )
        self._done_pub = self.node.create_publisher(TOPIC_DONE, HEADER, QOS_LOCKSTEP)
        self._ctl_pub = self.node.create_publisher(TOPIC_CONTROL, STRING, QOS_LOCKSTEP)
        self._diag_pub = self.node.create_publisher(
            TOPIC_DIAGNOSTICS, msgs.DIAGNOSTIC_ARRAY, QOS_DEFAULT
        )
        self.node.create_subscription(
            TOPIC_GRANT, msgs.CLOCK, self._on_grant, QOS_LOCKSTEP, raw=True
        )
        bus.watch_nodes(self._on_node_event)
        self._ctl_sub_declared = False

    def create_publisher(
        self, topic: str, msg_type: str, qos: QoS = QOS_LOCKSTEP
    ) -> TimedPublisher:
        """A publisher of this node whose publish time is counted in ``counters.publish_s``."""
        return TimedPublisher(self.node.create_publisher(topic, msg_type, qos), self.counters)

    def declare_ready(self) -> None:
        """Declare the control subscription: the clock counts this node as discovered from now on.

        Call after every publisher of the node exists (the node classes do it at the end of
        their constructor).
        """
        if not self._ctl_sub_declared:
            self.node.create_subscription(TOPIC_CONTROL, STRING, self._on_control, QOS_LOCKSTEP)
            self._ctl_sub_declared = True

    def acknowledge_with(self, acks: "Acks") -> None:
        """Hand this node's step acknowledgements to ``acks`` instead of publishing each at once
        (an :class:`AckBatch` shared by a process's nodes, or a record feed's
        :class:`~maglev_runtime.recording.feed.FeedAcks`).
        """
        self._acks = acks

    def tap(self, topic: str, fn: Callable[[int, str, bytes], None]) -> None:
        """Also hand every accepted message on the input ``topic`` to ``fn(t_ns, topic, data)``
        (its stamp and CDR bytes as received), e.g. to relay it in the process's record feed
        (:class:`~maglev_runtime.recording.feed.Relay`).  A ValueError or RuntimeError of
        ``fn`` fails this node (kind contract: the message cannot be relayed); an
        ``AcknowledgementLost``, or any other exception, too (kind error, as when it
        acknowledges a step or a phase raises).
        """
        if topic not in self.inbox:
            raise ValueError(f"{self.name}: {topic} is none of its inputs {sorted(self.inbox)}")
        self._taps[topic] = fn

    # ---------------------------------------------------------------- inputs
    def _make_cb(self, topic: str, codec) -> Callable[[bytes], None]:
        def cb(data: bytes) -> None:
            t0 = time.perf_counter()
            self.counters.messages_in += 1
            if self.failure is not None:
                return
            try:
                self._accept(topic, codec, data)
            except ContractViolation as exc:
                self.fail("contract", str(exc))
            except AcknowledgementLost as exc:  # a relay's feed lost a step (as _acknowledge)
                self.fail("error", f"relaying {topic}: {exc}")
            except Exception as exc:  # a bug (a tap's, a validator's): report, never vanish
                tb = traceback.format_exc(limit=6)
                self.fail("error", f"input {topic} raised {type(exc).__name__}: {exc}\n{tb}")
            finally:
                if self.counters.first_grant_wall_s is not None:  # as wait_s: run time only
                    self.counters.decode_s += time.perf_counter() - t0

        return cb

    def _accept(self, topic: str, codec, data: bytes) -> None:
        try:
            msg = codec.decode(data)
        except ValueError as exc:
            raise ContractViolation(f"message on {topic} rejected: {exc}") from None
        k = step_of(msg.t_ns, self.h_ns)
        if k < self.k or (k == self.k and self._consumed(topic)):
            raise ContractViolation(
                f"message on {topic} stamped for step {k} "
                f"arrived after that step was consumed (now at step {self.k})"
            )
        box = self.inbox[topic]
        if k in box:
            raise ContractViolation(f"second message on {topic} for step {k}")
        if topic in self.validators:
            self.validators[topic](msg, k)
        box[k] = msg
        tap = self._taps.get(topic)
        if tap is not None:
            try:
                tap(msg.t_ns, topic, data)
            except AcknowledgementLost:
                raise
            except (RuntimeError, ValueError) as exc:  # e.g. the feed has the step's topic
                raise ContractViolation(f"relaying {topic} of step {k}: {exc}") from None

    def _consumed(self, topic: str) -> bool:
        return any(topic in ph.inputs for ph in self.phases[: self.phase_idx])

    def _on_grant(self, data: bytes) -> None:
        try:
            k = step_of(msgs.clock_stamp_ns(data), self.h_ns)
        except (ValueError, ContractViolation) as exc:
            self.fail("contract", f"step grant rejected: {exc}")
            return
        self._clock_seen = True
        if self.counters.first_grant_wall_s is None:
            self.counters.first_grant_wall_s = time.perf_counter()
            self.counters.first_grant_cpu_s = time.process_time()
        self.granted = max(self.granted, k)

    def _on_control(self, msg: Any) -> None:
        cmd = parse_control(msg)
        if (
            cmd is not None
            and cmd.get("cmd") == "stop"
            and cmd.get("from", CLOCK_NODE) == CLOCK_NODE
        ):
            self.stop_cmd = cmd
            self.publish_diagnostics(final=True)

    def _on_node_event(self, event: str, fqn: str) -> None:
        # the clock's process died after the run started: nobody will ever grant or stop
        if (
            event == "down"
            and fqn.rsplit("/", 1)[-1] == CLOCK_NODE
            and self._clock_seen
            and not self.ended
        ):
            self.clock_lost = True
            self.fail("error", f"the sim clock vanished at step {self.k}")

    def _check_router(self) -> None:
        """Backup for a clock that died with its embedded router: a session that has not reached
        its router for ``ROUTER_LOSS_S`` will get no grant and no stop any more.
        """
        now = time.monotonic()
        if now < self._next_router_check or not self._clock_seen or self.ended:
            return
        self._next_router_check = now + ROUTER_CHECK_S
        if self.bus.connected():
            self._router_lost_since = None
        elif self._router_lost_since is None:
            self._router_lost_since = now
        elif now - self._router_lost_since > ROUTER_LOSS_S:
            self.clock_lost = True
            self.fail(
                "error",
                f"lost the connection to the Zenoh router at step {self.k} "
                f"(for {now - self._router_lost_since:.1f} s): the sim clock and its router are "
                "gone",
            )

    # --------------------------------------------------------------- state
    @property
    def finished(self) -> bool:
        """Every step of the run is done."""
        return self.k >= self.n_steps

    def waiting_for(self) -> list[str]:
        """The inputs of step :attr:`k`'s current phase that have not arrived (empty when the
        node is finished, failed, or waits only for the clock's grant): what a stalled node
        waits for, so that a stall names the node that did not deliver.
        """
        if self.finished or self.failure is not None or self.k > self.granted:
            return []
        ph = self.phases[self.phase_idx]
        return [t for t in ph.inputs if self.k not in self.inbox[t]]

    @property
    def stopped(self) -> str | None:
        """The status of the clock's stop command, once received."""
        return None if self.stop_cmd is None else str(self.stop_cmd.get("status", "stopped"))

    @property
    def error(self) -> str | None:
        """Message of a non-physical failure of this node (None otherwise)."""
        f = self.failure
        return None if f is None or f["kind"] == "physical" else f["reason"]

    @property
    def ended(self) -> bool:
        """No more steps to compute: finished, failed or stopped by the clock."""
        return self.finished or self.failure is not None or self.stop_cmd is not None

    @property
    def done(self) -> bool:
        """Nothing more to do: stopped by the clock, or ended and no stop is coming (clock lost,
        interrupted, or ``linger_s`` passed).
        """
        if self.stop_cmd is not None or self.clock_lost or self.interrupted_by is not None:
            return True
        return self._ended_at is not None and time.monotonic() - self._ended_at > self.linger_s

    def fail(self, kind: str, reason: str, step: int | None = None) -> None:
        """Report a failure of this node at ``step`` (default: the current step) to the clock
        (once) and stop computing.
        """
        if self.failure is not None:
            return
        if kind not in FAIL_KINDS:
            raise ValueError(f"failure kind {kind!r}; allowed: {FAIL_KINDS}")
        step = self.k if step is None else int(step)
        self.failure = {"kind": kind, "reason": reason, "step": step}
        if self._acks is not None:  # the steps done before the failure, acknowledged first
            self._acks.flush()
        self._ctl_pub.publish(
            control_msg(cmd="fail", kind=kind, reason=reason, step=step, **{"from": self.name})
        )
        self.publish_diagnostics(final=True)

    def interrupt(self, signal_name: str) -> None:
        """The process received ``signal_name``: report it as this node's failure and end."""
        if self.done:
            return
        self.fail("error", f"{self.name} received {signal_name} at step {self.k}")
        self.interrupted_by = signal_name

    def note_wait(self, dt_s: float) -> None:
        """Time the executor spent in the bus's delivery on this node's behalf."""
        if self.counters.first_grant_wall_s is not None:  # waiting for discovery is not run time
            self.counters.wait_s += dt_s

    # --------------------------------------------------------------- running
    def work(self) -> bool:
        """Run every phase that is ready; True if one ran.  Never blocks."""
        ran = False
        while self.failure is None and self.stop_cmd is None and self._ready():
            self._run_phase()
            ran = True
        if self._acks is not None and self.k > self.granted:
            # waiting for the clock: it needs our steps now (and a paced, real-time clock
            # times each node's acknowledgement, so none waits for the round's end; a record
            # feed's leave with their step's feed message, when the process's last node is done)
            self._acks.flush()
        self._check_router()
        if self.finished and not self._final_diag_sent:
            self.publish_diagnostics(final=True)
        if self.ended and self._ended_at is None:
            self._ended_at = time.monotonic()
        return ran

    def _ready(self) -> bool:
        if self.finished or self.k > self.granted or self.failure is not None:
            return False
        ph = self.phases[self.phase_idx]
        return all(self.k in self.inbox[t] for t in ph.inputs)

    def _run_phase(self) -> None:
        ph = self.phases[self.phase_idx]
        k = self.k
        data = {t: self.inbox[t].pop(k) for t in ph.inputs}
        t0 = time.perf_counter()
        try:
            ph.run(k, data)
        except PhysicalFailure as exc:
            self.fail("physical", str(exc))
            return
        except ContractViolation as exc:
            self.fail("contract", str(exc))
            return
        except Exception as exc:  # a bug or a core's error: report it instead of vanishing
            tb = traceback.format_exc(limit=6)
            self.fail(
                "error", f"{ph.name} phase of step {k} raised {type(exc).__name__}: {exc}\n{tb}"
            )
            return
        dt = time.perf_counter() - t0
        self.counters.compute_s += dt
        self.counters.phase_s[ph.name] = self.counters.phase_s.get(ph.name, 0.0) + dt
        self.phase_idx += 1
        if self.phase_idx == len(self.phases):
            self.phase_idx = 0
            self.k += 1
            self.counters.steps += 1
            if self.diag_every > 0 and self.k % self.diag_every == 0 and self.k < self.n_steps:
                self.publish_diagnostics()
            self._acknowledge(k)

    def _acknowledge(self, k: int) -> None:
        """Step k is done: tell the clock, or hand it to :attr:`_acks` (a record feed's hand-off
        may publish the step's feed message: counted as publish time).
        """
        t0 = time.perf_counter()
        try:
            if self._acks is not None:
                self._acks.add(k * self.h_ns, self.name)
            else:
                self._done_pub.publish_cdr(msgs.header_cdr(k * self.h_ns, self.name))
        except AcknowledgementLost as exc:  # say so rather than leave the clock to stall
            self.fail("error", f"acknowledging step {k}: {exc}", step=k)
        dt = time.perf_counter() - t0
        self.counters.compute_s += dt
        self.counters.publish_s += dt

    def publish_diagnostics(self, final: bool = False) -> None:
        """Counters (and ``diag_extra``) on /diagnostics, stamped with the last completed step."""
        if final:
            if self._final_diag_sent:
                return
            self._final_diag_sent = True
        values = self.counters.as_values()
        values["final"] = bool(final)
        if self.failure is not None:
            values["failure_kind"] = self.failure["kind"]
        if self.diag_extra is not None:
            try:
                values.update(self.diag_extra())
            except Exception as exc:  # diagnostics must never take a node down
                values["diag_error"] = repr(exc)
        level = 0 if self.failure is None else (1 if self.failure["kind"] == "physical" else 2)
        msg = "" if self.failure is None else self.failure["reason"].splitlines()[0][:200]
        t_ns = max(self.k - 1, 0) * self.h_ns
        self._diag_pub.publish(diagnostic_array(t_ns, self.name, values, level, msg))

    def destroy(self) -> None:
        self.node.destroy()


class Acks(Protocol):
    """Where a :class:`LockstepNode` hands its step acknowledgements
    (:meth:`~LockstepNode.acknowledge_with`).
    """

    def add(self, t_ns: int, name: str) -> None:
        """Node ``name`` finished the step stamped ``t_ns``."""

    def flush(self) -> None:
        """Send what is held back (the node waits for the clock, or is about to fail)."""


class AckBatch:
    """The step acknowledgements of the nodes of one process, sent together: :meth:`flush`
    publishes one ``/maglev/step_done`` per step for every node that finished it since the last
    flush, ``frame_id`` their names comma separated, in step order.

    The executor flushes after every round, a node as soon as it waits for a grant (the clock
    needs its steps then; a real-time clock's grants keep every node there, so each node's
    acknowledgement is timed as its own) and before it reports a failure.  In a container the
    nodes finish a step within one round, so a step costs the process one acknowledgement per
    step value (two: the controllers finish a step one round before the guideway and the
    vehicle) instead of one per node, and the clock as many deliveries.

    Parameters
    ----------
    publisher : a publisher of ``/maglev/step_done`` (std_msgs/Header) on the process's bus
    """

    def __init__(self, publisher) -> None:
        self._pub = publisher
        self._due: dict[int, list[str]] = {}

    def add(self, t_ns: int, name: str) -> None:
        """Node ``name`` finished the step stamped ``t_ns``."""
        self._due.setdefault(t_ns, []).append(name)

    def flush(self) -> None:
        """Publish what is due."""
        if not self._due:
            return
        due, self._due = self._due, {}
        for t_ns in sorted(due):
            self._pub.publish_cdr(msgs.header_cdr(t_ns, ",".join(due[t_ns])))


class RelayedAcks:
    """The acknowledgements of a node whose steps another process acknowledges: that process
    receives every topic the node publishes and relays them in its record feed, with the
    node's acknowledgement once all of a step's are in
    (:class:`~maglev_runtime.recording.feed.Relay`).  The node publishes its topics last in a
    step, so their arrival proves the step done; it sends nothing else.
    """

    def add(self, t_ns: int, name: str) -> None:
        """Nothing to send: the step's topics are its acknowledgement."""

    def flush(self) -> None:
        """Nothing held back."""


def share_acks(nodes: list[LockstepNode]) -> AckBatch:
    """One :class:`AckBatch` for the lock-stepped ``nodes`` of a process.

    Parameters
    ----------
    nodes : the process's nodes, on one bus; the first one's acknowledgement publisher sends

    Returns
    -------
    The batch; call its ``flush`` after every executor round (``Executor(after_round=...)``).
    """
    batch = AckBatch(nodes[0]._done_pub)
    for n in nodes:
        n.acknowledge_with(batch)
    return batch
