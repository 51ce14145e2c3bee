"""Bring-up of a run over the bus: every node in one process (``single``) or one OS process
per node (``processes``), the sim clock, and the recorder.  Both modes run the same node
classes on the same messages and give bit-identical recorded data.
"""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import yaml

from maglev_sim import bringup, msgs, topics as T
from maglev_sim.runtime import h_ns_of
from maglev_sim.scenario import Scenario

NODE_EXECUTABLES = {
    "sim_clock": "maglev_sim.sim_clock_node",
    "guideway_node": "maglev_guideway.guideway_node",
    "vehicle_node": "maglev_vehicle.vehicle_node",
    "controller_node": "maglev_control.controller_node",
}


@dataclass
class LaunchResult:
    ok: bool
    error: str | None
    completed_steps: int
    n_steps: int
    h_s: float
    wall_time_s: float
    mcap: Path
    processes: dict | None = None


def recorded_topics(n_groups: int) -> list[tuple[str, str]]:
    out = [(s.name, s.msg_type) for s in T.TOPIC_TABLE]
    out += [(T.t_voltage(g), msgs.JOINT_STATE) for g in range(n_groups)]
    out += [("/clock", msgs.CLOCK)]
    return out


def expected_nodes(n_groups: int) -> list[str]:
    from maglev_control.controller_node import node_name

    return ["guideway_node", "vehicle_node"] + [node_name(g) for g in range(n_groups)]


def resolve(sc: Scenario) -> tuple[Scenario, float, int, int]:
    """Fill in the step size; return (scenario, h_s, n_steps, n_groups)."""
    mpc_params = bringup.build_controller_params(sc)
    h = bringup.step_size(sc, mpc_params)
    if sc.step_s is None:
        sc = sc.replace(step_s=h)
    mech, _ = bringup.build_vehicle(sc)
    n_groups = len(bringup.build_groups(sc, mech))
    return sc, h, int(round(sc.duration_s / h)), n_groups


def write_scenario(sc: Scenario, out: Path) -> Path:
    p = out / "scenario.yaml"
    p.write_text(yaml.safe_dump({"scenario": {k: v for k, v in sc.to_dict().items() if k != "source"}},
                                sort_keys=True))
    return p


def _open_writer(sc: Scenario, out: Path, overwrite: bool):
    from maglev_sim.recording.mcap_writer import McapRunWriter

    return McapRunWriter(out / "run.mcap", metadata=sc.to_dict(), overwrite=overwrite)


def run_single_nodes(sc: Scenario, out: Path, overwrite: bool = False) -> LaunchResult:
    """All nodes, the clock and the recorder on one in-process bus."""
    from maglev_control.controller_node import ControllerNode
    from maglev_guideway.guideway_node import GuidewayNode
    from maglev_sim.bus.inproc import InprocBus
    from maglev_sim.recording.recorder import Recorder
    from maglev_sim.sim_clock import SimClock
    from maglev_vehicle.vehicle_node import VehicleNode

    sc, h, n_steps, n_groups = resolve(sc)
    bus = InprocBus()
    writer = _open_writer(sc, out, overwrite)
    rec = Recorder(bus, writer, topics=recorded_topics(n_groups))
    try:
        nodes = [GuidewayNode(bus, sc, h, n_steps), VehicleNode(bus, sc, h, n_steps)]
        nodes += [ControllerNode(bus, sc, h, n_steps, g) for g in range(n_groups)]
        from maglev_sim.sim_clock import RunFailed

        def pump() -> None:
            bus.spin_once(0.0)
            for nd in nodes:
                nd.ls.poll(0.0)
                if nd.ls.error:
                    raise RunFailed(f"node {nd.ls.name} failed at step {nd.ls.k}: {nd.ls.error}")

        clock = SimClock(bus, h_ns_of(h), n_steps, [nd.ls.name for nd in nodes], pump=pump,
                         stall_timeout_s=5.0)
        res = clock.run()
        bus.spin_once(0.0)
    finally:
        rec.close()
    return LaunchResult(res.error is None, res.error, res.completed_steps, n_steps, h, res.wall_time_s,
                        out / "run.mcap")


def _node_cmd(module: str, scenario_file: Path, router: str, domain_id: int | None, extra=()) -> list[str]:
    cmd = [sys.executable, "-m", module, "--scenario", str(scenario_file), "--zenoh-router", router]
    if domain_id is not None:
        cmd += ["--domain-id", str(domain_id)]
    return cmd + list(extra)


def run_processes(sc: Scenario, out: Path, router: str = "tcp/127.0.0.1:7447", domain_id: int | None = None,
                  overwrite: bool = False, stall_timeout_s: float = 5.0, discovery_timeout_s: float = 60.0,
                  log_dir: Path | None = None) -> LaunchResult:
    """Every node as its own OS process over Zenoh; the sim clock (with the recorder) first."""
    from maglev_control.controller_node import node_name

    sc, h, n_steps, n_groups = resolve(sc)
    scen = write_scenario(sc, out)
    log_dir = log_dir or out / "logs"
    log_dir.mkdir(parents=True, exist_ok=True)
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    procs: dict[str, subprocess.Popen] = {}
    logs = {}

    def start(name: str, cmd: list[str]) -> None:
        logs[name] = open(log_dir / f"{name}.log", "wb")
        procs[name] = subprocess.Popen(cmd, stdout=logs[name], stderr=subprocess.STDOUT, env=env,
                                       start_new_session=True)

    clock_extra = ["--record", str(out / "run.mcap"), "--stall-timeout-s", str(stall_timeout_s),
                   "--discovery-timeout-s", str(discovery_timeout_s), "--result", str(out / "clock_result.json")]
    if overwrite:
        clock_extra.append("--overwrite")
    t0 = time.perf_counter()
    interrupted = None
    try:
        start("sim_clock", _node_cmd(NODE_EXECUTABLES["sim_clock"], scen, router, domain_id, clock_extra))
        start("guideway_node", _node_cmd(NODE_EXECUTABLES["guideway_node"], scen, router, domain_id))
        start("vehicle_node", _node_cmd(NODE_EXECUTABLES["vehicle_node"], scen, router, domain_id))
        for g in range(n_groups):
            start(node_name(g), _node_cmd(NODE_EXECUTABLES["controller_node"], scen, router, domain_id,
                                          ["--group", str(g)]))
        try:
            rc = procs["sim_clock"].wait()
        except KeyboardInterrupt:
            interrupted = "interrupted (SIGINT)"
            procs["sim_clock"].send_signal(signal.SIGINT)
            rc = procs["sim_clock"].wait(timeout=30)
        # the clock has told everyone to stop; give them a moment, then make sure
        deadline = time.monotonic() + 5.0
        for name, p in procs.items():
            try:
                p.wait(timeout=max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
    finally:
        for p in procs.values():
            if p.poll() is None:
                p.kill()
                p.wait()
        for f in logs.values():
            f.close()
    wall = time.perf_counter() - t0
    result_file = out / "clock_result.json"
    res = json.loads(result_file.read_text()) if result_file.exists() else {}
    err = res.get("error") or interrupted
    if rc != 0 and err is None:
        tail = (log_dir / "sim_clock.log").read_text(errors="replace")[-2000:]
        err = f"sim_clock exited with code {rc}: {tail.strip()}"
    return LaunchResult(err is None, err, int(res.get("completed_steps", 0)), n_steps, h,
                        float(res.get("wall_time_s", wall)), out / "run.mcap",
                        {n: p.returncode for n, p in procs.items()})
