"""The reduced sweep end to end: runs, CSV/JSON, figures from MCAP, resume, failures kept."""

from __future__ import annotations

import csv
import json
import signal
import subprocess

import pytest
from studies_util import DURATION_S, E_FACTORS, MAGLEV, SPEEDS, sweep_cmd

from maglev_app.studies import sweep as S


def test_reduced_sweep_writes_table_and_figures(reduced_sweep):
    out, cp = reduced_sweep
    assert cp.returncode == 0, cp.stdout + cp.stderr
    rows = list(csv.DictReader(open(out / "sweep.csv")))
    assert len(rows) == len(SPEEDS) * len(E_FACTORS)
    got = {(float(r["speed_kmh"]), float(r["E_factor"])) for r in rows}
    assert got == {(v, e) for v in SPEEDS for e in E_FACTORS}
    for r in rows:
        assert r["status"] == "completed", r
        assert float(r["simulated_s"]) == pytest.approx(DURATION_S)
        assert (out / r["name"] / "run.mcap").stat().st_size > 1_000_000
        # the front magnets were on elastic beams: nonzero gap error, deflection, comfort index
        assert 0 < float(r["gap_rel_err_front"]) < 0.7
        assert float(r["max_midspan_mm"]) > 1.0
        assert r["carbody_wk_rms_acc_m_s2"].count(";") == 2  # one per section
    js = json.loads((out / "sweep.json").read_text())
    assert len(js["rows"]) == len(rows) and js["meta"]["wall_time_s"] > 0
    res = json.loads((out / "resonance.json").read_text())
    assert {c["E_factor"] for c in res} == set(E_FACTORS) and all(c["f1_hz"] > 5 for c in res)
    for fig in ("fig7", "fig8", "fig9"):
        p = out / f"{fig}.png"
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and 10_000 < p.stat().st_size < 200_000
    print("\nreduced sweep:", cp.stdout.strip().splitlines()[-1])


def test_stiffer_guideway_deflects_less(reduced_sweep):
    out, _ = reduced_sweep
    rows = json.loads((out / "sweep.json").read_text())["rows"]
    for v in SPEEDS:
        w = {r["E_factor"]: r["max_midspan_mm"] for r in rows if r["speed_kmh"] == v}
        # quasi-static scaling 1/E, dynamics aside: at least a 15 % reduction for E x 1.5
        assert w[1.5] < 0.85 * w[1.0], (v, w)


def test_resume_does_not_rerun(reduced_sweep):
    out, _ = reduced_sweep
    mtimes = {p: p.stat().st_mtime_ns for p in out.glob("*/run.mcap")}
    cmd = sweep_cmd(out, "--no-figures")
    cp = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert cp.returncode == 0, cp.stderr
    assert f"{len(mtimes)} of {len(mtimes)} runs already finished" in cp.stdout
    assert {p: p.stat().st_mtime_ns for p in mtimes} == mtimes
    assert len(list(open(out / "sweep.csv"))) == len(mtimes) + 1


def test_unstable_and_failed_runs_are_recorded(tmp_path):
    # unstable: the window [3, 10.1] mm excludes the initial gap of 11 mm -> unsafe at once
    unstable = S.plan(
        speeds=[100.0],
        E_factors=[1.0],
        duration_s=0.05,
        overrides={"initial_gap_offset_m": 0.001, "gap_safe_max_m": 0.0101},
    )
    failing = S.plan(
        speeds=[200.0],
        E_factors=[1.0],
        duration_s=0.05,
        overrides={"vehicle_file": str(tmp_path / "no_such_vehicle.yaml")},
    )
    res = S.run_sweep(unstable + failing, tmp_path / "sw", jobs=2, mode="single", progress=None)
    by = {r["name"]: r for r in res.rows}
    u, f = by["v100_E1.00"], by["v200_E1.00"]
    assert u["status"] == "unstable" and not u["stable"]
    assert "above the safe window" in u["unstable_cause"] and "t = " in u["unstable_cause"]
    assert u["fail_t_s"] is not None and u["fail_x_front_m"] == pytest.approx(
        100 / 3.6 * u["fail_t_s"]
    )
    assert f["status"] == "failed" and "exited with 2" in f["error"]
    fail = json.loads((tmp_path / "sw" / "v200_E1.00" / "failure.json").read_text())
    assert fail["exit_code"] == 2 and fail["when_utc"] and fail["run_dir"].endswith("v200_E1.00")
    # resume: the unstable run is a result (kept), the failed one is retried
    res2 = S.run_sweep(unstable + failing, tmp_path / "sw", jobs=2, mode="single", progress=None)
    assert res2.skipped == ["v100_E1.00"] and res2.ran == ["v200_E1.00"]
    S.write_table(tmp_path / "sw", res2.rows)
    assert {r["status"] for r in csv.DictReader(open(tmp_path / "sw" / "sweep.csv"))} == {
        "unstable",
        "failed",
    }


def test_paper_matrix_and_durations():
    specs = S.plan()
    assert len(specs) == 28
    assert {s.speed_kmh for s in specs} == set(S.PAPER_SPEEDS_KMH)
    assert {s.E_factor for s in specs} == set(S.PAPER_E_FACTORS)
    for s in specs:
        # every run lets the rear cross 3 elastic beams: front travels 78 m + 3 L
        assert s.speed_kmh / 3.6 * s.scenario["duration_s"] >= 78.0 + 3 * 24.768 - 1e-9
        assert s.scenario["extra_beams_behind"] == 1 and s.scenario["approach"] == "rigid"
    with pytest.raises(ValueError, match="E_factor"):
        S.plan(speeds=[100.0], E_factors=[-1.0])


def test_report_numbers_from_sweep(reduced_sweep):
    from maglev_app.studies import report

    out, _ = reduced_sweep
    table = report.markdown_table(json.loads((out / "sweep.json").read_text())["rows"])
    assert len(table.splitlines()) == 2 + len(SPEEDS) * len(E_FACTORS)
    c = report.comparison(out)
    assert c["position_order"]["runs"] == len(SPEEDS) * len(E_FACTORS)
    assert {r["speed_kmh"] for r in c["fig7"]} == set(SPEEDS)  # the E = 1 runs
    w600 = [r for r in c["fig7"] if r["speed_kmh"] == 600.0][0]
    # 600 km/h x 0.4 s: the front crossed beam 1 (the beam deflected), the rear never reached it
    assert w600["max_mm"] > 2.0 and not w600["complete"]
    assert c["gap_range_mm"]["min"] > 3.0 and c["gap_range_mm"]["max"] < 20.0


def test_sweep_draws_its_stability_map(tmp_path):
    """``maglev sweep --stability-map``: the map of the sweep's own runs; at 650 km/h the soft
    guideway (0.6 E) leaves the safe window within 0.4 s, the stiff one (1.5 E) does not.
    """
    out = tmp_path / "map"
    cmd = ["sweep", "--mode", "direct", "--speeds", "650", "--E-factors", "0.6", "1.5"]
    cmd += ["--duration-s", "0.4", "--no-figures", "--jobs", "2", "--quiet", "--out", str(out)]
    cp = subprocess.run(
        [*MAGLEV, *cmd, "--stability-map", "my map"], capture_output=True, text=True
    )
    assert cp.returncode == 0, cp.stderr[-2000:]
    assert (out / "stability_map.png").stat().st_size > 1000
    md = (out / "stability_map.md").read_text()
    assert "**my map**" in md and md.count("| ok |") == 1
    assert md.count(" s** s") == 1 and "x=" in md  # when and where the soft one left


def test_a_warm_worker_run_equals_a_fresh_maglev_run(tmp_path):
    """The sweep's runs share a warm worker process; a worker's second run records the same
    bytes on every topic as ``maglev run`` of the same scenario in a fresh process.
    """
    from maglev_runtime.recording.reader import read_run

    specs = S.plan(speeds=[200.0, 400.0], E_factors=[1.0], duration_s=0.05)
    res = S.run_sweep(specs, tmp_path / "sw", jobs=1, mode="single", progress=None)
    assert [r["status"] for r in res.rows] == ["completed", "completed"]
    second = tmp_path / "sw" / specs[1].name
    fresh = tmp_path / "fresh"
    cp = subprocess.run(
        [*MAGLEV, "run", "--config", str(second / "scenario.in.yaml"), "--mode", "single"]
        + ["--out", str(fresh), "--quiet"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert cp.returncode == 0, cp.stderr
    a, b = read_run(second / "run.mcap"), read_run(fresh / "run.mcap")
    assert sorted(a.topics) == sorted(b.topics)
    for topic in sorted(a.topics):
        if topic in ("/diagnostics", "/maglev/run_control"):  # wall-clock numbers
            continue
        assert a[topic].raw == b[topic].raw, topic
    log = (tmp_path / "sw" / "logs" / "workers.log").read_text()
    assert "Traceback" not in log, log


def _catches_sigterm(pid: int) -> bool:
    for line in open(f"/proc/{pid}/status"):
        if line.startswith("SigCgt:"):
            return bool(int(line.split()[1], 16) & (1 << (signal.SIGTERM - 1)))
    return False


def test_a_worker_terminated_while_warming_exits_130_not_killed():
    """SIGTERM to a worker before any run's handlers are installed (it is still warming up)
    ends it as an interrupted run (130), not by the default action (-15, nothing logged).
    """
    import sys
    import time

    proc = subprocess.Popen(
        [sys.executable, "-m", "maglev_app.studies.sweep_worker"],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    try:
        deadline = time.monotonic() + 30.0
        while not _catches_sigterm(proc.pid) and time.monotonic() < deadline:
            time.sleep(0.005)
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
    assert proc.returncode == 130, err.decode()[-2000:]
    assert b"Traceback" not in err, err.decode()[-2000:]


def test_a_direct_sweep_records_bags_with_record(tmp_path):
    """``--mode direct --record``: every run has its bag (resume needs it), and the figures can
    be drawn from them; ``record`` with a bus mode is refused.
    """
    specs = S.plan(speeds=[200.0], E_factors=[1.0, 1.5], duration_s=0.05)
    res = S.run_sweep(specs, tmp_path / "sw", jobs=2, mode="direct", progress=None, record=True)
    assert [r["status"] for r in res.rows] == ["completed", "completed"]
    for s in specs:
        assert (tmp_path / "sw" / s.name / "run.mcap").stat().st_size > 10_000
        assert (tmp_path / "sw" / s.name / "timeseries.npz").exists()
        assert S.finished_summary(tmp_path / "sw" / s.name, "direct", record=True) is not None
        assert S.finished_summary(tmp_path / "sw" / s.name, "single") is None  # another mode's
    (tmp_path / "sw" / specs[0].name / "run.mcap").unlink()  # a recorded run without its bag
    assert S.finished_summary(tmp_path / "sw" / specs[0].name, "direct", record=True) is None
    with pytest.raises(ValueError, match="record: direct mode only"):
        S.run_sweep(specs, tmp_path / "x", mode="single", progress=None, record=True)


def test_a_sweep_lets_the_runs_write_their_bags_in_their_thread_when_cores_are_busy(
    tmp_path, monkeypatch
):
    """A writer process per run pays where a core is idle, not when the runs fill every core."""
    monkeypatch.setattr(S.os, "cpu_count", lambda: 4)

    def cmd(mode, jobs, record=False):
        sw = S._Sweep(tmp_path, mode, jobs, "python", lambda m: None, 1, record)
        return sw._command(tmp_path / "r")

    assert "--bag-writer" not in cmd("single", 2)
    assert cmd("single", 3)[-6:-4] == ["--bag-writer", "thread"]
    assert "--bag-writer" in cmd("direct", 4, record=True)
    assert "--bag-writer" not in cmd("direct", 4) and "--bag-writer" not in cmd("processes", 4)
