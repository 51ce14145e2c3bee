"""McapRunWriter + read_run: rosbag2 compatibility read back with rosbags and the mcap reader."""

from __future__ import annotations

import json

import numpy as np
import pytest
import yaml
from mcap.reader import SeekingReader
from rosbags.rosbag2 import Reader as RosbagsReader

from maglev_interfaces.msgs import (
    CLOCK,
    DIAGNOSTIC_ARRAY,
    JOINT_STATE,
    clock,
    deserialize,
    joint_state,
    msgdef,
    rihs01,
    serialize,
)
from maglev_runtime.bus.base import QOS_CLOCK, QOS_LOCKSTEP
from maglev_runtime.recording import McapRunWriter, read_run
from maglev_runtime.recording.mcap_writer import qos_from_rosbag2

H_NS = 1_000_000  # 1 ms macro step
NAMES = [
    f"s{s}_m{m:02d}_h{h}" for s in range(2) for m in range(12) for h in range(2)
]  # 48 half magnets
SCENARIO = {
    "speed_kmh": 600.0,
    "steps": 0,
    "guideway": {"span_m": 24.768, "n_modes": 6},
    "seed": 7,
}


def _diag(t_ns):
    from maglev_interfaces.msgs import msg_class, stamp

    DA = msg_class(DIAGNOSTIC_ARRAY)
    Header = msg_class("std_msgs/msg/Header")
    return DA(header=Header(stamp=stamp(t_ns), frame_id=""), status=[])


def write_run(path, steps, chunk_size=1 << 16, writer=McapRunWriter, **kw):
    """A synthetic run: per step /clock, a 48-name JointState and a DiagnosticArray every 10th
    step, written by ``writer`` (a class with McapRunWriter's parameters).
    """
    rng = np.random.default_rng(1)
    gaps = 0.010 + 1e-4 * rng.standard_normal((steps, len(NAMES)))
    with writer(path, dict(SCENARIO, steps=steps), chunk_size=chunk_size, **kw) as w:
        for k in range(steps):
            t = k * H_NS
            w.write("/clock", CLOCK, serialize(clock(t), CLOCK), t)
            w.write(
                "/air_gaps",
                JOINT_STATE,
                serialize(joint_state(t, NAMES, gaps[k], -gaps[k], None), JOINT_STATE),
                t,
            )
            if k % 10 == 0:
                w.write("/diagnostics", DIAGNOSTIC_ARRAY, serialize(_diag(t), DIAGNOSTIC_ARRAY), t)
    return gaps


def test_mcap_reader_sees_profile_schemas_channels_statistics_indexes(tmp_path):
    p = tmp_path / "run.mcap"
    steps = 600
    write_run(p, steps)
    with open(p, "rb") as f:
        r = SeekingReader(f, validate_crcs=True)
        assert r.get_header().profile == "ros2"
        s = r.get_summary()
        schemas = {sc.name: sc for sc in s.schemas.values()}
        assert set(schemas) == {CLOCK, JOINT_STATE, DIAGNOSTIC_ARRAY}
        for name, sc in schemas.items():
            assert sc.encoding == "ros2msg"
            assert sc.data.decode() == msgdef(name)
        chans = {c.topic: c for c in s.channels.values()}
        assert all(c.message_encoding == "cdr" for c in chans.values())
        assert chans["/air_gaps"].metadata["topic_type_hash"] == rihs01(JOINT_STATE)
        # offered QoS in rosbag2's YAML form
        clock_qos = yaml.safe_load(chans["/clock"].metadata["offered_qos_profiles"])
        assert clock_qos[0]["reliability"] == "best_effort" and clock_qos[0]["depth"] == 1
        assert qos_from_rosbag2(clock_qos[0]) == QOS_CLOCK
        assert (
            qos_from_rosbag2(
                yaml.safe_load(chans["/air_gaps"].metadata["offered_qos_profiles"])[0]
            )
            == QOS_LOCKSTEP
        )
        # statistics: per-channel counts, time range
        st = s.statistics
        counts = {s.channels[cid].topic: n for cid, n in st.channel_message_counts.items()}
        print("statistics:", counts, "chunks", st.chunk_count)
        assert counts == {"/clock": steps, "/air_gaps": steps, "/diagnostics": steps // 10}
        assert st.message_start_time == 0 and st.message_end_time == (steps - 1) * H_NS
        # chunk indexes with message index offsets for every channel in each chunk
        assert st.chunk_count == len(s.chunk_indexes) > 1
        assert all(
            ci.message_index_length > 0 and ci.message_index_offsets for ci in s.chunk_indexes
        )
        # metadata records: our run record and rosbag2's serialized_metadata
        md = {m.name: m.metadata for m in r.iter_metadata()}
        assert json.loads(md["maglev_run"]["scenario"]) == dict(SCENARIO, steps=steps)
        assert md["maglev_run"]["code_version"]
        bag = yaml.safe_load(md["rosbag2"]["serialized_metadata"])
        assert bag["version"] == 9 and bag["storage_identifier"] == "mcap"
        assert bag["message_count"] == 2 * steps + steps // 10
        assert bag["duration"]["nanoseconds"] == (steps - 1) * H_NS
        by_topic = {t["topic_metadata"]["name"]: t for t in bag["topics_with_message_count"]}
        assert by_topic["/air_gaps"]["message_count"] == steps
        assert by_topic["/air_gaps"]["topic_metadata"]["type"] == JOINT_STATE
        # log-time ordered iteration gives one message per step per topic
        times = [m.log_time for _, c, m in r.iter_messages(topics=["/air_gaps"])]
        assert times == [k * H_NS for k in range(steps)]


def test_rosbags_reads_bare_mcap_and_directory(tmp_path):
    steps = 300
    p = tmp_path / "run.mcap"
    gaps = write_run(p, steps, metadata_yaml=True)
    # bare file (no metadata.yaml needed by rosbags 0.11)
    for src in (p, tmp_path):
        with RosbagsReader(src) as r:
            topics = {c.topic: c for c in r.connections}
            assert topics["/air_gaps"].msgtype == JOINT_STATE
            assert topics["/air_gaps"].msgcount == steps and topics["/clock"].msgcount == steps
            assert topics["/clock"].ext.offered_qos_profiles[0].reliability.name == "BEST_EFFORT"
            assert r.message_count == 2 * steps + steps // 10
            conn = [topics["/air_gaps"]]
            seen = []
            for c, t, data in r.messages(connections=conn):
                m = deserialize(data, c.msgtype)
                k = t // H_NS
                assert m.header.stamp.sec * 10**9 + m.header.stamp.nanosec == t
                np.testing.assert_array_equal(m.position, gaps[k])
                seen.append(k)
            assert seen == list(range(steps))
    meta = yaml.safe_load((tmp_path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["relative_file_paths"] == ["run.mcap"] and meta["version"] == 9


def test_read_run_joint_state_arrays_and_metadata(tmp_path):
    p = tmp_path / "run.mcap"
    steps = 500
    gaps = write_run(p, steps)
    run = read_run(p)
    assert run.complete and run.scenario["steps"] == steps
    assert {t: len(d) for t, d in run.topics.items()} == {
        "/clock": steps,
        "/air_gaps": steps,
        "/diagnostics": 50,
    }
    js = run.joint_state("/air_gaps")
    assert js.names == NAMES
    np.testing.assert_array_equal(js.times, np.arange(steps) * H_NS)
    assert js.position.shape == (steps, 48) and js.effort.shape == (steps, 0)
    np.testing.assert_array_equal(js.position, gaps)  # bit-exact
    np.testing.assert_array_equal(js.velocity, -gaps)
    # decoded messages agree with the arrays
    t5, m5 = run["/air_gaps"].items()[5]
    assert t5 == 5 * H_NS and list(m5.name) == NAMES
    np.testing.assert_array_equal(m5.position, gaps[5])
    assert run["/clock"].qos == [QOS_CLOCK]


def test_joint_state_fallback_when_layouts_differ(tmp_path):
    """Varying frame_id lengths defeat the byte-layout fast path; the slow path must agree."""
    p = tmp_path / "run.mcap"
    x = np.arange(12.0).reshape(4, 3)
    with McapRunWriter(p, {}) as w:
        for k in range(4):
            m = joint_state(k, ["a", "b", "c"], x[k], None, x[k] * 2, frame_id="f" * k)
            w.write("/js", JOINT_STATE, serialize(m, JOINT_STATE), k)
    js = read_run(p).joint_state("/js")
    np.testing.assert_array_equal(js.position, x)
    np.testing.assert_array_equal(js.effort, 2 * x)
    assert js.velocity.shape == (4, 0)


def test_never_overwrites_and_closes_on_exception(tmp_path):
    p = tmp_path / "run.mcap"
    with pytest.raises(RuntimeError, match="boom"):
        with McapRunWriter(p, {"a": 1}) as w:
            w.write("/clock", CLOCK, serialize(clock(5), CLOCK), 5)
            raise RuntimeError("boom")
    run = read_run(p)
    assert run.complete and len(run["/clock"]) == 1
    size = p.stat().st_size
    with pytest.raises(FileExistsError, match="overwrite=True"):
        McapRunWriter(p, {})
    assert p.stat().st_size == size  # untouched
    with McapRunWriter(p, {"b": 2}, overwrite=True):
        pass
    assert read_run(p).scenario == {"b": 2}
    with pytest.raises(RuntimeError, match="closed"):
        w.write("/clock", CLOCK, serialize(clock(6), CLOCK), 6)


def test_invalid_writer_parameters_name_the_field(tmp_path):
    with pytest.raises(ValueError, match="chunk_size"):
        McapRunWriter(tmp_path / "a.mcap", {}, chunk_size=10)
    with pytest.raises(ValueError, match="compression"):
        McapRunWriter(tmp_path / "b.mcap", {}, compression="bz2")


def test_zstd_compressed_file_reads_back(tmp_path):
    p = tmp_path / "run.mcap"
    gaps = write_run(p, 200, compression="zstd")
    np.testing.assert_array_equal(read_run(p).joint_state("/air_gaps").position, gaps)
    with RosbagsReader(p) as r:
        assert r.message_count == 420
