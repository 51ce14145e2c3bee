"""Run options of the bus modes: a limited recording (``--record-topics``, ``--record-every``)
keeps the summary's topics at every step, the chosen ones at every N-th, says so in the bag and
gives the same summary, in single and processes mode; a real-time run (``--realtime``) is paced
to wall time, reports every node's deadlines and computes the same numbers.
"""

from __future__ import annotations

import json
import time

import numpy as np
from runtime_util import STABLE, free_port, run_maglev, write_scenario

from maglev_app.launch import run_single_nodes
from maglev_app.results import summary_from_mcap
from maglev_cosim.scenario import Scenario
from maglev_interfaces import topics as T
from maglev_nodes.record_plan import SUMMARY_TOPICS, RecordPlan
from maglev_runtime.recording.reader import read_run

SC = Scenario(speed_kmh=300.0, duration_s=0.05, mode="single")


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


def test_processes_run_records_what_the_plan_says(tmp_path):
    cfg = write_scenario(tmp_path / "s.yaml", **STABLE)
    opts = ("--record-topics", "/vehicle/magnet_c*", "--record-every", "5")
    router = ("--zenoh-router", f"tcp/127.0.0.1:{free_port()}")
    p = run_maglev(cfg, tmp_path / "run", "processes", *router, *opts)
    assert p.returncode == 0, p.stderr[-3000:]
    summ = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summ["status"] == "completed" and summ["recording"]["every"] == 5
    run = read_run(tmp_path / "run" / "run.mcap")
    assert run.complete and run.recording["topics"] == [
        T.T_MIDSPAN,
        T.T_GAP_GMU,
        T.T_MOTION_GMU,
        T.T_CURRENT,
        T.T_STATE,
    ]
    n = summ["sim_steps"]
    for t in SUMMARY_TOPICS:
        assert len(run[t].times) == n, t
    assert len(run[T.T_CURRENT].times) == (n + 4) // 5
    assert T.T_FORCE not in run.topics


def test_a_realtime_run_is_paced_to_wall_time_and_computes_the_same_numbers(tmp_path):
    sc = Scenario(speed_kmh=100.0, duration_s=0.2, mode="single", guideway="rigid")
    free = run_single_nodes(sc, tmp_path / "free")
    t0 = time.perf_counter()
    paced = run_single_nodes(sc, tmp_path / "paced", realtime=True)
    wall = time.perf_counter() - t0
    assert free.ok and paced.ok
    rt = paced.clock["realtime"]
    assert free.clock["realtime"] is None
    assert rt["period_s"] == 0.001 and rt["completed_steps"] == 200
    assert wall >= 0.2 and rt["rtf"] <= 1.0  # never ahead of the wall clock
    assert set(rt["deadline_misses"]) == {
        "guideway_node",
        "vehicle_node",
        *(f"controller_node_{g}" for g in range(3)),
    }
    assert all(0 <= m <= 200 for m in rt["deadline_misses"].values())
    a, b = read_run(free.mcap), read_run(paced.mcap)
    for t in (T.T_GAP_GMU, T.T_CURRENT, T.T_FORCE):
        assert a[t].raw == b[t].raw, t


def test_figures_refuse_series_recorded_at_different_steps(tmp_path):
    """A bag made with --record-every: the figures pair series step by step, so they refuse
    (rather than pairing step 5 of one with step 1 of another).
    """
    import pytest

    from maglev_app.studies.figures import deflection_trace

    plan = RecordPlan((T.T_RING, T.T_FORCE), every=4)
    res = run_single_nodes(SC, tmp_path / "dec", record=plan)
    assert res.ok
    with pytest.raises(ValueError, match="recorded at different steps"):
        deflection_trace(res.mcap, beam=0)
    deflection_trace(run_single_nodes(SC, tmp_path / "full").mcap, beam=0)  # every step: fine


def test_direct_record_follows_the_plan_as_single_mode(tmp_path):
    """``--mode direct --record`` with a recording plan: the same messages as ``--mode single``
    with it (byte for byte), the bag says what it holds.
    """
    from maglev_app.recorded_direct import run_direct_recorded
    from maglev_cosim.bringup import build_models

    plan = RecordPlan((T.T_CURRENT,), every=4)
    bus = read_run(run_single_nodes(SC, tmp_path / "single", record=plan).mcap)
    res = run_direct_recorded(build_models(SC), tmp_path / "direct.mcap", plan)
    run = read_run(tmp_path / "direct.mcap")
    assert res.steps_done == round(SC.duration_s / 0.001) and run.complete
    assert run.recording == bus.recording and run.recording["every"] == 4
    for t in [*SUMMARY_TOPICS, T.T_CURRENT, "/clock"]:
        assert run[t].raw == bus[t].raw and len(run[t]) > 0, t
    assert T.T_FORCE not in run.topics


def test_direct_record_interrupted_keeps_the_steps_done(tmp_path):
    """A recorded direct run stopped by a signal ends after the step it was in: the bag is closed
    with those steps and an interrupted stop record.
    """
    import pytest

    from maglev_app.recorded_direct import Interrupted, run_direct_recorded
    from maglev_cosim.bringup import build_models

    asked = []

    def interrupted():
        asked.append(1)
        return "SIGTERM" if len(asked) == 10 else None

    with pytest.raises(Interrupted, match="SIGTERM"):
        run_direct_recorded(build_models(SC), tmp_path / "run.mcap", interrupted=interrupted)
    run = read_run(tmp_path / "run.mcap")
    assert run.complete and len(run[T.T_GAP_GMU]) == len(run["/clock"]) == 10
    stop = json.loads(run["/maglev/run_control"].messages[-1].data)
    assert stop["status"] == "interrupted" and stop["completed_steps"] == 10
    assert stop["error"] == "interrupted by SIGTERM at step 10"
    summ = summary_from_mcap(tmp_path / "run.mcap")
    assert summ["status"] == "interrupted" and summ["sim_steps"] == 10


def test_record_options_are_checked_by_mode(tmp_path):
    cfg = write_scenario(tmp_path / "s.yaml", **STABLE)
    p = run_maglev(cfg, tmp_path / "a", "single", "--record")
    assert p.returncode == 2 and "--record: direct mode only" in p.stderr, p.stderr
    p = run_maglev(cfg, tmp_path / "b", "direct", "--record-every", "3")
    assert p.returncode == 2 and "direct mode records with --record" in p.stderr, p.stderr
    p = run_maglev(cfg, tmp_path / "c", "direct", "--record", "--record-every", "3")
    assert p.returncode == 0, p.stderr[-2000:]
    summ = json.loads((tmp_path / "c" / "summary.json").read_text())
    assert summ["recording"]["every"] == 3
    assert len(read_run(tmp_path / "c" / "run.mcap")[T.T_GAP_GMU]) == summ["sim_steps"] == 100
    assert (tmp_path / "c" / "timeseries.npz").exists()
    assert read_run(tmp_path / "c" / "run.mcap").recording["every"] == 3
    p = run_maglev(cfg, tmp_path / "d", "direct", "--bag-writer", "thread")
    assert (
        p.returncode == 2 and "--bag-writer: --mode single or --mode direct --record" in p.stderr
    )
    p = run_maglev(cfg, tmp_path / "e", "processes", "--bag-writer", "thread")
    assert p.returncode == 2 and "--bag-writer" in p.stderr, p.stderr
    p = run_maglev(cfg, tmp_path / "f", "direct", "--record", "--bag-writer", "thread")
    assert p.returncode == 0, p.stderr[-2000:]
    a, b = read_run(tmp_path / "f" / "run.mcap"), read_run(tmp_path / "c" / "run.mcap")
    assert a[T.T_GAP_GMU].raw == b[T.T_GAP_GMU].raw  # the same bag, whoever writes it


def _failing_writes(monkeypatch, after: int, where: str = "write_many"):
    """The bag's writer raises ENOSPC on its ``after``-th ``where`` call and later ones (the
    in-process writer, which the runs below ask for: a forked one would not see the patch).
    """
    import errno

    from maglev_runtime.recording import mcap_writer

    orig = getattr(mcap_writer.McapRunWriter, where)
    calls = [0]

    def failing(self, *a, **kw):
        calls[0] += 1
        if calls[0] >= after:
            raise OSError(errno.ENOSPC, "No space left on device")
        return orig(self, *a, **kw)

    monkeypatch.setattr(mcap_writer.McapRunWriter, where, failing)


def test_a_bag_that_cannot_be_closed_fails_a_completed_run(tmp_path, monkeypatch):
    """The file is written to the end only at close (a short run): its failure there is the
    run's failure, not a completed run with a broken bag.
    """
    _failing_writes(monkeypatch, 1, "close")
    res = run_single_nodes(SC, tmp_path / "run", record_process=False)
    assert res.status == "failed", (res.status, res.error)
    assert res.error.startswith("recording failed: closing the bag:") and "No space" in res.error


def test_a_bag_that_cannot_be_written_fails_a_direct_recorded_run(tmp_path, monkeypatch):
    from maglev_app.cli.main import main

    _failing_writes(monkeypatch, 20)
    out = tmp_path / "run"
    argv = ["run", "--speed-kmh", "300", "--duration-s", "0.05", "--mode", "direct", "--record"]
    rc = main([*argv, "--bag-writer", "thread", "--out", str(out), "--quiet"])
    summ = json.loads((out / "summary.json").read_text())
    assert rc == 1 and summ["status"] == "failed", summ
    assert summ["error"].startswith("recording failed:") and "No space" in summ["error"]
