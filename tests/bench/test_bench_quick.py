"""Smoke test of ``scripts/bench.py --quick``: it runs and writes every figure (no timing
asserted).
"""

import json
import os
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


def test_bench_quick_writes_results(tmp_path):
    env = dict(os.environ, MAGLEV_BENCH_OUT=str(tmp_path))
    p = subprocess.run(
        [sys.executable, str(REPO / "scripts" / "bench.py"), "--quick"],
        cwd=REPO,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,  # a hang guard, not a speed figure: 80 s alone, 123 s in the loaded suite
    )
    assert p.returncode == 0, p.stderr[-2000:]
    res = json.loads((tmp_path / "results.json").read_text())
    for key in (
        "machine",
        "reference",
        "breakdown",
        "zenoh_latency",
        "scaling_track_length",
        "scaling_groups",
        "scaling_train_length",
        "scaling_beam_modes",
        "baseline_all_beams",
        "magnet_models",
        "handover",
        "sweep",
        "observers",
        "startup",
        "targets",
    ):
        assert key in res, key
    assert {"cpu_model", "cores", "python", "numpy", "date"} <= set(res["machine"])
    assert {
        "direct",
        "direct_record",
        "mode_single",
        "mode_single_writer_in_process",
        "mode_processes",
        "mode_composed",
        "mode_container",
        "mode_processes_no_feed",
        "mode_container_no_feed",
    } <= set(res["reference"])
    ref = res["reference"]
    assert ref["mode_processes"]["record_feeds"] == ["guideway_node", "vehicle_node"], ref
    relayed = {f"controller_node_{g}": "vehicle_node" for g in range(3)}
    assert ref["mode_processes"]["relayed_by"] == relayed, ref
    assert ref["mode_processes"]["feeds_per_step"] == 2, ref
    assert ref["mode_container_no_feed"]["record_feeds"] == [], ref
    assert res["sweep"]["single"]["statuses"] == ["completed"], res["sweep"]
    assert res["observers"]["pairs"][0]["statuses"] == ["completed"] * 2, res["observers"]
    su = res["startup"]["cases"]
    assert [c["exit_codes"] for c in su.values()] == [[0]] * 4, su
    assert all(c["median_wall_s"] > 0 and c["median_cpu_s"] > 0 for c in su.values()), su
    ho = res["handover"]
    assert ho["alone_compute_us"] > 0 and ho["blocking"]["step_us"] > 0, ho
    # the direct scheduler must run (the bus runs may fail and are then reported, not raised)
    assert res["reference"]["direct"]["rtf"] > 0 and res["reference"]["direct"]["stable"]
    bd = res["breakdown"]["us_per_step"]
    assert {"guideway", "vehicle_magnets", "mpc_all_groups", "total"} <= set(bd)
    assert len(res["breakdown"]["mpc_groups"]) == 3
    assert [c["n_groups"] for c in res["scaling_groups"]] == [1, 48]  # --quick: the ends
    assert all("error" not in c for c in res["scaling_groups"] + res["scaling_track_length"]), res[
        "scaling_groups"
    ]
    # the moving ring's state does not grow with the track; the all-beams baseline's does
    ring = [
        c["state_bytes"]
        for c in res["baseline_all_beams"]
        if c["spec"]["kind"] == "moving_boundaries"
    ]
    full = [
        c["state_bytes"] for c in res["baseline_all_beams"] if c["spec"]["kind"] == "all_beams"
    ]
    print(
        f"\nring state bytes {ring}, all-beams state bytes {full}, RTF direct "
        f"{res['reference']['direct']['rtf']:.3f}"
    )
    assert len(set(ring)) == 1 and full == sorted(full) and full[0] > ring[0]
    mm = res["magnet_models"]
    assert mm["ratio_vehicle"] > 1 and mm["fine"]["vehicle_us_per_step"] > 0, mm
    md = (tmp_path / "README.md").read_text()
    assert "| CPU |" in md and "Real-time factor" in md and "fine / coarse" in md
    assert "## Start-up" in md and "processes, forked (default)" in md
