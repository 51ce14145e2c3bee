"""Abrupt ends of a distributed run: a node SIGKILLed mid-run, SIGTERM/SIGINT to `maglev run`,
and a node started by hand (scripts/start_node.sh) joining a run.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import time

import numpy as np
import pytest
from proc_util import recorded_steps, wait_progress
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore
from runtime_util import REPO, children, maglev_cmd, pid_alive, wait_for, write_scenario

from maglev_interfaces import topics as T
from maglev_nodes.sim_clock_node import step_topics
from maglev_runtime.recording.reader import read_run

LONG = {"speed_kmh": 100.0, "duration_s": 60.0, "guideway": "rigid"}
H_NS = 1_000_000


def _start(tmp_path, mode, *extra):
    cfg = write_scenario(tmp_path / "long.yaml", **LONG)
    out = tmp_path / "run"
    p = subprocess.Popen(
        maglev_cmd(cfg, out, mode, *extra),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=REPO,
        env=dict(os.environ, PYTHONUNBUFFERED="1"),
    )
    return p, out


def _assert_prefix(path, k):
    """Every per-step topic holds exactly the steps 0..k-1 in order; rosbags reads the file."""
    run = read_run(path)
    assert run.complete, "the MCAP was not closed properly"
    for topic, _ in step_topics(3) + [("/clock", None)]:
        np.testing.assert_array_equal(run[topic].times, np.arange(k) * H_NS, err_msg=topic)
    with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as rd:
        n = sum(1 for c, _t, _r in rd.messages() if c.topic == T.T_GAP_GMU)
    assert n == k
    return run


def _controller_pid(p: subprocess.Popen, group: int) -> int:
    """The pid of the run's ``controller_node --group <group>`` process (a child of ``p``)."""
    ctl = [
        pid
        for pid, cmd in children(p.pid).items()
        if "controller_node" in cmd and f"--group {group}" in cmd
    ]
    assert len(ctl) == 1, children(p.pid)
    return ctl[0]


def test_sigkill_of_a_controller_stops_the_run_naming_it(tmp_path, router_endpoint):
    p, out = _start(tmp_path, "processes", "--zenoh-router", router_endpoint)
    try:
        wait_progress(p, out / "run.mcap", timeout_s=60.0)
        ctl = _controller_pid(p, 1)
        seen = recorded_steps(out / "run.mcap")
        t_kill = time.time_ns()
        os.kill(ctl, signal.SIGKILL)
        _, err = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            p.kill()
    assert p.returncode == 1, err[-3000:]
    res = json.loads((out / "clock_result.json").read_text())
    stop_s = (res["stopped_unix_ns"] - t_kill) / 1e9
    assert (
        res["status"] == "failed"
        and "controller_node_1" in res["error"]
        and "step" in res["error"]
    )
    assert stop_s < 5.0, f"the clock ended the run {stop_s:.2f} s after the kill"
    k = res["completed_steps"]
    assert k >= seen
    _assert_prefix(out / "run.mcap", k)
    summ = json.loads((out / "summary.json").read_text())
    assert summ["status"] == "failed" and summ["stable"] is False and summ["sim_steps"] == k
    assert "controller_node_1" in summ["error"]
    print(
        f"\nkilled controller_node_1 after >= {seen} recorded steps; the clock stopped "
        f"{stop_s:.3f} s later "
        f"after {k} completed steps: {res['error']}"
    )


def test_a_hung_controller_is_named_by_the_input_its_relay_waited_for(tmp_path, router_endpoint):
    """A controller that stops (SIGSTOP) mid-run: the vehicle cannot finish the step, so the
    stall names it and every controller it relays; the run's error then adds what the nodes of
    the stalled step waited for, which names the hung controller's voltage topic.
    """
    p, out = _start(tmp_path, "processes", "--zenoh-router", router_endpoint,
                    "--stall-timeout-s", "2")  # fmt: skip
    ctl = []
    try:
        wait_progress(p, out / "run.mcap", timeout_s=60.0)
        ctl = [_controller_pid(p, 1)]
        os.kill(ctl[0], signal.SIGSTOP)
        _, err = p.communicate(timeout=60)
    finally:
        for pid in ctl:
            if pid_alive(pid):
                os.kill(pid, signal.SIGCONT)  # let it take the launcher's SIGTERM, or exit
        if p.poll() is None:
            p.kill()
    assert p.returncode == 1, err[-3000:]
    summ = json.loads((out / "summary.json").read_text())
    assert summ["status"] == "failed" and "stalled at step" in summ["error"], summ["error"]
    k = int(summ["error"].split("stalled at step ")[1].split()[0])
    assert summ["error"].endswith(
        f"; vehicle_node waited for /control/group1/voltage at step {k}"
    ), summ["error"]
    # summary.json says it per node too
    assert summ["nodes"]["vehicle_node"]["waiting_for"] == {
        "step": k,
        "topics": ["/control/group1/voltage"],
    }, summ["nodes"]["vehicle_node"]


@pytest.mark.parametrize("mode,sig", [("processes", signal.SIGTERM), ("single", signal.SIGINT)])
def test_signal_to_maglev_run_stops_everything_and_closes_the_mcap(
    tmp_path, router_endpoint, mode, sig
):
    extra = ("--zenoh-router", router_endpoint) if mode == "processes" else ()
    p, out = _start(tmp_path, mode, *extra)
    try:
        wait_progress(p, out / "run.mcap", timeout_s=60.0)
        kids = children(p.pid)
        p.send_signal(sig)
        _, err = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            p.kill()
    assert p.returncode == 130, err[-3000:]
    assert all(not pid_alive(pid) for pid in kids), "a node process survived"
    summ = json.loads((out / "summary.json").read_text())
    assert summ["status"] == "interrupted" and summ["stable"] is False
    k = summ["sim_steps"]
    assert k >= 30
    _assert_prefix(out / "run.mcap", k)


def test_node_started_by_hand_joins_the_run(tmp_path, router_endpoint):
    cfg = write_scenario(
        tmp_path / "short.yaml", speed_kmh=100.0, duration_s=0.05, guideway="rigid"
    )
    out = tmp_path / "run"
    env = dict(os.environ, PYTHONUNBUFFERED="1", MAGLEV_NO_ROS2="1")
    p = subprocess.Popen(
        maglev_cmd(
            cfg,
            out,
            "processes",
            "--zenoh-router",
            router_endpoint,
            "--external",
            "controller_node_2",
            "--discovery-timeout-s",
            "60",
        ),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=REPO,
        env=env,
    )
    hand = None
    try:
        wait_for(lambda: (out / "scenario.yaml").exists(), 60, "the run's scenario file")
        hand = subprocess.run(
            [
                str(REPO / "scripts" / "start_node.sh"),
                "controller_node",
                "--group",
                "2",
                "--scenario",
                str(out / "scenario.yaml"),
                "--zenoh-router",
                router_endpoint,
            ],
            capture_output=True,
            text=True,
            timeout=90,
            env=env,
        )
        _, err = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            p.kill()
    assert hand.returncode == 0, hand.stderr[-3000:]
    assert p.returncode == 0, err[-3000:]
    assert "start_node.sh:" in hand.stderr  # it says which executable it ran
    summ = json.loads((out / "summary.json").read_text())
    assert summ["status"] == "completed" and summ["sim_steps"] == 50
    assert "controller_node_2" not in summ["exit_codes"]  # not started by the launcher
    assert summ["controller"]["groups"] == 3
