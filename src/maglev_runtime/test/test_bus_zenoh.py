"""ZenohBus over a real embedded router on a free loopback port, with a publisher subprocess."""

from __future__ import annotations

import os
import re
import shutil
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from maglev_interfaces import msgs
from maglev_runtime.bus import create_bus, ensure_router
from maglev_runtime.bus import rmw_zenoh as wire
from maglev_runtime.bus.base import QOS_LOCKSTEP
from maglev_runtime.bus.router import is_listening
from maglev_runtime.bus.zenoh_backend import ZenohBus, resolve_domain_id

N = 10_000


def test_10k_reliable_in_order_with_attachments_then_sigkill(router, spawn):
    bus = ZenohBus(domain_id=0, router=router)
    node = bus.create_node("listener")
    got_pos, seqs, gids = [], [], set()

    def cb(m):
        got_pos.append(m.position[0])
        info = sub.last_info
        seqs.append(info.sequence_number)
        gids.add(info.gid)

    sub = node.create_subscription("/joint_states", msgs.JOINT_STATE, cb, QOS_LOCKSTEP)
    proc = spawn("--router", router, "--count", str(N))
    proc.wait_line("READY", 20)
    t0 = time.monotonic()
    while len(got_pos) < N and time.monotonic() - t0 < 20:
        bus.spin_once(0.1)
    dt = time.monotonic() - t0
    print(f"\n10k JointState(48 doubles) via router: {dt:.2f} s, {N / dt:.0f} msg/s")
    assert len(got_pos) == N, f"received {len(got_pos)} of {N}"
    # content in order (position[0] = k) and rmw_zenoh sequence numbers 1..N from one publisher
    assert np.array_equal(np.asarray(got_pos), np.arange(1, N + 1, dtype=float))
    assert seqs == list(range(1, N + 1))
    assert sub.lost == 0 and sub.received == N

    # graph from liveliness tokens: the talker node, its publisher and our subscription, right
    # types
    g = bus.graph(query=True)
    assert "/talker" in g.nodes() and "/listener" in g.nodes()
    assert g.topics()["/joint_states"] == ["sensor_msgs/msg/JointState"]
    (pub_ent,) = g.publishers("/joint_states")
    (sub_ent,) = g.subscribers("/joint_states")
    assert pub_ent.node_fqn == "/talker" and sub_ent.node_fqn == "/listener"
    # announced as what its rmw_zenoh key delivers: reliable, keep_last (drop on congestion)
    assert pub_ent.qos.reliability == "reliable" and pub_ent.qos.history == "keep_last"
    (pub_tok,) = g.publisher_tokens("/joint_states")  # the parsed liveliness token behind pub_ent
    assert pub_tok.type_hash == wire.type_hash(msgs.JOINT_STATE)
    # the GID in every attachment is the one derived from the publisher's token
    assert gids == {wire.gid_for_token(pub_tok.token)}

    # SIGKILL the publisher process: its node must vanish from the graph within 5 s
    events = []
    bus.watch_nodes(lambda ev, fqn: events.append((ev, fqn, time.monotonic())))
    bus.spin_once(0.05)
    proc.p.send_signal(signal.SIGKILL)
    t_kill = time.monotonic()
    while time.monotonic() - t_kill < 5.0 and not any(
        e[:2] == ("down", "/talker") for e in events
    ):
        bus.spin_once(0.05)
    downs = [e for e in events if e[:2] == ("down", "/talker")]
    assert downs, "node /talker did not disappear within 5 s of SIGKILL"
    print(f"SIGKILL -> node token gone after {downs[0][2] - t_kill:.3f} s")
    # the session's other tokens go in the same breath (one DELETE sample each)
    assert bus.wait_for_graph(
        lambda g: not g.publishers("/joint_states"), 5.0 - (time.monotonic() - t_kill)
    )
    assert "/talker" not in bus.graph().nodes()
    bus.close()


def test_domains_do_not_see_each_other(router):
    a = ZenohBus(domain_id=11, router=router)
    b = ZenohBus(domain_id=12, router=router)
    c = ZenohBus(domain_id=11, router=router)
    try:
        pa = a.create_node("talker").create_publisher("/x", msgs.CLOCK)
        got_b, got_c = [], []
        b.create_node("listener").create_subscription("/x", msgs.CLOCK, got_b.append)
        c.create_node("listener").create_subscription("/x", msgs.CLOCK, got_c.append)
        assert pa.wait_for_subscribers(5.0)
        for k in range(20):
            pa.publish(msgs.clock(k))
        t0 = time.monotonic()
        while len(got_c) < 20 and time.monotonic() - t0 < 5:
            c.spin_once(0.05)
        b.spin_once(0.3)
        assert len(got_c) == 20 and got_b == []
        assert msgs.stamp_ns(got_c[-1].clock) == 19
        gb = b.graph(query=True)
        assert gb.nodes() == ["/listener"] and "/talker" not in gb.nodes()
        assert gb.tokens and all(t.domain_id == 12 for t in gb.tokens)
        assert "/talker" in c.graph(query=True).nodes()
    finally:
        for bus in (a, b, c):
            bus.close()


def test_routers_on_different_ports_are_separate(router):
    from bus_util import free_port

    other = ensure_router(f"tcp/127.0.0.1:{free_port()}")
    a = ZenohBus(domain_id=0, router=router)
    b = ZenohBus(domain_id=0, router=other.endpoint)
    try:
        pa = a.create_node("talker").create_publisher("/x", msgs.CLOCK)
        got = []
        b.create_node("listener").create_subscription("/x", msgs.CLOCK, got.append)
        assert not pa.wait_for_subscribers(0.5)
        pa.publish(msgs.clock(1))
        b.spin_once(0.3)
        assert got == []
        assert b.graph(query=True).nodes() == ["/listener"]
    finally:
        a.close()
        b.close()
        other.close()


def test_domain_id_resolution(monkeypatch):
    monkeypatch.delenv("ROS_DOMAIN_ID", raising=False)
    assert resolve_domain_id(None) == 0
    monkeypatch.setenv("ROS_DOMAIN_ID", "42")
    assert resolve_domain_id(None) == 42
    assert resolve_domain_id(3) == 3
    monkeypatch.setenv("ROS_DOMAIN_ID", "abc")
    with pytest.raises(ValueError, match="ROS_DOMAIN_ID"):
        resolve_domain_id(None)
    with pytest.raises(ValueError, match="domain_id"):
        resolve_domain_id(-1)


def test_ensure_router_connects_to_existing(router):
    assert is_listening(router)
    assert ensure_router(router) is None  # already there: use it, embed nothing
    bus = create_bus("zenoh", router=router, embed_router=True)
    assert bus.router_handle is None
    bus.close()
    assert is_listening(router)


def test_client_without_router_fails_clearly():
    from bus_util import free_port

    with pytest.raises(ConnectionError, match="router tcp/127.0.0.1:"):
        ZenohBus(router=f"tcp/127.0.0.1:{free_port()}")


def _listening_sockets(pid: int) -> list[str]:
    out = subprocess.run(["ss", "-H", "-ltunp"], capture_output=True, text=True, check=True).stdout
    return [line for line in out.splitlines() if f"pid={pid}," in line]


@pytest.mark.skipif(shutil.which("ss") is None, reason="ss (iproute2) not installed")
def test_only_loopback_listeners():
    import os

    from bus_util import free_port

    endpoint = f"tcp/127.0.0.1:{free_port()}"
    handle = ensure_router(endpoint)
    buses = [ZenohBus(router=endpoint), ZenohBus(router=endpoint, mode="peer")]
    try:
        buses[1].create_node("n").create_publisher("/x", msgs.CLOCK)
        lines = _listening_sockets(os.getpid())
        assert lines, "the embedded router must listen"
        for line in lines:
            local = line.split()[4]
            assert re.match(r"^(127\.0\.0\.1|\[::1\]|::1):\d+$", local), (
                f"non-loopback listener: {line}"
            )
        print("\nlisteners:", [ln.split()[4] for ln in lines])
    finally:
        for b in buses:
            b.close()
        handle.close()


def test_intra_process_delivery_local_once_remote_once(router):
    """A composed layout's bus: a sample between two of its nodes is handed over in the process
    (never through Zenoh, so exactly once), one to or from another session travels over Zenoh
    (exactly once), in publication order per publisher, with sequence numbers and the same
    graph as without intra-process delivery.
    """
    box = ZenohBus(domain_id=21, router=router, intra_process=True)
    other = ZenohBus(domain_id=21, router=router)
    try:
        talker = box.create_node("talker")
        pub = talker.create_publisher("/x", msgs.CLOCK)
        local, remote, back, back2 = [], [], [], []
        box.create_node("local").create_subscription("/x", msgs.CLOCK, local.append)
        sub_back = box.create_node("back").create_subscription("/y", msgs.CLOCK, back.append)
        # two subscriptions of the process on one remote topic share one Zenoh subscriber
        box.create_node("back2").create_subscription("/y", msgs.CLOCK, back2.append)
        assert len(box._feeds) == 2
        other.create_node("remote").create_subscription("/x", msgs.CLOCK, remote.append)
        pub_other = other.create_node("far").create_publisher("/y", msgs.CLOCK)
        assert pub.wait_for_subscribers(5.0, count=2) and pub.subscriber_count() == 2
        assert pub_other.wait_for_subscribers(5.0)
        for k in range(50):
            pub.publish(msgs.clock(k))
            pub_other.publish(msgs.clock(100 + k))
        deadline = time.monotonic() + 5
        while (len(remote) < 50 or len(back) < 50) and time.monotonic() < deadline:
            other.spin_once(0.02)
            box.spin_once(0.02)
        box.spin_once(0.3)
        other.spin_once(0.3)
        stamps = [msgs.stamp_ns(m.clock) for m in local]
        assert stamps == list(range(50))  # once each, in order: no second copy via Zenoh
        assert [msgs.stamp_ns(m.clock) for m in remote] == list(range(50))
        assert [msgs.stamp_ns(m.clock) for m in back] == list(range(100, 150))
        assert [msgs.stamp_ns(m.clock) for m in back2] == list(range(100, 150))
        assert sub_back.lost == 0 and sub_back.last_info.sequence_number == 50
        g = other.graph(query=True)
        assert {"/talker", "/local", "/back", "/back2"} <= set(g.nodes())
        assert len(g.subscriber_tokens("/x")) == 2 and len(g.subscriber_tokens("/y")) == 2
        box._nodes[("/", "back")].destroy()
        assert len(box._feeds) == 2  # back2 still reads /y
        box._nodes[("/", "back2")].destroy()
        assert len(box._feeds) == 1
    finally:
        box.close()
        other.close()


def test_run_environment_tunes_the_zenoh_runtime_unless_the_user_did():
    from maglev_runtime.bus.zenoh_backend import RUNTIME_SMALL_MACHINE, run_environment

    assert run_environment({"A": "1"}) == {"A": "1", "ZENOH_RUNTIME": RUNTIME_SMALL_MACHINE}
    mine = "(app: (worker_threads: 2))"
    assert run_environment({"ZENOH_RUNTIME": mine})["ZENOH_RUNTIME"] == mine
    # Zenoh parses it when it starts (a malformed value panics in zenoh.open); the session
    # listens and connects nowhere, multicast scouting off
    code = (
        "import zenoh\n"
        "c = zenoh.Config()\n"
        "for k, v in (('scouting/multicast/enabled', 'false'), ('listen/endpoints', '[]'),\n"
        "             ('connect/endpoints', '[]')):\n"
        "    c.insert_json5(k, v)\n"
        "zenoh.open(c).close()\n"
        "print('ok')\n"
    )
    p = subprocess.run(
        [sys.executable, "-c", code],
        env=run_environment(dict(os.environ)),
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert p.stdout.strip() == "ok", p.stderr[-2000:]
