"""sim_clock: the run's coordinator process (with the recorder as a component).

Connects to the Zenoh router at the endpoint (default tcp/127.0.0.1:7447) if one is
listening, otherwise embeds one there (loopback only, multicast scouting off).  Waits for
every expected node (guideway_node, vehicle_node, controller_node_<g>), runs the steps,
records every topic to MCAP, and ends the run.

Exit codes: 0 completed; 1 unstable (physical failure) or failed; 2 bad input; 130 interrupted.
"""
from __future__ import annotations

import argparse
import json
import signal
import sys
from pathlib import Path


def main(argv: list[str] | None = None) -> int:
    from maglev_sim import launch
    from maglev_sim.bus import create_bus
    from maglev_sim.bus.router import DEFAULT_ROUTER, ensure_router
    from maglev_sim.node_main import _split_ros_args, add_bus_args
    from maglev_sim.runtime import h_ns_of
    from maglev_sim.scenario import Scenario
    from maglev_sim.sim_clock import COMPLETED, INTERRUPTED, SimClock

    argv = list(sys.argv[1:] if argv is None else argv)
    own, _ros = _split_ros_args(argv)
    p = argparse.ArgumentParser(prog="sim_clock", description="lock-step sim clock of a maglev co-simulation run")
    p.add_argument("--scenario", required=True, help="scenario YAML of the run")
    p.add_argument("--params-file", action="append", default=[], help="accepted for symmetry; unused")
    p.add_argument("--record", help="write every topic to this MCAP file")
    p.add_argument("--overwrite", action="store_true", help="replace an existing --record file")
    p.add_argument("--stall-timeout-s", type=float, default=5.0,
                   help="no step acknowledged for this long [s] = the run fails naming the stalled nodes")
    p.add_argument("--discovery-timeout-s", type=float, default=60.0,
                   help="wait this long [s] for every expected node before failing")
    p.add_argument("--window", type=int, default=8, help="steps granted ahead of the slowest node")
    p.add_argument("--result", help="write the clock's result as JSON here")
    add_bus_args(p)
    args = p.parse_args(own)
    try:
        sc = Scenario.from_sources(args.scenario)
        sc, h, n_steps, n_groups = launch.resolve(sc)
        h_ns = h_ns_of(h)
        if args.window < 1:
            raise ValueError(f"--window {args.window} must be >= 1")
    except ValueError as exc:
        print(f"sim_clock: error: {exc}", file=sys.stderr)
        return 2
    # a signal only sets a flag: the clock stops the run and the recorder is closed in order
    signals_seen: list[str] = []
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda s, f: signals_seen.append(signal.Signals(s).name))
    endpoint = args.zenoh_router or DEFAULT_ROUTER
    try:
        router = ensure_router(endpoint, args.zenoh_config)
        kw = {"express": args.zenoh_express, "config_file": args.zenoh_config} if args.backend == "zenoh" else {}
        bus = create_bus(args.backend, domain_id=args.domain_id, router=endpoint, **kw)
    except (ConnectionError, ValueError) as exc:
        print(f"sim_clock: error: cannot reach or embed the Zenoh router at {endpoint}: {exc}", file=sys.stderr)
        return 1
    print(f"sim_clock: router {endpoint} ({'embedded' if router is not None else 'external'}); waiting for "
          f"{', '.join(launch.expected_nodes(n_groups))}", file=sys.stderr, flush=True)
    rec = None
    try:
        if args.record:
            try:
                rec = launch.open_recorder(bus, sc, Path(args.record), n_groups, h_ns, args.overwrite)
            except FileExistsError as exc:
                print(f"sim_clock: error: {exc}", file=sys.stderr)
                return 2
        clock = SimClock(bus, h_ns, n_steps, launch.expected_nodes(n_groups), window=args.window,
                         stall_timeout_s=args.stall_timeout_s, discovery_timeout_s=args.discovery_timeout_s,
                         recorder=rec, interrupted=lambda: signals_seen[0] if signals_seen else None)
        res = clock.run()
        out = res.as_dict()
        if rec is not None:
            out["recording_problems"] = rec.finish(res.completed_steps - 1, res.as_dict())
            out["recorded_messages"] = rec.count
    finally:
        if rec is not None:
            rec.close()
        bus.close()
        if router is not None:
            router.close()
    if args.result:
        Path(args.result).write_text(json.dumps(out, indent=2))
    if res.status == COMPLETED:
        print(f"sim_clock: run completed: {res.completed_steps} steps in {res.wall_time_s:.3f} s", file=sys.stderr)
        return 0
    print(f"sim_clock: run {res.status} after {res.completed_steps} steps: {res.error or res.unstable_cause}",
          file=sys.stderr)
    return 130 if res.status == INTERRUPTED else 1


if __name__ == "__main__":
    sys.exit(main())
