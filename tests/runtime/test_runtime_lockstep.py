"""Lock-step semantics on the in-process bus: every step exactly once with exactly its inputs,
whatever the arrival order; contract violations, stalls, missing nodes and failures stop the
run with a message naming the node and the step."""
from __future__ import annotations

import json
import random

import numpy as np
import pytest

from maglev_sim import msgs
from maglev_sim.bus.inproc import InprocBus
from maglev_sim.jointstate_cdr import JointStateCodec
from maglev_sim.runtime import (HEADER, STRING, TOPIC_CONTROL, TOPIC_DONE, TOPIC_GRANT, LockstepNode, Phase,
                                check_finite)
from maglev_sim.sim_clock import SimClock

H = 1_000_000
A, B = "/test/a", "/test/b"


class Sink:
    """One phase that needs A and B stamped k; records what it got."""

    def __init__(self, bus, n_steps=5, name="sink", raise_at=None):
        self.calls = []
        self.codec = JointStateCodec(["x"], ("position",))
        self.raise_at = raise_at
        self.ls = LockstepNode(bus, name, H, n_steps, {A: self.codec, B: self.codec},
                               [Phase("p", (A, B), self._run)], validators={A: check_finite(A, ("position",))})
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
    node.create_subscription(TOPIC_DONE, HEADER, lambda m: acks.append((m.frame_id, msgs.stamp_ns(m.stamp) // H)))
    node.create_subscription(TOPIC_CONTROL, STRING, lambda m: ctl.append(json.loads(m.data)))
    codec = JointStateCodec(["x"], ("position",))

    def send(topic, k, value=None):
        v = (10 * k + (1 if topic == A else 2)) if value is None else value
        pubs[topic].publish_cdr(codec.encode(k * H, np.array([v], dtype=float)))

    return send, (lambda k: grant.publish(msgs.clock(k * H))), acks, ctl


def _spin(sink, n=20):
    for _ in range(n):
        sink.ls.poll(0.0)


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
        bus.create_node("bad").create_publisher(A, msgs.JOINT_STATE).publish_cdr(bad.encode(H, np.ones(1)))
        expect = "does not match the topic contract"
    elif case == "nan":
        send(A, 1, float("nan"))
        expect = "/test/a for step 1: 'position'[0] = nan is not finite"
    else:
        bad = JointStateCodec(["x"], ("position",))
        bus.create_node("bad").create_publisher(A, msgs.JOINT_STATE).publish_cdr(bad.encode(H + 7, np.ones(1)))
        expect = "not a multiple of the step"
    _spin(sink)
    assert len(ctl) == 1 and ctl[0]["cmd"] == "fail" and ctl[0]["kind"] == "contract"
    assert ctl[0]["from"] == "sink" and expect in ctl[0]["reason"], ctl[0]
    assert not sink.ls.poll(0.0)


def _clock(bus, nodes, expected=None, **kw):
    def pump():
        for nd in nodes:
            nd.ls.poll(0.0)
    return SimClock(bus, H, 5, expected or [nd.ls.name for nd in nodes], pump=pump, **kw)


def test_clock_reports_a_stalled_node_with_its_step():
    bus = InprocBus()
    sink = Sink(bus)  # nobody publishes its inputs
    res = _clock(bus, [sink], stall_timeout_s=0.3).run()
    assert res.status == "failed" and res.completed_steps == 0
    assert "node(s) sink stalled at step 0" in res.error and "no acknowledgement for 0.3 s" in res.error
    assert sink.ls.stop_cmd is not None and sink.ls.stop_cmd["status"] == "failed"


def test_clock_discovery_timeout_names_the_missing_node():
    bus = InprocBus()
    sink = Sink(bus)
    res = _clock(bus, [sink], expected=["sink", "ghost_node"], discovery_timeout_s=0.2).run()
    assert res.status == "failed" and "missing node(s) ghost_node" in res.error


def test_exception_in_a_phase_fails_the_run_naming_node_and_step():
    bus = InprocBus()
    sink = Sink(bus, raise_at=2)
    send, _grant, _acks, _ctl = _tools(bus)
    for k in range(5):
        send(A, k), send(B, k)
    res = _clock(bus, [sink]).run()
    assert res.status == "failed" and res.completed_steps == 2 and res.failed_node == "sink"
    assert "node sink failed at step 2" in res.error and "ZeroDivisionError: boom" in res.error


def test_clock_completes_a_run_and_stops_every_node():
    bus = InprocBus()
    sink = Sink(bus)
    send, _grant, acks, _ctl = _tools(bus)
    for k in range(5):
        send(A, k), send(B, k)
    res = _clock(bus, [sink]).run()
    assert res.status == "completed" and res.completed_steps == 5 and res.error is None
    assert sink.calls == [(k, 10 * k + 1, 10 * k + 2) for k in range(5)]
    assert sink.ls.stop_cmd["status"] == "completed"


@pytest.mark.parametrize("names,fields", [(["x"], ("position",)), (["s0_m00_h0", "s0_m00_h1", "b"], ("position", "velocity")),
                                          ([f"slot{i}/n{j:02d}/w" for i in range(3) for j in range(11)],
                                           ("position", "velocity", "effort")), (["a", "bb", "ccc"], ("effort",))])
def test_fast_jointstate_codec_is_rosbags_cdr_and_rejects_other_layouts(names, fields):
    rng = np.random.default_rng(len(names))
    c = JointStateCodec(names, fields)
    arrays = {f: rng.normal(size=len(names)) for f in fields}
    t = 12_345_678_901
    ref = msgs.serialize(msgs.joint_state(t, names, **arrays), msgs.JOINT_STATE)
    assert c.encode(t, *[arrays[f] for f in c.fields]) == ref
    d = c.decode(ref)
    assert d.t_ns == t
    for f in fields:
        np.testing.assert_array_equal(getattr(d, f), arrays[f])
    others = [JointStateCodec(names[:-1] + [names[-1] + "x"], fields),           # another name
              JointStateCodec(names[:-1] + [names[-1][:-1] + "Z"], fields),     # same length, other name
              JointStateCodec(names, tuple(f for f in ("position", "velocity", "effort") if f not in fields) or
                              ("velocity",))]
    for o in others:
        data = o.encode(t, *[np.ones(o.n) for _ in o.fields])
        with pytest.raises(ValueError, match="topic contract"):
            c.decode(data)


def test_node_arguments_accept_ros_args_params_file(tmp_path):
    import subprocess
    import sys

    from maglev_sim.node_main import _ros_params_files, _split_ros_args

    own, ros = _split_ros_args(["--scenario", "s.yaml", "--ros-args", "--params-file", "p.yaml", "--", "--group", "1"])
    assert own == ["--scenario", "s.yaml", "--group", "1"] and _ros_params_files(ros) == ["p.yaml"]
    scen = tmp_path / "s.yaml"
    scen.write_text("scenario: {speed_kmh: 100, duration_s: 0.01}\n")
    p = subprocess.run([sys.executable, "-m", "maglev_control.controller_node", "--scenario", str(scen), "--group", "0",
                        "--ros-args", "--params-file", str(tmp_path / "missing.yaml")],
                       capture_output=True, text=True, timeout=60)
    assert p.returncode == 2 and "missing.yaml: file not found" in p.stderr, p.stderr
