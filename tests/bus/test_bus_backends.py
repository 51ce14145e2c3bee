"""create_bus dispatch; the rclpy backend (skipped where rclpy cannot be imported)."""
from __future__ import annotations

import time

import numpy as np
import pytest

from maglev_sim import msgs
from maglev_sim.bus import create_bus, rclpy_available
from maglev_sim.bus.inproc import InprocBus
from maglev_sim.bus.zenoh_backend import ZenohBus


def test_create_bus_dispatch(router):
    assert isinstance(create_bus("inproc"), InprocBus)
    bus = create_bus("zenoh", router=router, domain_id=5)
    assert isinstance(bus, ZenohBus) and bus.domain_id == 5
    bus.close()
    auto = create_bus("auto", router=router)
    assert auto.backend == ("rclpy" if rclpy_available() else "zenoh")
    auto.close()
    with pytest.raises(ValueError, match="backend"):
        create_bus("dds")


def test_embed_router_when_none_listens():
    from bus_util import free_port

    from maglev_sim.bus.router import is_listening

    endpoint = f"tcp/127.0.0.1:{free_port()}"
    assert not is_listening(endpoint)
    bus = create_bus("zenoh", router=endpoint, embed_router=True)
    assert bus._router_handle is not None and is_listening(endpoint)
    bus.close()
    time.sleep(0.1)
    assert not is_listening(endpoint)


def test_zenoh_and_inproc_deliver_identical_cdr(router):
    """The same message gives the same bytes on both backends (recording must not depend on the backend)."""
    m = msgs.joint_state(123, ["a", "b"], position=np.array([1.0, 2.0]), effort=np.array([3.0, 4.0]))
    out = {}
    for name, bus in (("inproc", create_bus("inproc")), ("zenoh", create_bus("zenoh", router=router))):
        got = []
        n = bus.create_node("n")
        n.create_subscription("/t", msgs.JOINT_STATE, got.append, raw=True)
        p = n.create_publisher("/t", msgs.JOINT_STATE)
        if hasattr(p, "wait_for_subscribers"):
            assert p.wait_for_subscribers(5.0)
        p.publish(m)
        t0 = time.monotonic()
        while not got and time.monotonic() - t0 < 5:
            bus.spin_once(0.05)
        out[name] = got
        bus.close()
    assert out["inproc"] == out["zenoh"] == [msgs.serialize(m, msgs.JOINT_STATE)]


@pytest.mark.skipif(not rclpy_available(), reason="rclpy not importable here (no ROS 2 install): rclpy backend untested")
def test_rclpy_round_trip():
    bus = create_bus("rclpy", domain_id=77)
    try:
        node = bus.create_node("maglev_rclpy_test")
        got = []
        node.create_subscription("/maglev_test", msgs.CLOCK, got.append)
        pub = node.create_publisher("/maglev_test", msgs.CLOCK)
        assert pub.wait_for_subscribers(5.0)
        for k in range(10):
            pub.publish(msgs.clock(k))
        t0 = time.monotonic()
        while len(got) < 10 and time.monotonic() - t0 < 5:
            bus.spin_once(0.1)
        assert [msgs.stamp_ns(m.clock) for m in got] == list(range(10))
        assert "/maglev_rclpy_test" in bus.node_fqns()
    finally:
        bus.close()
