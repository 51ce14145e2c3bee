"""Common ``main()`` of every node executable: arguments, bus, lock-step loop, exit codes.

Exit codes: 0 the run ended as designed (completed, or stopped by the clock because the
simulated system became unstable); 1 the run failed (this node or another one, message
printed); 2 bad arguments or parameters; 130 interrupted (SIGINT/SIGTERM) before the end.

A node may be started before the sim clock and its router: it retries connecting for
``--connect-timeout-s`` and then waits (indefinitely) for the clock's first grant.
"""
from __future__ import annotations

import argparse
import json
import signal
import sys
import time
from typing import Callable


def _split_ros_args(argv: list[str]) -> tuple[list[str], list[str]]:
    """Separate ``--ros-args ... [--]`` (rclpy style) from our own options."""
    if "--ros-args" not in argv:
        return argv, []
    i = argv.index("--ros-args")
    rest = argv[i + 1:]
    if "--" in rest:
        j = rest.index("--")
        return argv[:i] + rest[j + 1:], rest[:j]
    return argv[:i], rest


def _ros_params_files(ros_args: list[str]) -> list[str]:
    files = []
    for i, a in enumerate(ros_args):
        if a == "--params-file" and i + 1 < len(ros_args):
            files.append(ros_args[i + 1])
    return files


def add_bus_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--backend", default="zenoh", choices=["zenoh", "rclpy", "auto"],
                   help="middleware (default zenoh, speaking the rmw_zenoh wire format)")
    p.add_argument("--zenoh-router", default=None, help="Zenoh router endpoint (default tcp/127.0.0.1:7447)")
    p.add_argument("--domain-id", type=int, default=None, help="ROS_DOMAIN_ID (default: environment, else 0)")
    p.add_argument("--zenoh-express", action="store_true",
                   help="send every sample at once instead of letting Zenoh batch them (measured slower here: "
                        "a node's burst of publications then costs one system call each)")
    p.add_argument("--zenoh-config", default=None, metavar="FILE",
                   help="JSON5 Zenoh config with TLS and user/password settings for multi-machine runs "
                        "(docs/security.md); endpoints and scouting stay as set by the options")
    p.add_argument("--connect-timeout-s", type=float, default=60.0,
                   help="keep retrying to reach the router for this long [s] (default 60)")


def make_parser(node_name: str, extra_args=()) -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog=node_name, description=f"maglev co-simulation node {node_name}")
    p.add_argument("--scenario", required=True, help="scenario file of the run (written by `maglev run`)")
    p.add_argument("--params-file", action="append", default=[],
                   help="ROS 2 parameter YAML for this node (also accepted as --ros-args --params-file FILE)")
    p.add_argument("--linger-s", type=float, default=10.0,
                   help="after its last step, wait this long [s] for the clock's stop before exiting")
    add_bus_args(p)
    for flag, kw in extra_args:
        p.add_argument(flag, **kw)
    return p


def connect_bus(backend: str, domain_id: int | None, router: str | None, timeout_s: float,
                should_stop: Callable[[], bool] = lambda: False, express: bool = False,
                config_file: str | None = None):
    """Open the bus, retrying while the router is not up yet (ConnectionError after ``timeout_s``)."""
    from maglev_sim.bus import create_bus

    kw = {"express": express, "config_file": config_file} if backend == "zenoh" else {}
    deadline = time.monotonic() + max(0.0, timeout_s)
    while True:
        try:
            return create_bus(backend, domain_id=domain_id, router=router, **kw)
        except ConnectionError:
            if time.monotonic() > deadline or should_stop():
                raise
            time.sleep(0.2)


def run_node(node_name: str, build: Callable, argv: list[str] | None = None, extra_args=()) -> int:
    from maglev_sim import bringup
    from maglev_sim.scenario import Scenario

    argv = list(sys.argv[1:] if argv is None else argv)
    own, ros_args = _split_ros_args(argv)
    parser = make_parser(node_name, extra_args)
    args = parser.parse_args(own)
    params_files = list(args.params_file) + _ros_params_files(ros_args)
    stop_requested: list[str] = []

    def on_signal(signum, frame):
        stop_requested.append(signal.Signals(signum).name)

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)
    try:
        sc = Scenario.from_sources(args.scenario)
        if params_files:
            sc = sc.with_params_files(node_name, params_files)
        from maglev_sim.cli_run import validate_inputs

        # every parameter source is checked before the node connects to anything
        n_steps = validate_inputs(sc)["n_steps"]
        if args.connect_timeout_s < 0 or args.linger_s < 0:
            raise ValueError(f"--connect-timeout-s {args.connect_timeout_s} / --linger-s {args.linger_s}: "
                             f"allowed range [0, inf)")
        if args.zenoh_router is not None:
            from maglev_sim.bus.router import parse_tcp_endpoint

            parse_tcp_endpoint(args.zenoh_router)
        if args.zenoh_config is not None:
            from maglev_sim.bus.router import load_config_file

            load_config_file(args.zenoh_config)
        h = bringup.step_size(sc, bringup.build_controller_params(sc))
    except ValueError as exc:
        print(f"{node_name}: error: {exc}", file=sys.stderr)
        return 2
    try:
        bus = connect_bus(args.backend, args.domain_id, args.zenoh_router, args.connect_timeout_s,
                          lambda: bool(stop_requested), express=args.zenoh_express, config_file=args.zenoh_config)
    except (ConnectionError, ValueError) as exc:
        print(f"{node_name}: error: {exc}", file=sys.stderr)
        return 1
    rc = 0
    try:
        try:
            node = build(bus, sc, h, n_steps, args)
        except ValueError as exc:
            print(f"{node_name}: error: {exc}", file=sys.stderr)
            return 2
        ls = node.ls
        while ls.poll(0.05):
            if stop_requested:
                ls.fail("error", f"{ls.name} received {stop_requested[0]} at step {ls.k}")
                print(f"{ls.name}: interrupted by {stop_requested[0]} at step {ls.k}", file=sys.stderr)
                rc = 130
                break
        # wait for the clock's stop: it comes once every node's last step is acknowledged and
        # recorded, so closing the session before it could lose our last messages
        deadline = time.monotonic() + args.linger_s
        while ls.stop_cmd is None and time.monotonic() < deadline and not stop_requested and not ls.clock_lost:
            ls.poll(0.05)
        f = ls.failure
        status = ls.stopped
        if rc == 0:
            if f is not None and f["kind"] != "physical":
                print(f"{ls.name}: error at step {f['step']}: {f['reason']}", file=sys.stderr)
                rc = 1
            elif f is not None:
                print(f"{ls.name}: unstable at step {f['step']}: {f['reason']}", file=sys.stderr)
            elif status not in (None, "completed", "unstable"):
                print(f"{ls.name}: run {status} at step {ls.k}: {ls.stop_cmd.get('error')}", file=sys.stderr)
                rc = 1
            elif status is None and not ls.finished:
                print(f"{ls.name}: no stop from the sim clock within {args.linger_s:g} s", file=sys.stderr)
                rc = 1
        print(json.dumps({"node": ls.name, "counters": ls.counters.as_values(), "status": status}), file=sys.stderr)
    finally:
        bus.close()
    return rc
