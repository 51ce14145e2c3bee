"""What a run records (``--record-topics``, ``--record-every``): the plan's choices and refusals,
and a limited recording that keeps the summary's topics at every step, the chosen ones at every
N-th, says so in the bag's metadata, and gives the same summary as the full recording.
"""

import numpy as np
import pytest

from maglev_app.launch import run_single_nodes
from maglev_app.results import summary_from_mcap
from maglev_cosim.bringup import build_models
from maglev_cosim.scenario import Scenario
from maglev_interfaces import topics as T
from maglev_nodes.record_plan import SUMMARY_TOPICS, RecordPlan, record_plan
from maglev_runtime.recording.reader import read_run

SC = Scenario(speed_kmh=300.0, duration_s=0.05, mode="single")


@pytest.fixture(scope="module")
def shape():
    return build_models(SC).shape


def test_plan_choices_and_refusals(shape):
    assert not record_plan(None, None, shape).limited
    p = record_plan("/control/*, /vehicle/magnet_current", 5, shape)
    assert p.topics == (
        T.T_CURRENT,
        "/control/group0/voltage",
        "/control/group1/voltage",
        "/control/group2/voltage",
    )
    recorded = [t for t, _ in p.step_topics(shape)]
    assert set(SUMMARY_TOPICS) <= set(recorded) and len(recorded) == 8
    assert p.metadata(shape)["every"] == 5 and p.args() == [
        "--record-topics",
        ",".join(p.topics),
        "--record-every",
        "5",
    ]
    with pytest.raises(ValueError, match=r"--record-topics: '/vehicle/pole_forces' matches no"):
        record_plan("/vehicle/pole_forces", None, shape)  # a fine-model topic, coarse run
    with pytest.raises(
        ValueError, match=r"--record-every 0: allowed an integer in \[1, 1000000\]"
    ):
        record_plan(None, 0, shape)
    with pytest.raises(ValueError, match="--record-topics '': give topic names"):
        record_plan(" , ", None, shape)


def test_a_limited_recording_keeps_the_summary_and_says_what_it_holds(tmp_path):
    full = run_single_nodes(SC, tmp_path / "full")
    plan = RecordPlan((T.T_CURRENT,), every=4)
    part = run_single_nodes(SC, tmp_path / "part", record=plan)
    assert full.ok and part.ok
    a, b = read_run(full.mcap), read_run(part.mcap)
    n = round(SC.duration_s / 0.001)
    assert b.recording["every"] == 4 and a.recording == {}
    assert sorted(b.topics) == sorted(
        [*SUMMARY_TOPICS, T.T_CURRENT, "/clock", "/diagnostics", "/maglev/run_control"]
    )
    for t in SUMMARY_TOPICS:
        assert b[t].raw == a[t].raw, t  # every step, byte for byte
    cur_a, cur_b = a.joint_state(T.T_CURRENT), b.joint_state(T.T_CURRENT)
    np.testing.assert_array_equal(cur_b.times, cur_a.times[::4])
    np.testing.assert_array_equal(cur_b.position, cur_a.position[::4])
    assert len(b["/clock"].times) == n
    sa, sb = summary_from_mcap(full.mcap), summary_from_mcap(part.mcap)
    for key in (
        "max_rel_gap_error",
        "max_rel_gap_error_all",
        "carbody_wk_rms_acc_m_s2",
        "max_midspan_deflection_m",
        "sim_steps",
    ):
        assert sa[key] == sb[key], key
    count = [sum(len(r[t].times) for t in r.topics) for r in (a, b)]
    assert count[1] < 0.35 * count[0], count
    assert part.mcap.stat().st_size < 0.7 * full.mcap.stat().st_size
