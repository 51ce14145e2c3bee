"""A limited recording in processes mode: the sim clock's recorder subscribes to and writes only
the chosen topics (plus the summary's, every step), decimated as asked, and the bag says so.
"""

from __future__ import annotations

import json

from runtime_util import STABLE, free_port, run_maglev, write_scenario

from maglev_interfaces import topics as T
from maglev_nodes.record_plan import SUMMARY_TOPICS
from maglev_runtime.recording.reader import read_run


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
