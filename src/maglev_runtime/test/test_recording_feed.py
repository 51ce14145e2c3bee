"""A step recorded in one piece: record feeds (a process's messages of a step as one bus
message) and blocks (a step's messages as one writer call) give the bag the per-topic path
gives, and refuse what they cannot record.
"""

from __future__ import annotations

import numpy as np
import pytest

from maglev_interfaces import msgs
from maglev_interfaces.codec import CdrBlock, JointStateCodec
from maglev_interfaces.lockstep import diagnostic_array
from maglev_interfaces.qos import QOS_LOCKSTEP
from maglev_interfaces.record_feed import TOPIC_RECORD_FEED, UINT8_MULTI_ARRAY
from maglev_runtime.bus.inproc import InprocBus
from maglev_runtime.recording import McapRunWriter, read_run
from maglev_runtime.recording.feed import RecordFeed
from maglev_runtime.recording.lockstep_recorder import LockstepRecorder
from maglev_runtime.recording.writer_process import McapWriterProcess

JS = msgs.JOINT_STATE
H = 1_000_000
CODECS = {
    "/a": JointStateCodec(["x", "y"], ("position", "velocity")),
    "/b": JointStateCodec(["z"], ("position",)),
    "/c": JointStateCodec(["u", "v", "w"], ("effort",)),
}
TOPICS = [(t, JS) for t in CODECS]


def _arrays(k):
    rng = np.random.default_rng(k)
    return {t: [rng.normal(size=c.n) for _ in c.fields] for t, c in CODECS.items()}


def _messages(k):
    return {t: CODECS[t].encode(k * H, *a) for t, a in _arrays(k).items()}


def _recorder(path, bus=None, writer=McapRunWriter, **kw):
    return LockstepRecorder(bus or InprocBus(), writer(path), TOPICS, [], H, **kw)


def _payloads(path):
    """{topic: (log times, payloads)} of the topics with messages."""
    r = read_run(path)
    return {t: (list(r[t].times), r[t].raw) for t in sorted(r.topics) if len(r[t])}


def _per_topic_bag(path, steps, every=1, every_step=None):
    """The bag the lock-step recorder must write, written message by message with the writer
    alone (not through the recorder): each step's recorded topics in order at their stamps,
    then /clock.
    """
    w = McapRunWriter(path)
    for k in range(steps):
        t = k * H
        for topic, data in _messages(k).items():
            if k % every == 0 or topic in (every_step or set(CODECS)):
                w.write(topic, JS, data, t)
        w.write("/clock", msgs.CLOCK, msgs.clock_cdr(t), t)
    w.close()
    return _payloads(path)


@pytest.mark.parametrize("writer", [McapRunWriter, McapWriterProcess])
@pytest.mark.parametrize("every", [1, 3])
def test_a_block_per_step_gives_the_per_topic_bag(tmp_path, writer, every):
    steps = 8
    ref = _per_topic_bag(tmp_path / "ref.mcap", steps, every=every, every_step={"/b"})
    rec = _recorder(tmp_path / "blk.mcap", writer=writer, every=every, every_step={"/b"})
    block = CdrBlock(CODECS)
    for k in range(steps):
        for t, a in _arrays(k).items():
            block.put(t, *a)
        rec.record_block(k, block.layout, block.data(k * H))
        assert rec.flush(k) == k
    assert rec.finish(steps - 1) == []
    assert rec.count == sum(1 + (3 if k % every == 0 else 1) for k in range(steps))
    rec.close()
    assert _payloads(tmp_path / "blk.mcap") == ref


def test_a_block_is_refused_when_it_cannot_be_recorded(tmp_path):
    rec = _recorder(tmp_path / "r.mcap")
    block = CdrBlock(CODECS)
    rec.record_block(0, block.layout, block.data(0))
    with pytest.raises(ValueError, match="step 0 is recorded already"):
        rec.record_block(0, block.layout, block.data(0))
    with pytest.raises(ValueError, match="stamped 5000000 ns"):
        rec.record_block(1, block.layout, block.data(5 * H))
    short = CdrBlock({t: CODECS[t] for t in ("/a", "/b")})
    with pytest.raises(ValueError, match="no message on /c"):
        rec.record_block(1, short.layout, short.data(H))
    odd = CdrBlock(dict(CODECS, **{"/d": CODECS["/b"]}))
    with pytest.raises(ValueError, match=r"not per-step topics \['/d'\]"):
        rec.record_block(1, odd.layout, odd.data(H))
    rec.close()


def test_writers_refuse_a_block_of_unregistered_topics(tmp_path):
    for cls in (McapRunWriter, McapWriterProcess):
        w = cls(tmp_path / f"{cls.__name__}.mcap")
        w.add_topic("/a", JS)
        with pytest.raises(ValueError, match="not registered as"):
            w.add_block(0, (("/a", JS, 0, 10), ("/b", JS, 10, 5)))
        with pytest.raises(ValueError, match="not registered as"):
            w.add_block(0, (("/a", msgs.CLOCK, 0, 10),))
        with pytest.raises(ValueError, match="block 3 has no layout"):
            w.write_block(3, b"", 0)
        w.close()


def _feed_bus():
    bus = InprocBus()
    pub = bus.create_node("vehicle_node").create_publisher(
        TOPIC_RECORD_FEED, UINT8_MULTI_ARRAY, QOS_LOCKSTEP
    )
    return bus, pub


def test_a_fed_recorder_writes_the_bag_of_the_per_topic_path(tmp_path):
    """/a and /b come in the feed (in the publisher's order, an unsafe step's partial outputs
    dropped), /c on its own topic: the bag equals the per-topic one.
    """
    steps = 6
    ref = _per_topic_bag(tmp_path / "ref.mcap", steps)
    bus, pub = _feed_bus()
    rec = _recorder(tmp_path / "fed.mcap", bus=bus, fed={"/a", "/b"})
    assert rec.fed == {"/a", "/b"} and rec.topics == ["/c"]
    c_pub = bus.create_node("controller").create_publisher("/c", JS, QOS_LOCKSTEP)
    feed = RecordFeed(pub, ["/b", "/a"])
    for k in range(steps):
        m = _messages(k)
        if k == 2:
            feed.add(-H, "/b", m["/b"])  # an earlier step that never completed
        feed.add(k * H, "/b", m["/b"])
        assert feed.sent == k
        feed.add(k * H, "/a", m["/a"])
        c_pub.publish_cdr(m["/c"])
        bus.spin_once(0.0)
        rec.flush(k)
    assert feed.sent == steps and feed._pending == {}
    assert rec.finish(steps - 1) == []
    rec.close()
    assert _payloads(tmp_path / "fed.mcap") == ref


def test_a_feed_refuses_a_topic_it_does_not_carry_and_one_published_twice():
    _bus, pub = _feed_bus()
    with pytest.raises(ValueError, match="at least one topic"):
        RecordFeed(pub, [])
    feed = RecordFeed(pub, ["/a", "/b"])
    with pytest.raises(ValueError, match="none of its topics"):
        feed.add(0, "/c", b"")
    feed.add(0, "/a", b"1")
    with pytest.raises(RuntimeError, match="published twice"):
        feed.add(0, "/a", b"1")


def test_a_malformed_feed_message_is_a_recording_problem(tmp_path):
    """Not raised into the bus: a message that is no feed, an item too short to be stamped."""
    from maglev_interfaces.record_feed import pack

    bus, pub = _feed_bus()
    rec = _recorder(tmp_path / "r.mcap", bus=bus, fed={"/a"})
    pub.publish_cdr(b"\x00\x01\x00\x00garbage")
    pub.publish_cdr(pack([("/a", b"\x00\x01\x00\x00")]))
    bus.spin_once(0.0)
    assert len(rec.duplicates) == 2 and "record_feed" in rec.duplicates[0]
    assert rec.duplicates[1] == "/maglev/record_feed: /a: not a stamped CDR message"
    assert rec.fed_seen == set()
    rec.close()


def test_every_topic_keeps_its_channel_id_whether_it_is_fed_or_not(tmp_path):
    from mcap.reader import make_reader

    def channels(path):
        with open(path, "rb") as f:
            return {c.topic: c.id for c in make_reader(f).get_summary().channels.values()}

    ids = []
    for name, fed in (("own", set()), ("fed", {"/a", "/c"})):
        bus, _pub = _feed_bus()
        _recorder(tmp_path / f"{name}.mcap", bus=bus, fed=fed).close()
        ids.append(channels(tmp_path / f"{name}.mcap"))
    assert ids[0] == ids[1] and list(ids[0])[:3] == ["/a", "/b", "/c"]


def test_fed_topics_without_any_feed_fail_the_recording_naming_the_cause(tmp_path):
    """--fed-by without --record-feed: after FEED_SILENCE_STEPS completed steps and no feed
    message the recording fails with the cause (not a bag of incomplete steps).
    """
    from maglev_runtime.recording.lockstep_recorder import FEED_SILENCE_STEPS, MissingFeed

    bus, pub = _feed_bus()
    rec = _recorder(tmp_path / "r.mcap", bus=bus, fed={"/a", "/b"})
    c_pub = bus.create_node("controller").create_publisher("/c", JS, QOS_LOCKSTEP)
    feed = RecordFeed(pub, ["/a"])  # /b's node does not feed
    for k in range(FEED_SILENCE_STEPS + 2):
        m = _messages(k)
        c_pub.publish_cdr(m["/c"])
        feed.add(k * H, "/a", m["/a"])
    bus.spin_once(0.0)
    assert rec.flush(FEED_SILENCE_STEPS - 1) == -1  # waiting, not failing yet
    with pytest.raises(MissingFeed, match=r"no record feed carried /b while 101 steps.*--record"):
        rec.flush(FEED_SILENCE_STEPS)
    # the bag is still closed with what it has: every step incomplete, each one a problem
    assert rec.flush(FEED_SILENCE_STEPS + 1) == -1  # raised once: the run's draining goes on
    problems = rec.finish(FEED_SILENCE_STEPS)
    assert problems == [
        f"steps 0-{FEED_SILENCE_STEPS} ({FEED_SILENCE_STEPS + 1}): no message on /b: no record "
        "feed carried them"
    ]
    rec.close()
    assert len(read_run(tmp_path / "r.mcap")["/a"]) == FEED_SILENCE_STEPS + 1


def test_a_message_stamped_inside_its_step_keeps_its_own_log_time(tmp_path):
    """Steps go to the writer joined into one block, except a step with a message stamped off
    the step's time: that step is written message by message, each at its stamp.
    """
    rec = _recorder(tmp_path / "r.mcap")
    for k in range(3):
        m = _messages(k)
        if k == 1:
            m["/b"] = CODECS["/b"].encode(k * H + 5, *_arrays(k)["/b"])
        for t, data in m.items():
            rec.record_cdr(t, JS, data)
        rec.flush(k)
    rec.close()
    r = read_run(tmp_path / "r.mcap")
    assert list(r["/b"].times) == [0, H + 5, 2 * H] and list(r["/a"].times) == [0, H, 2 * H]


def test_the_recorder_writes_what_the_writer_alone_would_with_diagnostics_and_gaps(tmp_path):
    """Through record_cdr: a /diagnostics of a step after its data, a step that misses a topic
    (written by finish, reported), messages counted; the bag equals one written message by
    message with the writer alone at the same log times.
    """
    diag = msgs.serialize(diagnostic_array(H, "n", {"final": False}), msgs.DIAGNOSTIC_ARRAY)
    rec = LockstepRecorder(
        InprocBus(), McapRunWriter(tmp_path / "rec.mcap"), TOPICS,
        [("/diagnostics", msgs.DIAGNOSTIC_ARRAY)], H,
    )  # fmt: skip
    ref = McapRunWriter(tmp_path / "ref.mcap")
    for k in range(3):
        m = _messages(k)
        if k == 2:
            del m["/c"]  # its node failed: written incomplete at the end
        for topic, data in m.items():
            rec.record_cdr(topic, JS, data)
            ref.write(topic, JS, data, k * H)
        if k == 1:
            rec.record_cdr("/diagnostics", msgs.DIAGNOSTIC_ARRAY, diag)
            ref.write("/diagnostics", msgs.DIAGNOSTIC_ARRAY, diag, H)
        ref.write("/clock", msgs.CLOCK, msgs.clock_cdr(k * H), k * H)
        rec.flush(k)
    assert rec.flushed == 1
    assert rec.finish(2) == ["step 2: no message on /c"]
    assert rec.count == (3 + 1) + (3 + 1 + 1) + (2 + 1) and rec.last_t_ns == 2 * H
    rec.close()
    ref.close()
    assert _payloads(tmp_path / "rec.mcap") == _payloads(tmp_path / "ref.mcap")


def test_a_feed_whose_topic_never_comes_holds_a_bounded_number_of_steps():
    from maglev_runtime.recording.feed import MAX_PENDING_STEPS

    _bus, pub = _feed_bus()
    feed = RecordFeed(pub, ["/a", "/b"])
    for k in range(3 * MAX_PENDING_STEPS):
        feed.add(k * H, "/a", b"x")  # /b never published
    assert len(feed._pending) == MAX_PENDING_STEPS and feed.sent == 0
    assert min(feed._pending) == 2 * MAX_PENDING_STEPS * H  # the newest kept
    feed.add(-H, "/a", b"x")  # an old step: dropped at once, not kept
    assert min(feed._pending) == 2 * MAX_PENDING_STEPS * H
    assert len(feed._pending) == MAX_PENDING_STEPS


def test_a_feed_carries_its_nodes_acknowledgements_and_the_clock_counts_them(tmp_path):
    """A step's feed message leaves once every topic is there and every node of the feed
    acknowledged the step; its last item is one /maglev/step_done naming them all, which the
    clock counts as each node's acknowledgement.
    """
    from maglev_interfaces.lockstep import TOPIC_DONE
    from maglev_interfaces.record_feed import FeedReader
    from maglev_runtime.clock import SimClock

    bus, pub = _feed_bus()
    sent = []
    bus.create_node("tap").create_subscription(
        TOPIC_RECORD_FEED, UINT8_MULTI_ARRAY, sent.append, qos=QOS_LOCKSTEP, raw=True
    )
    rec = _recorder(tmp_path / "r.mcap", bus=bus, fed={"/a", "/b", "/c"})
    clock = SimClock(bus, H, 5, ["gw", "veh", "other"], recorder=rec)
    feed = RecordFeed(pub, ["/a", "/b", "/c"], ["gw", "veh"])
    acks = feed.acks()
    for k in range(2):
        for topic, data in _messages(k).items():
            feed.add(k * H, topic, data)
        acks.add(k * H, "veh")
        assert feed.sent == k  # the guideway's acknowledgement is still missing
        acks.add(k * H, "gw")
        acks.flush()  # nothing held back: sent with the step
        assert feed.sent == k + 1
    bus.spin_once(0.0)
    items = FeedReader().unpack(sent[-1])
    assert [t for t, _cdr in items] == ["/a", "/b", "/c", TOPIC_DONE]
    assert msgs.header_from_cdr(items[-1][1]) == (H, "veh,gw")
    assert clock.last_done == {"gw": 1, "veh": 1, "other": -1}
    assert rec.fed_seen == {"/a", "/b", "/c"}
    rec.close()


def test_a_feed_refuses_an_acknowledgement_of_another_node_or_one_given_twice():
    _bus, pub = _feed_bus()
    feed = RecordFeed(pub, ["/a"], ["gw", "veh"])
    with pytest.raises(ValueError, match=r"ctl is none of its nodes \['gw', 'veh'\]"):
        feed.ack(0, "ctl")
    feed.ack(0, "gw")
    with pytest.raises(RuntimeError, match="gw acknowledged t = 0 ns twice"):
        feed.ack(0, "gw")
    assert feed.sent == 0  # /a and veh's acknowledgement never came


def test_a_step_acknowledged_but_never_complete_is_an_error_not_a_silent_stall():
    """A feed drops a step that never completes (its node found it unsafe: no acknowledgement);
    one that some node acknowledged would leave the clock waiting for ever, so dropping it is an
    error naming what the step lacks: when a later step is sent, or when too many are open.
    """
    from maglev_runtime.recording.feed import MAX_PENDING_STEPS

    _bus, pub = _feed_bus()
    feed = RecordFeed(pub, ["/a", "/b"], ["gw", "veh"])
    feed.add(0, "/a", b"x")
    feed.ack(0, "gw")  # /b of step 0 never comes (veh never finishes it)
    feed.add(H, "/a", b"x")
    feed.add(H, "/b", b"x")
    feed.ack(H, "gw")
    with pytest.raises(RuntimeError, match=r"t = 0 ns was acknowledged by gw but never got /b"):
        feed.ack(H, "veh")
    feed = RecordFeed(pub, ["/a", "/b"], ["gw"])
    feed.add(0, "/a", b"x")
    with pytest.raises(RuntimeError, match=r"gw finished the step at t = 0 ns without publish"):
        feed.ack(0, "gw")
    assert feed._pending == feed._acked == {}
    feed = RecordFeed(pub, ["/a"], ["gw", "veh"])
    with pytest.raises(RuntimeError, match=r"acknowledged by gw but never got veh"):
        for k in range(3 * MAX_PENDING_STEPS):
            feed.add(k * H, "/a", b"x")
            feed.ack(k * H, "gw")  # veh never acknowledges
    assert k == MAX_PENDING_STEPS and feed.sent == 0


@pytest.mark.parametrize("recorded", ["all", "none of theirs", "no recorder"])
def test_nodes_acknowledging_in_their_feed_complete_a_run_whatever_is_recorded(tmp_path, recorded):
    """Two lock-stepped nodes of one process hand their acknowledgements to its feed
    (``acknowledge_with``): none goes to /maglev/step_done, and the clock completes the run
    through the recorder where it reads the feed, else on its own (the record plan keeps none
    of the feeding process's topics, or nothing is recorded).
    """
    from maglev_interfaces.lockstep import HEADER, TOPIC_DONE
    from maglev_runtime.clock import SimClock
    from maglev_runtime.executor import Executor
    from maglev_runtime.lockstep import LockstepNode, Phase

    bus, pub = _feed_bus()
    own_acks = []
    bus.create_node("tap").create_subscription(TOPIC_DONE, HEADER, own_acks.append)
    feed = RecordFeed(pub, ["/a", "/b"], ["gw", "veh"])
    nodes = []
    for name, topic in (("gw", "/a"), ("veh", "/b")):

        def run(k, _inputs, topic=topic):
            feed.add(k * H, topic, _messages(k)[topic])

        ls = LockstepNode(bus, name, H, 5, {}, [Phase("p", (), run)])
        ls.acknowledge_with(feed.acks())
        ls.declare_ready()
        nodes.append(ls)
    fed = {"all": {"/a", "/b"}, "none of theirs": set()}.get(recorded)
    rec = None
    if fed is not None:  # "none of theirs": a record plan of other topics (here: none)
        topics = TOPICS[:2] if fed else []
        rec = LockstepRecorder(bus, McapRunWriter(tmp_path / "r.mcap"), topics, [], H, fed=fed)
    assert rec is None or rec.reads_feed == bool(fed)
    clock = SimClock(bus, H, 5, ["gw", "veh"], recorder=rec, stall_timeout_s=1.0, drain_s=0.1)
    Executor(bus, nodes + [clock], idle_wait_s=0.0).spin()
    assert clock.result.status == "completed" and clock.result.completed_steps == 5
    assert feed.sent == 5 and own_acks == []
    if rec is not None:
        rec.close()
        r = read_run(tmp_path / "r.mcap")
        assert len(r["/clock"]) == 5
        if fed:
            assert len(r["/a"]) == len(r["/b"]) == 5


def test_a_node_whose_feed_loses_an_acknowledged_step_fails_naming_it():
    """A node that acknowledges a step its feed cannot complete (here a topic nobody publishes)
    fails at once with the feed's reason, instead of a stall the clock cannot explain.
    """
    from maglev_runtime.clock import SimClock
    from maglev_runtime.executor import Executor
    from maglev_runtime.lockstep import LockstepNode, Phase
    from maglev_runtime.recording.feed import MAX_PENDING_STEPS

    bus, pub = _feed_bus()
    feed = RecordFeed(pub, ["/a", "/b"], ["gw"])

    def run(k, _inputs):
        feed.add(k * H, "/a", _messages(k)["/a"])  # /b never

    ls = LockstepNode(bus, "gw", H, 3 * MAX_PENDING_STEPS, {}, [Phase("p", (), run)])
    ls.acknowledge_with(feed.acks())
    ls.declare_ready()
    clock = SimClock(bus, H, 3 * MAX_PENDING_STEPS, ["gw"], stall_timeout_s=2.0, drain_s=0.1)
    Executor(bus, [ls, clock], idle_wait_s=0.0).spin()
    res = clock.result
    assert res.status == "failed" and res.completed_steps == 0
    assert ls.failure["kind"] == "error" and ls.failure["step"] == 0
    assert res.error.startswith("node gw failed at step 0 (t = 0.0000 s): acknowledging step 0: ")
    assert "record feed: gw finished the step at t = 0 ns without publishing /b" in res.error


def test_the_clock_reads_feeds_itself_and_names_one_it_cannot_read():
    """Without a recorder the clock takes the acknowledgement items of feed messages, ignores
    their data, and a message that is no feed is named when the run stalls.
    """
    from maglev_interfaces.record_feed import pack
    from maglev_runtime.clock import RunFailed, SimClock

    bus, pub = _feed_bus()
    clock = SimClock(bus, H, 5, ["gw"], stall_timeout_s=0.0)
    pub.publish_cdr(pack([("/a", _messages(0)["/a"])]))  # data only: no acknowledgement
    pub.publish_cdr(
        pack([("/a", _messages(0)["/a"]), ("/maglev/step_done", msgs.header_cdr(0, "gw"))])
    )
    bus.spin_once(0.0)
    assert clock.last_done == {"gw": 0} and clock.feed_problem is None
    pub.publish_cdr(b"\x00\x01\x00\x00garbage")
    bus.spin_once(0.0)
    assert clock.feed_problem.startswith("/maglev/record_feed: ")
    clock.state, clock.completed, clock._target = "running", 0, 4
    with pytest.raises(RunFailed, match=r"gw stalled at step 1 .*\(an unreadable feed message: "):
        clock._run_step()


def _relay_run(tmp_path, relay: bool, n_steps: int = 5):
    """A node "ctl" publishing /c and acknowledging nothing (RelayedAcks), and "veh" reading /c
    and publishing /b, whose feed relays /c and ctl's acknowledgements if ``relay``.
    """
    from maglev_interfaces.lockstep import HEADER, TOPIC_DONE
    from maglev_runtime.clock import SimClock
    from maglev_runtime.executor import Executor
    from maglev_runtime.lockstep import LockstepNode, Phase, RelayedAcks
    from maglev_runtime.recording.feed import Relay

    bus, pub = _feed_bus()
    own_acks, sent = [], []
    tap = bus.create_node("tap")
    tap.create_subscription(TOPIC_DONE, HEADER, own_acks.append)
    tap.create_subscription(TOPIC_RECORD_FEED, UINT8_MULTI_ARRAY, sent.append, raw=True)
    feed = RecordFeed(pub, ["/b", "/c"] if relay else ["/b"], ["veh", "ctl"] if relay else ["veh"])
    ctl = LockstepNode(bus, "ctl", H, n_steps, {}, [])
    out = ctl.create_publisher("/c", JS)
    ctl.phases = [Phase("control", (), lambda k, _i: out.publish_cdr(_messages(k)["/c"]))]
    ctl.acknowledge_with(RelayedAcks())
    seen = []

    def advance(k, inputs):
        seen.append(inputs["/c"].effort.copy())
        feed.add(k * H, "/b", _messages(k)["/b"])

    veh = LockstepNode(
        bus, "veh", H, n_steps, {"/c": CODECS["/c"]}, [Phase("a", ("/c",), advance)]
    )
    veh.acknowledge_with(feed.acks())
    if relay:
        veh.tap("/c", Relay(feed, "ctl", ["/c"]).add)
    for ls in (ctl, veh):
        ls.declare_ready()
    rec = LockstepRecorder(
        bus, McapRunWriter(tmp_path / "r.mcap"), TOPICS[1:], [], H, fed={"/b", "/c"}
    )
    clock = SimClock(bus, H, n_steps, ["veh", "ctl"], recorder=rec, stall_timeout_s=1.0,
                     drain_s=0.1)  # fmt: skip
    Executor(bus, [ctl, veh, clock], idle_wait_s=0.0).spin()
    rec.close()
    return clock, feed, own_acks, sent, seen


def test_a_relayed_node_sends_its_topics_only_and_its_relay_s_feed_carries_them(tmp_path):
    """A node whose every topic another process's node reads (a controller's voltages, read by
    the vehicle) neither feeds nor acknowledges: the reader's feed carries its messages as
    received and its acknowledgement once they are in.  The run completes, the bag holds its
    messages byte for byte, and nothing goes to /maglev/step_done.
    """
    from maglev_interfaces.lockstep import TOPIC_DONE
    from maglev_interfaces.record_feed import FeedReader

    clock, feed, own_acks, sent, seen = _relay_run(tmp_path, relay=True)
    assert clock.result.status == "completed" and clock.result.completed_steps == 5
    assert feed.sent == 5 and own_acks == []
    items = FeedReader().unpack(sent[-1])
    assert [t for t, _ in items] == ["/c", "/b", TOPIC_DONE]
    assert msgs.header_from_cdr(items[-1][1]) == (4 * H, "ctl,veh")
    r = read_run(tmp_path / "r.mcap")
    assert r["/c"].raw == [_messages(k)["/c"] for k in range(5)]
    assert r["/b"].raw == [_messages(k)["/b"] for k in range(5)]
    assert np.array_equal(seen[3], _arrays(3)["/c"][0])  # the reader still gets its input


def test_a_relayed_node_without_its_relay_stalls_the_run_naming_it(tmp_path):
    """A node started as relayed (``--relayed-by``) whose reader's process does not relay it
    (no ``--relay``): nothing acknowledges its steps, and the stall names it.
    """
    clock, feed, own_acks, _sent, _seen = _relay_run(tmp_path, relay=False, n_steps=3)
    assert clock.result.status == "failed" and own_acks == []
    assert clock.result.error.startswith("node(s) ctl stalled at step 0 (t = 0.0000 s)")


def test_a_relay_refuses_what_its_feed_does_not_carry_and_a_failing_tap_fails_the_node():
    from maglev_runtime.lockstep import LockstepNode, Phase
    from maglev_runtime.recording.feed import Relay

    bus, pub = _feed_bus()
    feed = RecordFeed(pub, ["/b", "/c"], ["veh", "ctl"])
    with pytest.raises(ValueError, match=r"relay of ctl: .* \(missing \['/a'\]\)"):
        Relay(feed, "ctl", ["/a"])
    with pytest.raises(ValueError, match="relay of gw: the record feed must carry the node"):
        Relay(feed, "gw", ["/c"])
    with pytest.raises(ValueError, match=r"record feed: topic\(s\) /c given twice"):
        RecordFeed(pub, ["/b", "/c", "/c"], ["veh", "ctl"])
    with pytest.raises(ValueError, match=r"record feed: node\(s\) ctl given twice"):
        RecordFeed(pub, ["/b", "/c"], ["ctl", "veh", "ctl"])
    relay = Relay(feed, "ctl", ["/c"])
    with pytest.raises(ValueError, match=r"/b is none of \['/c'\]"):
        relay.add(0, "/b", b"x")
    veh = LockstepNode(bus, "veh", H, 3, {"/c": CODECS["/c"]}, [Phase("a", ("/c",), print)])
    with pytest.raises(ValueError, match=r"veh: /a is none of its inputs \['/c'\]"):
        veh.tap("/a", relay.add)
    veh.tap("/c", relay.add)
    relay.add(0, "/c", b"early")  # the step's /c is in the feed already: the tap's add fails
    bus.create_node("ctl").create_publisher("/c", JS, QOS_LOCKSTEP).publish_cdr(_messages(0)["/c"])
    bus.spin_once(0.0)
    assert veh.failure["kind"] == "contract"
    assert veh.failure["reason"].startswith("relaying /c of step 0: record feed: /c published")


def test_a_relay_that_loses_an_acknowledged_step_fails_its_node_as_an_error():
    """The relaying node acknowledged step 0 without its own topic /b; the relayed /c then
    completes every acknowledgement of a step that can never be sent: the node fails (kind
    error, as when it acknowledges), naming the topic it relayed and what the step lacks.
    """
    from maglev_runtime.lockstep import LockstepNode, Phase
    from maglev_runtime.recording.feed import Relay

    bus, pub = _feed_bus()
    feed = RecordFeed(pub, ["/b", "/c"], ["veh", "ctl"])
    veh = LockstepNode(bus, "veh", H, 3, {"/c": CODECS["/c"]}, [Phase("a", ("/c",), print)])
    veh.tap("/c", Relay(feed, "ctl", ["/c"]).add)
    feed.ack(0, "veh")  # /b of step 0 never published
    bus.create_node("ctl").create_publisher("/c", JS, QOS_LOCKSTEP).publish_cdr(_messages(0)["/c"])
    bus.spin_once(0.0)
    assert veh.failure["kind"] == "error"
    assert veh.failure["reason"].startswith(
        "relaying /c: record feed: veh, ctl finished the step at t = 0 ns without publishing /b"
    )


def test_an_input_callback_that_raises_fails_the_node_as_an_error():
    from maglev_runtime.lockstep import LockstepNode, Phase

    bus, _pub = _feed_bus()
    veh = LockstepNode(bus, "veh", H, 3, {"/c": CODECS["/c"]}, [Phase("a", ("/c",), print)])
    veh.tap("/c", lambda *_a: 1 / 0)
    bus.create_node("ctl").create_publisher("/c", JS, QOS_LOCKSTEP).publish_cdr(_messages(0)["/c"])
    bus.spin_once(0.0)
    assert veh.failure["kind"] == "error"
    assert veh.failure["reason"].startswith("input /c raised ZeroDivisionError: division by zero")
