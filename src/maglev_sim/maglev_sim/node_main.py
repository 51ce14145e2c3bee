"""Common ``main()`` of every node executable: arguments, bus, lock-step loop, exit codes.

Exit codes: 0 run completed; 1 the run failed (this node or another one, message printed);
2 bad arguments or parameters; 130 interrupted.
"""
from __future__ import annotations

import argparse
import json
import signal
import sys
from typing import Callable

from maglev_sim import msgs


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


def make_parser(node_name: str, extra_args=()) -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog=node_name, description=f"maglev co-simulation node {node_name}")
    p.add_argument("--scenario", required=True, help="scenario file of the run (written by `maglev run`)")
    p.add_argument("--params-file", action="append", default=[],
                   help="ROS 2 parameter YAML for this node (also accepted as --ros-args --params-file FILE)")
    add_bus_args(p)
    for flag, kw in extra_args:
        p.add_argument(flag, **kw)
    return p


def run_node(node_name: str, build: Callable, argv: list[str] | None = None, extra_args=()) -> int:
    from maglev_sim import bringup
    from maglev_sim.bus import create_bus
    from maglev_sim.runtime import STRING, TOPIC_CONTROL
    from maglev_sim.scenario import Scenario

    argv = list(sys.argv[1:] if argv is None else argv)
    own, ros_args = _split_ros_args(argv)
    parser = make_parser(node_name, extra_args)
    args = parser.parse_args(own)
    params_files = list(args.params_file) + _ros_params_files(ros_args)
    try:
        sc = Scenario.from_sources(args.scenario)
        if params_files:
            sc = sc.with_params_files(node_name, params_files)
        h = bringup.step_size(sc, bringup.build_controller_params(sc))
        n_steps = int(round(sc.duration_s / h))
    except ValueError as exc:
        print(f"{node_name}: error: {exc}", file=sys.stderr)
        return 2
    bus = create_bus(args.backend, domain_id=args.domain_id, router=args.zenoh_router)
    stop_requested = []

    def on_signal(signum, frame):
        stop_requested.append(signal.Signals(signum).name)

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)
    rc = 0
    try:
        try:
            node = build(bus, sc, h, n_steps, args)
        except ValueError as exc:
            print(f"{node_name}: error: {exc}", file=sys.stderr)
            return 2
        ls = node.ls
        ctl = ls.node.create_publisher(TOPIC_CONTROL, STRING)
        while ls.poll(0.05):
            if stop_requested:
                ls.error = f"{ls.name} received {stop_requested[0]} at step {ls.k}"
                break
        if ls.error:
            print(f"{ls.name}: error: {ls.error}", file=sys.stderr)
            ctl.publish(msgs.msg_class(STRING)(data=json.dumps({"cmd": "stop", "reason": ls.error, "from": ls.name})))
            rc = 1
        elif ls.stopped and ls.stopped != "completed" and not ls.finished:
            print(f"{ls.name}: run stopped at step {ls.k}: {ls.stopped}", file=sys.stderr)
            rc = 1
    finally:
        bus.close()
    return rc
