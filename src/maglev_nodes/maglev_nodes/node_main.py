"""Common ``main()`` of the node executables: arguments, bus, executor, exit codes.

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
from typing import Any, Callable

from maglev_cosim.bringup import RunModels, build_models
from maglev_cosim.scenario import Scenario
from maglev_interfaces.qos import QOS_LOCKSTEP
from maglev_interfaces.record_feed import TOPIC_RECORD_FEED, UINT8_MULTI_ARRAY
from maglev_interfaces.topics import (
    CONTROLLER_NODE,
    TopicSpec,
    controller_node_name,
    run_topics,
)
from maglev_runtime.bus import create_bus
from maglev_runtime.bus.base import Bus
from maglev_runtime.bus.router import load_config_file, parse_tcp_endpoint
from maglev_runtime.executor import Executor
from maglev_runtime.heap import process_main
from maglev_runtime.lockstep import LockstepNode, RelayedAcks, share_acks
from maglev_runtime.recording.feed import RecordFeed, Relay


def split_ros_args(argv: list[str]) -> tuple[list[str], list[str]]:
    """Separate ``--ros-args ... [--]`` (rclpy style) from our own options."""
    if "--ros-args" not in argv:
        return argv, []
    i = argv.index("--ros-args")
    rest = argv[i + 1 :]
    if "--" in rest:
        j = rest.index("--")
        return argv[:i] + rest[j + 1 :], rest[:j]
    return argv[:i], rest


def ros_params_files(ros_args: list[str]) -> list[str]:
    """The files of every ``--params-file FILE`` among the ``--ros-args``."""
    return [
        ros_args[i + 1]
        for i, a in enumerate(ros_args)
        if a == "--params-file" and i + 1 < len(ros_args)
    ]


def add_bus_args(p: argparse.ArgumentParser) -> None:
    """The bus options every executable of a run takes."""
    p.add_argument(
        "--backend",
        default="zenoh",
        choices=["zenoh", "rclpy", "auto"],
        help="middleware (default zenoh, speaking the rmw_zenoh wire format)",
    )
    p.add_argument(
        "--zenoh-router", default=None, help="Zenoh router endpoint (default tcp/127.0.0.1:7447)"
    )
    p.add_argument(
        "--domain-id", type=int, default=None, help="ROS_DOMAIN_ID (default: environment, else 0)"
    )
    p.add_argument(
        "--zenoh-express",
        action="store_true",
        help="send every sample at once instead of letting Zenoh batch them (measured slower "
        "here: "
        "a node's burst of publications then costs one system call each)",
    )
    p.add_argument(
        "--zenoh-config",
        default=None,
        metavar="FILE",
        help="JSON5 Zenoh config with TLS and user/password settings for multi-machine runs "
        "(docs/security.md); endpoints and scouting stay as set by the options",
    )
    p.add_argument(
        "--connect-timeout-s",
        type=float,
        default=60.0,
        help="keep retrying to reach the router for this long [s] (default 60)",
    )


def check_bus_args(args: argparse.Namespace) -> None:
    """ValueError naming the option when a bus option is out of range."""
    if args.connect_timeout_s < 0:
        raise ValueError(f"--connect-timeout-s {args.connect_timeout_s}: allowed range [0, inf)")
    if args.zenoh_router is not None:
        parse_tcp_endpoint(args.zenoh_router)
    if args.zenoh_config is not None:
        load_config_file(args.zenoh_config)


def make_parser(node_name: str, extra_args=()) -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog=node_name, description=f"maglev co-simulation node {node_name}"
    )
    p.add_argument(
        "--scenario", required=True, help="scenario file of the run (written by `maglev run`)"
    )
    p.add_argument(
        "--params-file",
        action="append",
        default=[],
        help="ROS 2 parameter YAML for this node (also accepted as --ros-args --params-file FILE)",
    )
    p.add_argument(
        "--linger-s",
        type=float,
        default=10.0,
        help="after its last step, wait this long [s] for the clock's stop before exiting",
    )
    p.add_argument(
        "--record-feed",
        action="store_true",
        help="also send the recorder this process's messages of each step as one message on "
        f"{TOPIC_RECORD_FEED}, with the step's acknowledgements (the sim clock counts them from "
        "there; --fed-by tells it to record the process's topics from the feed; `maglev run` "
        "sets both)",
    )
    p.add_argument(
        "--relay",
        action="append",
        default=[],
        metavar="NODE",
        help="with --record-feed: NODE runs in another process (started with --relayed-by) and "
        "a node here reads every topic it publishes per step; the feed carries them as received "
        "and NODE's acknowledgement of each step once they are in (repeatable; `maglev run` "
        "sets it where a layout allows)",
    )
    p.add_argument(
        "--relayed-by",
        metavar="NODE",
        default=None,
        help="the nodes of this process publish their topics and nothing else: NODE's process "
        "(started with --record-feed --relay) relays them to the recorder and acknowledges "
        "their steps; excludes --record-feed",
    )
    add_bus_args(p)
    for flag, kw in extra_args:
        p.add_argument(flag, **kw)
    return p


def bus_kwargs(args: argparse.Namespace, intra_process: bool = False) -> dict:
    """The backend's own options from the bus arguments (Zenoh: batching, config file, and
    intra-process delivery for a process that hosts several nodes).
    """
    if args.backend != "zenoh":
        return {}
    return {
        "express": args.zenoh_express,
        "config_file": args.zenoh_config,
        "intra_process": intra_process,
    }


def connect_bus(
    args: argparse.Namespace,
    should_stop: Callable[[], bool] = lambda: False,
    intra_process: bool = False,
) -> Bus:
    """Open the bus, retrying while the router is not up yet (ConnectionError after the
    timeout).
    """
    kw = bus_kwargs(args, intra_process)
    deadline = time.monotonic() + max(0.0, args.connect_timeout_s)
    while True:
        try:
            return create_bus(
                args.backend, domain_id=args.domain_id, router=args.zenoh_router, **kw
            )
        except ConnectionError:
            if time.monotonic() > deadline or should_stop():
                raise
            time.sleep(0.2)


def load_models(node_name: str, args: argparse.Namespace, ros_args: list[str]) -> RunModels:
    """The run's cores from ``--scenario`` and the node's parameter files; ValueError on bad
    input.
    """
    files = list(args.params_file) + ros_params_files(ros_args)
    sc = Scenario.from_sources(args.scenario)
    if files:
        sc = sc.with_params_files(node_name, files)
    if args.linger_s < 0:
        raise ValueError(f"--linger-s {args.linger_s}: allowed range [0, inf)")
    check_bus_args(args)
    return build_models(sc)


def exit_code(ls: LockstepNode) -> tuple[int, str | None]:
    """The process's exit code and the line that explains it, from the node's final state."""
    f, status = ls.failure, ls.stopped
    if ls.interrupted_by is not None:
        return 130, f"{ls.name}: interrupted by {ls.interrupted_by} at step {ls.k}"
    if f is not None and f["kind"] != "physical":
        return 1, f"{ls.name}: error at step {f['step']}: {f['reason']}"
    if f is not None:
        return 0, f"{ls.name}: unstable at step {f['step']}: {f['reason']}"
    if status not in (None, "completed", "unstable"):
        return 1, f"{ls.name}: run {status} at step {ls.k}: {ls.stop_cmd.get('error')}"
    if status is None and not ls.finished:
        return 1, f"{ls.name}: no stop from the sim clock within {ls.linger_s:g} s"
    return 0, None


def worst_exit_code(codes: list[int]) -> int:
    """The exit code of a process hosting nodes that ended with ``codes``: a failure (1) before
    an interruption (130) before bad input (2) before success (0).
    """
    for rc in (1, 130, 2):
        if rc in codes:
            return rc
    return 0


def report_exit(nodes: list[Any]) -> int:
    """Print each hosted node's outcome line and counters (the launcher reads them); the
    process's exit code.
    """
    codes = []
    for node in nodes:
        ls = node.ls
        rc, line = exit_code(ls)
        codes.append(rc)
        if line:
            print(line, file=sys.stderr)
        rec = {"node": ls.name, "counters": ls.counters.as_values(), "status": ls.stopped}
        waits = ls.waiting_for()
        if waits:  # a stalled run: the inputs this node never got (a relay names its nodes')
            rec["waiting_for"] = {"step": ls.k, "topics": waits}
        print(json.dumps(rec), file=sys.stderr)
    return worst_exit_code(codes)


def feed_publisher(bus: Bus, node_name: str):
    """The publisher of a process's record feed, on a node of its own
    (``<node_name>_record_feed``, ``node_name`` the process's first node): declared before the
    process's nodes declare themselves ready, as every publisher of theirs.
    """
    node = bus.create_node(f"{node_name}_record_feed")
    return node.create_publisher(TOPIC_RECORD_FEED, UINT8_MULTI_ARRAY, QOS_LOCKSTEP)


def hosted_names(node_name: str, args: argparse.Namespace) -> list[str]:
    """The nodes this process hosts, from its options: a container's ``--node``, a
    controller's ``--group``, else the executable's one node.
    """
    if getattr(args, "node", None):
        return list(args.node)
    if node_name == CONTROLLER_NODE:
        return [controller_node_name(args.group)]
    return [node_name]


def check_relay_args(args: argparse.Namespace, models: RunModels, hosted: list[str]) -> None:
    """``--relay`` and ``--relayed-by`` of a process hosting ``hosted``, before it connects:
    nodes of the run, not hosted here, each relayed node's every topic read here, every topic
    published here read by the ``--relayed-by`` node; ``--relay`` with ``--record-feed``,
    ``--relayed-by`` without it, not both.  ValueError naming the option and what is allowed.
    """
    names = list(models.shape.node_names)
    for flag, given in (("--relay", args.relay), ("--relayed-by", [args.relayed_by or ""])):
        bad = [n for n in given if n and n not in names]
        if bad:
            raise ValueError(f"{flag} {', '.join(bad)}: not a node of this run; allowed {names}")
    if args.relay and args.relayed_by:
        raise ValueError("--relay and --relayed-by exclude each other: a relaying process is "
                         "not relayed itself (one hop)")  # fmt: skip
    if args.relay and not args.record_feed:
        raise ValueError(
            "--relay: the relayed topics travel in this process's record feed: add --record-feed"
        )
    if args.relayed_by and args.record_feed:
        raise ValueError(
            f"--relayed-by {args.relayed_by}: this process's topics travel in that "
            "node's record feed: drop --record-feed"
        )
    _check_relay_topics(args, run_topics(models.shape.n_groups, models.shape.magnet_model),
                        hosted, [n for n in names if n not in hosted])  # fmt: skip


def _check_relay_topics(
    args: argparse.Namespace, table: list[TopicSpec], hosted: list[str], others: list[str]
) -> None:
    """:func:`check_relay_args`' part that reads the topic table."""
    for i, name in enumerate(args.relay):
        if name in hosted or name in args.relay[:i]:
            why = "hosted in this process" if name in hosted else "given twice"
            raise ValueError(f"--relay {name}: {why}; allowed once each of {others}")
        for t in table:
            if t.publisher == name and not any(t.read_by(n) for n in hosted):
                raise ValueError(
                    f"--relay {name}: no node of this process ({', '.join(hosted)}) reads "
                    f"{t.name} (a relayed node's every topic must arrive here)"
                )
    by = args.relayed_by
    if by:
        own = [t for t in table if t.publisher in hosted]
        fit = [n for n in others if all(t.read_by(n) for t in own)]
        unread = [t.name for t in own if not t.read_by(by)] if by not in hosted else []
        if by in hosted or unread:
            why = "hosted in this process" if by in hosted else f"it does not read {unread[0]}"
            raise ValueError(
                f"--relayed-by {by}: {why}; allowed a node of another process that reads "
                f"every topic published here: {fit or 'none'}"
            )


def relayed_topics(relays: list[str], models: RunModels) -> dict[str, list[str]]:
    """{relayed node: the per-step topics it publishes} for ``--relay`` (checked by
    :func:`check_relay_args`).
    """
    table = run_topics(models.shape.n_groups, models.shape.magnet_model)
    return {name: [t.name for t in table if t.publisher == name] for name in relays}


def attach_feed(
    nodes: list[Any], publisher, relayed: dict[str, list[str]] | None = None
) -> RecordFeed:
    """One record feed for the hosted ``nodes`` (every topic they publish, and their step
    acknowledgements) sent with ``publisher`` (:func:`feed_publisher`); it also relays the
    nodes of other processes in ``relayed`` ({node: its per-step topics}, every one read here).
    """
    relayed = relayed or {}
    feed = RecordFeed(
        publisher,
        [t for n in nodes for t in n.publications] + [t for ts in relayed.values() for t in ts],
        [n.ls.name for n in nodes] + list(relayed),
    )
    acks = feed.acks()
    for n in nodes:
        n.feed_to(feed)
        n.ls.acknowledge_with(acks)
    for name, topics in relayed.items():
        relay = Relay(feed, name, topics)
        for t in topics:
            reader = next((n for n in nodes if t in n.subscriptions), None)
            if reader is None:  # check_relay_args refuses this before connecting
                raise ValueError(f"--relay {name}: no node of this process reads {t}")
            reader.ls.tap(t, relay.add)
    return feed


def wire_acknowledgements(
    nodes: list[Any], args: argparse.Namespace, models: RunModels, feed_pub
) -> list[Callable[[], None]]:
    """Where the hosted ``nodes``' step acknowledgements go: into the process's record feed
    (``feed_pub``, with the nodes it relays, ``--relay``), nowhere (``--relayed-by``: another
    process's feed relays them), or together per step for a container; returns what the
    executor calls after every round (the relay options are checked before connecting:
    :func:`check_relay_args`).
    """
    if feed_pub is not None:
        attach_feed(nodes, feed_pub, relayed_topics(args.relay, models))
    if args.relayed_by:
        for n in nodes:
            n.ls.acknowledge_with(RelayedAcks())
    # the hosted nodes of a container acknowledge their steps together (in the feed if any)
    if len(nodes) > 1 and feed_pub is None and not args.relayed_by:
        return [share_acks([n.ls for n in nodes]).flush]
    return []


@process_main
def run_node(
    node_name: str,
    build: Callable[[Bus, RunModels, argparse.Namespace], Any],
    argv: list[str] | None = None,
    extra_args=(),
    intra_process: bool = False,
    check: Callable[[RunModels, argparse.Namespace], None] | None = None,
) -> int:
    """Main of a node executable: ``build(bus, models, args)`` makes the node (with ``.ls``), or
    a list of nodes that share the process (``intra_process``: delivered among them without
    Zenoh).  ``check(models, args)`` refuses further options (ValueError) before connecting.
    """
    own, ros_args = split_ros_args(list(sys.argv[1:] if argv is None else argv))
    args = make_parser(node_name, extra_args).parse_args(own)
    signals: list[str] = []
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda s, _f: signals.append(signal.Signals(s).name))
    try:
        models = load_models(node_name, args, ros_args)  # every input checked before connecting
        if check is not None:
            check(models, args)
        check_relay_args(args, models, hosted_names(node_name, args))
    except ValueError as exc:
        print(f"{node_name}: error: {exc}", file=sys.stderr)
        return 2
    try:
        bus = connect_bus(args, lambda: bool(signals), intra_process)
    except (ConnectionError, ValueError) as exc:
        print(f"{node_name}: error: {exc}", file=sys.stderr)
        return 1
    try:
        # a container's feed is named after its first node: two containers, two names
        owner = (getattr(args, "node", None) or [node_name])[0]
        feed_pub = feed_publisher(bus, owner) if args.record_feed else None
        try:
            built = build(bus, models, args)
            nodes = built if isinstance(built, list) else [built]
            acks = wire_acknowledgements(nodes, args, models, feed_pub)
        except ValueError as exc:
            print(f"{node_name}: error: {exc}", file=sys.stderr)
            return 2
        # the clock's stop comes once every node's last step is acknowledged and recorded:
        # the executor runs until then, so closing the session cannot lose our last messages
        Executor(
            bus,
            [n.ls for n in nodes],
            interrupted=lambda: signals[0] if signals else None,
            after_round=acks,
            settle_heap=True,  # the node waits for the run's discovery first
        ).spin()
        rc = report_exit(nodes)
    finally:
        bus.close()
    return rc
