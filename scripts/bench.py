#!/usr/bin/env python3
"""Benchmark of the co-simulation on the machine it runs on.

Writes ``<out>/results.json`` and ``<out>/README.md`` (default ``bench/``):

- real-time factor (simulated s per wall s) of the reference scenario (600 km/h, elastic, default
  groups; 3 s, ``--quick`` 0.3 s) with the direct scheduler and, where they run, ``--mode single``
  (in-process bus) and ``--mode processes`` (Zenoh);
- where the time goes per step (guideway, vehicle + magnets, MPC per group and per QP block);
- Zenoh one-way latency between two processes (loopback, embedded router on a free port,
  JointState of 48 doubles) and the lock-step critical path (2 hops per step) as a multiple of it;
- scaling of wall time and peak memory (each case in its own process) with track length, number
  of controller groups, train length and beam modes;
- the baseline "whole track as simultaneous beams" vs moving system boundaries, guideway only.

Usage: ``python scripts/bench.py [--quick] [--out DIR]`` (env ``MAGLEV_BENCH_OUT`` also sets DIR).
No number here is asserted anywhere; the smoke test only checks that the keys are there.
"""

from __future__ import annotations

import argparse
import contextlib
import datetime as _dt
import json
import math
import os
import platform
import resource
import signal
import socket
import subprocess
import sys
import tempfile
import time
import traceback
from pathlib import Path
from typing import Iterator

import numpy as np

REPO = Path(__file__).resolve().parents[1]
SPEED_KMH = 600.0
# The project's modules are imported inside the cases, not here: most cases run in a fresh child
# process (``--_child``) that measures its own start-up and peak memory, and the parent must not
# carry what it does not measure.


# ----------------------------------------------------------------------------- helpers
def machine_info() -> dict:
    cpu = "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {
        "cpu_model": cpu,
        "cores": os.cpu_count(),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "platform": platform.platform(),
        "date": _dt.datetime.now().isoformat(timespec="seconds"),
        "load_avg_at_start": list(os.getloadavg()),
    }


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def run_child(args: list[str], timeout_s: float) -> dict:
    """Run ``bench.py --_child ...`` in a fresh interpreter; its last stdout line is JSON."""
    cmd = [sys.executable, str(Path(__file__).resolve()), "--_child", *args]
    try:
        p = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout_s, cwd=REPO)
    except subprocess.TimeoutExpired:
        return {"error": f"timeout after {timeout_s:.0f} s"}
    lines = [ln for ln in p.stdout.splitlines() if ln.startswith("{")]
    if p.returncode != 0 or not lines:
        return {"error": f"exit {p.returncode}: {(p.stderr or p.stdout)[-800:]}"}
    return json.loads(lines[-1])


def maxrss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


# ----------------------------------------------------------------------------- direct runs
def timed_loop(sc) -> dict:
    """The direct scheduler with every phase of the step plan timed
    (``run_single(timed=True)``).
    """
    from maglev_cosim.bringup import build_models
    from maglev_cosim.scheduler import run_single

    t_setup = time.perf_counter()
    models = build_models(sc)
    t_setup = time.perf_counter() - t_setup
    r = run_single(sc, models=models, keep_series=False, timed=True)
    n = max(r.steps_done, 1)
    us = {key: v / n * 1e6 for key, v in r.phase_s.items()}
    groups = []
    for j, st in enumerate(r.controller_stats):
        n_blocks = st["block_solves"] + st["active_set_solves"]
        groups.append(
            {
                "group": j,
                "n_half_magnets": int(len(models.groups[j])),
                "us_per_step": us.get(
                    f"controller.control[{j}]", us.get("controller.control", 0.0)
                ),
                "qp_steps": st["qp_solves"],
                "qp_blocks": n_blocks,
                "active_set_blocks": st["active_set_solves"],
                "osqp_blocks": st["block_solves"],
                "us_per_qp_block": st["solve_time_s"] / max(n_blocks, 1) * 1e6,
                "failures": st["failures"],
                "max_iter": st["max_iter"],
            }
        )
    guideway = us["guideway.output"] + us["guideway.advance"]
    vehicle = us["vehicle.output"] + us["vehicle.advance"]
    mpc = sum(g["us_per_step"] for g in groups)
    total = r.wall_time_s / n * 1e6
    per_phase = {k.replace(".", "_"): v for k, v in us.items()}
    return {
        "steps": n,
        "sim_s": n * models.h_s,
        "wall_s": r.wall_time_s,
        "setup_s": t_setup,
        "rtf": n * models.h_s / r.wall_time_s,
        "us_per_step": {
            "total": total,
            "guideway": guideway,
            "vehicle_magnets": vehicle,
            "mpc_all_groups": mpc,
            "scheduler_other": total - guideway - vehicle - mpc,
            **per_phase,
        },
        "mpc_groups": groups,
        "critical_path_us_per_step": vehicle
        + max([g["us_per_step"] for g in groups] + [guideway]),
    }


def magnet_model_cost(quick: bool) -> dict:
    """Fine / coarse magnet model, side by side: the reference scenario in the direct scheduler
    with both models, alternating, ``repeats`` times; the vehicle's phases (output + advance:
    rail at the FAPs, GMUs and poles, mechanics and magnets, RK4) and the whole step per model
    (medians), and their ratios (the paper's is about 100 for the whole vehicle).
    """
    from maglev_cosim.scenario import Scenario

    dur, repeats = (0.3, 1) if quick else (1.0, 3)
    runs: dict[str, list] = {"coarse": [], "fine": []}
    for _ in range(repeats):
        for m in runs:
            sc = Scenario(speed_kmh=SPEED_KMH, duration_s=dur, mode="single", magnet_model=m)
            runs[m].append(timed_loop(sc))

    def med(m: str, key: str) -> float:
        return float(np.median([r["us_per_step"][key] for r in runs[m]]))

    out: dict = {
        m: {
            "vehicle_us_per_step": med(m, "vehicle_magnets"),
            "vehicle_us_per_step_runs": [r["us_per_step"]["vehicle_magnets"] for r in runs[m]],
            "total_us_per_step": med(m, "total"),
            "rtf": float(np.median([r["rtf"] for r in runs[m]])),
        }
        for m in runs
    }
    out["duration_s"], out["repeats"] = dur, repeats
    out["ratio_vehicle"] = (
        out["fine"]["vehicle_us_per_step"] / out["coarse"]["vehicle_us_per_step"]
    )
    out["ratio_whole_step"] = out["fine"]["total_us_per_step"] / out["coarse"]["total_us_per_step"]
    return out


def direct_rtf(duration_s: float) -> dict:
    from maglev_cosim.scenario import Scenario
    from maglev_cosim.scheduler import run_single

    sc = Scenario(speed_kmh=SPEED_KMH, duration_s=duration_s, mode="single")
    t0 = time.perf_counter()
    r = run_single(sc, keep_series=False)
    total = time.perf_counter() - t0
    return {
        "sim_s": r.steps_done * r.models.h_s,
        "wall_s": r.wall_time_s,
        "wall_incl_setup_s": total,
        "rtf": r.steps_done * r.models.h_s / r.wall_time_s,
        "stable": r.stable,
        "qp_failures": [s["failures"] for s in r.controller_stats],
    }


# ----------------------------------------------------------------------------- handover floor
def _chunk(a: np.ndarray, b: np.ndarray, n: int = 40) -> None:
    """~120 µs of small numpy work (the size of one node's share of a step)."""
    for _ in range(n):
        x = a @ b
        x = np.sin(x) + x.sum()


def _alternate(rd: int | None, wr: int | None, n: int, wait_first: bool, spin: bool) -> tuple:
    """``n`` chunks, each after a byte from ``rd`` (blocking, or polling when ``spin``), each
    followed by a byte to ``wr``; (compute µs per chunk, wall µs per chunk).
    """
    a, b = np.random.default_rng(0).random((60, 60)), np.ones(60)
    comp = 0.0
    t0 = time.perf_counter()
    for k in range(n):
        if rd is not None and (k or wait_first):
            while True:
                try:
                    os.read(rd, 1)
                    break
                except BlockingIOError:
                    pass
        t = time.perf_counter()
        _chunk(a, b)
        comp += time.perf_counter() - t
        if wr is not None:
            os.write(wr, b"x")
    return comp / n * 1e6, (time.perf_counter() - t0) / n * 1e6


def handover_case(spec: dict) -> dict:
    """The machine's cost of a lock step between two processes, without any middleware: the
    same compute chunk alone, and alternating with a forked peer through two pipes (the peer
    computes while this one waits), the waiting side blocked in read() or polling.
    """
    n = int(spec["n"])
    out = {"n": n}
    out["alone_compute_us"] = _alternate(None, None, n, False, False)[0]
    for mode in ("blocking", "polling"):
        r1, w1 = os.pipe()
        r2, w2 = os.pipe()
        if mode == "polling":
            os.set_blocking(r1, False)
            os.set_blocking(r2, False)
        pid = os.fork()
        if pid == 0:  # the peer: answers every chunk with one of its own
            _alternate(r1, w2, n, True, mode == "polling")
            os._exit(0)
        comp, wall = _alternate(r2, w1, n, False, mode == "polling")
        os.waitpid(pid, 0)
        for fd in (r1, w1, r2, w2):
            os.close(fd)
        # a step is one chunk here and one in the peer: the handover is what is left of it
        out[mode] = {
            "compute_us": comp,
            "step_us": wall,
            "handover_us": max(wall - 2 * comp, 0.0) / 2,
        }
    return out


# ----------------------------------------------------------------------------- sweeps
#: the recorded sweep without a bus: ``maglev sweep --mode direct --record``
SWEEP_DIRECT_RECORD = ("direct", True)


def sweep_rate(quick: bool) -> dict:
    """``maglev sweep``'s throughput, start-up included: 200/400/600 km/h × E/E0 1.0/1.5, 2 s
    each (``--quick``: two 0.1 s runs), ``--jobs 2``, recorded (``--mode single``) and direct.
    """
    from maglev_app.studies.sweep import plan, run_sweep

    speeds, e_factors, dur = (
        ([200.0], [1.0, 1.5], 0.1) if quick else ([200.0, 400.0, 600.0], [1.0, 1.5], 2.0)
    )
    out = {"runs": len(speeds) * len(e_factors), "duration_s": dur, "jobs": 2}
    cases = (
        (("single", False),)
        if quick
        else (("single", False), SWEEP_DIRECT_RECORD, ("direct", False))
    )
    for mode, record in cases:
        specs = plan(speeds=speeds, E_factors=e_factors, duration_s=dur)
        with tempfile.TemporaryDirectory() as td:
            t0 = time.perf_counter()
            res = run_sweep(specs, Path(td), jobs=2, mode=mode, progress=None, record=record)
            wall = time.perf_counter() - t0
        sim = sum(r.get("simulated_s") or 0.0 for r in res.rows)
        out[mode + (" --record" if record else "")] = {
            "wall_s": wall,
            "sim_s": sim,
            "sim_s_per_wall_s": sim / wall,
            "statuses": sorted({r["status"] for r in res.rows}),
        }
    return out


#: the start-up cases: (label, `maglev run` options)
STARTUP_CASES = (
    ("direct", ["--mode", "direct"]),
    ("single", ["--mode", "single"]),
    ("processes, forked (default)", ["--mode", "processes", "--start-method", "fork"]),
    ("processes, exec'd", ["--mode", "processes", "--start-method", "exec"]),
)


def startup_times(quick: bool) -> dict:
    """Whole ``maglev run`` commands of a short run (0.1 s at 600 km/h) in fresh processes, the
    cases alternating round by round: wall time from the command's start to its exit and the CPU
    of the command and every process it waited for (``os.wait4``).
    """
    rounds, dur = (1 if quick else 3), 0.1
    rows: dict[str, list[dict]] = {label: [] for label, _ in STARTUP_CASES}
    for _ in range(rounds):
        for label, opts in STARTUP_CASES:
            with tempfile.TemporaryDirectory() as td:
                cmd = [sys.executable, "-m", "maglev_app.cli.main", "run", "--quiet"]
                cmd += ["--speed-kmh", str(SPEED_KMH), "--duration-s", str(dur)]
                cmd += ["--out", str(Path(td) / "run"), *opts]
                if "processes" in opts:
                    cmd += ["--zenoh-router", f"tcp/127.0.0.1:{free_port()}"]
                t0 = time.perf_counter()
                # nothing reads the output: a pipe left unread could fill and stall the run
                p = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
                _pid, status, ru = os.wait4(p.pid, 0)
                wall = time.perf_counter() - t0
                rc = os.waitstatus_to_exitcode(status)
                rows[label].append({"wall_s": wall, "cpu_s": ru.ru_utime + ru.ru_stime, "rc": rc})
    out = {"duration_s": dur, "rounds": rounds, "cases": {}}
    for label, rs in rows.items():
        out["cases"][label] = {
            "wall_s": [r["wall_s"] for r in rs],
            "cpu_s": [r["cpu_s"] for r in rs],
            "median_wall_s": float(np.median([r["wall_s"] for r in rs])),
            "median_cpu_s": float(np.median([r["cpu_s"] for r in rs])),
            "exit_codes": sorted({r["rc"] for r in rs}),
        }
    return out


def observer_cost(quick: bool) -> dict:
    """A processes run watched by a slow and a stuck third-party subscriber against the same run
    unwatched (docs/runtime.md, "Observers never hold a run back"): ``pairs`` alternating pairs
    of 1 s runs (``--quick``: one of 0.3 s), the RTF ratio watched / unwatched of each pair.
    """
    dur, pairs = (0.3, 1) if quick else (1.0, 3)
    rows = []
    for _ in range(pairs):
        got = {}
        for name, obs in (("unwatched", []), ("watched", ["slow", "stuck"])):
            spec = {"mode": "processes", "duration_s": dur, "observers": obs}
            got[name] = run_child(["launch", json.dumps(spec)], 900)
        rows.append(
            {
                "rtf_unwatched": got["unwatched"].get("rtf"),
                "rtf_watched": got["watched"].get("rtf"),
                "statuses": [got["unwatched"].get("status"), got["watched"].get("status")],
                # the slow observer's received samples (it drops the rest): it really watched
                "received": {o["behaviour"]: o["received"] for o in got["watched"]["observers"]},
            }
        )
    ratios = [
        r["rtf_watched"] / r["rtf_unwatched"]
        for r in rows
        if r["rtf_watched"] and r["rtf_unwatched"]
    ]
    return {
        "duration_s": dur,
        "pairs": rows,
        "ratio_median": float(np.median(ratios)) if ratios else None,
    }


# ----------------------------------------------------------------------------- bus runs
def launch_run(
    mode: str,
    duration_s: float,
    groups: str = "per-section",
    layout: str = "per-node",
    record_process: bool = True,
    observers: tuple[str, ...] = (),
    record_feed: bool = True,
) -> dict:
    """One run of the reference scenario at 600 km/h; ``observers``: behaviours of third-party
    subscribers (``tests/runtime/observer_proc.py``: slow, stuck) watching a processes run;
    ``record_feed``: as ``maglev run --record-feed on|off``.
    """
    from maglev_app import launch
    from maglev_cosim.scenario import Scenario

    if mode == "direct-record":
        return _direct_record_run(duration_s, groups)
    sc = Scenario(speed_kmh=SPEED_KMH, duration_s=duration_s, mode=mode, groups=groups)
    router = f"tcp/127.0.0.1:{free_port()}"
    with _observed(router, observers) as watched, tempfile.TemporaryDirectory() as td:
        t0 = time.perf_counter()
        if mode == "single":
            res = launch.run_single_nodes(
                sc, Path(td), overwrite=True, record_process=record_process
            )
        else:
            res = launch.run_processes(
                sc, Path(td), router=router, overwrite=True, layout=layout, record_feed=record_feed
            )
        total = time.perf_counter() - t0
        recorded = _recorded_messages(res.mcap)
    sim = res.completed_steps * res.h_s
    return {
        "status": res.status,
        "error": res.error,
        "completed_steps": res.completed_steps,
        "n_steps": res.n_steps,
        "sim_s": sim,
        "wall_s": res.wall_time_s,
        "wall_incl_start_s": total,
        "rtf": sim / res.wall_time_s if res.wall_time_s else None,
        "n_processes": (len(res.processes) + 1) if res.processes else 1,
        "start_method": (res.layout or {}).get("start_method") if mode != "single" else None,
        "record_feeds": (res.layout or {}).get("record_feeds") if mode != "single" else None,
        "relayed_by": (res.layout or {}).get("relayed_by") if mode != "single" else None,
        **(_clock_inputs(sc, layout, record_feed) if mode != "single" else {}),
        "counters": _jsonable(res.counters),
        "recorded_messages": recorded,
        "clock_cpu_s": (res.clock or {}).get("cpu_s"),
        "observers": watched,
        "record_s": (res.clock or {}).get("record_s"),
    }


@contextlib.contextmanager
def _observed(router: str, behaviours: tuple[str, ...]) -> Iterator[list[dict]]:
    """Third-party subscribers (``tests/runtime/observer_proc.py``) watching the run at
    ``router`` for the block; at its end each is stopped (SIGTERM) and what it received goes into
    the yielded list (``{"behaviour", "received"}``).
    """
    script = str(REPO / "tests/runtime/observer_proc.py")
    procs = [
        subprocess.Popen(
            [sys.executable, script, "--router", router, "--behaviour", b],
            stdout=subprocess.PIPE,
            text=True,
        )
        for b in behaviours
    ]
    seen: list[dict] = []
    try:
        yield seen
    finally:
        for w in procs:  # SIGTERM: each prints what it received, per topic
            w.send_signal(signal.SIGTERM)
            try:
                out, _ = w.communicate(timeout=30)
            except subprocess.TimeoutExpired:
                w.kill()
                out, _ = w.communicate()
            last = (out or "").strip().splitlines()[-1:] or ["{}"]
            st = json.loads(last[0]) if last[0].startswith("{") else {}
            received = sum(st.get("received", {}).values())
            seen.append({"behaviour": st.get("behaviour"), "received": received})


def _direct_record_run(duration_s: float, groups: str) -> dict:
    """``maglev run --mode direct --record``: the direct scheduler encoding every topic into the
    bag (RTF over the step loop, as for the other runtimes; ``wall_incl_start_s``: roles built,
    writer started and the bag closed too).
    """
    from maglev_app.recorded_direct import run_direct_recorded
    from maglev_cosim.bringup import build_models
    from maglev_cosim.scenario import Scenario

    models = build_models(Scenario(speed_kmh=SPEED_KMH, duration_s=duration_s, groups=groups))
    with tempfile.TemporaryDirectory() as td:
        t0 = time.perf_counter()
        res = run_direct_recorded(models, Path(td) / "run.mcap")
        wall = time.perf_counter() - t0
        recorded = _recorded_messages(Path(td) / "run.mcap")
    sim = res.steps_done * models.h_s
    return {
        "status": "completed" if res.stable else "unstable",
        "completed_steps": res.steps_done,
        "n_steps": models.n_steps,
        "sim_s": sim,
        "wall_s": res.wall_time_s,
        "wall_incl_start_s": wall,
        "rtf": sim / res.wall_time_s,
        "recorded_messages": recorded,
    }


def _recorded_messages(path) -> int | None:
    """Message count of a finished MCAP file (its summary statistics)."""
    try:
        from mcap.reader import make_reader

        with open(path, "rb") as f:
            summ = make_reader(f).get_summary()
        return int(summ.statistics.message_count) if summ and summ.statistics else None
    except Exception:  # noqa: BLE001 - a figure of the report, not a check
        return None


def _jsonable(x):
    try:
        return json.loads(
            json.dumps(x, default=lambda o: o.tolist() if hasattr(o, "tolist") else str(o))
        )
    except (TypeError, ValueError):
        return str(x)


# ----------------------------------------------------------------------------- zenoh latency
#: round trips before the measured ones (connections, first-call costs)
_LATENCY_WARMUP = 50


def zenoh_latency(n_msgs: int) -> dict:
    """Ping-pong with an echo process; one-way latency = round trip / 2."""
    from maglev_interfaces.codec import JointStateCodec
    from maglev_runtime.bus import create_bus

    router = f"tcp/127.0.0.1:{free_port()}"
    bus = create_bus("zenoh", router=router, embed_router=True, domain_id=0)
    echo = None
    try:
        pub, got = _ping_endpoints(bus)
        echo = _start_echo(router)
        if not pub.wait_for_subscribers(30.0):
            raise RuntimeError("echo process did not subscribe within 30 s")
        codec = JointStateCodec([f"hm{i:02d}" for i in range(48)])
        payload = codec.encode(0, np.arange(48, dtype=float))
        rtts_ns, cpu_s = _ping_pong(bus, pub, got, payload, n_msgs)
        return _latency_stats(rtts_ns, cpu_s, len(payload))
    finally:
        if echo is not None:
            echo.kill()
            echo.wait()
        bus.close()


def _ping_endpoints(bus) -> tuple:
    """The /bench_ping publisher and the list the /bench_pong arrival times [ns] go to."""
    from maglev_interfaces import msgs
    from maglev_runtime.bus.base import QOS_LOCKSTEP

    node = bus.create_node("bench_ping")
    got: list[int] = []
    node.create_subscription(
        "/bench_pong",
        msgs.JOINT_STATE,
        lambda data: got.append(time.perf_counter_ns()),
        QOS_LOCKSTEP,
        raw=True,
    )
    pub = node.create_publisher("/bench_ping", msgs.JOINT_STATE, QOS_LOCKSTEP)
    return pub, got


def _start_echo(router: str) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, str(Path(__file__).resolve()), "--_echo", router],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=REPO,
    )


def _ping_pong(bus, pub, got: list[int], payload: bytes, n_msgs: int) -> tuple[list[int], float]:
    """One message in flight, ``_LATENCY_WARMUP`` + ``n_msgs`` times (30 s at most).

    Returns
    -------
    rtts_ns : list of int
        Round trips after the warm-up [ns].
    cpu_s : float
        This process's CPU time over them [s].
    """
    warm = _LATENCY_WARMUP
    rtts = []
    deadline = time.monotonic() + 30.0
    cpu0 = None
    while len(rtts) < n_msgs + warm and time.monotonic() < deadline:
        if len(rtts) == warm and cpu0 is None:
            cpu0 = time.process_time()
        got.clear()
        t0 = time.perf_counter_ns()
        pub.publish_cdr(payload)
        while not got and time.monotonic() < deadline:
            bus.spin_once(0.01)
        if got:
            rtts.append(got[0] - t0)
    cpu = time.process_time() - (cpu0 if cpu0 is not None else time.process_time())
    return rtts[warm:], cpu


def _latency_stats(rtts_ns: list[int], cpu_s: float, payload_bytes: int) -> dict:
    """One-way latency [µs] (median, p90, min) from the round trips [ns], and CPU [µs] per
    message sent or received.
    """
    rtts = np.array(rtts_ns, dtype=float) / 1e3
    if rtts.size == 0:
        raise RuntimeError("no echo received")
    one = rtts / 2.0
    # this process sends one and receives one message per round trip (all its threads: Zenoh's
    # runtime and the embedded router included)
    return {
        "one_way_us_median": float(np.median(one)),
        "one_way_us_p90": float(np.percentile(one, 90)),
        "one_way_us_min": float(one.min()),
        "round_trips": int(rtts.size),
        "payload_bytes": payload_bytes,
        "cpu_us_per_message": cpu_s / (2 * rtts.size) * 1e6,
    }


def echo_main(router: str) -> int:
    from maglev_interfaces import msgs
    from maglev_runtime.bus import create_bus
    from maglev_runtime.bus.base import QOS_LOCKSTEP

    bus = create_bus("zenoh", router=router, domain_id=0)
    node = bus.create_node("bench_echo")
    pub = node.create_publisher("/bench_pong", msgs.JOINT_STATE, QOS_LOCKSTEP)
    node.create_subscription(
        "/bench_ping",
        msgs.JOINT_STATE,
        lambda data: pub.publish_cdr(bytes(data)),
        QOS_LOCKSTEP,
        raw=True,
    )
    while True:
        bus.spin_once(0.1)


# ----------------------------------------------------------------------------- scaling cases
def scenario_case(spec: dict) -> dict:
    """One direct run in this (fresh) process: wall time, peak RSS, state sizes."""
    from maglev_cosim.scenario import Scenario
    from maglev_cosim.scheduler import run_single

    rss0 = maxrss_mb()
    sc = Scenario(mode="single", speed_kmh=SPEED_KMH, **spec)
    t0 = time.perf_counter()
    r = run_single(sc, keep_series=False)
    total = time.perf_counter() - t0
    gw = r.models.guideway
    return {
        "spec": spec,
        "sim_s": r.steps_done * r.models.h_s,
        "wall_s": r.wall_time_s,
        "wall_incl_setup_s": total,
        "rtf": r.steps_done * r.models.h_s / r.wall_time_s,
        "stable": r.stable,
        "peak_rss_mb": maxrss_mb(),
        "rss_after_imports_mb": rss0,
        "guideway_state_bytes": int(gw.nbytes),
        "n_ring_beams": int(gw.n_beams),
        "n_groups": len(r.controller_stats),
        "n_half_magnets": int(r.models.mech.n_hm),
    }


class AllBeamsGuideway:
    """The baseline a user would otherwise build: every beam of the track simulated at once.

    A :class:`maglev_guideway.guideway.Guideway` holding all ``ceil(track / L) + 1`` beams, never
    recycled: the state grows with the track length (the moving-boundary ring keeps
    ``n_required(train)`` beams, eq. 6-7).
    """

    def __init__(self, beam, track_length_m: float) -> None:
        from maglev_guideway.guideway import Guideway

        self.gw = Guideway(beam, int(math.ceil(track_length_m / beam.L)) + 1, first_beam=0)

    def step(self, h: float, x0: np.ndarray, x1: np.ndarray, F: np.ndarray) -> None:
        self.gw.step(h, x0, x1, F)

    def output(self) -> np.ndarray:
        return self.gw.nodal_state()


def guideway_case(spec: dict) -> dict:
    """Guideway only: a 48-force train at 600 km/h, ``n_steps`` steps, all-beams vs moving ring."""
    import tracemalloc

    from maglev_cosim import bringup
    from maglev_cosim.scenario import Scenario
    from maglev_guideway.guideway import Guideway

    sc = Scenario(mode="single", speed_kmh=SPEED_KMH)
    mech, _ = bringup.build_vehicle(sc)
    beam, _ = bringup.build_guideway(sc, mech.length_m)
    L_track, kind, n_steps = float(spec["track_m"]), spec["kind"], int(spec["n_steps"])
    h, v = 1e-3, SPEED_KMH / 3.6
    x_f = 0.5 * L_track + mech.length_m  # the train in the middle of the track

    def make():
        if kind == "all_beams":
            return AllBeamsGuideway(beam, L_track).gw
        return Guideway.for_train(
            beam, mech.length_m, first_beam=int(np.floor((x_f - mech.length_m) / beam.L))
        )

    def drive(gw, steps):
        for k in range(steps):
            x0 = x_f + v * k * h + mech.fap_x_m
            gw.step(h, x0, x0 + v * h, mech.F0)
            gw.nodal_state()
            if kind != "all_beams":
                gw.update_boundaries(float(np.min(x0 + v * h)))

    gw = make()
    drive(gw, 5)  # discretisation cache, first-call costs
    gw = make()
    t0 = time.perf_counter()
    drive(gw, n_steps)
    wall = time.perf_counter() - t0
    # memory in a separate pass: tracemalloc slows numpy calls several-fold
    tracemalloc.start()
    drive(make(), min(n_steps, 100))
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return {
        "spec": spec,
        "us_per_step": wall / n_steps * 1e6,
        "n_beams": int(gw.n_beams),
        "n_states": int(gw.n_states),
        "state_bytes": int(gw.nbytes),
        "tracemalloc_peak_kb": peak / 1024,
    }


# ----------------------------------------------------------------------------- main
#: what the figures are weighed against (README.md's last section)
TARGETS = {
    "rtf_single_min": 10.0,
    "rtf_processes_min": 1.0,
    "lockstep_overhead_max_x_floor": 2.0,
    "memory_10km_vs_1km_max_rel": 0.05,
}
#: (number of groups, ``Scenario.groups``) of the group-scaling cases
GROUP_CASES = ((1, "all"), (3, "per-section"), (6, "8"), (12, "4"), (48, "per-magnet"))
#: ``--quick`` (the CI smoke test) runs the ends of each scaling only: a case is a fresh process
QUICK_GROUP_CASES = (GROUP_CASES[0], GROUP_CASES[-1])


def _attempt(name, fn, *a, **kw):
    """``fn(*a, **kw)``, or the error it raised as a result; prints the time it took."""
    t0 = time.perf_counter()
    try:
        val = fn(*a, **kw)
    except Exception as exc:  # noqa: BLE001 - report, do not crash the benchmark
        val = {
            "error": f"{type(exc).__name__}: {exc}",
            "traceback": traceback.format_exc()[-1500:],
        }
    print(f"[bench] {name}: {time.perf_counter() - t0:.1f} s", flush=True)
    return val


def run_bench(quick: bool, out: Path) -> dict:
    t_start = time.perf_counter()
    res: dict = {"quick": quick, "machine": machine_info(), "targets": dict(TARGETS)}
    _reference_runs(res, quick)
    res["zenoh_latency"] = _attempt("zenoh latency", zenoh_latency, 300 if quick else 2000)
    res["handover"] = _attempt(
        "handover", run_child, ["handover", json.dumps({"n": 500 if quick else 3000})], 300
    )
    lockstep = _lockstep(res)
    if lockstep is not None:
        res["lockstep"] = lockstep

    # scaling (each case a fresh process: peak RSS is per case)
    res["scaling_track_length"] = _scaling_track_length(quick)
    gdur = 0.1 if quick else 0.5
    res["scaling_groups"] = _scaling_groups(gdur, QUICK_GROUP_CASES if quick else GROUP_CASES)
    res["scaling_groups_processes"] = _scaling_groups_processes(
        gdur, quick, res["reference"]["mode_processes"]
    )
    tdur = 0.1 if quick else 0.5
    res["scaling_train_length"] = _scaling_train_length(tdur)
    res["scaling_beam_modes"] = _scaling_beam_modes(tdur, (3, 12) if quick else (3, 6, 12))
    res["baseline_all_beams"] = _baseline_all_beams(
        200 if quick else 1000, (1000.0, 2000.0) if quick else (1000.0, 2000.0, 5000.0)
    )
    res["magnet_models"] = _attempt("magnet models", magnet_model_cost, quick)
    res["sweep"] = _attempt("sweep", sweep_rate, quick)
    res["startup"] = _attempt("start-up", startup_times, quick)
    res["observers"] = _attempt("observers", observer_cost, quick)
    res["speed_probe_after_ms"] = speed_probe_ms()
    res["bench_wall_s"] = time.perf_counter() - t_start
    out.mkdir(parents=True, exist_ok=True)
    (out / "results.json").write_text(json.dumps(res, indent=1, default=str))
    (out / "README.md").write_text(render_markdown(res))
    return res


def _reference_runs(res: dict, quick: bool) -> None:
    """The reference scenario with every runtime, and the step breakdown, into ``res``."""
    ref_s = 0.3 if quick else 3.0
    res["reference"] = {
        "scenario": {
            "speed_kmh": SPEED_KMH,
            "guideway": "elastic",
            "duration_s": ref_s,
            "groups": "per-section",
        }
    }
    # this machine's speed varies with its host's load: each reference figure is the median of
    # `repeats` runs (their range is reported), and a fixed workload is timed before and after
    repeats = 1 if quick else 3
    res["speed_probe_before_ms"] = speed_probe_ms()
    ref = res["reference"]
    ref["direct"] = _attempt("direct", _median_of, repeats, lambda: direct_rtf(ref_s))
    res["breakdown"] = _attempt("breakdown", _breakdown, 0.3 if quick else 1.0)
    ref["direct_record"] = _attempt(
        "direct --record",
        _median_of,
        repeats,
        lambda: run_child(
            ["launch", json.dumps({"mode": "direct-record", "duration_s": ref_s})], 600
        ),
    )
    ref["mode_single"] = _attempt(
        "mode single",
        _median_of,
        repeats,
        lambda: run_child(["launch", json.dumps({"mode": "single", "duration_s": ref_s})], 600),
    )
    # side by side: the bag written by the run's own thread, as before the writer process
    inproc = {"mode": "single", "duration_s": ref_s, "record_process": False}
    ref["mode_single_writer_in_process"] = _attempt(
        "mode single, bag written in the run's thread",
        _median_of,
        repeats,
        lambda: run_child(["launch", json.dumps(inproc)], 600),
    )
    per_node = {"mode": "processes", "duration_s": ref_s}
    _with_and_without_feed(ref, "mode_processes", "mode processes", per_node, repeats)
    composed = {"mode": "processes", "duration_s": ref_s, "layout": "composed"}
    ref["mode_composed"] = _attempt(
        "mode processes, composed layout",
        _median_of,
        repeats,
        lambda: run_child(["launch", json.dumps(composed)], 900),
    )
    container = {"mode": "processes", "duration_s": ref_s, "layout": "container"}
    _with_and_without_feed(
        ref, "mode_container", "mode processes, container layout", container, repeats
    )


def _with_and_without_feed(ref: dict, key: str, name: str, spec: dict, repeats: int) -> None:
    """``ref[key]`` and ``ref[key + "_no_feed"]`` (``--record-feed off``: the recorder
    subscribed to every topic) from alternating runs, so that the machine's drift does not
    decide the comparison.
    """
    runs: dict[str, list] = {key: [], f"{key}_no_feed": []}

    def pairs() -> None:
        for _ in range(repeats):
            for k, feed in ((key, True), (f"{key}_no_feed", False)):
                runs[k].append(
                    run_child(["launch", json.dumps(dict(spec, record_feed=feed))], 900)
                )

    err = _attempt(f"{name}, with and without record feeds (alternating)", pairs)
    for k, got in runs.items():
        ref[k] = _median(got) if got else err


def _lockstep(res: dict) -> dict | None:
    """The lock-step messaging floor [µs per step] (2 one-way latencies) against the compute
    critical path and the processes run's overhead; None without latency or breakdown.
    """
    lat = res["zenoh_latency"].get("one_way_us_median")
    bd = res["breakdown"]
    if not (lat and "us_per_step" in bd):
        return None
    floor = 2 * lat
    ls = {
        "messaging_floor_us_per_step": floor,
        "critical_path_compute_us_per_step": bd["critical_path_us_per_step"],
        "compute_critical_path_x_floor": bd["critical_path_us_per_step"] / floor,
    }
    proc = res["reference"]["mode_processes"]
    if proc.get("rtf"):
        step_us = proc["wall_s"] / max(proc["completed_steps"], 1) * 1e6
        over = step_us - bd["critical_path_us_per_step"]
        ls.update(
            processes_us_per_step=step_us,
            processes_overhead_us_per_step=over,
            processes_overhead_x_floor=over / floor,
        )
    return ls


def _scaling_track_length(quick: bool) -> list[dict]:
    lengths = (100.0, 1000.0) if quick else (1000.0, 10000.0)
    v = SPEED_KMH / 3.6
    return [
        _attempt(
            f"track {L:g} m", run_child, ["scenario", json.dumps({"duration_s": L / v})], 3000
        )
        | {"track_m": L}
        for L in lengths
    ]


def _scaling_groups(gdur: float, cases=GROUP_CASES) -> list[dict]:
    return [
        _attempt(
            f"groups {g}",
            run_child,
            ["scenario", json.dumps({"duration_s": gdur, "groups": spec})],
            900,
        )
        | {"groups": spec, "n_groups": g}
        for g, spec in cases
    ]


def _scaling_groups_processes(gdur: float, quick: bool, ref_processes: dict) -> list[dict] | dict:
    """The group cases with ``--mode processes``; skipped in quick mode or when the reference
    did not complete there.
    """
    if quick or ref_processes.get("status") != "completed":
        return {
            "skipped": "quick mode"
            if quick
            else "mode processes did not complete for the reference"
        }
    return [
        _attempt(
            f"processes groups {g}",
            run_child,
            ["launch", json.dumps({"mode": "processes", "duration_s": gdur, "groups": spec})],
            900,
        )
        | {"groups": spec, "n_groups": g}
        for g, spec in GROUP_CASES
    ]


def _scaling_train_length(tdur: float) -> list[dict]:
    return [
        _attempt(
            f"train {name}",
            run_child,
            ["scenario", json.dumps({"duration_s": tdur, **({"vehicle_file": vf} if vf else {})})],
            900,
        )
        | {"sections": name}
        for name, vf in ((3, None), (5, "shanghai_5sections"))
    ]


def _scaling_beam_modes(tdur: float, modes=(3, 6, 12)) -> list[dict]:
    return [
        _attempt(
            f"modes {nm}",
            run_child,
            ["scenario", json.dumps({"duration_s": tdur, "n_modes": nm})],
            900,
        )
        | {"n_modes": nm}
        for nm in modes
    ]


def _baseline_all_beams(gsteps: int, lengths=(1000.0, 2000.0, 5000.0)) -> list[dict]:
    return [
        _attempt(
            f"guideway {kind} {L:g} m",
            run_child,
            ["guideway", json.dumps({"track_m": L, "kind": kind, "n_steps": gsteps})],
            900,
        )
        for L in lengths
        for kind in ("all_beams", "moving_boundaries")
    ]


def speed_probe_ms() -> float:
    """Wall time [ms] of a fixed mix of Python and small-numpy work (best of 3): the machine's
    speed now.
    """
    a = np.arange(48, dtype=float)
    best = math.inf
    for _ in range(3):
        t0 = time.perf_counter()
        acc = 0.0
        for i in range(20000):
            acc += float(np.add.reduce(a * 1.0001)) + i % 7
        best = min(best, time.perf_counter() - t0)
    return best * 1e3


def _median_of(n: int, fn) -> dict:
    """The run with the median RTF of ``n`` runs of ``fn``, with every run's RTF in
    ``rtf_runs``.
    """
    return _median([fn() for _ in range(n)])


def _median(runs: list[dict]) -> dict:
    """The run with the median RTF of ``runs``, with every run's RTF in ``rtf_runs``."""
    ok = [r for r in runs if r.get("rtf") is not None]
    if not ok:
        return runs[-1]
    ok.sort(key=lambda r: r["rtf"])
    med = dict(ok[len(ok) // 2])
    med["rtf_runs"] = [r.get("rtf") for r in runs]
    return med


def _breakdown(duration_s: float) -> dict:
    from maglev_cosim.scenario import Scenario

    return timed_loop(Scenario(speed_kmh=SPEED_KMH, duration_s=duration_s, mode="single"))


def _fmt(x, nd=2):
    if x is None:
        return "–"
    if isinstance(x, float):
        return f"{x:.{nd}f}"
    return str(x)


def _status(val: dict) -> str:
    err = val.get("error")
    status = val.get("status")
    if err and status is None:
        return "failed: " + " ".join(str(err).split())[:200]
    if status not in (None, "completed"):
        return f"{status}: " + " ".join(str(err).split())[:200]
    return "ok"


def _md_machine(r: dict) -> list[str]:
    m = r["machine"]
    L = [
        "# Benchmark" + (" (quick)" if r["quick"] else ""),
        "",
        "Written by `scripts/bench.py`"
        + (" --quick" if r["quick"] else "")
        + ". Numbers of this machine:",
        "",
        "| machine | |",
        "|---|---|",
        f"| CPU | {m['cpu_model']} |",
        f"| cores | {m['cores']} |",
        f"| Python | {m['python']} |",
        f"| numpy | {m['numpy']} |",
        f"| date | {m['date']} |",
        f"| load average at start | {', '.join(f'{x:.2f}' for x in m['load_avg_at_start'])} |",
        "",
    ]
    if "speed_probe_before_ms" in r:
        L += [
            "Speed probe (a fixed Python + small-numpy workload, best of 3): "
            f"{r['speed_probe_before_ms']:.1f} ms "
            f"before the benchmark, {r.get('speed_probe_after_ms', float('nan')):.1f} ms after. "
            "This is a "
            "virtual machine whose speed follows its host's load: the same run has been "
            "measured up to "
            "±40 % apart within minutes, so compare figures within one run of this script.",
            "",
        ]
    if m["load_avg_at_start"][0] > (m["cores"] or 1):
        L += [
            f"**The machine was shared** (load average {m['load_avg_at_start'][0]:.1f} on "
            f"{m['cores']} cores when "
            "the run started): every wall time below is inflated by the other processes; rerun "
            "on an idle "
            "machine for the machine's own figures.",
            "",
        ]
    return L


def _rtf_range(val: dict) -> str:
    runs = [x for x in val.get("rtf_runs", []) if x is not None]
    return f" ({min(runs):.3f}–{max(runs):.3f} over {len(runs)} runs)" if len(runs) > 1 else ""


def _met(val: dict, target: float) -> str:
    rtf = val.get("rtf")
    if rtf is None:
        return "not measured"
    return "yes" if rtf >= target else f"**no** (×{target / rtf:.0f} short)"


def _md_reference(r: dict) -> list[str]:
    ref = r["reference"]
    L = [
        "## Real-time factor of the reference scenario (600 km/h, elastic, default groups, "
        f"{ref['scenario']['duration_s']:g} s)",
        "",
        "| runtime | RTF (sim s / wall s), median | target | target met? | run status |",
        "|---|---|---|---|---|",
    ]
    rows = (
        ("direct scheduler (`run_single`)", "direct", 10, "(≥ 10 for single)"),
        ("`--mode direct --record` (no bus, the same bag as single)", "direct_record", 10, "–"),
        ("`--mode single` (in-process bus)", "mode_single", 10, "≥ 10"),
        (
            "`--mode single`, the bag written in the run's thread (before: no writer process)",
            "mode_single_writer_in_process",
            10,
            "(comparison)",
        ),
        ("`--mode processes` (Zenoh, one process per node)", "mode_processes", 1, "≥ 1"),
        (
            "`--mode processes --record-feed off` (the recorder subscribed to every topic, "
            "acknowledgements on their own)",
            "mode_processes_no_feed",
            1,
            "(comparison)",
        ),
        (
            "`--mode processes --layout composed` (two processes, intra-process inside)",
            "mode_composed",
            2,
            "≥ 2",
        ),
        (
            "`--mode processes --layout container` (every node in one process, the clock and "
            "recorder in the other)",
            "mode_container",
            2,
            "≥ 2 (as composed)",
        ),
        (
            "`--mode processes --layout container --record-feed off`",
            "mode_container_no_feed",
            2,
            "(comparison)",
        ),
    )
    for label, key, target, target_txt in rows:
        val = ref.get(key) or {}
        L.append(
            f"| {label} | {_fmt(val.get('rtf'), 3)}{_rtf_range(val)} | {target_txt} | "
            f"{_met(val, target)} | "
            f"{_status(val)} |"
        )
    return L


def _md_breakdown(bd: dict) -> list[str]:
    if "us_per_step" not in bd:
        return []
    u = bd["us_per_step"]
    L = [
        "",
        f"## Where the time goes per step (direct scheduler, {bd['sim_s']:g} s of the reference "
        "scenario)",
        "",
        "| part (phase of the step plan) | µs per step |",
        "|---|---|",
    ]
    for key, val in u.items():
        L.append(f"| {key} | {val:.1f} |")
    L += [
        "",
        "| MPC group | half magnets | µs per step | constrained steps | QP blocks solved | "
        "of them certified active set / OSQP | µs per QP block | failures |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for g in bd["mpc_groups"]:
        L.append(
            f"| {g['group']} | {g['n_half_magnets']} | {g['us_per_step']:.1f} | {g['qp_steps']} | "
            f"{g['qp_blocks']} | {g.get('active_set_blocks', '–')} / "
            f"{g.get('osqp_blocks', '–')} | "
            f"{g['us_per_qp_block']:.1f} | {g['failures']} |"
        )
    L.append(
        f"\nCritical path per step if guideway and controllers ran in parallel: "
        f"{bd['critical_path_us_per_step']:.0f} µs (vehicle + max(guideway, slowest group))."
    )
    return L


COUNTER_TITLES = {
    "mode_single": "`--mode single`",
    "mode_processes": "`--mode processes`",
    "mode_composed": "`--mode processes --layout composed` (process CPU: the container's)",
    "mode_container": "`--mode processes --layout container` (process CPU: the container's)",
}


def _md_counters(ref: dict) -> list[str]:
    L = []
    for mode in ("mode_single", "mode_processes", "mode_composed", "mode_container"):
        run = ref.get(mode, {})
        cnt = run.get("counters") or {}
        steps = max(run.get("completed_steps") or 0, 1)
        if not cnt:
            continue
        L += [
            "",
            f"### Node counters, {COUNTER_TITLES[mode]} (the nodes' own counters, also on "
            "/diagnostics)",
            "",
            "Per step [µs, wall time unless CPU]: the phases (compute) split into the physics, "
            "encoding outputs into messages and the publish calls (with a record feed, also the "
            "feed's publish at the step's acknowledgement); the bus's delivery (waiting) "
            "with the input callbacks (decode and check); the process's CPU (all threads). "
            "Encode includes computing outputs made only for observation (the guideway's nodal "
            "loads, eq. 5); decoding a phase's inputs from the received messages is physics.",
            "",
            "| node | compute | of it: physics | encode | publish | waiting | of it: decode | "
            "process CPU | messages in |",
            "|---|---|---|---|---|---|---|---|---|",
        ]
        for name, c in cnt.items():
            us = {
                k: c.get(k, 0) / steps * 1e6
                for k in (
                    "compute_s",
                    "encode_s",
                    "publish_s",
                    "wait_s",
                    "decode_s",
                    "process_cpu_s",
                )
            }
            physics = us["compute_s"] - us["encode_s"] - us["publish_s"]
            L.append(
                f"| {name} | {us['compute_s']:.0f} | {physics:.0f} | {us['encode_s']:.0f} | "
                f"{us['publish_s']:.0f} | {us['wait_s']:.0f} | {us['decode_s']:.0f} | "
                f"{us['process_cpu_s']:.0f} | {c.get('messages_in', 0) / steps:.1f} |"
            )
        if run.get("record_s") is not None:
            L.append(
                "| sim_clock's recorder (writing completed steps to MCAP) | "
                f"{run['record_s'] / steps * 1e6:.0f} "
                "| – | – | – |"
            )
        if run.get("recorded_messages"):
            L.append(
                f"\nRecorded: {run['recorded_messages'] / steps:.1f} messages per step (MCAP "
                "statistics); "
                f"wall time per step {run['wall_s'] / steps * 1e6:.0f} µs."
            )
    return L


def _md_latency(r: dict) -> list[str]:
    zl = r["zenoh_latency"]
    L = ["", "## Messaging floor (Zenoh, two processes, loopback)", ""]
    if "one_way_us_median" not in zl:
        return L + [f"not measured: {_status(zl)}"]
    L += [
        f"One-way latency of a JointState of 48 doubles ({zl['payload_bytes']} B): median "
        f"{zl['one_way_us_median']:.0f} µs, p90 {zl['one_way_us_p90']:.0f} µs, min "
        f"{zl['one_way_us_min']:.0f} µs "
        f"({zl['round_trips']} round trips). CPU per message sent or received (all threads of the "
        f"pinging process, which also hosts the router, over its sends and receives): "
        f"{zl.get('cpu_us_per_message', float('nan')):.0f} µs."
    ]
    ls = r.get("lockstep", {})
    if ls:
        L.append(
            f"Lock-step floor (2 hops per step): {ls['messaging_floor_us_per_step']:.0f} µs per "
            "step; the "
            f"compute critical path is {ls['compute_critical_path_x_floor']:.2f}× that floor."
        )
        if "processes_overhead_x_floor" in ls:
            L.append(
                f" `--mode processes`: {ls['processes_us_per_step']:.0f} µs per step, overhead "
                "beyond compute "
                f"{ls['processes_overhead_us_per_step']:.0f} µs = "
                f"{ls['processes_overhead_x_floor']:.2f}× the "
                "floor (target ≤ 2×)."
            )
    return L


def _md_handover(h: dict) -> list[str]:
    """The handover floor: what alternating two processes costs this machine by itself."""
    if "blocking" not in h:
        return []
    L = [
        "",
        "## Lock-step handover between two processes (this machine, no middleware)",
        "",
        f"A {h['alone_compute_us']:.0f} µs numpy chunk alone, then alternating with a forked "
        "peer through two pipes (each computes while the other waits), "
        f"{h['n']} steps:",
        "",
        "| waiting side | compute µs per chunk | µs per step (2 chunks) | handover µs |",
        "|---|---|---|---|",
    ]
    for mode in ("blocking", "polling"):
        m = h[mode]
        L.append(
            f"| {mode} (read() {'blocks' if mode == 'blocking' else 'polls'}) | "
            f"{m['compute_us']:.0f} | {m['step_us']:.0f} | {m['handover_us']:.0f} |"
        )
    b = h["blocking"]
    L.append(
        "\nAfter waiting for its peer a process computes the same chunk "
        f"{b['compute_us'] / h['alone_compute_us']:.2f}× as long as alone, and every handover "
        f"costs {b['handover_us']:.0f} µs: what a lock step that alternates between processes "
        "pays this machine at every hop before any middleware."
    )
    return L


def _md_scaling(r: dict) -> list[str]:
    L = [
        "",
        "## Scaling (each case a fresh process; peak RSS includes the interpreter and libraries)",
        "",
        "| case | sim s | wall s | RTF | peak RSS MB | guideway state B | ring beams | status |",
        "|---|---|---|---|---|---|---|---|",
    ]

    def row(name, c):
        L.append(
            f"| {name} | {_fmt(c.get('sim_s'))} | {_fmt(c.get('wall_s'))} | "
            f"{_fmt(c.get('rtf'), 3)} | "
            f"{_fmt(c.get('peak_rss_mb'), 1)} | {_fmt(c.get('guideway_state_bytes'))} | "
            f"{_fmt(c.get('n_ring_beams'))} | {_status(c)} |"
        )

    tl = r["scaling_track_length"]
    for c in tl:
        row(f"track {c['track_m'] / 1000:g} km", c)
    if all("peak_rss_mb" in c for c in tl) and len(tl) == 2:
        rel = tl[1]["peak_rss_mb"] / tl[0]["peak_rss_mb"] - 1.0
        tr = tl[1]["wall_s"] / tl[0]["wall_s"]
        L.append(
            f"| → {tl[1]['track_m'] / tl[0]['track_m']:g}× the track: peak RSS {rel * 100:+.1f} % "
            f"(target within ±5 %), wall time ×{tr:.2f} | | | | | | | |"
        )
    for c in r["scaling_groups"]:
        row(f"{c['n_groups']} controller groups (`{c['groups']}`)", c)
    for c in r["scaling_train_length"]:
        row(f"{c['sections']} sections", c)
    for c in r["scaling_beam_modes"]:
        row(f"{c['n_modes']} beam modes", c)
    gp = r["scaling_groups_processes"]
    if isinstance(gp, list):
        L += ["", "| `--mode processes`, groups | RTF | processes | status |", "|---|---|---|---|"]
        for c in gp:
            L.append(
                f"| {c['n_groups']} | {_fmt(c.get('rtf'), 3)} | {_fmt(c.get('n_processes'))} | "
                f"{_status(c)} |"
            )
    else:
        L.append(f"\n`--mode processes` vs groups: skipped ({gp['skipped']}).")
    return L


def _md_baseline(r: dict) -> list[str]:
    L = [
        "",
        "## Baseline: whole track as simultaneous beams vs moving system boundaries (guideway "
        "only, 48 forces)",
        "",
        "| track | model | beams | states | state bytes | µs per step | tracemalloc peak kB | "
        "status |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for c in r["baseline_all_beams"]:
        s = c.get("spec", {})
        L.append(
            f"| {_fmt(s.get('track_m', 0) / 1000, 0)} km | {s.get('kind', '?')} | "
            f"{_fmt(c.get('n_beams'))} | "
            f"{_fmt(c.get('n_states'))} | {_fmt(c.get('state_bytes'))} | "
            f"{_fmt(c.get('us_per_step'), 1)} | "
            f"{_fmt(c.get('tracemalloc_peak_kb'), 0)} | {_status(c)} |"
        )
    return L


def _md_sweep(sw: dict) -> list[str]:
    if "single" not in sw:
        return ["", "## Sweeps", "", f"not measured: {_status(sw)}"]
    L = [
        "",
        f"## Sweeps (`maglev sweep`, {sw['runs']} runs of {sw['duration_s']:g} s, "
        f"`--jobs {sw['jobs']}`, start-up included)",
        "",
        "| mode | wall s | simulated s | sim s per wall s | target | runs |",
        "|---|---|---|---|---|---|",
    ]
    for mode, target in (
        ("single", "≥ 10 (recorded)"),
        ("direct --record", "≥ 10 (recorded, no bus)"),
        ("direct", "–"),
    ):
        if mode not in sw:  # --quick: the recorded sweep only
            continue
        m = sw[mode]
        L.append(
            f"| `--mode {mode}` | {m['wall_s']:.1f} | {m['sim_s']:.1f} | "
            f"{m['sim_s_per_wall_s']:.2f} | {target} | {', '.join(m['statuses'])} |"
        )
    L.append(
        "\nEach job is a warm worker process that imports and loads the compiled kernels once "
        "and runs its share of the runs one after the other."
    )
    return L


def _md_startup(su: dict) -> list[str]:
    if not su.get("cases"):
        return ["", "## Start-up", "", f"not measured: {_status(su)}"]
    L = [
        "",
        f"## Start-up: a whole `maglev run` of {su['duration_s']:g} s at {SPEED_KMH:g} km/h "
        f"({su['rounds']} rounds, the cases alternating)",
        "",
        "| command | wall s, median (all) | CPU s, median (all processes) | exit codes |",
        "|---|---|---|---|",
    ]
    for label, c in su["cases"].items():
        walls = ", ".join(f"{w:.2f}" for w in c["wall_s"])
        cpus = ", ".join(f"{x:.2f}" for x in c["cpu_s"])
        codes = ", ".join(str(x) for x in c["exit_codes"])
        L.append(
            f"| {label} | {c['median_wall_s']:.2f} ({walls}) | {c['median_cpu_s']:.2f} ({cpus}) "
            f"| {codes} |"
        )
    L.append(
        "\nFrom the command's start to its exit: imports, models, the run, the bag and "
        "`summary.json`. Forked: the launcher imports the node executables and runs the "
        "scenario's first two steps once, then forks every process of the run "
        "(`maglev_app.fork_start`); exec'd: each process is its own `python -m` executable."
    )
    return L


def _md_observers(ob: dict) -> list[str]:
    if not ob.get("pairs"):
        return ["", "## Observers", "", f"not measured: {_status(ob)}"]
    L = [
        "",
        f"## Observers: a processes run watched by a slow and a stuck subscriber "
        f"({ob['duration_s']:g} s runs, alternating pairs)",
        "",
        "| pair | RTF unwatched | RTF watched | watched / unwatched | samples the slow observer "
        "received | statuses |",
        "|---|---|---|---|---|---|",
    ]
    for i, p in enumerate(ob["pairs"], start=1):
        ratio = p["rtf_watched"] / p["rtf_unwatched"] if p["rtf_watched"] else None
        L.append(
            f"| {i} | {_fmt(p['rtf_unwatched'], 3)} | {_fmt(p['rtf_watched'], 3)} | "
            f"{_fmt(ratio)} | {p.get('received', {}).get('slow', '–')} | "
            f"{', '.join(map(str, p['statuses']))} |"
        )
    L.append(
        f"\nMedian ratio {_fmt(ob['ratio_median'])}. The slow subscriber sleeps 20 ms per message "
        "on every data topic, the stuck one never reads (docs/runtime.md); before the design of "
        'docs/runtime.md, "Observers never hold a run back", the same pair slowed a run ~5× '
        "(ratio ~0.2) or stalled it. tests/runtime/test_runtime_observers.py checks the data "
        "and a gross stall bound; the ratio is measured here."
    )
    return L


def _md_magnet_models(r: dict) -> list[str]:
    mm = r.get("magnet_models") or {}
    if "ratio_vehicle" not in mm:
        return ["", "## Magnet models", "", f"not measured: {_status(mm)}"]
    c, f = mm["coarse"], mm["fine"]
    return [
        "",
        "## Magnet models: fine (pole-resolved) / coarse",
        "",
        f"Reference scenario, direct scheduler, {mm['duration_s']:g} s, both models alternating "
        f"{mm['repeats']}×, medians (docs/magnet.md).",
        "",
        "| model | vehicle + magnets [µs/step] | whole step [µs/step] | RTF |",
        "|---|---|---|---|",
        f"| coarse (48 forces) | {_fmt(c['vehicle_us_per_step'], 0)} | "
        f"{_fmt(c['total_us_per_step'], 0)} | {_fmt(c['rtf'])} |",
        f"| fine (288 poles) | {_fmt(f['vehicle_us_per_step'], 0)} | "
        f"{_fmt(f['total_us_per_step'], 0)} | {_fmt(f['rtf'])} |",
        f"| **fine / coarse** | **{mm['ratio_vehicle']:.1f}** | {mm['ratio_whole_step']:.2f} | |",
        "",
        "The paper's ratio for the whole vehicle is about 100; the target here is ≤ 20.",
    ]


def render_markdown(r: dict) -> str:
    """bench/README.md from the results."""
    L = (
        _md_machine(r)
        + _md_reference(r)
        + _md_breakdown(r["breakdown"])
        + _md_counters(r["reference"])
    )
    L += (
        _md_latency(r)
        + _md_handover(r.get("handover") or {})
        + _md_scaling(r)
        + _md_baseline(r)
        + _md_magnet_models(r)
        + _md_sweep(r.get("sweep") or {})
        + _md_startup(r.get("startup") or {})
        + _md_observers(r.get("observers") or {})
    )
    L += ["", f"Benchmark wall time: {r['bench_wall_s']:.0f} s.", ""]
    L += ["", "## Targets: where they stand and what limits them", ""] + _limits(r)
    return "\n".join(L)


def _limits(r: dict) -> list[str]:
    """The targets, each with the measured figure and the measured reason it is (not) met."""
    ref, bd, zl = r["reference"], r.get("breakdown", {}) or {}, r.get("zenoh_latency", {}) or {}
    L = []
    direct = (bd.get("us_per_step") or {}).get("total")
    single, proc = ref.get("mode_single", {}), ref.get("mode_processes", {})
    if single.get("rtf") is not None and direct:
        L.append(_limit_single(single, direct, ref.get("mode_single_writer_in_process")))
    if proc.get("rtf") is not None:
        L.append(_limit_processes(proc, r["machine"]["cores"], zl.get("cpu_us_per_message")))
    comp = ref.get("mode_composed", {})
    if comp.get("rtf") is not None:
        L.append(_limit_composed(comp, single, r.get("handover") or {}))
    cont = ref.get("mode_container", {})
    if cont.get("rtf") is not None:
        L.append(_limit_container(cont, single))
    sw = (r.get("sweep") or {}).get("single")
    swd = (r.get("sweep") or {}).get("direct --record")
    if sw and single.get("rtf") is not None:
        best = max(sw["sim_s_per_wall_s"], (swd or {}).get("sim_s_per_wall_s", 0.0))
        L.append(
            "- **Recorded sweep ≥ 10 sim s per wall s: "
            f"{'met' if best >= 10 else 'not met'}** "
            f"({sw['sim_s_per_wall_s']:.2f} with `--mode single`"
            + (
                f", {swd['sim_s_per_wall_s']:.2f} with `--mode direct --record`, the same bags "
                "without the bus"
                if swd
                else ""
            )
            + "). Start-up is paid once per job (warm workers); "
            f"each job then simulates at its mode's RTF (`--mode single` {single['rtf']:.2f} "
            "here), so two jobs cannot exceed twice that; even without the bus each recorded "
            "step pays the physics (direct scheduler, above) plus encoding its ~40 kB of "
            "messages and writing them: the target needs the physics several times faster."
        )
    ls = r.get("lockstep", {})
    if "processes_overhead_x_floor" in ls:
        L.append(
            f"- **Lock-step overhead ≤ 2× the messaging floor: not met** "
            f"({ls['processes_overhead_x_floor']:.1f}×): the floor is two one-way latencies per "
            "step "
            f"({ls['messaging_floor_us_per_step']:.0f} µs), but every message also costs CPU "
            "(above: the processes' CPU per step against what two cores offer), so the "
            "overhead is the per-message CPU of every process queued on two cores."
        )
    su = (r.get("startup") or {}).get("cases") or {}
    if su:
        fork, exe = su.get("processes, forked (default)"), su.get("processes, exec'd")
        direct_su = su.get("direct")
        # "well under a second": half a second for a whole short run, start to exit
        well = [m for m, c in su.items() if c["median_wall_s"] < 0.5]
        under = [m for m, c in su.items() if c["median_wall_s"] < 1.0]
        verdict = (
            "met"
            if len(well) == len(su)
            else f"not met (under 1 s: {', '.join(under)}; none under 0.5 s)"
            if under and not well
            else "not met"
            if not well
            else f"not met (under 0.5 s: {', '.join(well)})"
        )
        L.append(
            "- **Start-up: a short run should start in well under a second: "
            f"{verdict}** "
            + (
                f"(a whole 0.1 s `--mode direct` run {direct_su['median_wall_s']:.2f} s"
                if direct_su
                else "("
            )
            + (
                f", `--mode processes` {fork['median_wall_s']:.2f} s forked against "
                f"{exe['median_wall_s']:.2f} s exec'd"
                if fork and exe
                else ""
            )
            + "). What is left is mostly the `maglev` process's own imports (~0.6 s: numba, "
            "scipy.linalg, numpy; a direct run imports no launcher, Zenoh or ROS 2 type store, "
            "and no process imports scipy.signal), numba loading the cached kernels (~0.3 s), "
            "and each process building its models; the forked processes inherit the imports, "
            "the kernels and the type store from the launcher."
        )
    tl = r.get("scaling_track_length", [])
    if len(tl) == 2 and all("peak_rss_mb" in c for c in tl):
        rel = tl[1]["peak_rss_mb"] / tl[0]["peak_rss_mb"] - 1.0
        L.append(
            "- **Peak memory of a 10 km run within 5 % of a 1 km run: "
            f"{'met' if abs(rel) <= 0.05 else 'not met'}** "
            f"({rel * 100:+.1f} %; moving system boundaries keep a fixed ring of beams)."
        )
    L.append("")
    return L


def _us_per_step(run: dict) -> float | None:
    """Wall time per completed step [µs] of a bus run; None without a wall time."""
    return (
        run["wall_s"] / max(run.get("completed_steps") or 1, 1) * 1e6
        if run.get("wall_s")
        else None
    )


def _limit_single(single: dict, direct: float, inproc: dict | None = None) -> str:
    """The ``--mode single`` target against the direct scheduler's ``direct`` µs per step."""
    s_us = _us_per_step(single)
    msgs_step = (single.get("recorded_messages") or 0) / max(single.get("completed_steps") or 1, 1)
    verdict = "met" if single["rtf"] >= 10 else "not met"
    return (
        f"- **`--mode single` RTF ≥ 10: {verdict}** ({single['rtf']:.2f}). RTF 10 leaves "
        "100 µs per "
        "step. The physics alone (direct scheduler: guideway, vehicle, 3 MPC groups, no "
        "bus) takes "
        f"{direct:.0f} µs per step, i.e. RTF {1000 / direct:.1f}; the in-process bus adds "
        f"{s_us - direct:.0f} µs per step for its {msgs_step:.0f} recorded messages per step "
        f"(≈ {(s_us - direct) / max(msgs_step, 1):.0f} µs per message: CDR encode, "
        "delivery, decode, finiteness check, lock-step bookkeeping and handing each step to "
        "the bag's writer process, all Python)."
        + (
            f" With the bag written in the run's own thread instead: RTF {inproc['rtf']:.2f}."
            if (inproc or {}).get("rtf")
            else ""
        )
    )


def _physics_us(run: dict) -> dict[str, float]:
    """Each node's physics per step [µs] of a bus run: its phases without encoding and
    publishing (as the node-counter tables count it).
    """
    steps = max(run.get("completed_steps") or 1, 1)
    return {
        n: (c.get("compute_s", 0) - c.get("encode_s", 0) - c.get("publish_s", 0)) / steps * 1e6
        for n, c in (run.get("counters") or {}).items()
    }


def _limit_composed(comp: dict, single: dict, handover: dict) -> str:
    """The composed layout's target, against ``--mode single`` (the same nodes in one process)
    and the machine's handover floor.
    """
    c_us, s_us = _us_per_step(comp), _us_per_step(single)
    phys, s_phys = _physics_us(comp), _physics_us(single)
    verdict = "met" if comp["rtf"] >= 2 else "not met"
    line = (
        f"- **Composed layout RTF ≥ 2: {verdict}** ({comp['rtf']:.3f}, {c_us:.0f} µs per step; "
        f"the same nodes in one process, `--mode single`: {s_us:.0f} µs)."
        if c_us and s_us
        else f"- **Composed layout RTF ≥ 2: {verdict}** ({comp['rtf']:.3f})."
    )
    if "vehicle_node" in phys and "vehicle_node" in s_phys:
        line += (
            " Its two processes alternate twice per step (the vehicle's samples to the "
            "controllers, their voltages back) and never work at once, so RTF 2 would need "
            "the step faster than in one process. The vehicle's physics takes "
            f"{phys['vehicle_node']:.0f} µs per step here against {s_phys['vehicle_node']:.0f} "
            "µs in `--mode single`"
        )
        b = handover.get("blocking")
        if b:
            line += (
                "; the machine alone, without middleware (handover table): compute after a "
                f"wait ×{b['compute_us'] / handover['alone_compute_us']:.2f}, "
                f"{b['handover_us']:.0f} µs per handover"
            )
        line += "."
    return line


def _limit_container(cont: dict, single: dict) -> str:
    """The container layout against the same nodes in one process (``--mode single``): what
    each part of the step costs more there.
    """
    c_us, s_us = _us_per_step(cont), _us_per_step(single)
    line = (
        f"- **Container layout (the composed target, RTF ≥ 2): "
        f"{'met' if cont['rtf'] >= 2 else 'not met'}** ({cont['rtf']:.3f}"
    )
    if c_us and s_us:
        line += f", {c_us:.0f} µs per step; `--mode single`: {s_us:.0f} µs"
    line += ")."
    cc, sc = cont.get("counters") or {}, single.get("counters") or {}
    if not (cc and sc):
        return line

    def per_step(counters: dict, run: dict, key: str) -> float:
        steps = max(run.get("completed_steps") or 0, 1)
        return sum((c.get(key) or 0.0) for c in counters.values()) / steps * 1e6

    parts = {
        key: (per_step(cc, cont, key), per_step(sc, single, key))
        for key in ("publish_s", "encode_s", "wait_s")
    }
    phys_c, phys_s = sum(_physics_us(cont).values()), sum(_physics_us(single).values())
    line += (
        " No hop of a step leaves the nodes' process, yet every part of the step costs more "
        "than in one process (container against single, µs per step summed over the nodes): "
        f"publish calls {parts['publish_s'][0]:.0f} against {parts['publish_s'][1]:.0f} ("
        + (
            "the step's messages also go over Zenoh to the recorder's process, as one record "
            "feed message"
            if cont.get("record_feeds")
            else "each message also goes over Zenoh to the recorder's process"
        )
        + ", on the nodes' own thread), "
        f"physics {phys_c:.0f} against {phys_s:.0f} and encoding {parts['encode_s'][0]:.0f} "
        f"against {parts['encode_s'][1]:.0f} (the same code: the process waits and resumes, "
        "as in the handover table), waiting "
        f"{parts['wait_s'][0] / max(len(cc), 1):.0f} against "
        f"{parts['wait_s'][1] / max(len(sc), 1):.0f} per node."
    )
    return line


def _limit_processes(proc: dict, cores: int, cpu_msg: float | None) -> str:
    """The ``--mode processes`` target; with the processes' CPU time where they reported it.
    ``cpu_msg``: the latency test's CPU per message [µs].
    """
    cnt = proc.get("counters") or {}
    steps = max(proc.get("completed_steps") or 1, 1)
    p_us = _us_per_step(proc)
    verdict = "met" if proc["rtf"] >= 1 else "not met"
    line = (
        f"- **`--mode processes` RTF ≥ 1: {verdict}** ({proc['rtf']:.3f}, "
        f"{proc.get('n_processes')} "
        f"processes on {cores} cores, {p_us:.0f} µs per step)."
    )
    cpu_nodes = [c.get("process_cpu_s") for c in cnt.values()]
    if proc.get("clock_cpu_s") is not None and all(v is not None for v in cpu_nodes):
        cpu_step = (proc["clock_cpu_s"] + sum(cpu_nodes)) / steps * 1e6
        recorded = (proc.get("recorded_messages") or 0) / steps
        line += _processes_cpu_text(
            cnt,
            steps,
            recorded,
            cpu_step,
            cores * p_us,
            cores,
            cpu_msg,
            proc.get("recorder_inputs_per_step"),
            proc.get("acks_per_step"),
            proc.get("feeds_per_step") or 0,
        )
    return line


def _processes_cpu_text(
    cnt: dict,
    steps: int,
    recorded: float,
    cpu_step: float,
    avail: float,
    cores: int,
    cpu_msg: float | None,
    recorder_inputs: float | None = None,
    acks: float | None = None,
    feeds: float = 0,
) -> str:
    """Where a processes run's CPU goes per step: compute vs messaging events.

    Parameters
    ----------
    cnt : the nodes' counters ({name: counters}, times in s)
    steps : completed steps
    recorded : recorded messages per step
    cpu_step : CPU of all processes per step [µs]
    avail : CPU that ``cores`` cores offer in a step [µs]
    cpu_msg : the latency test's CPU per message [µs], or None
    recorder_inputs : messages per step the recorder receives (None: every recorded one)
    acks : acknowledgement messages per step outside record feeds (None: one per node)
    feeds : record feed messages published per step
    """
    deliveries = sum(c.get("messages_in", 0) for c in cnt.values()) / steps
    # Python-level send/receive events per step: every recorded message is published once,
    # the recorder receives its inputs (a feed message for a process that feeds it, with its
    # acknowledgements), the nodes theirs, and the lock-step adds one step_done per node outside
    # a feed (sent and received; fewer for a container, whose nodes acknowledge together) and a
    # grant every window/2 steps
    inputs = recorder_inputs if recorder_inputs is not None else recorded
    events = recorded + feeds + inputs + deliveries + 2 * (len(cnt) if acks is None else acks) + 1
    compute = (
        sum(c.get("compute_s", 0) - c.get("publish_s", 0) for c in cnt.values()) / steps * 1e6
    )
    return (
        f" Measured CPU of all its processes during the run: {cpu_step / 1000:.1f} ms "
        "per step of the "
        f"{avail / 1000:.1f} ms that {cores} cores offer in a step "
        f"({100 * cpu_step / avail:.0f} % busy). Of it, the "
        "phases without "
        f"their publish calls take {compute / 1000:.1f} ms; the remaining "
        f"{(cpu_step - compute) / 1000:.1f} ms go to messaging — {events:.0f} "
        "Python-level "
        f"send/receive events per step ({recorded:.0f} messages published and recorded, "
        f"{feeds:.0f} record feed messages, "
        f"{inputs:.0f} received by the recorder, {deliveries:.0f} delivered to nodes, the "
        "lock-step's acknowledgements and grants), "
        f"≈ {(cpu_step - compute) / events:.0f} µs of CPU each (the latency test above: "
        f"{cpu_msg or float('nan'):.0f} µs). RTF 1 would need the whole step, messaging "
        f"included, within {cores} ms of CPU"
        + (
            ": the messaging alone exceeds that, whatever the physics costs."
            if cpu_step - compute > cores * 1000
            else "."
        )
    )


def _clock_inputs(sc, layout: str, record_feed: bool) -> dict[str, int]:
    """Messages per step around the clock's process of a processes run (estimated from the
    layout): ``recorder_inputs_per_step`` (each topic of a process that does not feed the
    recorder, one feed message per process that does), ``feeds_per_step`` (feed messages
    published: a relayed process sends none, its relay's feed carries its topics) and
    ``acks_per_step`` (acknowledgements outside feeds: one per node that does not feed and is
    not relayed, the clock's own process included; a container without a feed sends fewer).
    """
    from maglev_app.layout import CLOCK, parse_layout
    from maglev_cosim.bringup import validate
    from maglev_interfaces.topics import run_topics

    shape = validate(sc)
    lay = parse_layout(layout, shape)
    feeding = lay.feeding(shape) if record_feed else []
    sending = [i for i in feeding if i not in lay.relays(shape, feeding)]
    fed = {n for i in feeding for n in lay.processes[i]}
    topics = run_topics(shape.n_groups, shape.magnet_model)
    at_clock = set(lay.processes[0][1:])
    return {
        "recorder_inputs_per_step": sum(t.publisher not in (fed | at_clock) for t in topics)
        + len(sending),
        "feeds_per_step": len(sending),
        "acks_per_step": sum(n not in fed for p in lay.processes for n in p if n != CLOCK),
    }


def child_main(kind: str, spec_json: str) -> int:
    spec = json.loads(spec_json)
    if kind == "scenario":
        out = scenario_case(spec)
    elif kind == "guideway":
        out = guideway_case(spec)
    elif kind == "handover":
        out = handover_case(spec)
    elif kind == "launch":
        out = launch_run(
            spec["mode"],
            spec["duration_s"],
            spec.get("groups", "per-section"),
            spec.get("layout", "per-node"),
            spec.get("record_process", True),
            tuple(spec.get("observers", ())),
            spec.get("record_feed", True),
        )
        out["peak_rss_mb"] = maxrss_mb()
    else:
        raise SystemExit(f"unknown child kind {kind!r}")
    print(json.dumps(out, default=str), flush=True)
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--quick",
        action="store_true",
        help="short cases, the ends of each scaling only (CI smoke test, ~1.5 min)",
    )
    ap.add_argument(
        "--out",
        default=os.environ.get("MAGLEV_BENCH_OUT", str(REPO / "bench")),
        help="output directory (default bench/, or $MAGLEV_BENCH_OUT)",
    )
    ap.add_argument("--_child", nargs=2, help=argparse.SUPPRESS)
    ap.add_argument("--_echo", help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a._echo:
        return echo_main(a._echo)
    if a._child:
        return child_main(*a._child)
    res = run_bench(a.quick, Path(a.out))
    print(
        f"[bench] wrote {Path(a.out) / 'results.json'} and README.md in "
        f"{res['bench_wall_s']:.0f} s"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
