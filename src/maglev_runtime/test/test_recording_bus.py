"""Recorder over a Bus (in-process and zenoh) and the player."""

from __future__ import annotations

import socket
import time

import numpy as np
import pytest

from maglev_interfaces.msgs import (
    CLOCK,
    JOINT_STATE,
    MARKER_ARRAY,
    clock,
    deserialize,
    joint_state,
    msg_class,
    serialize,
    stamp_ns,
)
from maglev_runtime.bus import create_bus
from maglev_runtime.bus.base import QOS_CLOCK, QOS_LOCKSTEP, QoS
from maglev_runtime.bus.inproc import InprocBus
from maglev_runtime.recording import McapRunWriter, Recorder, play, read_run
from maglev_runtime.recording.recorder import is_stamped_first, stamp_ns_from_cdr

H_NS = 1_000_000
NAMES = [f"s0_m{m:02d}_h{h}" for m in range(24) for h in range(2)]


def _publish_steps(bus, steps, t0_ns=0, markers=False):
    """A 'vehicle' node publishing /clock and /air_gaps per step, delivered with spin_once."""
    node = bus.create_node("fake_vehicle")
    pc = node.create_publisher("/clock", CLOCK, QOS_CLOCK)
    pg = node.create_publisher("/air_gaps", JOINT_STATE, QOS_LOCKSTEP)
    pm = node.create_publisher("/markers", MARKER_ARRAY, QOS_LOCKSTEP) if markers else None
    gaps = 0.01 + 1e-3 * np.sin(np.arange(steps)[:, None] * 0.01 + np.arange(48)[None, :])
    for k in range(steps):
        t = t0_ns + k * H_NS
        pc.publish(clock(t))
        pg.publish(joint_state(t, NAMES, gaps[k], None, gaps[k] * 1e5))
        if pm is not None:
            pm.publish(msg_class(MARKER_ARRAY)(markers=[]))
        bus.spin_once(0.0)
    node.destroy()
    return gaps


def test_stamp_from_cdr_matches_deserialisation():
    t = 123 * 10**9 + 456_789
    for typ, msg in ((JOINT_STATE, joint_state(t, NAMES, np.ones(48))), (CLOCK, clock(t))):
        assert is_stamped_first(typ)
        cdr = serialize(msg, typ)
        m = deserialize(cdr, typ)
        assert stamp_ns_from_cdr(cdr) == stamp_ns(m.clock if typ == CLOCK else m.header.stamp) == t
    assert not is_stamped_first(MARKER_ARRAY)


@pytest.mark.parametrize("explicit", [True, False])
def test_recorder_on_inproc_bus_one_message_per_step(tmp_path, explicit):
    p = tmp_path / "run.mcap"
    steps = 400
    t0 = 5 * 10**9  # stamps, not arrival order or wall time, drive log time
    with InprocBus() as bus:
        topics = (
            [("/clock", CLOCK), ("/air_gaps", JOINT_STATE), ("/markers", MARKER_ARRAY)]
            if explicit
            else None
        )
        with Recorder(bus, McapRunWriter(p, {"explicit": explicit}), topics=topics) as rec:
            gaps = _publish_steps(bus, steps, t0, markers=True)
            assert rec.count == 3 * steps
    run = read_run(p)
    expect = t0 + np.arange(steps) * H_NS
    for topic in ("/clock", "/air_gaps"):
        np.testing.assert_array_equal(run[topic].times, expect)
    # unstamped MarkerArray gets the latest sim time seen (published after that step's gaps)
    np.testing.assert_array_equal(run["/markers"].times, expect)
    js = run.joint_state("/air_gaps")
    np.testing.assert_array_equal(js.position, gaps)
    np.testing.assert_array_equal(js.effort, gaps * 1e5)
    assert run["/clock"].qos == [QOS_CLOCK] and run["/air_gaps"].qos == [QOS_LOCKSTEP]


def test_direct_record_path(tmp_path):
    p = tmp_path / "run.mcap"
    with InprocBus() as bus:
        rec = Recorder(bus, McapRunWriter(p, {}), topics=[])
        for k in range(10):
            rec.record("/clock", CLOCK, serialize(clock(k * H_NS), CLOCK), k * H_NS)
        rec.close()
    np.testing.assert_array_equal(read_run(p)["/clock"].times, np.arange(10) * H_NS)


def _recorded(tmp_path, steps=200, chunk_size=1 << 20):
    p = tmp_path / "src.mcap"
    with InprocBus() as bus:
        with Recorder(
            bus,
            McapRunWriter(p, {}, chunk_size=chunk_size),
            topics=[("/clock", CLOCK), ("/air_gaps", JOINT_STATE)],
        ):
            gaps = _publish_steps(bus, steps)
    return p, gaps


class FakeClock:
    """Injected wall clock: sleep advances time, so pacing is checked exactly and instantly."""

    def __init__(self):
        self.t = 100.0
        self.slept = 0.0

    def now(self):
        return self.t

    def sleep(self, dt):
        self.t += dt
        self.slept += dt


@pytest.mark.parametrize("rate", [1.0, 4.0])
def test_play_paces_by_sim_time_and_replays_payloads(tmp_path, rate):
    p, gaps = _recorded(tmp_path)
    fc = FakeClock()
    got = {"/clock": [], "/air_gaps": []}
    with InprocBus() as bus:
        sink = bus.create_node("sink")
        sink.create_subscription(
            "/clock", CLOCK, lambda m: got["/clock"].append((fc.t, stamp_ns(m.clock))), QOS_CLOCK
        )
        sink.create_subscription(
            "/air_gaps", JOINT_STATE, lambda m: got["/air_gaps"].append((fc.t, m))
        )
        stats = play(p, bus, rate=rate, sleep=fc.sleep, now=fc.now)
    span = 199 * H_NS / 1e9
    print(f"rate {rate}: slept {fc.slept:.6f} s for sim span {span} s")
    assert fc.slept == pytest.approx(span / rate, rel=1e-9)
    assert stats.published == {"/clock": 200, "/air_gaps": 200}
    assert stats.clock_published == 0  # the recorded /clock is replayed, none generated
    # each message leaves at t_wall0 + (t_log - t_log0)/rate
    walls = np.array([w for w, _ in got["/air_gaps"]])
    np.testing.assert_allclose(walls - walls[0], np.arange(200) * H_NS / 1e9 / rate, atol=1e-9)
    np.testing.assert_array_equal(np.stack([m.position for _, m in got["/air_gaps"]]), gaps)
    assert [t for _, t in got["/clock"]] == [k * H_NS for k in range(200)]


def test_play_fast_topic_filter_generates_clock_and_loops(tmp_path):
    p, _ = _recorded(tmp_path, steps=50)
    fc = FakeClock()
    got = []
    with InprocBus() as bus:
        sink = bus.create_node("sink")
        sink.create_subscription(
            "/clock", CLOCK, lambda m: got.append(stamp_ns(m.clock)), QOS_CLOCK
        )
        stats = play(
            p,
            bus,
            fast=True,
            topics=["/air_gaps"],
            loop=True,
            max_loops=2,
            sleep=fc.sleep,
            now=fc.now,
        )
    assert fc.slept == 0.0
    assert stats.published == {"/air_gaps": 100} and stats.loops == 2
    # /clock not selected: one generated Clock per distinct sim time, per pass
    assert stats.clock_published == 100
    assert got == [k * H_NS for k in range(50)] * 2


def test_play_truncated_file(tmp_path):
    p, _ = _recorded(tmp_path, steps=300, chunk_size=1 << 14)
    data = p.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) * 2 // 3])
    stats = play(cut, InprocBus(), fast=True)
    assert stats.truncated and 0 < stats.published["/air_gaps"] < 300


def test_recorder_over_zenoh(tmp_path):
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    endpoint = f"tcp/127.0.0.1:{port}"
    p = tmp_path / "run.mcap"
    bus_rec = create_bus("zenoh", router=endpoint, embed_router=True)
    bus_pub = create_bus("zenoh", router=endpoint)
    try:
        node = bus_pub.create_node("fake_vehicle")
        pub = node.create_publisher("/air_gaps", JOINT_STATE, QOS_LOCKSTEP)
        rec = Recorder(bus_rec, McapRunWriter(p, {}), topics=None)  # discovers from the graph
        assert bus_rec.wait_for_graph(lambda g: bool(g.publishers("/air_gaps")), 5.0), (
            "publisher not discovered"
        )
        rec.discover()  # (the constructor may already have found it)
        assert rec.topics == ["/air_gaps"]
        assert pub.wait_for_subscribers(5.0), "recorder subscription not matched"
        # one sample in flight at a time: the recorder is an observer (keep_last, the offered
        # QoS), whose copy Zenoh drops when the publisher's queue stays full (congestion
        # control DROP, by design); a burst of 100 lost up to 22 on a loaded machine
        deadline = time.monotonic() + 10
        for k in range(100):
            pub.publish(joint_state(k * H_NS, NAMES, np.full(48, float(k))))
            while rec.count <= k and time.monotonic() < deadline:
                bus_rec.spin_once(0.1)
        rec.close()
        assert rec.count == 100, f"recorded {rec.count} of 100 within 10 s"
    finally:
        bus_pub.close()
        bus_rec.close()
    run = read_run(p)
    np.testing.assert_array_equal(run["/air_gaps"].times, np.arange(100) * H_NS)
    np.testing.assert_array_equal(run.joint_state("/air_gaps").position[:, 0], np.arange(100.0))
    # offered QoS from the publisher's liveliness token: a keep_all publisher is announced as
    # keep_last 42, what its rmw_zenoh key delivers (docs/runtime.md, "Observers")
    assert run["/air_gaps"].qos == [QoS("reliable", "volatile", "keep_last", 42)]


def test_decimated_steps_drop_their_other_topics_even_after_the_step_was_written(tmp_path):
    """Every = 2, /a at every step: a late /b message of a written odd step is dropped as
    decimated, not reported as a duplicate; a second /a of a written step still is.
    """
    from maglev_interfaces import msgs
    from maglev_interfaces.codec import JointStateCodec
    from maglev_runtime.bus.inproc import InprocBus
    from maglev_runtime.recording.lockstep_recorder import LockstepRecorder
    from maglev_runtime.recording.mcap_writer import McapRunWriter

    js = msgs.JOINT_STATE
    codec = JointStateCodec(["x"], ("position",))
    h = 1_000_000
    rec = LockstepRecorder(
        InprocBus(),
        McapRunWriter(tmp_path / "r.mcap"),
        [("/a", js), ("/b", js)],
        [],
        h,
        every=2,
        every_step={"/a"},
    )
    for k in range(2):
        rec.record_cdr("/a", js, codec.encode(k * h, [1.0]))
    rec.record_cdr("/b", js, codec.encode(0, [2.0]))
    assert rec.flush(1) == 1  # step 0 has /a and /b, step 1 only needs /a
    rec.record_cdr("/b", js, codec.encode(1 * h, [2.0]))  # decimated step, late
    assert rec.duplicates == [] and rec.decimated == 1
    rec.record_cdr("/a", js, codec.encode(1 * h, [1.0]))
    assert rec.duplicates == ["/a for step 1 arrived after that step was written"]
    assert rec.finish(1) == rec.duplicates
    rec.close()
