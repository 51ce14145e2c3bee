"""The nodes derive their phases, subscriptions and publications from the step plan and the topic
table, and on the in-process bus they compute exactly what the direct scheduler computes.
"""

from types import SimpleNamespace

import numpy as np
import pytest

from maglev_cosim import plan
from maglev_cosim.bringup import build_models
from maglev_cosim.scenario import Scenario
from maglev_cosim.scheduler import run_single
from maglev_interfaces import topics as T
from maglev_nodes.controller_node import ControllerNode
from maglev_nodes.guideway_node import GuidewayNode
from maglev_nodes.signals import TopicLayout, decode_rail
from maglev_nodes.sim_clock_node import SimClockNode
from maglev_nodes.vehicle_node import VehicleNode
from maglev_runtime.bus.inproc import InprocBus
from maglev_runtime.executor import Executor
from maglev_runtime.recording.reader import read_run

SC = Scenario(speed_kmh=100.0, duration_s=0.02, mode="single")


@pytest.fixture(scope="module")
def models():
    return build_models(SC)


def _nodes(bus, models):
    return [GuidewayNode(bus, models), VehicleNode(bus, models)] + [
        ControllerNode(bus, models, g) for g in range(len(models.groups))
    ]


def test_every_signal_travels_on_topics_the_table_names(models):
    table = T.run_topics(len(models.groups))
    carried = {t.signal for t in table if t.signal is not None}
    consumed = {s for p in plan.STEP_PLAN for s in p.consumes}
    assert carried == consumed
    keys = {p.key for p in plan.STEP_PLAN}
    assert all(t.phase in keys for t in table), "every topic is published by a phase of the plan"


def test_subscriptions_and_publications_follow_the_plan(models):
    bus = InprocBus()
    g, v, *ctl = _nodes(bus, models)
    voltages = [T.t_voltage(i) for i in range(len(ctl))]
    assert g.subscriptions == [T.T_FORCE]
    assert v.subscriptions == sorted([T.T_NODAL, T.T_RING] + voltages)
    assert all(c.subscriptions == [T.T_SENSORS] for c in ctl)  # one message per step
    assert [c.publications for c in ctl] == [[t] for t in voltages]
    table = T.run_topics(len(ctl))
    for node in (g, v, *ctl):
        assert node.publications == [t.name for t in table if t.publisher == node.ls.name]
    # the table's subscriber column says the same (a controller stands for every group)
    for t in table:
        if t.signal is None:
            assert t.subscribers == ("recorder",), t.name
            continue
        subs = {n.ls.name for n in (g, v, *ctl) if t.name in n.subscriptions}
        named = {s for s in t.subscribers if s != "recorder"}
        assert {
            s if not s.startswith("controller_node_") else "controller_node_*" for s in subs
        } == named, t.name


def test_nodes_on_the_inproc_bus_compute_what_the_direct_scheduler_computes(models, tmp_path):
    direct = run_single(SC)
    bus = InprocBus()
    nodes = _nodes(bus, build_models(SC))
    clock = SimClockNode(bus, SC, models.shape, tmp_path / "run.mcap", drain_s=0.2)
    Executor(bus, [n.ls for n in nodes] + [clock], idle_wait_s=0.0).spin()
    res = clock.finish()
    assert res["status"] == "completed" and res["completed_steps"] == models.n_steps
    run = read_run(tmp_path / "run.mcap")
    np.testing.assert_array_equal(
        run.joint_state(T.T_GAP_GMU).position, direct.series["gap_gmu_m"]
    )
    np.testing.assert_array_equal(run.joint_state(T.T_FORCE).effort, direct.series["force_n"])
    # the controllers' one input carries the values of the three observation topics
    sensors = run.joint_state(T.T_SENSORS)
    np.testing.assert_array_equal(sensors.position, run.joint_state(T.T_GAP_GMU).position)
    np.testing.assert_array_equal(sensors.velocity, run.joint_state(T.T_CURRENT).position)
    np.testing.assert_array_equal(sensors.effort, run.joint_state(T.T_MOTION_GMU).effort)
    assert np.ptp(sensors.velocity) > 0 and np.ptp(sensors.effort) > 0  # not constant


def test_a_rail_of_another_span_is_refused_not_misread(models):
    """Nodes given different guideway files: the vehicle decoding a ring of 25 m beams with its
    own 24.768 m model would silently misplace the rail; the beam starts on the ring say so.
    """
    layout = TopicLayout(models)
    ids = np.arange(layout.n_slots, dtype=float)
    nn = layout.n_elements + 1
    nodal = SimpleNamespace(position=np.zeros(layout.n_slots * nn * 2), velocity=None)
    nodal.velocity = nodal.position

    def data(span):
        return {T.T_RING: SimpleNamespace(position=ids, velocity=ids * span), T.T_NODAL: nodal}

    assert decode_rail(data(layout.span_m), 0, layout).span_m == layout.span_m
    with pytest.raises(ValueError, match="do not match this node's guideway"):
        decode_rail(data(25.0), 0, layout)


def test_a_process_s_acknowledgements_go_where_its_options_say(models):
    """``wire_acknowledgements``: a lone node acknowledges on its own; a container's nodes
    together (one batch flushed after every round); with a record feed in the feed (the feed
    carries every topic they publish); a relay also carries the relayed nodes' topics and
    acknowledgements (tapped from its inputs); a relayed node sends none itself.
    """
    from argparse import Namespace

    from maglev_nodes.node_main import feed_publisher, wire_acknowledgements
    from maglev_runtime.lockstep import AckBatch, RelayedAcks
    from maglev_runtime.recording.feed import FeedAcks

    def opts(relay=(), relayed_by=None):
        return Namespace(relay=list(relay), relayed_by=relayed_by)

    lone = GuidewayNode(InprocBus(), models)
    assert wire_acknowledgements([lone], opts(), models, None) == []
    assert lone.ls._acks is None and lone.feed is None

    nodes = _nodes(InprocBus(), models)
    after = wire_acknowledgements(nodes, opts(), models, None)
    batch = nodes[0].ls._acks
    assert isinstance(batch, AckBatch) and all(n.ls._acks is batch for n in nodes)
    assert after == [batch.flush]

    bus = InprocBus()
    nodes = _nodes(bus, models)
    assert wire_acknowledgements(nodes, opts(), models, feed_publisher(bus, "container_1")) == []
    feed = nodes[0].feed
    assert all(n.feed is feed and isinstance(n.ls._acks, FeedAcks) for n in nodes)
    assert set(feed.topics) == {t for n in nodes for t in n.publications}
    assert list(feed.nodes) == [n.ls.name for n in nodes]

    ctl = [T.controller_node_name(g) for g in range(len(models.groups))]
    bus = InprocBus()
    veh = VehicleNode(bus, models)
    wire_acknowledgements([veh], opts(relay=ctl), models, feed_publisher(bus, T.VEHICLE_NODE))
    voltages = [T.t_voltage(g) for g in range(len(models.groups))]
    assert set(veh.feed.topics) == set(veh.publications) | set(voltages)
    assert list(veh.feed.nodes) == [T.VEHICLE_NODE] + ctl
    assert set(voltages) <= set(veh.ls._taps)

    c0 = ControllerNode(InprocBus(), models, 0)
    assert wire_acknowledgements([c0], opts(relayed_by=T.VEHICLE_NODE), models, None) == []
    assert isinstance(c0.ls._acks, RelayedAcks) and c0.feed is None
