"""Faults injected into distributed runs.

Already covered in tests/runtime/test_runtime_failures.py (not repeated here): SIGKILL of
controller_node_1 (stops < 5 s naming it, MCAP prefix intact), SIGTERM to `maglev run
--mode processes`, SIGINT to `--mode single`, a node started by hand joining.  Here: SIGKILL of
every other node kind (guideway_node, vehicle_node, the sim_clock with the recorder), a crash
(SIGABRT) of a controller, an exception inside a node (single mode), a node missing at start,
two runs at once, two nodes claiming one role, a sweep surviving a failing run.
SIGINT to `--mode processes` is in test_reliability_security.py (with the socket check).
"""

from __future__ import annotations

import importlib.util
import json
import os
import signal
import time

import pytest
import reliability_helpers as H

from maglev_runtime.bus.router import open_router

FAULTS: list[str] = []


def _node_pid(p, needle: str) -> int:
    pids = [pid for pid, cmd in H.children(p.pid).items() if needle in cmd]
    assert len(pids) == 1, (needle, H.children(p.pid))
    return pids[0]


@pytest.mark.parametrize(
    "victim,needle,sig",
    [
        ("guideway_node", "maglev_nodes.guideway_node", signal.SIGKILL),
        ("vehicle_node", "maglev_nodes.vehicle_node", signal.SIGKILL),
        ("controller_node_0", "--group 0", signal.SIGABRT),  # a crash: the process aborts
    ],
)
def test_node_killed_mid_run_stops_the_run_naming_it(tmp_path, victim, needle, sig):
    cfg = H.write_scenario(tmp_path / "long.yaml", **H.LONG)
    out = tmp_path / "run"
    p = H.start(H.maglev_cmd(cfg, out, "processes", "--zenoh-router", H.endpoint()))
    try:
        seen = H.wait_progress(p, out / "run.mcap")
        kids = H.children(p.pid)
        pid = _node_pid(p, needle)
        t_kill = time.time_ns()
        os.kill(pid, sig)
        _, err = p.communicate(timeout=90)
    finally:
        if p.poll() is None:
            p.kill()
    assert p.returncode == 1, err[-3000:]
    res = json.loads((out / "clock_result.json").read_text())
    stop_s = (res["stopped_unix_ns"] - t_kill) / 1e9
    assert res["status"] == "failed" and victim in res["error"] and "step" in res["error"], res[
        "error"
    ]
    assert stop_s < 5.0, f"the clock ended the run {stop_s:.2f} s after the kill"
    k = res["completed_steps"]
    assert k >= seen
    assert H.assert_step_prefix(out / "run.mcap") == k
    summ = json.loads((out / "summary.json").read_text())
    assert summ["status"] == "failed" and summ["stable"] is False and summ["sim_steps"] == k
    # every other node noticed and exited non-zero (a failed run), none is left running
    codes = summ["exit_codes"]
    assert all(c != 0 for n, c in codes.items()), codes
    assert all(not H.pid_alive(q) for q in kids)
    FAULTS.append(f"{signal.Signals(sig).name} {victim}")
    print(
        f"\n{signal.Signals(sig).name} {victim} after >= {seen} steps: run stopped {stop_s:.3f} "
        "s later, "
        f"{k} steps recorded; exit codes {codes}; {res['error'][:160]}"
    )


def test_sim_clock_killed_nodes_exit_nonzero_and_the_mcap_reads_back(tmp_path):
    cfg = H.write_scenario(tmp_path / "long.yaml", **H.LONG)
    out = tmp_path / "run"
    p = H.start(H.maglev_cmd(cfg, out, "processes", "--zenoh-router", H.endpoint()))
    try:
        H.wait_progress(p, out / "run.mcap")
        # the recorder finishes a chunk at least every second: what was recorded 1.5 s before the
        # kill is on disk for sure
        time.sleep(0.2)
        seen = H.recorded_steps(out / "run.mcap")
        time.sleep(1.5)
        kids = H.children(p.pid)
        nodes = {pid: cmd for pid, cmd in kids.items() if "sim_clock_node" not in cmd}
        clock = _node_pid(p, "maglev_nodes.sim_clock_node")
        t_kill = time.monotonic()
        os.kill(clock, signal.SIGKILL)
        # the nodes must notice on their own (the clock and its embedded router are gone)
        H.wait_for(lambda: all(not H.pid_alive(q) for q in nodes), 15.0, "the nodes to exit")
        t_nodes = time.monotonic() - t_kill
        _, err = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            p.kill()
    assert p.returncode == 1, err[-3000:]
    summ = json.loads((out / "summary.json").read_text())
    assert summ["status"] == "failed" and "sim_clock" in summ["error"], summ.get("error")
    codes = summ["exit_codes"]
    assert codes["sim_clock"] == -signal.SIGKILL
    # every node noticed by itself and failed (exit code 1), before the launcher's 5 s grace period
    assert all(c == 1 for n, c in codes.items() if n != "sim_clock"), codes
    assert t_nodes < 5.0
    # the bag's writer process outlives the clock: it writes what it was sent and closes the file
    # (summary, statistics), so the bag is complete and holds a prefix of whole steps
    k = H.assert_step_prefix(out / "run.mcap", complete=True)
    assert k >= seen, f"{k} steps read back, {seen} were recorded 1.5 s before the kill"
    FAULTS.append("SIGKILL sim_clock")
    print(
        f"\nSIGKILL sim_clock: nodes exited {t_nodes:.2f} s later with {codes}; the MCAP, closed "
        f"by its writer process, reads back {k} steps (>= {seen} recorded 1.5 s before the kill)"
    )


def test_exception_inside_a_node_fails_the_run_with_its_traceback(tmp_path, monkeypatch):
    from maglev_app import launch
    from maglev_cosim.roles import GuidewayRole
    from maglev_cosim.scenario import Scenario

    orig = GuidewayRole.advance

    def broken(self, k, inputs):
        if k == 7:
            raise RuntimeError("injected fault")
        return orig(self, k, inputs)

    monkeypatch.setattr(GuidewayRole, "advance", broken)
    sc = Scenario.from_dict({**H.SHORT, "mode": "single"})
    out = tmp_path / "run"
    out.mkdir()
    res = launch.run_single_nodes(sc, out)
    assert res.status == "failed"
    assert "guideway_node" in res.error and "step 7" in res.error and "injected fault" in res.error
    assert res.completed_steps == 7
    assert H.assert_step_prefix(res.mcap) == 7
    FAULTS.append("exception in guideway_node")


def test_missing_node_fails_after_the_discovery_timeout_listing_it(tmp_path):
    cfg = H.write_scenario(tmp_path / "s.yaml", **H.SHORT)
    out = tmp_path / "run"
    t0 = time.monotonic()
    r = H.run(
        H.maglev_cmd(
            cfg,
            out,
            "processes",
            "--zenoh-router",
            H.endpoint(),
            "--external",
            "controller_node_1",
            "--external",
            "vehicle_node",
            # long enough for the started nodes to come up on a busy machine (two test workers,
            # six processes importing numba at once: 3 s once was not)
            "--discovery-timeout-s",
            "12",
        ),
        timeout=120,
    )
    wall = time.monotonic() - t0
    assert r.returncode == 1, r.stderr[-3000:]
    summ = json.loads((out / "summary.json").read_text())
    err = summ["error"]
    assert summ["status"] == "failed" and "discovery timeout after 12 s" in err, err
    assert (
        "controller_node_1" in err
        and "vehicle_node" in err
        and "guideway_node" not in err.split("missing")[1]
    )
    assert "Traceback" not in r.stderr
    FAULTS.append("missing nodes at start")
    print(f"\nmissing nodes: failed after {wall:.1f} s wall: {err}")


@pytest.mark.parametrize("isolation", ["domain", "router"])
def test_two_runs_at_once_do_not_see_each_other(tmp_path, isolation):
    cfg = H.write_scenario(tmp_path / "s.yaml", speed_kmh=100.0, duration_s=0.1, guideway="rigid")
    router = None
    if isolation == "domain":  # one router, two ROS domains
        ep = H.endpoint()
        router = open_router(ep)
        args = [
            ("--zenoh-router", ep, "--domain-id", "11"),
            ("--zenoh-router", ep, "--domain-id", "12"),
        ]
    else:  # two routers, the same domain
        args = [
            ("--zenoh-router", H.endpoint(), "--domain-id", "0"),
            ("--zenoh-router", H.endpoint(), "--domain-id", "0"),
        ]
    try:
        procs = [
            H.start(H.maglev_cmd(cfg, tmp_path / f"run{i}", "processes", *a))
            for i, a in enumerate(args)
        ]
        results = [p.communicate(timeout=150) for p in procs]
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
        if router is not None:
            router.close()
    for i, (p, (_o, err)) in enumerate(zip(procs, results)):
        assert p.returncode == 0, err[-3000:]
        summ = json.loads((tmp_path / f"run{i}" / "summary.json").read_text())
        # a message of the other run would be a second message for a step: a contract violation
        assert summ["status"] == "completed" and summ["sim_steps"] == 100
        assert H.assert_step_prefix(tmp_path / f"run{i}" / "run.mcap") == 100
    FAULTS.append(f"two concurrent runs ({isolation})")


@pytest.mark.parametrize(
    "role,cmd",
    [
        ("guideway_node", ["guideway_node"]),
        ("controller_node_0", ["controller_node", "--group", "0"]),
    ],
)
def test_two_nodes_claiming_one_role_are_rejected(tmp_path, role, cmd):
    cfg = H.write_scenario(tmp_path / "s.yaml", speed_kmh=100.0, duration_s=2.0, guideway="rigid")
    out = tmp_path / "run"
    ep = H.endpoint()
    p = H.start(
        H.maglev_cmd(
            cfg,
            out,
            "processes",
            "--zenoh-router",
            ep,
            "--external",
            role,
            "--discovery-timeout-s",
            "60",
        )
    )
    extra = []
    try:
        H.wait_for(lambda: (out / "scenario.yaml").exists(), 60, "the run's scenario file")
        exe = [
            H.sys.executable,
            "-m",
            {
                "guideway_node": "maglev_nodes.guideway_node",
                "controller_node": "maglev_nodes.controller_node",
            }[cmd[0]],
        ]
        for _ in range(2):
            extra.append(
                H.start(
                    exe
                    + cmd[1:]
                    + ["--scenario", str(out / "scenario.yaml"), "--zenoh-router", ep]
                )
            )
        _, err = p.communicate(timeout=120)
        extra_rc = [q.wait(timeout=30) for q in extra]
    finally:
        for q in [p, *extra]:
            if q.poll() is None:
                q.kill()
    assert p.returncode == 1, err[-3000:]
    summ = json.loads((out / "summary.json").read_text())
    assert summ["status"] == "failed" and f"role {role} is claimed by 2 nodes" in summ["error"], (
        summ["error"]
    )
    assert all(rc != 0 for rc in extra_rc), extra_rc
    FAULTS.append(f"duplicate {role}")
    print(f"\nduplicate {role}: {summ['error']}; the two hand-started nodes exited {extra_rc}")


def test_a_sweep_survives_a_failing_run(tmp_path):
    """One run of a sweep is SIGKILLed mid-run, one has a bad parameter file: both are recorded
    as failed (failure.json, row with the error) and the sweep runs the rest to completion.
    """
    if (
        importlib.util.find_spec("maglev_app.studies") is None
        or importlib.util.find_spec("maglev_app.studies.sweep") is None
    ):
        pytest.skip(
            "maglev_app.studies.sweep does not exist yet (the studies helper implements the sweep)"
        )
    import threading

    from maglev_app.studies.sweep import RunSpec, run_sweep

    base = {"guideway": "rigid", "speed_kmh": 100.0}
    specs = [
        RunSpec("killed", 100.0, 1.0, {**base, "duration_s": 600.0}),
        RunSpec(
            "bad_input",
            100.0,
            1.0,
            {**base, "duration_s": 0.02, "controller_params": str(tmp_path / "missing.yaml")},
        ),
        RunSpec("good", 100.0, 1.0, {**base, "duration_s": 0.02}),
    ]
    timers = []

    def progress(msg: str) -> None:
        if msg.startswith("[start] killed") and " pid " in msg:
            pid = int(msg.rsplit(" pid ", 1)[1].split()[0])
            timers.append(threading.Timer(2.0, os.kill, (pid, signal.SIGKILL)))
            timers[-1].start()

    res = run_sweep(
        specs, tmp_path / "sweep", jobs=1, mode="direct", progress=progress, poll_s=0.1
    )
    rows = {r["name"]: r for r in res.rows}
    assert rows["killed"]["status"] == "failed" and "-9" in rows["killed"]["error"], rows["killed"]
    assert rows["bad_input"]["status"] == "failed" and "missing.yaml" in rows["bad_input"]["error"]
    assert rows["good"]["status"] == "completed" and rows["good"]["stable"] is True
    for name in ("killed", "bad_input"):
        fail = json.loads((tmp_path / "sweep" / name / "failure.json").read_text())
        assert fail["status"] == "failed"
    FAULTS.extend(["sweep: SIGKILL of one run", "sweep: bad input of one run"])
    print(f"\nsweep: {[(r['name'], r['status'], (r.get('error') or '')[:80]) for r in res.rows]}")


def test_the_bag_writer_killed_fails_the_run_by_name(tmp_path):
    """SIGKILL of the child process that writes the bag (``--mode single``): the run fails with
    the recorder named as the cause (exit 1, no traceback), and the bag reads back what it wrote.
    """
    cfg = H.write_scenario(tmp_path / "long.yaml", **H.LONG)
    out = tmp_path / "run"
    p = H.start(H.maglev_cmd(cfg, out, "single"))
    try:
        H.wait_progress(p, out / "run.mcap")
        writers = [c for c, cmd in H.children(p.pid).items() if "maglev" in cmd]
        assert len(writers) == 1, H.children(p.pid)
        os.kill(writers[0], signal.SIGKILL)
        _, err = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            p.kill()
    assert p.returncode == 1, err[-3000:]
    assert "Traceback" not in err, err[-3000:]
    summ = json.loads((out / "summary.json").read_text())
    assert summ["status"] == "failed", summ
    assert summ["error"].startswith("recording failed: MCAP writer process for"), summ["error"]
    assert "killed by SIGKILL" in summ["error"]
    assert H.recorded_steps(out / "run.mcap") >= 30
    FAULTS.append("SIGKILL of the bag's writer process")


def test_report_faults():
    print(f"\nfaults injected and survived in this file: {len(FAULTS)}: {FAULTS}")


def test_a_sweep_worker_stopped_mid_run_is_not_reused(tmp_path):
    """SIGTERM to the worker running a sweep's run: that run stops in order (exit 130, recorded
    as failed, its bag readable) and its worker ends; the next runs go to a fresh worker and
    complete.
    """
    import threading

    from maglev_app.studies.sweep import RunSpec, run_sweep
    from maglev_runtime.recording.reader import read_run

    base = {"guideway": "rigid", "speed_kmh": 100.0}
    specs = [
        RunSpec("stopped", 100.0, 1.0, {**base, "duration_s": 600.0}),
        RunSpec("next", 100.0, 1.0, {**base, "duration_s": 0.02}),
        RunSpec("last", 100.0, 1.0, {**base, "duration_s": 0.02}),
    ]
    pids, timers = [], []
    bag = tmp_path / "sweep" / "stopped" / "run.mcap"

    def stop_mid_run(pid: int) -> None:
        # mid-run = after the bag's first 1 MiB chunk is on disk, however slow the warm-up is
        deadline = time.monotonic() + 120.0
        while time.monotonic() < deadline and (not bag.exists() or bag.stat().st_size < 1 << 20):
            time.sleep(0.05)
        os.kill(pid, signal.SIGTERM)

    def progress(msg: str) -> None:
        if msg.startswith("[start]") and " pid " in msg:
            pid = int(msg.rsplit(" pid ", 1)[1].split()[0])
            pids.append(pid)
            if msg.startswith("[start] stopped"):
                timers.append(threading.Thread(target=stop_mid_run, args=(pid,), daemon=True))
                timers[-1].start()

    res = run_sweep(
        specs, tmp_path / "sweep", jobs=1, mode="single", progress=progress, poll_s=0.1
    )
    rows = {r["name"]: r for r in res.rows}
    assert rows["stopped"]["status"] == "failed" and "130" in rows["stopped"]["error"]
    assert rows["next"]["status"] == "completed" and rows["last"]["status"] == "completed"
    assert pids[1] != pids[0] and pids[2] == pids[1]  # a fresh worker, then reused
    run = read_run(tmp_path / "sweep" / "stopped" / "run.mcap")
    assert run.complete and len(run["/vehicle/air_gap_gmu"]) > 10
    FAULTS.append("sweep: SIGTERM of a worker mid-run")
