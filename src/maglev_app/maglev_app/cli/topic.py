"""``maglev topic list|echo|hz``: inspect a live bus, in the spirit of ``ros2 topic``.

Topics and types are discovered from rmw_zenoh liveliness tokens, so these
commands work on a run started elsewhere (our nodes or ROS 2 nodes on
rmw_zenoh_cpp) as long as it uses the same router and domain.  They connect
as Zenoh clients and never embed a router.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import sys
import time
from collections import deque
from typing import Any

import numpy as np
import yaml

from maglev_app.cli.errors import CliError
from maglev_runtime.bus.base import QOS_DEFAULT
from maglev_runtime.bus.rmw_zenoh import qualify_topic
from maglev_runtime.bus.router import DEFAULT_ROUTER
from maglev_runtime.bus.zenoh_backend import ZenohBus


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("topic", help="inspect the live bus: list, echo, hz")
    sub = p.add_subparsers(dest="topic_command", metavar="SUBCOMMAND")
    sub.required = True
    _add_list_parser(sub)
    _add_echo_parser(sub)
    _add_hz_parser(sub)


def _add_bus_options(sp: argparse.ArgumentParser) -> None:
    """Which bus to connect to: router and ROS domain (every subcommand)."""
    sp.add_argument(
        "--zenoh-router",
        default=DEFAULT_ROUTER,
        metavar="ENDPOINT",
        help=f"Zenoh router to connect to (default {DEFAULT_ROUTER})",
    )
    sp.add_argument(
        "--domain-id", type=int, default=None, help="ROS domain (default: $ROS_DOMAIN_ID or 0)"
    )
    sp.add_argument(
        "--zenoh-config",
        default=None,
        metavar="FILE",
        help="JSON5 Zenoh config with TLS / user-password settings (docs/security.md)",
    )


def _add_discovery_options(sp: argparse.ArgumentParser, type_help: str) -> None:
    """How the topic's type is found: given, or discovered within a timeout."""
    sp.add_argument("--type", default=None, help=type_help)
    sp.add_argument(
        "--timeout", type=float, default=5.0, help="seconds to wait for the topic to appear [s]"
    )


def _add_list_parser(sub: argparse._SubParsersAction) -> None:
    ls = sub.add_parser("list", help="list the topics of the live graph")
    ls.add_argument("-t", "--show-types", action="store_true", help="show each topic's type")
    ls.add_argument(
        "-v", "--verbose", action="store_true", help="also list publishers and subscribers"
    )
    _add_bus_options(ls)
    ls.set_defaults(func=cmd_list)


def _add_echo_parser(sub: argparse._SubParsersAction) -> None:
    ec = sub.add_parser("echo", help="print the messages of a topic")
    ec.add_argument("topic")
    _add_echo_output_options(ec)
    _add_discovery_options(
        ec, "message type if no publisher is discovered yet, e.g. sensor_msgs/msg/JointState"
    )
    _add_bus_options(ec)
    ec.set_defaults(func=cmd_echo)


def _add_echo_output_options(ec: argparse.ArgumentParser) -> None:
    """How many messages echo prints, and how much of each."""
    ec.add_argument("--once", action="store_true", help="print one message and exit")
    ec.add_argument(
        "--count", type=int, default=0, help="exit after this many messages (0: never)"
    )
    ec.add_argument(
        "--field",
        default=None,
        help="print only this (dotted) field, e.g. position or header.stamp",
    )
    ec.add_argument("--no-arr", action="store_true", help="print array sizes instead of contents")


def _add_hz_parser(sub: argparse._SubParsersAction) -> None:
    hz = sub.add_parser("hz", help="print the receive rate of a topic")
    hz.add_argument("topic")
    _add_hz_window_options(hz)
    _add_discovery_options(hz, "message type if no publisher is discovered yet")
    _add_bus_options(hz)
    hz.set_defaults(func=cmd_hz)


def _add_hz_window_options(hz: argparse.ArgumentParser) -> None:
    """What hz measures over: the statistics window and the run time."""
    hz.add_argument(
        "--window", type=int, default=10000, help="number of intervals the statistics use"
    )
    hz.add_argument(
        "--duration",
        type=float,
        default=0.0,
        help="stop after this many seconds [s] (0: until Ctrl-C)",
    )


# --------------------------------------------------------------------------- helpers
def _open(args):
    try:
        return ZenohBus(
            domain_id=args.domain_id, router=args.zenoh_router, config_file=args.zenoh_config
        )
    except ConnectionError as exc:
        raise CliError(
            f"no Zenoh router reachable at {args.zenoh_router} (is a run going? "
            f"--zenoh-router?): {exc}"
        ) from exc


def _topic_type(bus, topic: str, explicit: str | None, timeout_s: float) -> str:
    """The topic's type from the graph (waits up to ``timeout_s``), or ``explicit``."""
    topic = qualify_topic(topic)
    if explicit:
        return explicit
    deadline = time.monotonic() + timeout_s
    while True:
        types = bus.graph(query=True).topics().get(topic)
        if types:
            if len(types) > 1:
                raise CliError(f"topic {topic} has several types {types}: choose one with --type")
            return types[0]
        if time.monotonic() > deadline:
            raise CliError(
                f"topic {topic} not found in the graph within {timeout_s} s (give --type to "
                "wait anyway)"
            )
        time.sleep(0.1)


def to_plain(value: Any, no_arr: bool = False) -> Any:
    """A rosbags message (or field) as plain Python data for YAML output."""
    if isinstance(value, np.ndarray):
        if no_arr:
            return f"<array type: {value.dtype}[{value.size}]>"
        return value.tolist()
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        # rosbags classes carry their type name as a dunder field: not message content
        return {
            f.name: to_plain(getattr(value, f.name), no_arr)
            for f in dataclasses.fields(value)
            if not f.name.startswith("__")
        }
    if isinstance(value, (list, tuple)):
        if (
            no_arr
            and value
            and not isinstance(value[0], str)
            and dataclasses.is_dataclass(value[0])
        ):
            return f"<sequence length: {len(value)}>"
        return [to_plain(v, no_arr) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    return value


def format_message(msg: Any, field: str | None = None, no_arr: bool = False) -> str:
    """YAML text of a message like ``ros2 topic echo`` prints it (without the ``---``)."""
    value = msg
    if field:
        for part in field.split("."):
            if not hasattr(value, part):
                raise ValueError(f"--field {field!r}: message has no field {part!r}")
            value = getattr(value, part)
    plain = to_plain(value, no_arr)
    if not isinstance(plain, (dict, list)):
        return yaml.safe_dump(plain, width=sys.maxsize).removesuffix("...\n").rstrip("\n")
    return yaml.safe_dump(
        plain, sort_keys=False, default_flow_style=False, width=sys.maxsize
    ).rstrip("\n")


# --------------------------------------------------------------------------- commands
def cmd_list(args: argparse.Namespace) -> int:
    bus = _open(args)
    try:
        g = bus.graph(query=True)
    finally:
        bus.close()
    for topic, types in g.topics().items():
        if args.show_types or args.verbose:
            print(f"{topic} [{', '.join(types)}]")
        else:
            print(topic)
        if args.verbose:
            for kind, ents in (
                ("publisher", g.publishers(topic)),
                ("subscriber", g.subscribers(topic)),
            ):
                for e in ents:
                    q = e.qos
                    print(
                        f"  {kind}: {e.node_fqn} ({q.reliability}, {q.durability}, {q.history}, "
                        f"depth {q.depth})"
                    )
    return 0


def cmd_echo(args: argparse.Namespace) -> int:
    bus = _open(args)
    try:
        msg_type = _topic_type(bus, args.topic, args.type, args.timeout)
        node = bus.create_node(f"_maglev_topic_echo_{os.getpid()}")
        limit = 1 if args.once else args.count
        n = [0]

        def cb(msg):
            if limit and n[0] >= limit:
                return
            print(format_message(msg, args.field, args.no_arr))
            print("---", flush=True)
            n[0] += 1

        node.create_subscription(args.topic, msg_type, cb, QOS_DEFAULT)
        while not limit or n[0] < limit:
            bus.spin_once(0.2)
    finally:
        bus.close()
    return 0


@dataclasses.dataclass
class RateStats:
    """Receive-rate statistics over the last intervals (``ros2 topic hz`` style)."""

    rate_hz: float
    min_s: float
    max_s: float
    std_s: float
    window: int


def rate_stats(stamps_s: np.ndarray) -> RateStats | None:
    """Statistics of arrival times ``stamps_s`` [s], shape (n,); None if fewer than 2."""
    if stamps_s.size < 2:
        return None
    d = np.diff(stamps_s)
    mean = float(d.mean())
    return RateStats(
        1.0 / mean if mean > 0 else math.inf,
        float(d.min()),
        float(d.max()),
        float(d.std()),
        int(d.size),
    )


def cmd_hz(args: argparse.Namespace) -> int:
    if args.window < 1:
        raise CliError(f"--window must be >= 1, got {args.window}")
    bus = _open(args)
    try:
        msg_type = _topic_type(bus, args.topic, args.type, args.timeout)
        node = bus.create_node(f"_maglev_topic_hz_{os.getpid()}")
        stamps: deque[float] = deque(maxlen=args.window + 1)
        # raw: the rate does not need decoding; stamp on arrival in the Zenoh thread's order
        sub = node.create_subscription(
            args.topic,
            msg_type,
            lambda _b: stamps.append(
                sub.last_info.received_ns * 1e-9 if sub.last_info else time.time()
            ),
            QOS_DEFAULT,
            raw=True,
        )
        t_end = time.monotonic() + args.duration if args.duration > 0 else math.inf
        t_report = time.monotonic() + 1.0
        seen = 0
        while time.monotonic() < t_end:
            bus.spin_once(min(0.1, max(0.0, t_report - time.monotonic())))
            if time.monotonic() >= t_report:
                t_report += 1.0
                st = rate_stats(np.asarray(stamps))
                fresh, seen = sub.received > seen, sub.received
                if st is None or not fresh:
                    print("no new messages", flush=True)
                    continue
                print(
                    f"average rate: {st.rate_hz:.3f}\n\tmin: {st.min_s:.3f}s max: {st.max_s:.3f}s "
                    f"std dev: {st.std_s:.5f}s window: {st.window}",
                    flush=True,
                )
    finally:
        bus.close()
    return 0
