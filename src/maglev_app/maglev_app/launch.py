"""Bring-up of a run over the bus: every node in one process (``single``) or one OS process per
node (``processes``), the sim clock, and the recorder.  Both modes run the same node classes on
the same messages and give bit-identical recorded data.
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

from maglev_app.fork_start import START_METHODS, ForkedProcess, fork_unsafe, preload
from maglev_app.layout import Layout, parse_layout
from maglev_cosim import bringup
from maglev_cosim.scenario import Scenario
from maglev_nodes.controller_node import ControllerNode
from maglev_nodes.guideway_node import GuidewayNode
from maglev_nodes.record_plan import RECORD_ALL, RecordPlan
from maglev_nodes.sim_clock_node import SimClockNode, open_writer
from maglev_nodes.vehicle_node import VehicleNode
from maglev_runtime.bus.inproc import InprocBus
from maglev_runtime.bus.router import is_listening, parse_tcp_endpoint
from maglev_runtime.bus.zenoh_backend import run_environment
from maglev_runtime.executor import Executor
from maglev_vehicle import comfort

#: executable -> module run with ``python -m`` (the console scripts call the same main())
NODE_EXECUTABLES = {
    "sim_clock": "maglev_nodes.sim_clock_node",
    "guideway_node": "maglev_nodes.guideway_node",
    "vehicle_node": "maglev_nodes.vehicle_node",
    "controller_node": "maglev_nodes.controller_node",
    "node_container": "maglev_nodes.node_container",
}
#: the ROS package of the node executables (``ros2 run maglev_nodes <exe>``)
NODES_PACKAGE = "maglev_nodes"
#: the launcher waits this long [s] for the sim clock's router to listen
CLOCK_START_S = 60.0
#: a node process that exited with an error this long [s] before the clock noticed stops the run
DEAD_NODE_GRACE_S = 2.0
#: after the clock ends, the node processes get this long [s] to exit before they are killed
EXIT_GRACE_S = 5.0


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
    #: processes runs: which nodes shared a process (:meth:`maglev_app.layout.Layout.record`)
    layout: dict | None = None

    @property
    def ok(self) -> bool:
        return self.status == "completed"


def write_scenario(sc: Scenario, out: Path) -> Path:
    """``out/scenario.yaml``: the resolved scenario every node process reads."""
    p = out / "scenario.yaml"
    p.write_text(yaml.safe_dump({"scenario": sc.record()}, sort_keys=True))
    return p


def run_single_nodes(
    sc: Scenario,
    out: Path,
    overwrite: bool = False,
    stall_timeout_s: float = 5.0,
    interrupted: Callable[[], str | None] | None = None,
    record: RecordPlan = RECORD_ALL,
    realtime: bool = False,
    record_process: bool = True,
) -> LaunchResult:
    """All nodes, the clock and the recorder on one in-process bus, driven by one executor;
    ``record``: what the bag holds (default everything); ``realtime``: paced to wall time;
    ``record_process``: the bag is written by a child process (else by this one's thread).
    """
    sc = bringup.resolved(sc)
    models = bringup.build_models(sc)
    shape = models.shape
    bus = InprocBus()
    mcap = out / "run.mcap"
    clock = SimClockNode(
        bus,
        sc,
        shape,
        mcap,
        overwrite,
        stall_timeout_s=stall_timeout_s,
        drain_s=0.5,
        plan=record,
        realtime=realtime,
        writer=open_writer(sc, mcap, shape, overwrite, record, process=record_process),
    )
    try:
        nodes = [GuidewayNode(bus, models), VehicleNode(bus, models)]
        nodes += [ControllerNode(bus, models, g) for g in range(shape.n_groups)]
        # deterministic: the in-process bus delivers in publication order, the nodes work in this
        # order
        # (real time: wait between periods instead of spinning; the order is the same)
        Executor(
            bus,
            [n.ls for n in nodes] + [clock],
            idle_wait_s=clock.idle_wait_s if realtime else 0.0,
            interrupted=interrupted,
            settle_heap=realtime,
        ).spin()
    finally:
        result = clock.finish()
    res = clock.clock.result
    counters = {n.ls.name: n.ls.counters.as_values() for n in nodes}
    return LaunchResult(
        res.status,
        res.error,
        res.completed_steps,
        shape.n_steps,
        shape.h_s,
        res.wall_time_s,
        mcap,
        res.unstable_cause,
        None,
        counters,
        result,
    )


# ------------------------------------------------------------------------ processes
def _node_cmd(
    module: str,
    scenario_file: Path,
    router: str,
    domain_id: int | None,
    extra=(),
    python: str = sys.executable,
) -> list[str]:
    cmd = [python, "-m", module, "--scenario", str(scenario_file), "--zenoh-router", router]
    if domain_id is not None:
        cmd += ["--domain-id", str(domain_id)]
    return cmd + list(extra)


def _single_node_cmd(name: str, scen: Path, router: str, domain_id: int | None) -> list[str]:
    exe = name if not name.startswith("controller_node_") else "controller_node"
    extra = ["--group", name.rsplit("_", 1)[1]] if exe == "controller_node" else []
    return _node_cmd(NODE_EXECUTABLES[exe], scen, router, domain_id, extra)


def node_commands(
    scen: Path,
    router: str,
    domain_id: int | None,
    layout: Layout,
    feeding: list[int] = (),
    relays: dict[int, str] | None = None,
) -> dict[str, list[str]]:
    """The command line of every process of ``layout`` but the clock's: a node's own
    executable, or a ``node_container`` for several nodes; the processes ``feeding`` (their
    indices) feed the recorder, but those in ``relays`` ({index: node}, :meth:`Layout.relays`),
    whose topics that node's process relays in its feed.
    """
    relays = relays or {}
    cmds = {}
    for i, nodes in enumerate(layout.processes[1:], start=1):
        if len(nodes) == 1:
            cmd = _single_node_cmd(nodes[0], scen, router, domain_id)
        else:
            hosted = [a for n in nodes for a in ("--node", n)]
            cmd = _node_cmd(NODE_EXECUTABLES["node_container"], scen, router, domain_id, hosted)
        if i in relays:
            cmd += ["--relayed-by", relays[i]]
        elif i in feeding:
            cmd += ["--record-feed"] + [
                a
                for j, by in sorted(relays.items())
                if by in nodes
                for n in layout.processes[j]
                for a in ("--relay", n)
            ]
        cmds[layout.process_name(i)] = cmd
    return cmds


def _log_tail(path: Path, n: int = 600) -> str:
    try:
        return path.read_text(errors="replace")[-n:].strip()
    except OSError:
        return ""


def _read_counters(log: Path) -> dict[str, dict]:
    """The JSON counters lines the nodes of a process print at exit, by node name (see
    maglev_nodes.node_main.report_exit).
    """
    try:
        lines = log.read_text(errors="replace").splitlines()
    except OSError:
        return {}
    out = {}
    for line in lines:
        if line.startswith('{"node"'):
            try:
                rec = json.loads(line)
                out[rec["node"]] = dict(rec["counters"])
            except (ValueError, KeyError, TypeError):
                continue
            if rec.get("waiting_for"):
                out[rec["node"]]["waiting_for"] = rec["waiting_for"]
    return out


def _stall_detail(err: str | None, step: int | None, counters: dict[str, dict]) -> str | None:
    """A stall's error (the clock's ``stalled_step``: ``step``, else None) with what the nodes
    still waited for at that step at their exit (a relaying node's missing input names the
    relayed node that did not deliver), e.g. ``…; vehicle_node waited for
    /control/group1/voltage at step 812``; nodes a step further wait for that step's inputs,
    which is no news.
    """
    if not err or step is None:
        return err
    told = [
        f"{node} waited for {', '.join(w['topics'])} at step {step}"
        for node, c in sorted(counters.items())
        if isinstance(w := c.get("waiting_for"), dict) and w.get("step") == step
    ]
    return f"{err}; {'; '.join(told)}" if told else err


class _Processes:
    """The OS processes of a run, each logging to ``log_dir/<name>.log``; started as
    ``start_method`` says (:mod:`maglev_app.fork_start`).
    """

    def __init__(self, log_dir: Path, extra: list[str], start_method: str = "exec") -> None:
        self.log_dir, self.extra, self.start_method = log_dir, extra, start_method
        #: why forking was refused (None: it was not, or it was not asked for)
        self.fork_refused: str | None = None
        self.procs: dict[str, subprocess.Popen | ForkedProcess] = {}
        self._logs = {}
        self._env = run_environment(dict(os.environ, PYTHONUNBUFFERED="1"))

    def start(self, name: str, cmd: list[str]) -> subprocess.Popen | ForkedProcess:
        self._logs[name] = log = open(self.log_dir / f"{name}.log", "wb")
        cmd = cmd + self.extra
        if self.start_method == "fork":
            why = fork_unsafe()  # again: a thread may have started since the last process
            if why is None:  # cmd is [python, "-m", module, *args]
                self.procs[name] = ForkedProcess(cmd, cmd[2], cmd[3:], log.fileno(), self._env)
                return self.procs[name]
            self.no_fork(why)
        # own session: a terminal's Ctrl-C reaches only us, and we stop the run in order
        self.procs[name] = subprocess.Popen(
            cmd,
            stdout=log,
            stderr=subprocess.STDOUT,
            env=self._env,
            start_new_session=True,
        )
        return self.procs[name]

    def no_fork(self, why: str) -> None:
        """Start this and every later process by exec: forking is unsafe here (``why``)."""
        print(f"maglev: processes started by exec, not forked: {why}", file=sys.stderr)
        self.start_method, self.fork_refused = "exec", why

    @property
    def started_by(self) -> str:
        """How the processes were started: fork, exec, or mixed (forking became unsafe)."""
        forked = sum(isinstance(p, ForkedProcess) for p in self.procs.values())
        if not self.procs:
            return self.start_method
        return "fork" if forked == len(self.procs) else ("exec" if not forked else "mixed")

    def dead_nodes(self) -> list[str]:
        return [
            n
            for n, p in self.procs.items()
            if n != "sim_clock" and p.poll() is not None and p.returncode != 0
        ]

    def wait_all(self, grace_s: float) -> None:
        deadline = time.monotonic() + grace_s
        for p in self.procs.values():
            try:
                p.wait(timeout=max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()

    def close(self) -> None:
        for p in self.procs.values():
            if p.poll() is None:
                p.kill()
                p.wait()
        for f in self._logs.values():
            f.close()


def _supervise(
    clock: subprocess.Popen, ps: _Processes, interrupted
) -> tuple[str | None, str | None]:
    """Wait for the clock to end; forward a user's signal; stop the clock when a node died before
    it
    noticed.  Returns (launcher error, signal that interrupted the run).
    """
    dead_since: dict[str, float] = {}
    signalled, launcher_error, interrupted_by = False, None, None
    while clock.poll() is None:
        sig = interrupted() if interrupted is not None else None
        if sig and not signalled:
            interrupted_by = sig
            clock.send_signal(signal.SIGTERM)
            signalled = True
        for name in ps.dead_nodes():
            dead_since.setdefault(name, time.monotonic())
        # a node that died before the clock saw it (e.g. during discovery): stop the clock
        if (
            dead_since
            and not signalled
            and time.monotonic() - min(dead_since.values()) > DEAD_NODE_GRACE_S
        ):
            name = min(dead_since, key=dead_since.get)
            launcher_error = (
                f"node {name} exited with code {ps.procs[name].returncode} before the run ended: "
                f"{_log_tail(ps.log_dir / f'{name}.log')}"
            )
            clock.send_signal(signal.SIGTERM)
            signalled = True
        time.sleep(0.05)
    return launcher_error, interrupted_by


def _outcome(
    res: dict, launcher_error: str | None, interrupted_by: str | None, clock_rc, log_dir: Path
):
    """(status, error) of a processes run from the clock's result and what the launcher saw."""
    status, err = res.get("status", "failed"), res.get("error")
    if launcher_error is not None and status != "failed":
        # the clock only saw our SIGTERM; when it failed by itself its error names the root cause
        return "failed", launcher_error
    if interrupted_by is not None:
        # the launcher forwarded the user's signal to the clock as SIGTERM: name the user's one
        err = (
            err.replace("interrupted by SIGTERM", f"interrupted by {interrupted_by}", 1)
            if err
            else None
        )
        return "interrupted", err or f"interrupted by {interrupted_by}"
    if not res and err is None:
        err = (
            f"sim_clock exited with code {clock_rc}: {_log_tail(log_dir / 'sim_clock.log', 2000)}"
        )
    return status, err


def _check_external(external: tuple[str, ...], shape: bringup.RunShape) -> None:
    """Reject ``external`` names that are no node of this run (before anything is started)."""
    bad = sorted(set(external) - set(shape.node_names))
    if bad:
        raise ValueError(
            f"--external {', '.join(bad)}: not a node of this run; allowed: "
            f"{sorted(shape.node_names)}"
        )


def _zenoh_args(zenoh_express: bool, zenoh_config: str | None) -> list[str]:
    """Zenoh options every process of the run gets (the clock's included)."""
    return (["--zenoh-express"] if zenoh_express else []) + (
        ["--zenoh-config", str(zenoh_config)] if zenoh_config is not None else []
    )


def _clock_args(
    out: Path,
    result_file: Path,
    stall_timeout_s: float,
    discovery_timeout_s: float,
    overwrite: bool,
) -> list[str]:
    """The sim clock's own options: recording, timeouts [s], where to write its result."""
    args = [
        "--record",
        str(out / "run.mcap"),
        "--stall-timeout-s",
        str(stall_timeout_s),
        "--discovery-timeout-s",
        str(discovery_timeout_s),
        "--result",
        str(result_file),
    ]
    if overwrite:
        args.append("--overwrite")
    return args


def _wait_for_router(router: str, clock: subprocess.Popen) -> None:
    """Until the clock's router listens, the clock exited, or ``CLOCK_START_S`` passed."""
    deadline = time.monotonic() + CLOCK_START_S
    while not is_listening(router, 0.2) and clock.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)


def _start_nodes(
    ps: _Processes,
    cmds: dict[str, list[str]],
    on_started: Callable[[dict], None] | None,
) -> None:
    """Start every node process (those left to the user are not in ``cmds``), then report all
    pids.
    """
    for name, cmd in cmds.items():
        ps.start(name, cmd)
    if on_started is not None:
        on_started({n: p.pid for n, p in ps.procs.items()})


def _processes_result(
    res: dict,
    status: str,
    err: str | None,
    shape: bringup.RunShape,
    wall_s: float,
    out: Path,
    ps: _Processes,
) -> LaunchResult:
    """The :class:`LaunchResult` of a processes run; ``wall_s`` [s] counts when the clock's
    result has none.
    """
    counters = {
        node: c for n in ps.procs for node, c in _read_counters(ps.log_dir / f"{n}.log").items()
    }
    return LaunchResult(
        status,
        _stall_detail(err, res.get("stalled_step"), counters),
        int(res.get("completed_steps", 0)),
        shape.n_steps,
        shape.h_s,
        float(res.get("wall_time_s", wall_s)),
        out / "run.mcap",
        res.get("unstable_cause"),
        {n: p.returncode for n, p in ps.procs.items()},
        counters,
        res,
    )


def run_processes(
    sc: Scenario,
    out: Path,
    router: str = "tcp/127.0.0.1:7447",
    domain_id: int | None = None,
    overwrite: bool = False,
    stall_timeout_s: float = 5.0,
    discovery_timeout_s: float = 60.0,
    log_dir: Path | None = None,
    external: tuple[str, ...] = (),
    interrupted: Callable[[], str | None] | None = None,
    on_started: Callable[[dict], None] | None = None,
    zenoh_express: bool = False,
    zenoh_config: str | None = None,
    record: RecordPlan = RECORD_ALL,
    realtime: bool = False,
    layout: str = "per-node",
    start_method: str = "fork",
    record_feed: bool = True,
) -> LaunchResult:
    """The nodes as OS processes over Zenoh; the sim clock (with the recorder) first.

    ``layout``: which nodes share a process (:mod:`maglev_app.layout`: per-node, composed or
    a layout file).
    ``external``: node names not started here (the user starts them by hand, e.g. with
    ``scripts/start_node.sh``; the clock waits ``discovery_timeout_s`` for them).
    ``on_started(pids)`` is called once every process is started ({name: pid}).
    ``zenoh_express``: send each sample at once instead of letting Zenoh batch them.
    ``start_method``: "fork" (the processes are forked from this one after it imported their
    executables and ran the scenario's first two steps; "exec" where forking is unsafe here,
    :mod:`maglev_app.fork_start`) or "exec" (each process is ``python -m <executable>``).
    ``record_feed``: the processes that publish a topic nobody beside the clock reads send the
    recorder each step's messages and their acknowledgements as one message
    (:meth:`Layout.feeding`, :mod:`maglev_interfaces.record_feed`); False: the recorder
    subscribes to every topic and every node acknowledges on its own.
    """
    if start_method not in START_METHODS:
        raise ValueError(f"start_method: {start_method!r}; allowed: {list(START_METHODS)}")
    parse_tcp_endpoint(router)
    sc = bringup.resolved(sc)
    shape = bringup.validate(sc)
    _check_external(external, shape)
    lay = parse_layout(layout, shape, external)
    scen = write_scenario(sc, out)
    log_dir = log_dir or out / "logs"
    log_dir.mkdir(parents=True, exist_ok=True)
    ps = _Processes(log_dir, _zenoh_args(zenoh_express, zenoh_config), start_method)
    warm_up_error = None
    if start_method == "fork":
        why = fork_unsafe()
        if why is None:
            warm_up_error = preload(list(NODE_EXECUTABLES.values()), sc)
        else:
            ps.no_fork(why)
    result_file = out / "clock_result.json"
    clock_extra = _clock_args(out, result_file, stall_timeout_s, discovery_timeout_s, overwrite)
    clock_extra += record.args() + (["--realtime"] if realtime else [])
    feeding = lay.feeding(shape) if record_feed else []
    relays = lay.relays(shape, feeding)
    clock_extra += _layout_args(lay, feeding)
    if overwrite:
        result_file.unlink(missing_ok=True)
    t0 = time.perf_counter()
    launcher_error = interrupted_by = clock = None
    try:
        clock = ps.start(
            "sim_clock",
            _node_cmd(NODE_EXECUTABLES["sim_clock"], scen, router, domain_id, clock_extra),
        )
        # nodes connect to the clock's router: start them once it listens (they would retry anyway)
        _wait_for_router(router, clock)
        if clock.poll() is None:
            cmds = node_commands(scen, router, domain_id, lay, feeding, relays)
            _start_nodes(ps, cmds, on_started)
            _import_for_summary()
        launcher_error, interrupted_by = _supervise(clock, ps, interrupted)
        # the clock has told everyone to stop; give them a moment, then make sure
        ps.wait_all(EXIT_GRACE_S)
    finally:
        ps.close()
    wall = time.perf_counter() - t0
    res = json.loads(result_file.read_text()) if result_file.exists() else {}
    status, err = _outcome(
        res, launcher_error, interrupted_by, clock.returncode if clock else None, log_dir
    )
    result = _processes_result(res, status, err, shape, wall, out, ps)
    result.layout = _layout_record(lay, ps, feeding, relays, warm_up_error)
    return result


def _import_for_summary() -> None:
    """Load what the run's summary needs and no process of the run does (the comfort filter's
    compiled cascade) once they are started: while they discover each other and run, this
    process only waits for them.
    """
    comfort.load()


def _layout_args(lay: Layout, feeding: list[int]) -> list[str]:
    """The sim clock's options for ``lay``: the nodes it hosts, the nodes whose topics come in
    record feeds (their own, or their relay's).
    """
    hosted = [a for n in lay.processes[0][1:] for a in ("--compose", n)]
    return hosted + [a for i in feeding for n in lay.processes[i] for a in ("--fed-by", n)]


def _layout_record(
    lay: Layout,
    ps: _Processes,
    feeding: list[int],
    relays: dict[int, str],
    warm_up_error: str | None,
) -> dict:
    """What summary.json says of the run's processes: the layout, how they started, which fed
    the recorder and which were relayed by whom (and why none was forked, or why the warm-up
    failed, if so).
    """
    out = dict(
        lay.record(),
        start_method=ps.started_by,
        record_feeds=[lay.process_name(i) for i in feeding if i not in relays],
        relayed_by={lay.process_name(i): by for i, by in relays.items()},
    )
    if ps.fork_refused is not None:
        out["fork_refused"] = ps.fork_refused
    if warm_up_error is not None:  # the children loaded their kernels themselves
        out["warm_up_error"] = warm_up_error
    return out
