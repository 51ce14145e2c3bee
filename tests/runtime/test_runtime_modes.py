"""`maglev run` in its three modes on the same short scenarios: the bus modes record
bit-identical messages and summaries, and both equal the direct scheduler's numbers (with the
default computation delay of one step, and with two and noisy sensors); `--mode direct --record`
records the same messages without a bus; the MCAP is a rosbag2-compatible file with one message
per step on every data topic.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from runtime_util import STABLE, UNSTABLE, run_maglev, write_scenario

from maglev_app.results import comparable
from maglev_cosim.scenario import Scenario
from maglev_guideway.irregularity import RailGeometry
from maglev_guideway.state import GuidewayState
from maglev_interfaces import topics as T
from maglev_nodes.sim_clock_node import step_topics
from maglev_runtime.recording.reader import read_run

CONTROL = "/maglev/run_control"
CONTROLLERS = ["controller_node_0", "controller_node_1", "controller_node_2"]
#: topics whose payload holds wall-clock measurements (not simulation results)
TIMING_TOPICS = {"/diagnostics", CONTROL}


def _runs(tmp_path_factory, fields, router_port_name, layout="per-node", start="fork"):
    """The scenario in every mode; ``layout``: the processes run's launch layout, ``start``: how
    its processes start (``--start-method``).
    """
    from runtime_util import free_port

    base = tmp_path_factory.mktemp(router_port_name)
    cfg = write_scenario(base / "scenario_in.yaml", **fields)
    out = {}
    for mode in ("processes", "single", "direct"):
        extra = (
            ("--zenoh-router", f"tcp/127.0.0.1:{free_port()}", "--layout", layout)
            + ("--start-method", start)
            if mode == "processes"
            else ("--record",)
            if mode == "direct"
            else ()
        )
        p = run_maglev(cfg, base / mode, mode, *extra)
        out[mode] = (p, base / mode)
    return out


@pytest.fixture(scope="module")
def stable_runs(tmp_path_factory):
    return _runs(tmp_path_factory, STABLE, "stable")


@pytest.fixture(scope="module")
def unstable_runs(tmp_path_factory):
    # the container layout (every node in one process, the clock and recorder in the other),
    # its processes exec'd as `python -m <executable>` (the other runs' are forked)
    return _runs(tmp_path_factory, UNSTABLE, "unstable", layout="container", start="exec")


#: the stable scenario with a computation delay of two steps (the default is one), noisy,
#: quantised gap sensors (seeded), the packaged irregular guideway (the front starts on beam 1,
#: past the irregularity's fade-in) and the fine, pole-resolved magnet model
DELAYED = {
    **STABLE,
    "control_delay_steps": 2,
    "gap_sensor_noise_m": 2e-5,
    "gap_sensor_quantum_m": 1e-5,
    "acc_sensor_noise_m_s2": 0.05,
    "sensor_seed": 7,
    "irregularity": "tve",
    "x_front_start_m": 30.0,
    "magnet_model": "fine",
}


@pytest.fixture(scope="module")
def delayed_runs(tmp_path_factory):
    # the composed layout (clock, recorder, guideway and vehicle in one process, the
    # controllers in another, intra-process delivery inside each): the same bytes as single
    return _runs(tmp_path_factory, DELAYED, "delayed", layout="composed")


def _summary(d):
    return json.loads((d / "summary.json").read_text())


def _channels(path):
    """{topic: channel id} of a bag (the ids are in every message record)."""
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        return {c.topic: c.id for c in make_reader(f).get_summary().channels.values()}


def _assert_bus_runs_identical(runs):
    ra, rb = read_run(runs["processes"][1] / "run.mcap"), read_run(runs["single"][1] / "run.mcap")
    assert ra.complete and rb.complete
    assert sorted(ra.topics) == sorted(rb.topics)
    assert _channels(runs["processes"][1] / "run.mcap") == _channels(
        runs["single"][1] / "run.mcap"
    )
    for topic in sorted(ra.topics):
        if topic in TIMING_TOPICS:
            assert len(ra[topic]) == len(rb[topic]), topic
            continue
        np.testing.assert_array_equal(ra[topic].times, rb[topic].times, err_msg=topic)
        assert ra[topic].raw == rb[topic].raw, (
            f"{topic}: payloads differ between processes and single"
        )
    sa, sb = _summary(runs["processes"][1]), _summary(runs["single"][1])
    assert sa["mode"] == "processes" and sb["mode"] == "single"
    assert comparable(sa) == comparable(sb)
    _assert_direct_bag_identical(runs["direct"][1] / "run.mcap", rb)
    return ra, sa


def _assert_direct_bag_identical(path, bus_run):
    """``--mode direct --record``: every per-step message as the bus run's, byte for byte (no
    bus, so no nodes' /diagnostics); the stop record says how the run ended.
    """
    rd = read_run(path)
    assert rd.complete
    assert sorted(rd.topics) == sorted(bus_run.topics)
    assert set(_channels(path).items()) <= set(_channels(bus_run.path).items())
    assert len(rd["/diagnostics"]) == 0 < len(bus_run["/diagnostics"])
    for topic in sorted(rd.topics):
        if topic in TIMING_TOPICS:
            continue
        np.testing.assert_array_equal(rd[topic].times, bus_run[topic].times, err_msg=topic)
        assert rd[topic].raw == bus_run[topic].raw, f"{topic}: direct --record differs"
    a, b = (
        json.loads(rd[CONTROL].messages[-1].data),
        json.loads(bus_run[CONTROL].messages[-1].data),
    )
    assert (a["status"], a["completed_steps"]) == (b["status"], b["completed_steps"])


def _assert_gaps_equal_direct(run, runs, k):
    d = np.load(runs["direct"][1] / "timeseries.npz")
    gap = run.joint_state(T.T_GAP_GMU).position
    assert gap.shape[0] == k
    # same subsystem code, same float64 data through CDR: bit-identical, not just close
    np.testing.assert_array_equal(gap, d["gap_gmu_m"][:k])
    np.testing.assert_array_equal(run.joint_state(T.T_CURRENT).position, d["current_a"][:k])
    np.testing.assert_array_equal(run.joint_state(T.T_FORCE).effort, d["force_n"][:k])
    return d


def test_stable_run_processes_equals_single_equals_direct(stable_runs):
    for mode, (p, _d) in stable_runs.items():
        assert p.returncode == 0, f"{mode}: rc {p.returncode}\n{p.stderr[-3000:]}"
    run, sa = _assert_bus_runs_identical(stable_runs)
    n = round(STABLE["duration_s"] / sa["step_s"])
    assert sa["stable"] is True and sa["status"] == "completed" and sa["sim_steps"] == n
    _assert_gaps_equal_direct(run, stable_runs, n)
    sd = _summary(stable_runs["direct"][1])
    for key in (
        "max_rel_gap_error",
        "magnet_motion_amplitude_m",
        "gap_min_m",
        "gap_max_m",
        "sim_steps",
        "stable",
    ):
        assert sa[key] == sd[key], key
    assert sa["max_midspan_deflection_m"] > 0
    print(
        f"\nstable run: {n} steps, max rel gap error {sa['max_rel_gap_error']}, "
        f"processes wall {sa['wall_time_s']:.3f} s"
    )


def test_the_recorder_without_feeds_records_the_same_bag(stable_runs, tmp_path):
    """``--record-feed off``: the recorder subscribes to every topic itself (the stable run's
    processes run had every node's topics and acknowledgements in the feeds: the guideway's
    and the vehicle's own, the vehicle's also relaying the controllers').
    """
    from runtime_util import free_port

    lay = _summary(stable_runs["processes"][1])["layout"]
    assert lay["record_feeds"] == ["guideway_node", "vehicle_node"]
    assert lay["relayed_by"] == {f"controller_node_{g}": "vehicle_node" for g in range(3)}
    cfg = stable_runs["processes"][1].parent / "scenario_in.yaml"
    router = f"tcp/127.0.0.1:{free_port()}"
    p = run_maglev(cfg, tmp_path, "processes", "--zenoh-router", router, "--record-feed", "off")
    assert p.returncode == 0, p.stderr[-3000:]
    assert _summary(tmp_path)["layout"]["record_feeds"] == []
    _assert_bus_runs_identical({"processes": (p, tmp_path), **stable_runs})


def test_mcap_is_rosbag2_compatible_one_message_per_step(stable_runs):
    from mcap.reader import make_reader
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    path = stable_runs["processes"][1] / "run.mcap"
    s = _summary(stable_runs["processes"][1])
    n, h_ns = s["sim_steps"], round(s["step_s"] * 1e9)
    with open(path, "rb") as f:
        reader = make_reader(f)
        header = reader.get_header()
        summary = reader.get_summary()
        assert header.profile == "ros2"
        assert summary.statistics is not None and summary.statistics.message_count > 0
        assert summary.chunk_indexes and all(
            ci.message_index_offsets for ci in summary.chunk_indexes
        )
        assert {sc.encoding for sc in summary.schemas.values()} == {"ros2msg"}
        assert {ch.message_encoding for ch in summary.channels.values()} == {"cdr"}
        assert all("offered_qos_profiles" in ch.metadata for ch in summary.channels.values())
        per_topic: dict[str, list[int]] = {}
        for _schema, ch, msg in reader.iter_messages():
            per_topic.setdefault(ch.topic, []).append(msg.log_time)
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
    assert (
        "maglev_run" in meta
        and json.loads(meta["maglev_run"]["scenario"])["speed_kmh"] == STABLE["speed_kmh"]
    )
    per_step = [t for t, _ in step_topics(3)] + ["/clock"]
    for topic in per_step:
        assert per_topic[topic] == [k * h_ns for k in range(n)], (
            f"{topic}: not one message per step"
        )
    assert len(per_topic[CONTROL]) == 1
    # rosbags decodes every message with its own typestore
    with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as rd:
        conns = {c.topic: c for c in rd.connections}
        assert conns[T.T_GAP_GMU].msgtype == "sensor_msgs/msg/JointState"
        count = 0
        for conn, t, raw in rd.messages(connections=[conns[T.T_GAP_GMU], conns["/clock"]]):
            m = rd.deserialize(raw, conn.msgtype)
            stamp = m.header.stamp if hasattr(m, "header") else m.clock
            assert stamp.sec * 1_000_000_000 + stamp.nanosec == t
            count += 1
        assert count == 2 * n


def test_unstable_run_stops_with_the_cause_in_every_mode(unstable_runs):
    for mode, (p, _d) in unstable_runs.items():
        assert p.returncode == 1, f"{mode}: rc {p.returncode}\n{p.stderr[-3000:]}"
        assert "unstable" in p.stderr
    run, sa = _assert_bus_runs_identical(unstable_runs)
    lay = _summary(unstable_runs["processes"][1])["layout"]
    assert lay["start_method"] == "exec" and lay["name"] == "container"
    assert lay["processes"] == [["sim_clock"], ["guideway_node", "vehicle_node", *CONTROLLERS]]
    assert lay["record_feeds"] == ["container_1"]  # every topic reached the recorder in its feed
    sd = _summary(unstable_runs["direct"][1])
    assert sa["stable"] is False and sa["status"] == "unstable"
    assert (
        sa["unstable_cause"] == sd["unstable_cause"] and "the safe window" in sa["unstable_cause"]
    )
    # one run policy in every mode: the unsafe step is not completed, the same step stops every
    # mode
    k = sa["sim_steps"]
    assert (
        k == sd["sim_steps"]
        and sd["status"] == "unstable"
        and 0 < k < round(UNSTABLE["duration_s"] / sa["step_s"])
    )
    _assert_gaps_equal_direct(run, unstable_runs, k)
    ctl = json.loads(run[CONTROL].messages[-1].data)
    assert ctl["status"] == "unstable" and ctl["completed_steps"] == k
    print(f"\nunstable run: stopped after {k} steps: {sa['unstable_cause']}")


def test_delayed_run_processes_equals_single_equals_direct(delayed_runs, stable_runs):
    """The delay is the controller's own queue and the sensor noise a function of seed and step:
    every mode gives the same numbers with them.
    """
    for mode, (p, _d) in delayed_runs.items():
        assert p.returncode == 0, f"{mode}: rc {p.returncode}\n{p.stderr[-3000:]}"
    run, sa = _assert_bus_runs_identical(delayed_runs)
    sp = _summary(delayed_runs["processes"][1])
    assert sp["layout"]["start_method"] == "fork"
    assert sp["layout"]["record_feeds"] == []  # the voltages are read beside the clock anyway
    assert sp["layout"]["processes"] == [
        ["sim_clock", "guideway_node", "vehicle_node"],
        ["controller_node_0", "controller_node_1", "controller_node_2"],
    ]
    assert sp["exit_codes"] == {"sim_clock": 0, "container_1": 0}
    assert sorted(sp["nodes"]) == sorted(sa["nodes"])  # every hosted node's counters
    n = round(DELAYED["duration_s"] / sa["step_s"])
    assert sa["stable"] is True and sa["sim_steps"] == n
    assert sa["scenario"]["control_delay_steps"] == 2
    d = _assert_gaps_equal_direct(run, delayed_runs, n)
    # the voltage topics carry the voltage applied over each step (per-section groups: the
    # half magnets in order)
    u = np.concatenate([run.joint_state(T.t_voltage(g)).position for g in range(3)], axis=1)
    np.testing.assert_array_equal(u, d["voltage_v"][:n], err_msg="voltages")
    # ... and the delay changed the run (default: one step)
    d1 = np.load(stable_runs["direct"][1] / "timeseries.npz")
    assert not np.array_equal(d["gap_gmu_m"], d1["gap_gmu_m"])
    # the first two steps apply the equilibrium voltage, the same in both runs
    np.testing.assert_array_equal(d["voltage_v"][:1], d1["voltage_v"][:1])
    _assert_rail_is_elastic_plus_geometry(run, sa)
    _assert_forces_at_the_poles(run, sa)
    print(f"\ndelayed run (2 steps): {n} steps, max rel gap error {sa['max_rel_gap_error']}")


def _assert_forces_at_the_poles(run, summary):
    """Fine magnet model: /vehicle/pole_forces carries 6 forces per half magnet at the poles,
    their sums are /vehicle/magnet_force_fap, and the guideway's nodal loads are those of the
    pole forces (eq. 4–5), not of the half-magnet sums at the FAPs.
    """
    assert summary["magnet_model"] == "fine"
    poles, hm = run.joint_state(T.T_POLE_FORCE), run.joint_state(T.T_FORCE)
    assert poles.effort.shape[1] == 6 * hm.effort.shape[1] == 288
    np.testing.assert_allclose(
        poles.effort.reshape(len(poles.effort), 48, 6).sum(axis=2), hm.effort, rtol=1e-12
    )
    np.testing.assert_allclose(np.diff(poles.position[0].reshape(48, 6), axis=1), -0.258)
    sc = Scenario.from_record(summary["scenario"], source="summary")
    from maglev_cosim.roles import build_roles

    gsub = build_roles(sc).guideway.sub
    ring, loads = run.joint_state(T.T_RING), run.joint_state(T.T_NODAL_LOADS)
    k = len(loads.effort) - 1
    # the ring has not moved on in this short run: the start's beams are the recorded ones
    np.testing.assert_array_equal(ring.position[k].astype(np.int64), gsub.gw.beam_ids)
    want = gsub.nodal_loads(poles.position[k], poles.effort[k]).reshape(-1)
    np.testing.assert_allclose(loads.effort[k], want, rtol=1e-12, atol=1e-9)
    coarse = gsub.nodal_loads(hm.position[k], hm.effort[k]).reshape(-1)
    assert np.abs(coarse - want).max() > 1.0  # N: the pole forces load the beams differently


def _assert_rail_is_elastic_plus_geometry(run, summary):
    """The recorded rail under the GMUs is the ring's elastic deflection (eq. 3) plus the built
    geometry of the scenario's irregularity (identical in every mode: the run's recorded fields
    rebuild it).
    """
    sc = Scenario.from_record(summary["scenario"], source="summary")
    geom = RailGeometry(sc.irregularity, 24.768)
    ring, nodal, rail = (run.joint_state(t) for t in (T.T_RING, T.T_NODAL, T.T_RAIL_GMU))
    worst = 0.0
    for k in range(0, len(rail.position), 17):
        ids = ring.position[k].astype(np.int64)
        nod = nodal.position[k].reshape(len(ids), -1, 2)
        vel = nodal.velocity[k].reshape(len(ids), -1, 2)
        st = GuidewayState(ids, 24.768, nod.shape[1] - 1, np.concatenate([nod, vel], axis=2))
        x = rail.velocity[k]
        want = st.rail_at(x)[0] + geom.rail_at(x)[0]
        np.testing.assert_allclose(rail.position[k], want, rtol=0, atol=1e-15)
        worst = max(worst, float(np.abs(geom.rail_at(x)[0]).max()))
    assert worst > 1e-4, f"the irregularity under the GMUs is only {worst} m"


def test_a_delay_that_is_not_whole_controller_samples_is_refused_before_start(tmp_path):
    cfg = write_scenario(tmp_path / "sc.yaml", **{**STABLE, "step_s": 0.0005})
    p = run_maglev(cfg, tmp_path / "out", "processes", "--control-delay-steps", "1")
    assert p.returncode == 2, p.stderr
    assert "control_delay_steps: 1 is not allowed" in p.stderr
    assert "control_every = 2: 0, 2, 4" in p.stderr
    assert not (tmp_path / "out" / "run.mcap").exists()
