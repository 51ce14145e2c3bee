#!/usr/bin/env python3
"""A distributed run across hosts, proven on one machine: one network namespace per process.

    scripts/multihost_demo.sh OUT_DIR [--tls] [--fault partition:NODE@T] [--delay-ms MS]

Creates a switch namespace with a bridge and one "host" namespace per process — the router with
the sim clock, guideway_node, vehicle_node, every controller_node — with addresses from the
private /24 10.77.0.0/24 that exists only inside them.  Every node is started the way a user
starts it on its own machine (``scripts/start_node.sh NODE --scenario S --zenoh-router EP
--ros-args --params-file FILE``), the router endpoint being the clock host's address.  The run
(300 km/h, 1 s by default) is recorded on the clock's host; afterwards the same scenario runs in
``--mode single`` and the recorded payloads are compared.

- ``--tls``: a throwaway CA and a key and certificate per host; mutual TLS on every link
  (``tls/`` endpoints); before the run a client with only the CA and one with a certificate of
  another CA try to connect and must be refused.
- ``--fault partition:NODE@T``: NODE's link goes down about T s of sim time after step 0; the
  run must stop (exit 1) naming NODE and the step, the MCAP holding exactly the completed steps;
  ``partition.failure_declared_after_s`` is the time from the cut to the clock's verdict,
  ``partition.run_stopped_after_s`` to the clock's exit.
- ``--delay-ms MS``: a userspace TCP proxy adds MS one way (each direction) on the link of one
  node (``--delay-node``, default vehicle_node); the run must still equal single mode.

Writes ``OUT_DIR/summary.json`` (the run's summary plus ``hosts``, ``matches_single_mode`` and
what the options checked), ``OUT_DIR/run.mcap`` and ``OUT_DIR/logs/``.  Every namespace, link and
process it created is removed on every exit path (success, failure, Ctrl-C).  Exit codes: 0 the
run completed and matches single mode, 1 it failed or differs (a partition: its expected
outcome), 2 bad input or namespaces not allowed here (not root), 130 interrupted.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from importlib import resources
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import netns  # noqa: E402
import pki  # noqa: E402
from clock_echo import echo_command, sim_times  # noqa: E402

REPO = HERE.parents[1]
START_NODE = REPO / "scripts" / "start_node.sh"
PORT = 7447
PROXY_PORT = 17447
#: the clock's stall timeout in the demo [s]: a partition is reported within this (plus lease)
STALL_S = 2.0
GRACE_S = 8.0


def _parse(argv: list[str]) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="multihost_demo.sh", description=__doc__.split("\n\n")[1])
    p.add_argument("out", type=Path, help="output directory (must not exist or be empty)")
    p.add_argument("--tls", action="store_true", help="mutual TLS on every link")
    p.add_argument("--fault", metavar="partition:NODE@T", help="cut NODE's link at sim time T")
    p.add_argument("--delay-ms", type=float, default=0.0, help="one-way delay on one link [ms]")
    p.add_argument("--delay-node", default="vehicle_node", help="the delayed node")
    p.add_argument("--speed-kmh", type=float, default=300.0)
    p.add_argument("--duration-s", type=float, default=1.0)
    p.add_argument("--timeout-s", type=float, default=600.0, help="give up on the run after this")
    return p.parse_args(argv)


def _fault(spec: str | None, nodes: list[str], duration_s: float) -> tuple[str, float] | None:
    """(node, sim time [s]) of ``partition:NODE@T``; ValueError naming the allowed values."""
    if spec is None:
        return None
    m = re.fullmatch(r"partition:([A-Za-z0-9_]+)@([0-9.]+)", spec)
    if not m or m.group(1) not in nodes:
        raise ValueError(f"--fault {spec!r}: expected partition:NODE@T with NODE in {nodes}")
    t = float(m.group(2))
    if not 0 < t < duration_s:
        raise ValueError(f"--fault {spec!r}: T = {t:g} s is out of range (0, {duration_s:g})")
    return m.group(1), t


def _host_of(node: str) -> str:
    return {"sim_clock": "clock", "guideway_node": "guideway", "vehicle_node": "vehicle"}.get(
        node, node.replace("controller_node_", "ctl")
    )


def _params_file(node: str) -> str:
    pkg = {"guideway_node": "maglev_guideway", "vehicle_node": "maglev_vehicle"}.get(
        node, "maglev_control"
    )
    exe = "controller_node" if node.startswith("controller_node_") else node
    return str(resources.files(pkg) / "config" / f"{exe}.yaml")


class Processes:
    """The demo's processes, each in its own session (its process group is stopped as one)."""

    def __init__(self, log_dir: Path) -> None:
        self.log_dir = log_dir
        self.procs: dict[str, subprocess.Popen] = {}

    def start(self, name: str, cmd: list[str], pipe: bool = False) -> subprocess.Popen:
        log = open(self.log_dir / f"{name}.log", "w")  # noqa: SIM115 (closed by the child's exit)
        p = subprocess.Popen(
            cmd,
            stdout=subprocess.PIPE if pipe else log,
            stderr=log,
            text=True,
            start_new_session=True,
        )
        self.procs[name] = p
        return p

    def stop(self, names: list[str] | None = None, grace_s: float = 3.0) -> list[str]:
        """SIGTERM, then SIGKILL after ``grace_s``, for every process still running; the names
        of those it had to stop.
        """
        live = {n: p for n, p in self.procs.items() if (names is None or n in names)}
        live = {n: p for n, p in live.items() if p.poll() is None}
        for p in live.values():
            _signal(p, signal.SIGTERM)
        deadline = time.monotonic() + grace_s
        for p in live.values():
            try:
                p.wait(max(0.05, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                _signal(p, signal.SIGKILL)
                p.wait()
        return sorted(live)


def _signal(p: subprocess.Popen, sig: int) -> None:
    try:
        os.killpg(p.pid, sig)
    except ProcessLookupError:
        pass


def _watch_clock(watch: subprocess.Popen, clock: subprocess.Popen, t_s: float) -> float | None:
    """The first sim time >= ``t_s`` [s] that ``maglev topic echo /clock --field clock`` prints
    (None when it ends first, or the clock does).
    """
    for seen in sim_times(watch.stdout):
        if clock.poll() is not None:
            return None
        if seen >= t_s:
            return seen
    return None


def _wait_line(p: subprocess.Popen, pattern: str, timeout_s: float) -> bool:
    """Read ``p``'s stdout until a line matches ``pattern`` (False at EOF or timeout)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        line = p.stdout.readline()
        if not line:
            return False
        if re.search(pattern, line):
            return True
    return False


class Demo:
    """One run of the demo; :meth:`run` returns the summary, :meth:`close` removes everything."""

    def __init__(self, args: argparse.Namespace, nodes: list[str]) -> None:
        self.args, self.nodes = args, nodes
        self.out: Path = args.out
        self.tag = f"{os.getpid() % 100000}"
        self.net: netns.Net | None = None
        self.ps = Processes(self.out / "logs")
        self.configs: dict[str, Path] = {}
        self.notes: dict = {}
        self.endpoint: str | None = None
        #: monotonic wall times [s] of the partition's cut and of the clock's exit
        self.cut_wall: float | None = None
        self.cut_unix_ns: int | None = None
        self.clock_exit_wall: float | None = None

    # ------------------------------------------------------------------ set-up
    def setup(self) -> None:
        hosts = ["clock"] + [_host_of(n) for n in self.nodes]
        self.net = netns.create(self.tag, hosts)
        clock_ip = self.net.hosts["clock"].ip
        self.endpoint = f"{'tls' if self.args.tls else 'tcp'}/{clock_ip}:{PORT}"
        d = self.out / "zenoh"
        d.mkdir(exist_ok=True)
        if self.args.tls:
            self._tls(d, hosts)
        else:
            for h in hosts + ["router"]:
                self.configs[h] = pki.write_config(d / f"{h}.json5", None)

    def _tls(self, d: Path, hosts: list[str]) -> None:
        ca = pki.make_ca(d)
        clock_ip = self.net.hosts["clock"].ip
        for h in hosts:
            # the router's certificate also names 127.0.0.1: a delayed node reaches it through
            # the proxy on its own loopback
            ips = [self.net.hosts[h].ip] + (["127.0.0.1"] if h == "clock" else [])
            cert, key = pki.make_host_cert(d, ca, h, ips)
            self.configs[h] = pki.write_config(
                d / f"{h}.json5", pki.tls_block(ca[0], cert, key, listen=False)
            )
            if h == "clock":
                router_tls = pki.tls_block(ca[0], cert, key, listen=True)
                self.configs["router"] = pki.write_config(d / "router.json5", router_tls)
        # the refused clients: only the CA; a certificate of another CA
        other = pki.make_ca(d / "other", "other-ca")
        ocert, okey = pki.make_host_cert(d / "other", other, "intruder", [clock_ip])
        self.configs["no_cert"] = pki.write_config(
            d / "no_cert.json5", pki.tls_block(ca[0], None, None, listen=False)
        )
        self.configs["foreign_cert"] = pki.write_config(
            d / "foreign_cert.json5", pki.tls_block(ca[0], ocert, okey, listen=False)
        )

    def _cmd(self, host: str, exe: list[str], endpoint: str | None = None) -> list[str]:
        zenoh = ["--zenoh-router", endpoint or self.endpoint, "--zenoh-config"]
        return self.net.exec(host, exe + zenoh + [str(self.configs[host])])

    def start_router(self) -> None:
        cmd = [str(REPO / ".venv" / "bin" / "maglev"), "router"]
        argv = self.net.exec(
            "clock",
            cmd + ["--zenoh-router", self.endpoint, "--zenoh-config", str(self.configs["router"])],
        )
        p = self.ps.start("router", argv, pipe=True)
        if not _wait_line(p, r"listening on", 30.0):
            raise RuntimeError(f"the router did not start: see {self.out}/logs/router.log")

    def check_refusals(self) -> None:
        """A client with only the CA, and one with another CA's certificate, must be refused;
        one with this host's certificate must connect.
        """
        py = str(REPO / ".venv" / "bin" / "python")
        probe = str(HERE / "probe.py")
        got = {}
        for case, cfg in (
            ("no_certificate", "no_cert"),
            ("foreign_ca_certificate", "foreign_cert"),
            ("valid_certificate", "ctl0"),
        ):
            r = subprocess.run(
                self.net.exec("ctl0", [py, probe, self.endpoint, str(self.configs[cfg])]),
                capture_output=True,
                text=True,
                timeout=60,
            )
            got[case] = {"connected": r.returncode == 0, "message": r.stdout.strip()[:300]}
        self.notes["tls_clients"] = got
        self.notes["unauthenticated_client_refused"] = (
            not got["no_certificate"]["connected"]
            and not got["foreign_ca_certificate"]["connected"]
            and got["valid_certificate"]["connected"]
        )

    def start_clock(self) -> None:
        exe = [str(START_NODE), "sim_clock", "--scenario", str(self.out / "scenario.yaml")]
        exe += ["--record", str(self.out / "run.mcap"), "--result", str(self.out / "clock.json")]
        exe += ["--stall-timeout-s", str(STALL_S), "--discovery-timeout-s", "60"]
        self.ps.start("sim_clock", self._cmd("clock", exe))

    def start_nodes(self) -> None:
        for node in self.nodes:
            host = _host_of(node)
            exe = "controller_node" if node.startswith("controller_node_") else node
            cmd = [str(START_NODE), exe, "--scenario", str(self.out / "scenario.yaml")]
            if exe == "controller_node":
                cmd += ["--group", node.rsplit("_", 1)[1]]
            endpoint = None
            if self.args.delay_ms > 0 and node == self.args.delay_node:
                endpoint = self._start_proxy(host)
            tail = ["--ros-args", "--params-file", _params_file(node)]
            self.ps.start(node, self._cmd(host, cmd, endpoint) + tail)

    def _start_proxy(self, host: str) -> str:
        """The delay proxy on ``host``'s loopback, towards the router; the endpoint to use."""
        target = f"{self.net.hosts['clock'].ip}:{PORT}"
        cmd = [str(REPO / ".venv" / "bin" / "python"), str(HERE / "delay_proxy.py")]
        cmd += [f"127.0.0.1:{PROXY_PORT}", target, str(self.args.delay_ms)]
        p = self.ps.start("delay_proxy", self.net.exec(host, cmd), pipe=True)
        if not _wait_line(p, r"listening", 20.0):
            raise RuntimeError("the delay proxy did not start")
        self.notes["delay"] = {"node": self.args.delay_node, "one_way_ms": self.args.delay_ms}
        return f"{'tls' if self.args.tls else 'tcp'}/127.0.0.1:{PROXY_PORT}"

    def partition_when(self, node: str, t_s: float) -> None:
        """Cut ``node``'s link once ``/clock`` (watched from the clock's host, as any observer
        would) shows sim time ``t_s``; blocks until then or until the clock exits.  The observer
        is started again whenever it ends early (e.g. the topic was not up within its timeout on a
        busy machine).
        """
        echo = echo_command(str(REPO / ".venv" / "bin" / "maglev"))
        clock = self.ps.procs["sim_clock"]
        while clock.poll() is None and "partition" not in self.notes:
            watch = self.ps.start("clock_watch", self._cmd("clock", echo), pipe=True)
            seen = _watch_clock(watch, clock, t_s)
            self.ps.stop(["clock_watch"], grace_s=1.0)
            if seen is not None:
                self.net.cut(_host_of(node))
                self.cut_wall, self.cut_unix_ns = time.monotonic(), time.time_ns()
                self.notes["partition"] = {
                    "node": node,
                    "host": _host_of(node),
                    "at_sim_s": round(seen, 6),
                }
            elif clock.poll() is None:
                time.sleep(0.5)

    def wait(self) -> int | None:
        """Until the clock exits (its exit code) or the timeout (None); then the nodes get
        ``GRACE_S`` to exit on their own before they are stopped.
        """
        clock = self.ps.procs["sim_clock"]
        try:
            rc = clock.wait(self.args.timeout_s)
        except subprocess.TimeoutExpired:
            rc = None
        self.clock_exit_wall = time.monotonic()
        deadline = time.monotonic() + GRACE_S
        for n in self.nodes:
            p = self.ps.procs.get(n)
            if p is not None and p.poll() is None:
                try:
                    p.wait(max(0.05, deadline - time.monotonic()))
                except subprocess.TimeoutExpired:
                    pass
        self.notes["stopped_by_demo"] = self.ps.stop(self.nodes, grace_s=3.0)
        return rc

    def close(self) -> None:
        """Stop in order: the clock first (it stops the run and closes the bag while the router
        still carries its stop), then the nodes, then the router and the helpers; then the
        namespaces.
        """
        self.ps.stop(["sim_clock"], grace_s=10.0)
        self.ps.stop(self.nodes, grace_s=5.0)
        self.ps.stop(None, grace_s=3.0)
        if self.net is not None:
            self.net.destroy()


# ----------------------------------------------------------------------------- results
def compare_with_single(out: Path) -> dict:
    """Run the scenario in ``--mode single`` (``out/single``) and compare the recorded payloads
    topic by topic: every message of the multi-host bag must equal the single run's at the same
    step (a bag cut short by a fault: its steps are a prefix of the single run's).
    """
    from maglev_interfaces.lockstep import TOPIC_CONTROL, TOPIC_DIAGNOSTICS
    from maglev_runtime.recording.reader import read_run

    cmd = [str(REPO / ".venv" / "bin" / "maglev"), "run", "--config", str(out / "scenario.yaml")]
    cmd += ["--mode", "single", "--out", str(out / "single"), "--quiet"]
    subprocess.run(cmd, capture_output=True, text=True, timeout=900)
    a, b = read_run(out / "run.mcap"), read_run(out / "single" / "run.mcap")
    differ, steps = [], {}
    for topic in sorted(set(a.topics) | set(b.topics)):
        if topic in (TOPIC_DIAGNOSTICS, TOPIC_CONTROL):  # wall-clock measurements
            continue
        if topic not in a.topics or topic not in b.topics:
            differ.append(topic)
            continue
        n = len(a[topic].raw)
        steps[topic] = n
        if a[topic].raw != b[topic].raw[:n]:
            differ.append(topic)
    return {
        "matches_single_mode": not differ and len(a.topics) == len(b.topics),
        "differing_topics": differ,
        "mcap_complete": a.complete,
        "mcap_steps_per_topic": sorted(set(steps.values())),
    }


def summarise(demo: Demo, rc: int | None, before: list[str]) -> dict:
    """The run's summary (as ``maglev run`` writes it) plus what the demo checked."""
    from maglev_app.results import summary_from_mcap

    out = demo.out
    clock = json.loads((out / "clock.json").read_text()) if (out / "clock.json").exists() else {}
    try:
        summ = summary_from_mcap(out / "run.mcap")
    except (OSError, KeyError, ValueError):  # no bag, or one without a single step
        summ = {}
    summ["status"] = clock.get("status", summ.get("status", "failed"))
    summ["error"] = clock.get("error")
    summ["completed_steps"] = clock.get("completed_steps")
    summ["sim_clock_exit_code"] = rc
    summ["exit_codes"] = {n: p.returncode for n, p in demo.ps.procs.items()}
    summ["hosts"] = len(demo.net.hosts) if demo.net else 0
    summ["host_addresses"] = {h.name: h.ip for h in demo.net.hosts.values()} if demo.net else {}
    summ["router_endpoint"] = demo.endpoint
    summ["tls"] = bool(demo.args.tls)
    wall, k = clock.get("wall_time_s") or 0.0, clock.get("completed_steps") or 0
    h = demo.args.duration_s / max(int(clock.get("n_steps") or 1), 1)
    summ["real_time_factor"] = k * h / wall if wall > 0 else None  # the clock's stepping phase
    summ.update(demo.notes)
    part = summ.get("partition")
    if part is not None and demo.clock_exit_wall is not None:
        part["run_stopped_after_s"] = round(demo.clock_exit_wall - demo.cut_wall, 3)
        stop_ns = clock.get("stopped_unix_ns")
        if stop_ns:
            part["failure_declared_after_s"] = round((stop_ns - demo.cut_unix_ns) / 1e9, 3)
        part["named_in_error"] = part["node"] in (summ["error"] or "")
    summ["netns_before"] = before
    return summ


def _prepare(args: argparse.Namespace) -> list[str]:
    """Check the options and write ``OUT/scenario.yaml``; the node names of the run."""
    from maglev_app.launch import write_scenario
    from maglev_cosim import bringup
    from maglev_cosim.scenario import Scenario

    if args.out.exists() and any(args.out.iterdir()):
        raise ValueError(f"{args.out}: exists and is not empty (choose a new directory)")
    if not 0 <= args.delay_ms <= 1000:
        raise ValueError(f"--delay-ms {args.delay_ms:g} is out of range [0, 1000]")
    sc = Scenario.from_dict(
        {"speed_kmh": args.speed_kmh, "duration_s": args.duration_s}, source="multihost_demo"
    )
    sc = bringup.resolved(sc)
    nodes = bringup.validate(sc).node_names
    if args.delay_ms > 0 and args.delay_node not in nodes:
        raise ValueError(f"--delay-node {args.delay_node!r}: allowed {nodes}")
    args.partition = _fault(args.fault, nodes, args.duration_s)
    (args.out / "logs").mkdir(parents=True, exist_ok=True)
    write_scenario(sc, args.out)
    return nodes


def _run(demo: Demo) -> int | None:
    demo.setup()
    demo.start_router()
    if demo.args.tls:
        demo.check_refusals()
    demo.start_clock()
    demo.start_nodes()
    if demo.args.partition is not None:
        demo.partition_when(*demo.args.partition)
    return demo.wait()


def _outcome(summ: dict, args: argparse.Namespace) -> int:
    if args.partition is not None and "partition" not in summ:
        print("multihost_demo: the partition was never applied (no /clock seen)", file=sys.stderr)
        return 1
    ok = summ["status"] == "completed" and summ.get("matches_single_mode")
    if args.tls:
        ok = ok and summ.get("unauthenticated_client_refused")
    return 0 if ok else 1


def _raise_interrupt(_signum, _frame) -> None:
    raise KeyboardInterrupt


def main(argv: list[str] | None = None) -> int:
    args = _parse(sys.argv[1:] if argv is None else argv)
    try:
        netns.check_allowed()  # first: a user who cannot run the demo learns it at once
        nodes = _prepare(args)
    except (ValueError, netns.NetnsError) as exc:
        print(f"multihost_demo: {exc}", file=sys.stderr)
        return 2
    if shutil.which("openssl") is None and args.tls:
        print("multihost_demo: --tls needs openssl", file=sys.stderr)
        return 2
    before = netns.namespaces()
    demo = Demo(args, nodes)
    signal.signal(signal.SIGTERM, _raise_interrupt)
    rc, interrupted = None, False
    try:
        rc = _run(demo)
    except KeyboardInterrupt:
        interrupted = True
    finally:
        signal.signal(signal.SIGINT, signal.SIG_IGN)  # the clean-up is not interrupted
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        demo.close()
    summ = summarise(demo, rc, before)
    summ["interrupted"] = interrupted
    summ["netns_after"] = after = netns.namespaces()
    # unchanged: nothing else changed them meanwhile; left: what this demo did not remove
    summ["netns_unchanged"] = after == before
    summ["netns_tag"] = demo.tag
    summ["netns_left"] = netns.left_behind(demo.tag)
    if (args.out / "run.mcap").exists() and not interrupted:
        summ.update(compare_with_single(args.out))
    (args.out / "summary.json").write_text(json.dumps(summ, indent=2, default=str))
    print(json.dumps({k: summ.get(k) for k in _PRINTED if k in summ}, indent=2, default=str))
    return 130 if interrupted else _outcome(summ, args)


_PRINTED = (
    "status", "error", "completed_steps", "hosts", "router_endpoint", "tls",
    "unauthenticated_client_refused", "partition", "delay", "real_time_factor",
    "matches_single_mode", "mcap_complete", "mcap_steps_per_topic", "netns_unchanged",
    "netns_left", "stopped_by_demo", "interrupted",
)  # fmt: skip


if __name__ == "__main__":
    sys.exit(main())
