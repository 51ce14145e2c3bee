"""Lock-step semantics on the in-process bus: every step exactly once with exactly its inputs,
whatever the arrival order; contract violations, stalls, missing nodes and failures stop the
run with a message naming the node and the step.
"""

from __future__ import annotations

import json
import random

import numpy as np
import pytest

from maglev_interfaces import msgs
from maglev_interfaces.codec import JointStateCodec
from maglev_interfaces.lockstep import (
    HEADER,
    STRING,
    TOPIC_CONTROL,
    TOPIC_DONE,
    TOPIC_GRANT,
    check_finite,
)
from maglev_runtime.bus.inproc import InprocBus
from maglev_runtime.clock import SimClock
from maglev_runtime.executor import Executor
from maglev_runtime.lockstep import LockstepNode, Phase

H = 1_000_000
A, B = "/test/a", "/test/b"


class Sink:
    """One phase that needs A and B stamped k; records what it got."""

    def __init__(self, bus, n_steps=5, name="sink", raise_at=None):
        self.calls = []
        self.codec = JointStateCodec(["x"], ("position",))
        self.raise_at = raise_at
        self.ls = LockstepNode(
            bus,
            name,
            H,
            n_steps,
            {A: self.codec, B: self.codec},
            [Phase("p", (A, B), self._run)],
            validators={A: check_finite(A, ("position",))},
        )
        self.ls.declare_ready()

    def _run(self, k, inputs):
        if k == self.raise_at:
            raise ZeroDivisionError("boom")
        self.calls.append((k, float(inputs[A].position[0]), float(inputs[B].position[0])))


def _tools(bus):
    node = bus.create_node("tool")
    pubs = {t: node.create_publisher(t, msgs.JOINT_STATE) for t in (A, B)}
    grant = node.create_publisher(TOPIC_GRANT, msgs.CLOCK)
    acks, ctl = [], []
    node.create_subscription(
        TOPIC_DONE, HEADER, lambda m: acks.append((m.frame_id, msgs.stamp_ns(m.stamp) // H))
    )
    node.create_subscription(TOPIC_CONTROL, STRING, lambda m: ctl.append(json.loads(m.data)))
    codec = JointStateCodec(["x"], ("position",))

    def send(topic, k, value=None):
        v = (10 * k + (1 if topic == A else 2)) if value is None else value
        pubs[topic].publish_cdr(codec.encode(k * H, np.array([v], dtype=float)))

    return send, (lambda k: grant.publish(msgs.clock(k * H))), acks, ctl


def _spin(sink, n=20):
    ex = Executor(sink.ls.bus, [sink.ls], idle_wait_s=0.0)
    for _ in range(n):
        ex.spin_once()


@pytest.mark.parametrize("seed", range(6))
def test_each_step_once_with_its_own_inputs_whatever_the_order(seed):
    bus = InprocBus()
    sink = Sink(bus)
    send, grant, acks, ctl = _tools(bus)
    order = [(t, k) for t in (A, B) for k in range(5)]
    random.Random(seed).shuffle(order)
    for topic, k in order:
        send(topic, k)
    _spin(sink)
    assert sink.calls == [], "nothing may run before the step is granted"
    grant(1)
    _spin(sink)
    assert [c[0] for c in sink.calls] == [0, 1], "the grant bounds how far a node runs"
    grant(4)
    _spin(sink)
    assert sink.calls == [(k, 10 * k + 1, 10 * k + 2) for k in range(5)]
    assert acks == [("sink", k) for k in range(5)]
    assert sink.ls.finished and ctl == []


@pytest.mark.parametrize("case", ["duplicate", "late", "names", "nan", "stamp"])
def test_contract_violation_fails_the_node_naming_topic_and_step(case):
    bus = InprocBus()
    sink = Sink(bus)
    send, grant, acks, ctl = _tools(bus)
    grant(4)
    send(A, 0), send(B, 0)
    _spin(sink)
    assert sink.calls and not ctl
    if case == "duplicate":
        send(A, 2), send(A, 2)
        expect = "second message on /test/a for step 2"
    elif case == "late":
        send(B, 0)
        expect = "stamped for step 0 arrived after that step was consumed"
    elif case == "names":
        bad = JointStateCodec(["y"], ("position",))
        bus.create_node("bad").create_publisher(A, msgs.JOINT_STATE).publish_cdr(
            bad.encode(H, np.ones(1))
        )
        expect = "does not match the topic contract"
    elif case == "nan":
        send(A, 1, float("nan"))
        expect = "/test/a for step 1: 'position'[0] = nan is not finite"
    else:
        bad = JointStateCodec(["x"], ("position",))
        bus.create_node("bad").create_publisher(A, msgs.JOINT_STATE).publish_cdr(
            bad.encode(H + 7, np.ones(1))
        )
        expect = "not a multiple of the step"
    _spin(sink)
    assert len(ctl) == 1 and ctl[0]["cmd"] == "fail" and ctl[0]["kind"] == "contract"
    assert ctl[0]["from"] == "sink" and expect in ctl[0]["reason"], ctl[0]
    assert sink.ls.ended and sink.ls.failure["kind"] == "contract"


def _clock(bus, nodes, expected=None, **kw):
    """Run the clock and the nodes in one executor (as --mode single does); the clock's result."""
    clock = SimClock(bus, H, 5, expected or [nd.ls.name for nd in nodes], **kw)
    Executor(bus, [nd.ls for nd in nodes] + [clock], idle_wait_s=0.0).spin()
    return clock.result


def test_clock_reports_a_stalled_node_with_its_step():
    bus = InprocBus()
    sink = Sink(bus)  # nobody publishes its inputs
    res = _clock(bus, [sink], stall_timeout_s=0.3)
    assert res.status == "failed" and res.completed_steps == 0
    assert (
        "node(s) sink stalled at step 0" in res.error
        and "no acknowledgement for 0.3 s" in res.error
    )
    assert sink.ls.stop_cmd is not None and sink.ls.stop_cmd["status"] == "failed"
    # the stalled step as a field too (clock_result.json, the stop record): the launcher adds
    # what the nodes of that step waited for
    assert res.stalled_step == 0 and res.as_dict()["stalled_step"] == 0
    assert sink.ls.stop_cmd["stalled_step"] == 0


def test_clock_discovery_timeout_names_the_missing_node():
    bus = InprocBus()
    sink = Sink(bus)
    res = _clock(bus, [sink], expected=["sink", "ghost_node"], discovery_timeout_s=0.2)
    assert res.stalled_step is None  # a failure, not a stall
    assert res.status == "failed" and "missing node(s) ghost_node" in res.error


def test_exception_in_a_phase_fails_the_run_naming_node_and_step():
    bus = InprocBus()
    sink = Sink(bus, raise_at=2)
    send, _grant, _acks, _ctl = _tools(bus)
    for k in range(5):
        send(A, k), send(B, k)
    res = _clock(bus, [sink])
    assert res.status == "failed" and res.completed_steps == 2 and res.failed_node == "sink"
    assert "node sink failed at step 2" in res.error and "ZeroDivisionError: boom" in res.error


def test_clock_completes_a_run_and_stops_every_node():
    bus = InprocBus()
    sink = Sink(bus)
    send, _grant, acks, _ctl = _tools(bus)
    for k in range(5):
        send(A, k), send(B, k)
    res = _clock(bus, [sink])
    assert res.status == "completed" and res.completed_steps == 5 and res.error is None
    assert sink.calls == [(k, 10 * k + 1, 10 * k + 2) for k in range(5)]
    assert sink.ls.stop_cmd["status"] == "completed"


def test_deadlines_count_late_acknowledgements_per_node():
    """Step k is due at t0 + (k + 1) h: an acknowledgement after that is a miss, by how much
    it was late is kept per node; the due step follows wall time.
    """
    from maglev_runtime.clock import Deadlines

    d = Deadlines(0.001, ["a", "b"])
    d.t0 = 100.0
    assert d.due(100.0) == 0 and d.due(100.0025) == 2
    d.note("a", 0, 100.0009)  # in time
    d.note("a", 1, 100.0031)  # due at 100.002: 1.1 ms late
    d.note("b", 0, 100.0010001)
    rep = d.report(completed=2, wall_s=0.004)
    assert rep["deadline_misses"] == {"a": 1, "b": 1}
    assert abs(rep["max_late_s"]["a"] - 0.0011) < 1e-9 and rep["rtf"] == 0.5


def test_the_nodes_of_a_process_acknowledge_together_after_each_round():
    """Two sinks with shared acknowledgements: one message per step for both, in step order,
    only after the executor's round; a failure sends the steps done before it first; the
    clock takes each name of a shared acknowledgement as that node's.
    """
    from maglev_runtime.lockstep import share_acks

    bus = InprocBus()
    s1, s2 = Sink(bus, name="s1"), Sink(bus, name="s2", raise_at=3)
    batch = share_acks([s1.ls, s2.ls])
    send, grant, acks, ctl = _tools(bus)
    both = []  # acknowledgements and control messages in the order they were published
    tool = bus.create_node("tool2")
    tool.create_subscription(TOPIC_DONE, HEADER, lambda m: both.append(m.frame_id))
    tool.create_subscription(TOPIC_CONTROL, STRING, lambda m: both.append("control"))
    grant(4)  # the nodes wait for their inputs, not for the clock
    for k in range(2):
        send(A, k), send(B, k)
    ex = Executor(bus, [s1.ls, s2.ls], idle_wait_s=0.0, after_round=[batch.flush])
    bus.spin_once(0.0)
    s1.ls.work(), s2.ls.work()
    bus.spin_once(0.0)
    assert acks == []  # not before the round's end
    ex.spin_once()
    bus.spin_once(0.0)
    assert acks == [("s1,s2", 0), ("s1,s2", 1)]
    for k in range(2, 4):
        send(A, k), send(B, k)
    ex.spin_once()
    bus.spin_once(0.0)
    # s2 failed at step 3: the steps done before it acknowledged before its failure report
    assert acks[2:] == [("s1,s2", 2), ("s1", 3)]
    assert ctl[0]["cmd"] == "fail" and ctl[0]["from"] == "s2" and ctl[0]["step"] == 3
    assert both[-3:] == ["s1,s2", "s1", "control"]


def test_a_node_waiting_for_its_grant_sends_the_acknowledgements_at_once():
    """As a real-time clock keeps every node at its grant, each node's acknowledgement leaves
    when that node is done, not at the round's end.
    """
    from maglev_runtime.lockstep import share_acks

    bus = InprocBus()
    s1, s2 = Sink(bus, name="s1"), Sink(bus, name="s2")
    share_acks([s1.ls, s2.ls])
    send, grant, acks, _ctl = _tools(bus)
    send(A, 0), send(B, 0)
    grant(0)
    bus.spin_once(0.0)
    s1.ls.work()
    bus.spin_once(0.0)
    assert acks == [("s1", 0)]


def test_the_clock_counts_a_shared_acknowledgement_for_each_node_and_refuses_repeats():
    bus = InprocBus()
    node = bus.create_node("tool")
    done = node.create_publisher(TOPIC_DONE, HEADER)
    clock = SimClock(bus, H, 5, ["a", "b"])
    done.publish_cdr(msgs.header_cdr(0, "a,b"))
    done.publish_cdr(msgs.header_cdr(H, "a,ghost"))  # a tool's name is ignored
    bus.spin_once(0.0)
    assert clock.last_done == {"a": 1, "b": 0} and clock.violations == []
    done.publish_cdr(msgs.header_cdr(H, "b,a"))
    bus.spin_once(0.0)
    assert clock.last_done == {"a": 1, "b": 1}
    assert clock.violations == [
        "node a acknowledged step 1 after step 1 (two nodes claiming the role a? or a node "
        "relayed by another's record feed, --relay, that acknowledges on its own: start it with "
        "--relayed-by)"
    ]


def test_after_round_runs_after_every_round_of_the_executor():
    bus = InprocBus()
    sink = Sink(bus, n_steps=1)
    rounds = []
    ex = Executor(bus, [sink.ls], idle_wait_s=0.0, after_round=[lambda: rounds.append(1)])
    ex.spin_once(), ex.spin_once()
    assert rounds == [1, 1]


def test_a_realtime_clock_behind_wall_time_renews_its_grant_in_strides():
    """Behind wall time the window binds: a grant every half window, as without pacing; ahead
    of it a step is granted only once its start time has come.
    """
    clock = SimClock(InprocBus(), H, 1000, ["a"], window=8, realtime=True)
    sent = []
    clock._publish_grant = sent.append
    clock._granted, clock.completed = 7, 0
    clock.deadlines.due = lambda now: 10**6  # far behind wall time: every step is due
    for k in range(1, 9):
        clock.completed = k
        clock._pace()
    assert sent == [11, 15]  # not one grant per completed step
    clock.deadlines.due = lambda now: 18  # steps up to 18 have started
    clock.completed = 20
    assert clock._pace() is True and sent[-1] == 18  # ahead of wall time: paced
    assert clock._pace() is False
