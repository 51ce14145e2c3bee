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
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import yaml

from maglev_sim import bringup, msgs, topics as T
from maglev_sim.runtime import TOPIC_DIAGNOSTICS, h_ns_of
from maglev_sim.scenario import Scenario

#: executable -> module run with ``python -m`` (the console scripts call the same main())
NODE_EXECUTABLES = {
    "sim_clock": "maglev_sim.sim_clock_node",
    "guideway_node": "maglev_guideway.guideway_node",
    "vehicle_node": "maglev_vehicle.vehicle_node",
    "controller_node": "maglev_control.controller_node",
}
#: executable -> ROS package (``ros2 run <pkg> <exe>``, ``install/<pkg>/lib/<pkg>/<exe>``)
NODE_PACKAGES = {
    "sim_clock": "maglev_sim",
    "guideway_node": "maglev_guideway",
    "vehicle_node": "maglev_vehicle",
    "controller_node": "maglev_control",
}


@dataclass
class LaunchResult:
    """Outcome of a bus run.  ``status``: completed | unstable | failed | interrupted."""

    status: str
    error: str | None
    completed_steps: int
    n_steps: int
    h_s: float
    wall_time_s: float
    mcap: Path
    unstable_cause: str | None = None
    processes: dict | None = None
    counters: dict = field(default_factory=dict)
    clock: dict = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return self.status == "completed"


def step_topics(n_groups: int) -> list[tuple[str, str]]:
    """Topics that carry exactly one message per step (what the recorder checks step by step)."""
    out = [(s.name, s.msg_type) for s in T.TOPIC_TABLE]
    out += [(T.t_voltage(g), msgs.JOINT_STATE) for g in range(n_groups)]
    return out


def recorded_topics(n_groups: int) -> list[tuple[str, str]]:
    """Everything a run records: the per-step topics, /diagnostics and /clock."""
    return step_topics(n_groups) + [(TOPIC_DIAGNOSTICS, msgs.DIAGNOSTIC_ARRAY), ("/clock", msgs.CLOCK)]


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
    """``out/scenario.yaml``: the resolved scenario every node process reads."""
    p = out / "scenario.yaml"
    p.write_text(yaml.safe_dump({"scenario": {k: v for k, v in sc.to_dict().items() if k != "source"}},
                                sort_keys=True))
    return p


def open_recorder(bus, sc: Scenario, path: Path, n_groups: int, h_ns: int, overwrite: bool = False):
    """A :class:`~maglev_sim.sim_clock.LockstepRecorder` writing ``path`` (scenario as metadata)."""
    from maglev_sim.recording.mcap_writer import McapRunWriter
    from maglev_sim.sim_clock import LockstepRecorder

    meta = {k: v for k, v in sc.to_dict().items() if k != "source"}
    # zstd chunks: ~5x smaller files at no measured cost; rosbag2's MCAP reader decompresses them
    writer = McapRunWriter(path, metadata=meta, overwrite=overwrite, compression="zstd")
    try:
        return LockstepRecorder(bus, writer, step_topics(n_groups), [(TOPIC_DIAGNOSTICS, msgs.DIAGNOSTIC_ARRAY)],
                                h_ns)
    except Exception:
        writer.close()
        raise


def run_single_nodes(sc: Scenario, out: Path, overwrite: bool = False, stall_timeout_s: float = 5.0,
                     interrupted: Callable[[], str | None] | None = None) -> LaunchResult:
    """All nodes, the clock and the recorder on one in-process bus."""
    from maglev_control.controller_node import ControllerNode
    from maglev_guideway.guideway_node import GuidewayNode
    from maglev_sim.bus.inproc import InprocBus
    from maglev_sim.sim_clock import SimClock
    from maglev_vehicle.vehicle_node import VehicleNode

    sc, h, n_steps, n_groups = resolve(sc)
    h_ns = h_ns_of(h)
    bus = InprocBus()
    rec = open_recorder(bus, sc, out / "run.mcap", n_groups, h_ns, overwrite)
    try:
        nodes = [GuidewayNode(bus, sc, h, n_steps), VehicleNode(bus, sc, h, n_steps)]
        nodes += [ControllerNode(bus, sc, h, n_steps, g) for g in range(n_groups)]

        def pump() -> None:
            # deterministic round robin: the in-process bus delivers in publication order
            for nd in nodes:
                nd.ls.poll(0.0)

        clock = SimClock(bus, h_ns, n_steps, [nd.ls.name for nd in nodes], pump=pump, recorder=rec,
                         stall_timeout_s=stall_timeout_s, interrupted=interrupted, drain_s=0.5)
        res = clock.run()
        result = res.as_dict()
        result["recording_problems"] = rec.finish(res.completed_steps - 1, res.as_dict())
    finally:
        rec.close()
    counters = {nd.ls.name: nd.ls.counters.as_values() for nd in nodes}
    return LaunchResult(res.status, res.error, res.completed_steps, n_steps, h, res.wall_time_s, out / "run.mcap",
                        res.unstable_cause, None, counters, result)


def _node_cmd(module: str, scenario_file: Path, router: str, domain_id: int | None, extra=(),
              python: str = sys.executable) -> list[str]:
    cmd = [python, "-m", module, "--scenario", str(scenario_file), "--zenoh-router", router]
    if domain_id is not None:
        cmd += ["--domain-id", str(domain_id)]
    return cmd + list(extra)


def node_commands(scen: Path, router: str, domain_id: int | None, n_groups: int) -> dict[str, list[str]]:
    """The command line of every node process (without the clock)."""
    from maglev_control.controller_node import node_name

    cmds = {"guideway_node": _node_cmd(NODE_EXECUTABLES["guideway_node"], scen, router, domain_id),
            "vehicle_node": _node_cmd(NODE_EXECUTABLES["vehicle_node"], scen, router, domain_id)}
    for g in range(n_groups):
        cmds[node_name(g)] = _node_cmd(NODE_EXECUTABLES["controller_node"], scen, router, domain_id,
                                       ["--group", str(g)])
    return cmds


def _log_tail(path: Path, n: int = 600) -> str:
    try:
        return path.read_text(errors="replace")[-n:].strip()
    except OSError:
        return ""


def _read_counters(log: Path) -> dict | None:
    """The JSON counters line a node prints at exit (see node_main.run_node)."""
    try:
        lines = log.read_text(errors="replace").splitlines()
    except OSError:
        return None
    for line in reversed(lines):
        if line.startswith('{"node"'):
            try:
                return json.loads(line)["counters"]
            except (ValueError, KeyError):
                return None
    return None


def run_processes(sc: Scenario, out: Path, router: str = "tcp/127.0.0.1:7447", domain_id: int | None = None,
                  overwrite: bool = False, stall_timeout_s: float = 5.0, discovery_timeout_s: float = 60.0,
                  log_dir: Path | None = None, external: tuple[str, ...] = (),
                  interrupted: Callable[[], str | None] | None = None,
                  on_started: Callable[[dict], None] | None = None, zenoh_express: bool = False,
                  zenoh_config: str | None = None) -> LaunchResult:
    """Every node as its own OS process over Zenoh; the sim clock (with the recorder) first.

    ``external``: node names not started here (the user starts them by hand, e.g. with
    ``scripts/start_node.sh``; the clock waits ``discovery_timeout_s`` for them).
    ``on_started(pids)`` is called once every process is started ({name: pid}).
    ``zenoh_express``: send each sample at once instead of letting Zenoh batch them.
    """
    from maglev_sim.bus.router import is_listening, parse_tcp_endpoint

    parse_tcp_endpoint(router)
    sc, h, n_steps, n_groups = resolve(sc)
    known = set(expected_nodes(n_groups))
    bad = sorted(set(external) - known)
    if bad:
        raise ValueError(f"--external {', '.join(bad)}: not a node of this run; allowed: {sorted(known)}")
    scen = write_scenario(sc, out)
    log_dir = log_dir or out / "logs"
    log_dir.mkdir(parents=True, exist_ok=True)
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    procs: dict[str, subprocess.Popen] = {}
    logs = {}

    def start(name: str, cmd: list[str]) -> None:
        if zenoh_express:
            cmd = cmd + ["--zenoh-express"]
        if zenoh_config is not None:
            cmd = cmd + ["--zenoh-config", str(zenoh_config)]
        logs[name] = open(log_dir / f"{name}.log", "wb")
        # own session: a terminal's Ctrl-C reaches only us, and we stop the run in order
        procs[name] = subprocess.Popen(cmd, stdout=logs[name], stderr=subprocess.STDOUT, env=env,
                                       start_new_session=True)

    result_file = out / "clock_result.json"
    clock_extra = ["--record", str(out / "run.mcap"), "--stall-timeout-s", str(stall_timeout_s),
                   "--discovery-timeout-s", str(discovery_timeout_s), "--result", str(result_file)]
    if overwrite:
        clock_extra.append("--overwrite")
        result_file.unlink(missing_ok=True)
    t0 = time.perf_counter()
    launcher_error = None
    interrupted_by = None
    clock = None
    try:
        start("sim_clock", _node_cmd(NODE_EXECUTABLES["sim_clock"], scen, router, domain_id, clock_extra))
        clock = procs["sim_clock"]
        # nodes connect to the clock's router: start them once it listens (they would retry anyway)
        deadline = time.monotonic() + 60.0
        while not is_listening(router, 0.2) and clock.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)
        if clock.poll() is None:
            for name, cmd in node_commands(scen, router, domain_id, n_groups).items():
                if name not in external:
                    start(name, cmd)
            if on_started is not None:
                on_started({n: p.pid for n, p in procs.items()})
        dead_since: dict[str, float] = {}
        signalled = False
        while clock.poll() is None:
            sig = interrupted() if interrupted is not None else None
            if sig and not signalled:
                interrupted_by = sig
                clock.send_signal(signal.SIGTERM)
                signalled = True
            for name, p in procs.items():
                if name != "sim_clock" and p.poll() is not None and p.returncode != 0 and name not in dead_since:
                    dead_since[name] = time.monotonic()
            # a node that died before the clock saw it (e.g. during discovery): stop the clock
            if dead_since and not signalled and time.monotonic() - min(dead_since.values()) > 2.0:
                name = min(dead_since, key=dead_since.get)
                launcher_error = (f"node {name} exited with code {procs[name].returncode} before the run ended: "
                                  f"{_log_tail(log_dir / f'{name}.log')}")
                clock.send_signal(signal.SIGTERM)
                signalled = True
            time.sleep(0.05)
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
    res = json.loads(result_file.read_text()) if result_file.exists() else {}
    status = res.get("status", "failed")
    err = res.get("error")
    if launcher_error is not None and status != "failed":
        # the clock only saw our SIGTERM; when it failed by itself its error names the root cause
        status, err = "failed", launcher_error
    elif interrupted_by is not None:
        # the launcher forwarded the user's signal to the clock as SIGTERM: name the user's one
        err = err.replace("interrupted by SIGTERM", f"interrupted by {interrupted_by}", 1) if err else None
        status, err = "interrupted", err or f"interrupted by {interrupted_by}"
    rc = clock.returncode if clock is not None else None
    if not res and err is None:
        err = f"sim_clock exited with code {rc}: {_log_tail(log_dir / 'sim_clock.log', 2000)}"
    counters = {n: c for n in procs if n != "sim_clock" and (c := _read_counters(log_dir / f"{n}.log"))}
    return LaunchResult(status, err, int(res.get("completed_steps", 0)), n_steps, h,
                        float(res.get("wall_time_s", wall)), out / "run.mcap", res.get("unstable_cause"),
                        {n: p.returncode for n, p in procs.items()}, counters, res)
