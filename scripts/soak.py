#!/usr/bin/env python3
"""Soak test of the distributed run: a long run in processes mode (default 10 km at 600 km/h,
60 s of train), sampling the resident memory of every process of the run, then checking the bag.

    python scripts/soak.py --out out/soak [--distance-km 10] [--speed-kmh 600] [--every-s 1]

- Memory: ``VmRSS`` of the Zenoh router (``maglev router``, a process of its own, as
  ``rmw_zenohd``) and of every child process of ``maglev run`` (sim_clock with the recorder, the
  nodes) every ``--every-s`` seconds of wall time, placed on the train's distance by watching
  ``/clock`` as any observer would (``maglev topic echo /clock``).  "Flat" = the peak after the
  first km is within ``--flat-mb`` of the value at the first km.
- Messages: every data topic of the bag has exactly one message per step, stamped k·h in order
  (none lost, none reordered or repeated); the bag is complete (summary and footer).

Writes ``OUT/soak.json`` (per process: RSS at 1 km, peak after it, growth; the message checks;
the run's RTF) and ``OUT/soak.png`` (RSS over km), and prints the table in Markdown.
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
import threading
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "scripts" / "multihost"))

from clock_echo import echo_command, sim_times  # noqa: E402

from maglev_app.studies.longrun import rss_mb  # noqa: E402

MAGLEV = str(REPO / ".venv" / "bin" / "maglev")


def _children(pid: int) -> dict[int, str]:
    """{pid: node name} of the run's processes (children of ``maglev run``)."""
    out = {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
            if int(fields[1]) != pid:
                continue
            cmd = (stat.parent / "cmdline").read_bytes().split(b"\0")
        except (OSError, IndexError, ValueError):
            continue
        args = [a.decode() for a in cmd if a]
        if len(args) == 1:  # a forked process: its title is its command line in one string
            args = args[0].split()
        name = next((a.rsplit(".", 1)[-1] for a in args if a.startswith("maglev_nodes.")), None)
        if name is None:
            continue
        if "--group" in args:
            name = f"{name}_{args[args.index('--group') + 1]}"
        out[int(stat.parent.name)] = "sim_clock" if name == "sim_clock_node" else name
    return out


class ClockWatch(threading.Thread):
    """(wall time, sim time) pairs from ``maglev topic echo /clock``."""

    def __init__(self, router: str, run: subprocess.Popen) -> None:
        super().__init__(daemon=True)
        self.cmd = echo_command(MAGLEV) + ["--zenoh-router", router]
        self.run_proc = run
        self.proc: subprocess.Popen | None = None
        self.points: list[tuple[float, float]] = []

    def run(self) -> None:
        # the run's router may not be up yet: start the observer again until it gets messages
        while self.run_proc.poll() is None and not self.points:
            self.proc = subprocess.Popen(
                self.cmd, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True
            )
            self._read(self.proc)
            time.sleep(0.5)

    def _read(self, proc: subprocess.Popen) -> None:
        for t in sim_times(proc.stdout):
            self.points.append((time.monotonic(), t))

    def stop(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.terminate()

    def sim_at(self, wall: float) -> float | None:
        """Sim time [s] at ``wall`` (linear between the watched points; None before the first)."""
        pts = self.points
        if not pts or wall < pts[0][0]:
            return None
        for (w0, s0), (w1, s1) in zip(pts, pts[1:]):
            if w0 <= wall <= w1:
                return s0 + (s1 - s0) * (wall - w0) / max(w1 - w0, 1e-9)
        return pts[-1][1]


def sample(
    run: subprocess.Popen, every_s: float, router: subprocess.Popen
) -> list[tuple[float, dict[str, float]]]:
    """(wall time, {process: RSS [MB]}) every ``every_s`` until the run exits."""
    samples = []
    while run.poll() is None:
        kids = {**_children(run.pid), router.pid: "router"}
        rss = {name: r for pid, name in kids.items() if not math.isnan(r := rss_mb(pid))}
        if rss:
            samples.append((time.monotonic(), rss))
        time.sleep(every_s)
    return samples


def check_messages(mcap: Path, n_steps: int, h_s: float) -> dict:
    """One message per step on every data topic, stamped k·h in order; the bag complete."""
    import numpy as np

    from maglev_interfaces.lockstep import TOPIC_CONTROL, TOPIC_DIAGNOSTICS
    from maglev_runtime.recording.reader import read_run

    run = read_run(mcap)
    timing = {TOPIC_DIAGNOSTICS, TOPIC_CONTROL}  # wall-clock measurements, not one per step
    bad = {}
    for topic in sorted(run.topics):
        if topic in timing:
            continue
        t = np.asarray(run[topic].times, dtype=np.int64)
        want = np.arange(n_steps, dtype=np.int64) * round(h_s * 1e9)
        if t.shape != want.shape or not np.array_equal(t, want):
            bad[topic] = {"messages": int(t.size), "expected": n_steps}
    return {
        "complete": run.complete,
        "data_topics": len(set(run.topics) - timing),
        "messages_per_topic": n_steps,
        "lost_or_reordered": bad,
    }


def memory_table(samples, watch: ClockWatch, speed_m_s: float, flat_mb: float) -> dict:
    """Per process: RSS at the first km, the peak after it, the growth, flat or not."""
    per: dict[str, list[tuple[float, float]]] = {}
    for wall, rss in samples:
        t = watch.sim_at(wall)
        if t is None:
            continue
        for name, mb in rss.items():
            per.setdefault(name, []).append((t * speed_m_s / 1000.0, mb))
    table = {}
    for name, pts in sorted(per.items()):
        after = [mb for km, mb in pts if km >= 1.0]
        at1 = next((mb for km, mb in pts if km >= 1.0), None)
        if at1 is None:
            continue
        peak = max(after)
        table[name] = {
            "rss_at_1km_mb": round(at1, 1),
            "peak_after_1km_mb": round(peak, 1),
            "growth_mb": round(peak - at1, 1),
            "flat": peak - at1 <= flat_mb,
            "samples": len(pts),
        }
    return {"per_process": table, "series": per}


def plot(series: dict, out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 4))
    for name, pts in sorted(series.items()):
        ax.plot([p[0] for p in pts], [p[1] for p in pts], label=name)
    ax.axvline(1.0, color="k", ls=":", lw=1)
    ax.set_xlabel("train position [km]")
    ax.set_ylabel("resident memory [MB]")
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(out, dpi=90)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--distance-km", type=float, default=10.0)
    ap.add_argument("--speed-kmh", type=float, default=600.0)
    ap.add_argument("--every-s", type=float, default=1.0)
    ap.add_argument("--flat-mb", type=float, default=5.0, help="growth still called flat [MB]")
    ap.add_argument("--zenoh-router", default="tcp/127.0.0.1:7467")
    args = ap.parse_args(argv)
    v = args.speed_kmh / 3.6
    duration = args.distance_km * 1000.0 / v
    cmd = [MAGLEV, "run", "--mode", "processes", "--speed-kmh", str(args.speed_kmh)]
    cmd += ["--duration-s", f"{duration:.6g}", "--zenoh-router", args.zenoh_router]
    cmd += ["--out", str(args.out), "--overwrite", "--quiet"]
    # the router in a process of its own (as rmw_zenohd): its memory apart from the recorder's
    router = subprocess.Popen(
        [MAGLEV, "router", "--zenoh-router", args.zenoh_router],
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
    )
    router.stdout.readline()  # "listening on ..."
    t0 = time.monotonic()
    run = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    watch = ClockWatch(args.zenoh_router, run)
    watch.start()
    try:
        samples = sample(run, args.every_s, router)
    finally:
        router.terminate()
        router.wait(10)
    err = run.stderr.read()
    watch.stop()
    wall = time.monotonic() - t0
    summ = json.loads((args.out / "summary.json").read_text())
    mem = memory_table(samples, watch, v, args.flat_mb)
    msgs = check_messages(args.out / "run.mcap", int(summ["sim_steps"]), float(summ["step_s"]))
    res = {
        "distance_km": args.distance_km,
        "speed_kmh": args.speed_kmh,
        "run_exit_code": run.returncode,
        "status": summ.get("status"),
        "stable": summ.get("stable"),
        "sim_steps": summ.get("sim_steps"),
        "real_time_factor": summ.get("real_time_factor"),
        "wall_s": round(wall, 1),
        "memory": mem["per_process"],
        "messages": msgs,
        "clock_points_watched": len(watch.points),
        "rss_samples": len(samples),
        "stderr_tail": err[-2000:],
    }
    (args.out / "soak.json").write_text(json.dumps(res, indent=2))
    plot(mem["series"], args.out / "soak.png")
    print("| process | RSS at 1 km [MB] | peak after 1 km [MB] | growth [MB] | flat |")
    print("|---|---|---|---|---|")
    for name, row in res["memory"].items():
        print(
            f"| {name} | {row['rss_at_1km_mb']} | {row['peak_after_1km_mb']} | "
            f"{row['growth_mb']} | {'yes' if row['flat'] else 'NO'} |"
        )
    print(json.dumps({k: res[k] for k in ("status", "sim_steps", "real_time_factor", "wall_s")}))
    print(json.dumps(msgs))
    ok = run.returncode == 0 and msgs["complete"] and not msgs["lost_or_reordered"]
    return 0 if ok and all(r["flat"] for r in res["memory"].values()) else 1


if __name__ == "__main__":
    sys.exit(main())
