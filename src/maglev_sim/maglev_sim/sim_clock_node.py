"""sim_clock: the run's coordinator process (with the recorder as a component).

Connects to the Zenoh router at the endpoint (default tcp/127.0.0.1:7447) if one is
listening, otherwise embeds one there (loopback only, multicast scouting off).
"""
from __future__ import annotations

import argparse
import json
import signal
import sys
import time
from pathlib import Path


def main(argv: list[str] | None = None) -> int:
    from maglev_sim import launch
    from maglev_sim.bus import create_bus
    from maglev_sim.bus.router import DEFAULT_ROUTER, ensure_router
    from maglev_sim.node_main import _split_ros_args, add_bus_args
    from maglev_sim.recording.mcap_writer import McapRunWriter
    from maglev_sim.recording.recorder import Recorder
    from maglev_sim.runtime import h_ns_of
    from maglev_sim.scenario import Scenario
    from maglev_sim.sim_clock import SimClock

    argv = list(sys.argv[1:] if argv is None else argv)
    own, _ros = _split_ros_args(argv)
    p = argparse.ArgumentParser(prog="sim_clock", description="lock-step sim clock of a maglev co-simulation run")
    p.add_argument("--scenario", required=True)
    p.add_argument("--params-file", action="append", default=[])
    p.add_argument("--record", help="write every topic to this MCAP file")
    p.add_argument("--overwrite", action="store_true")
    p.add_argument("--stall-timeout-s", type=float, default=5.0)
    p.add_argument("--discovery-timeout-s", type=float, default=60.0)
    p.add_argument("--window", type=int, default=8)
    p.add_argument("--result", help="write the clock's result as JSON here")
    add_bus_args(p)
    args = p.parse_args(own)
    try:
        sc = Scenario.from_sources(args.scenario)
        sc, h, n_steps, n_groups = launch.resolve(sc)
    except ValueError as exc:
        print(f"sim_clock: error: {exc}", file=sys.stderr)
        return 2
    endpoint = args.zenoh_router or DEFAULT_ROUTER
    router = ensure_router(endpoint)
    bus = create_bus(args.backend, domain_id=args.domain_id, router=endpoint)
    writer = rec = None
    restore = None
    if args.record:
        try:
            writer = McapRunWriter(args.record, metadata=sc.to_dict(), overwrite=args.overwrite)
        except FileExistsError as exc:
            print(f"sim_clock: error: {exc}", file=sys.stderr)
            return 2
        rec = Recorder(bus, writer, topics=launch.recorded_topics(n_groups))
    # a signal only sets a flag: the clock stops the run and the recorder is closed in order
    signals_seen: list[str] = []
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda s, f: signals_seen.append(signal.Signals(s).name))
    clock = SimClock(bus, h_ns_of(h), n_steps, launch.expected_nodes(n_groups), window=args.window,
                     stall_timeout_s=args.stall_timeout_s, discovery_timeout_s=args.discovery_timeout_s,
                     interrupted=lambda: signals_seen[0] if signals_seen else None)
    res = clock.run()
    try:
        if rec is not None:
            # messages of the last steps may still be in flight to the recorder
            expected = n_steps if res.error is None else None
            deadline = time.monotonic() + 2.0
            while expected is not None and time.monotonic() < deadline:
                bus.spin_once(0.05)
                if all(writer.stats.per_topic.get(t, 0) >= expected
                       for t, _ in launch.recorded_topics(n_groups) if t != "/clock"):
                    break
            bus.spin_once(0.05)
    finally:
        if rec is not None:
            rec.close()
        out = {"completed_steps": res.completed_steps, "error": res.error, "wall_time_s": res.wall_time_s,
               "discovery_s": res.discovery_s, "n_steps": n_steps, "last_done": res.per_node_last_step}
        if args.result:
            Path(args.result).write_text(json.dumps(out, indent=2))
        bus.close()
        if router is not None:
            router.close()
    if res.error:
        print(f"sim_clock: run failed: {res.error}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
