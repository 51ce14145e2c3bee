"""An observer never slows or stalls a run (docs/runtime.md, "Observers").

Two third-party ROS 2 Zenoh subscribers (``observer_proc.py``, zenoh-python alone, on the
rmw_zenoh data keys with subscription tokens) watch a distributed run at 600 km/h: one sleeps
20 ms per message on every data topic, one subscribes and never reads.  The run completes, its
bag is complete and its data byte-identical to the unwatched run's; the slow observer received
data, in order; and the run was not held back (before: all reliable publishers BLOCKed on the
observers, the run slowed ~5x or stalled; the 6 s measurement is in docs/runtime.md).

That last check is a gross bound on the watched / unwatched RTF ratio (0.3; a blocked run sits
near 0.2 or stalls), not a speed figure: on this shared 2-core machine the ratio of one pair
varies from ~0.5 to ~1.1, so the ratio itself is measured in ``scripts/bench.py`` (alternating
pairs, bench/README.md "Observers").
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

from runtime_util import MAGLEV, REPO, free_port

from maglev_interfaces import topics as T
from maglev_runtime.recording.reader import read_run

HERE = Path(__file__).resolve().parent
DURATION_S = "1.0"
#: topics whose payload holds wall-clock measurements (not simulation results)
TIMING_TOPICS = {"/diagnostics", "/maglev/run_control"}
#: watched / unwatched RTF below which the observers held the run back (blocked: ~0.2)
STALL_RATIO = 0.3


def _run(out: Path, observers: tuple[str, ...] = ()) -> tuple[dict, list[dict]]:
    ep = f"tcp/127.0.0.1:{free_port()}"
    cmd = [
        *MAGLEV, "run", "--mode", "processes", "--speed-kmh", "600", "--duration-s", DURATION_S,
        "--zenoh-router", ep, "--out", str(out), "--quiet",
    ]  # fmt: skip
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    run = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
                           cwd=REPO)  # fmt: skip
    obs = [
        subprocess.Popen(
            [sys.executable, str(HERE / "observer_proc.py"), "--router", ep, "--behaviour", b],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env=env,
        )  # fmt: skip
        for b in observers
    ]
    try:
        _, err = run.communicate(timeout=300)
    finally:
        stats = []
        for o in obs:
            o.send_signal(signal.SIGTERM)
            so, se = o.communicate(timeout=30)
            lines = so.strip().splitlines()
            assert lines and lines[-1].startswith("{"), f"observer said: {so[-500:]} {se[-2000:]}"
            stats.append(json.loads(lines[-1]))
        if run.poll() is None:
            run.kill()
    assert run.returncode == 0, err[-3000:]
    return json.loads((out / "summary.json").read_text()), stats


def test_slow_and_stuck_observers_neither_slow_nor_stall_the_run(tmp_path):
    # a shared 2-core machine: the observers' own CPU and other jobs' load are the noise, so a
    # pair (unwatched, then watched) whose ratio looks blocked is measured once more
    for attempt in range(2):
        d = tmp_path / f"try{attempt}"
        base, _ = _run(d / "unwatched")
        watched, stats = _run(d / "watched", ("slow", "stuck"))
        n = base["sim_steps"]
        assert base["status"] == watched["status"] == "completed" and watched["sim_steps"] == n
        ratio = watched["real_time_factor"] / base["real_time_factor"]
        print(
            f"\nRTF unwatched {base['real_time_factor']:.3f}, watched by a slow and a stuck "
            f"observer {watched['real_time_factor']:.3f} (x{ratio:.2f}); observers: "
            f"{[(s['behaviour'], sum(s['received'].values())) for s in stats]}"
        )
        if ratio > STALL_RATIO:
            break
    assert ratio > STALL_RATIO, (
        f"watched RTF {watched['real_time_factor']} vs {base['real_time_factor']}"
    )
    slow = next(s for s in stats if s["behaviour"] == "slow")
    assert sum(slow["received"].values()) > 0 and all(slow["in_order"].values())
    # the bag is complete and the data are the unwatched run's, byte for byte
    a, b = read_run(d / "unwatched" / "run.mcap"), read_run(d / "watched" / "run.mcap")
    assert a.complete and b.complete and sorted(a.topics) == sorted(b.topics)
    data = [t.name for t in T.TOPIC_TABLE] + [t for t in b.topics if t.startswith("/control/")]
    for topic in data:
        assert len(b[topic]) == n, topic
    for topic in sorted(set(a.topics) - TIMING_TOPICS):
        assert a[topic].raw == b[topic].raw, topic
