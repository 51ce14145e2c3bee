"""``maglev run``: the train at constant speed over the infinite guideway.

Modes: ``processes`` (default: sim_clock, guideway_node, vehicle_node and one
controller_node per group as OS processes over Zenoh), ``single`` (the same nodes on the
in-process bus), ``direct`` (the scheduler calls the subsystems, no bus: fastest, for
studies).  The bus modes record ``DIR/run.mcap`` and compute ``DIR/summary.json`` from it.

Exit codes: 0 the run completed and was stable; 1 unstable (a gap left its safe window or
the state diverged) or the run failed (a node died, stalled, broke the topic contract);
2 bad input (parameters, options, existing output); 130 interrupted (SIGINT/SIGTERM).
"""
from __future__ import annotations

import json
import signal
import sys
from pathlib import Path

import numpy as np

from maglev_sim.scenario import Scenario


def register(sub) -> None:
    p = sub.add_parser("run", help="simulate a scenario and write DIR/summary.json (+ recorded data)",
                       description="Simulate the train at constant speed over the infinite elastic guideway, "
                                   "starting from the levitated equilibrium on undeflected beams.")
    p.add_argument("--config", help="scenario YAML file (fields of maglev_sim.scenario.Scenario)")
    p.add_argument("--speed-kmh", type=float, help="train speed [km/h] (default 600)")
    p.add_argument("--duration-s", type=float, help="simulated time [s] (default 3)")
    p.add_argument("--E-factor", dest="E_factor", type=float, help="Young's modulus factor E/E0 (default 1)")
    p.add_argument("--guideway", choices=["elastic", "rigid"], help="guideway model (default elastic)")
    p.add_argument("--groups", help="controller groups: per-section (default), per-magnet, all, or a group size")
    p.add_argument("--mode", choices=["processes", "single", "direct"],
                   help="processes (default): one OS process per node over Zenoh; single: the same nodes in this "
                        "process on the in-process bus; direct: no bus, the scheduler calls the subsystems")
    p.add_argument("--zenoh-router", default="tcp/127.0.0.1:7447",
                   help="processes mode: router endpoint; the sim clock connects to a router listening there "
                        "or embeds one (default tcp/127.0.0.1:7447, loopback)")
    p.add_argument("--zenoh-config", default=None, metavar="FILE",
                   help="processes mode: JSON5 Zenoh config (TLS, user/password) given to every process, "
                        "for runs across machines (docs/security.md)")
    p.add_argument("--domain-id", type=int, default=None, help="ROS_DOMAIN_ID for the processes (default: env, else 0)")
    p.add_argument("--discovery-timeout-s", type=float, default=60.0,
                   help="processes mode: wait this long [s] for every node to appear")
    p.add_argument("--stall-timeout-s", type=float, default=5.0,
                   help="a node that acknowledges no step for this long [s] fails the run")
    p.add_argument("--zenoh-express", action="store_true",
                   help="processes mode: send each sample at once instead of letting Zenoh batch them")
    p.add_argument("--external", action="append", default=[], metavar="NODE",
                   help="processes mode: do not start this node (e.g. controller_node_2); start it by hand with "
                        "scripts/start_node.sh --scenario DIR/scenario.yaml (repeatable)")
    p.add_argument("--step-s", type=float, help="co-simulation step = controller sample time [s]")
    p.add_argument("--initial-gap-offset-m", type=float, help="start every magnet this far off the nominal gap")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--overwrite", action="store_true", help="allow writing into an existing run directory")
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(func=main)


def make_summary(res) -> dict:
    from maglev_sim.metrics import reference_half_magnets, summarize

    sc, m = res.scenario, res.models
    s = res.series
    refs = reference_half_magnets(m.mech.gmu_x_m, m.mech.length_m)
    summ = {
        "speed_kmh": sc.speed_kmh,
        "duration_s": sc.duration_s,
        "E_factor": sc.E_factor,
        "guideway": sc.guideway,
        "stable": bool(res.stable),
        "unstable_cause": res.unstable_cause,
    }
    summ.update(summarize(t_s=s["t_s"], gap_gmu_m=s["gap_gmu_m"], z_gmu_m=s["z_gmu_m"], s_des_m=m.mech.s_des_m,
                          refs=refs, midspan_max_m=s["midspan_max_m"], carbody_acc_m_s2=s.get("carbody_acc_m_s2")))
    sim_time = res.steps_done * m.h_s
    summ.update({
        "sim_steps": int(res.steps_done),
        "step_s": m.h_s,
        "simulated_s": sim_time,
        "wall_time_s": res.wall_time_s,
        "real_time_factor": sim_time / res.wall_time_s if res.wall_time_s > 0 else float("inf"),
        "controller": {
            "groups": len(res.controller_stats),
            "qp_solves": int(sum(c.get("qp_solves", 0) for c in res.controller_stats)),
            "failures": int(sum(c.get("failures", 0) for c in res.controller_stats)),
        },
        "mode": sc.mode,
        "scenario": sc.to_dict(),
    })
    return summ


#: keys a vehicle_node parameter file may hold (mechanics, node, magnet model)
VEHICLE_NODE_KEYS = ("vehicle_file", "payload_factor", "nominal_gap_m", "hold_stiffness_n_per_m",
                     "chopper_current_max_a", "magnet")


def _labelled(label: str, fn, *a, **kw):
    """Call ``fn``; any error it raises on bad input becomes a ValueError starting with ``label``
    (the file), so that the message names the file as well as the field, value and range."""
    try:
        return fn(*a, **kw)
    except FileNotFoundError as exc:
        raise ValueError(f"{label}: file not found ({exc.filename})") from None
    except ValueError as exc:
        msg = str(exc)
        raise ValueError(msg if msg.startswith(str(label)) else f"{label}: {msg}") from None
    except (TypeError, KeyError, AttributeError, IndexError) as exc:
        # a value of the wrong shape (a list where a mapping belongs, ...) reached a constructor
        raise ValueError(f"{label}: invalid content ({type(exc).__name__}: {exc})") from None


def _number_option(name: str, value, lo: float, hi: float) -> None:
    if value is not None and not (np.isfinite(value) and lo < value <= hi):
        raise ValueError(f"option {name} = {value!r} is out of range ({lo:g}, {hi:g}]")


def validate_inputs(sc: Scenario, args=None) -> dict:
    """Check every parameter source of a run before anything starts (no directory, no process).

    Builds what every node builds (vehicle topology and mechanics, magnet model, guideway
    parameters, controller parameters, step size, groups) and reads every parameter file the
    scenario names; returns ``{"h_s", "n_steps", "n_groups"}``.  Raises ValueError naming the
    file (or option), the field, the value and the allowed range.
    """
    from maglev_control.params import MPCParams
    from maglev_guideway.params import GuidewayParams, default_config_path as gw_default
    from maglev_sim import bringup, launch
    from maglev_sim.runtime import h_ns_of
    from maglev_vehicle.magnet_params import MagnetParams
    from maglev_vehicle.mechanics import PARAMS_FILE, VehicleMechanics, read_node_params

    src = sc.source
    for f in sc.vehicle_params:
        raw = _labelled(f, read_node_params, f)
        unknown = sorted(set(raw) - set(VEHICLE_NODE_KEYS))
        if unknown:
            raise ValueError(f"{f}: vehicle_node.{unknown[0]} = {raw[unknown[0]]!r}: unknown parameter "
                             f"(allowed: {', '.join(VEHICLE_NODE_KEYS)})")
        if "magnet" in raw:
            _labelled(f, MagnetParams.from_yaml, f)
        if set(raw) & {"vehicle_file", "payload_factor", "nominal_gap_m", "hold_stiffness_n_per_m"}:
            _labelled(f, VehicleMechanics.from_params, f)
    if sc.guideway_params is not None:
        _labelled(sc.guideway_params, GuidewayParams.from_yaml, sc.guideway_params, E_factor=sc.E_factor)
    if sc.controller_params is not None:
        _labelled(sc.controller_params, MPCParams.from_yaml, sc.controller_params)
    veh_label = (f"{src}: vehicle_file {sc.vehicle_file}" if sc.vehicle_file is not None
                 else (sc.vehicle_params[0] if sc.vehicle_params else str(PARAMS_FILE)))
    mech, _mag = _labelled(veh_label, bringup.build_vehicle, sc)
    _labelled(sc.vehicle_params[0] if sc.vehicle_params else PARAMS_FILE, bringup.chopper_current_max_a, sc)
    _labelled(sc.guideway_params or gw_default(), bringup.build_guideway, sc, mech.length_m)
    mpc = _labelled(sc.controller_params or "controller_node.yaml", bringup.build_controller_params, sc)
    h = _labelled(src, bringup.step_size, sc, mpc)
    _labelled(src, h_ns_of, h)
    _labelled(src, bringup.control_every, mpc, h)
    groups = _labelled(src, bringup.build_groups, sc, mech)
    for ld in sc.section_loads:
        if ld.section >= mech.n_sections:
            raise ValueError(f"{src}: field 'section_loads[].section' = {ld.section} is out of range "
                             f"[0, {mech.n_sections - 1}]")
    if args is not None:
        _number_option("--discovery-timeout-s", getattr(args, "discovery_timeout_s", None), 0.0, 86400.0)
        _number_option("--stall-timeout-s", getattr(args, "stall_timeout_s", None), 0.0, 86400.0)
        if getattr(args, "zenoh_config", None) is not None:
            from maglev_sim.bus.router import load_config_file

            load_config_file(args.zenoh_config)
        if getattr(args, "domain_id", None) is not None and not 0 <= args.domain_id <= 232:
            raise ValueError(f"option --domain-id = {args.domain_id} is out of range [0, 232]")
        known = set(launch.expected_nodes(len(groups)))
        bad = sorted(set(getattr(args, "external", ()) or ()) - known)
        if bad:
            raise ValueError(f"option --external {', '.join(bad)}: not a node of this run; allowed: {sorted(known)}")
    return {"h_s": h, "n_steps": int(round(sc.duration_s / h)), "n_groups": len(groups)}


def _check_out(out: Path, overwrite: bool) -> None:
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {out}: exists and is not a directory")
    if out.exists() and any(out.iterdir()) and not overwrite:
        raise ValueError(f"--out {out}: directory exists and is not empty (use --overwrite)")
    out.mkdir(parents=True, exist_ok=True)
    if overwrite:
        for name in ("run.mcap", "summary.json", "clock_result.json", "timeseries.npz", "metadata.yaml"):
            (out / name).unlink(missing_ok=True)


def _print(summ: dict, quiet: bool) -> None:
    if not quiet:
        print(json.dumps({k: v for k, v in summ.items() if k not in ("scenario", "nodes")}, indent=2))


def run_direct(sc: Scenario, out: Path) -> dict:
    from maglev_sim.cosim.scheduler import run_single

    res = run_single(sc)
    summ = make_summary(res)
    summ["status"] = "completed" if res.stable else "unstable"
    summ["mode"] = "direct"
    np.savez_compressed(out / "timeseries.npz", **{k: v for k, v in res.series.items() if isinstance(v, np.ndarray)})
    return summ


def run_bus(sc: Scenario, out: Path, args, interrupted) -> tuple[dict, object]:
    from maglev_sim import launch
    from maglev_sim.results import summary_from_mcap

    if sc.mode == "single":
        res = launch.run_single_nodes(sc, out, overwrite=True, stall_timeout_s=args.stall_timeout_s,
                                      interrupted=interrupted)
    else:
        res = launch.run_processes(sc, out, router=args.zenoh_router, domain_id=args.domain_id, overwrite=True,
                                   stall_timeout_s=args.stall_timeout_s,
                                   discovery_timeout_s=args.discovery_timeout_s,
                                   external=tuple(args.external), interrupted=interrupted,
                                   zenoh_express=args.zenoh_express, zenoh_config=args.zenoh_config)
    if res.mcap.exists():
        summ = summary_from_mcap(res.mcap)
    else:
        summ = {"stable": False, "status": res.status, "error": res.error, "sim_steps": 0}
    summ["status"] = res.status
    summ["error"] = res.error
    if res.status != "completed":
        summ["stable"] = False
    if res.processes:
        summ["exit_codes"] = res.processes
    return summ, res


def main(args) -> int:
    sc = Scenario.from_sources(args.config, speed_kmh=args.speed_kmh, duration_s=args.duration_s,
                               E_factor=args.E_factor, guideway=args.guideway, groups=args.groups,
                               mode=None if args.mode == "direct" else args.mode, step_s=args.step_s,
                               initial_gap_offset_m=args.initial_gap_offset_m)
    mode = args.mode or sc.mode
    if args.external and mode != "processes":
        raise ValueError("--external is only meaningful with --mode processes")
    if mode == "processes":
        from maglev_sim.bus.router import parse_tcp_endpoint

        parse_tcp_endpoint(args.zenoh_router)
    validate_inputs(sc, args)
    out = Path(args.out)
    _check_out(out, args.overwrite)
    # SIGINT/SIGTERM only set a flag: the run is stopped in order and the MCAP closed
    seen: list[str] = []
    old = {}
    for sig in (signal.SIGINT, signal.SIGTERM):
        old[sig] = signal.signal(sig, lambda s, f: seen.append(signal.Signals(s).name))
    try:
        if mode == "direct":
            signal.signal(signal.SIGINT, old[signal.SIGINT])
            summ = run_direct(sc, out)
        else:
            summ, _res = run_bus(sc, out, args, lambda: seen[0] if seen else None)
    finally:
        for sig, h in old.items():
            signal.signal(sig, h)
    (out / "summary.json").write_text(json.dumps(summ, indent=2, sort_keys=False, default=str))
    _print(summ, args.quiet)
    if summ.get("status") == "interrupted":
        print(f"maglev run: {summ.get('error')}", file=sys.stderr)
        return 130
    if summ.get("status") == "failed":
        print(f"maglev run: run failed: {summ.get('error')}", file=sys.stderr)
        return 1
    if not summ["stable"]:
        print(f"maglev run: unstable: {summ.get('unstable_cause')}", file=sys.stderr)
        return 1
    return 0
