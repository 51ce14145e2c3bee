"""``maglev run``: the train at constant speed over the infinite guideway.

Modes: ``processes`` (default: sim_clock, guideway_node, vehicle_node and one
controller_node per group as OS processes over Zenoh), ``single`` (the same nodes on the
in-process bus), ``direct`` (the scheduler calls the subsystems, no bus: fastest, for
studies; with ``--record`` it records the bus modes' per-step messages too).  The bus modes record
``DIR/run.mcap`` and compute ``DIR/summary.json`` from it.

Exit codes: 0 the run completed and was stable; 1 unstable (a gap left its safe window or
the state diverged) or the run failed (a node died, stalled, broke the topic contract);
2 bad input (parameters, options, existing output); 130 interrupted (SIGINT/SIGTERM).
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from maglev_app.fork_start import START_METHODS
from maglev_cosim import bringup
from maglev_cosim.scenario import Scenario
from maglev_cosim.scheduler import make_summary, run_single
from maglev_nodes.record_plan import RecordPlan, record_plan

if TYPE_CHECKING:
    from maglev_app.launch import LaunchResult

# The launcher, the recorder and the middleware are imported where a mode needs them: a direct
# run does without them (~0.1 s of imports, a tenth of its start-up).


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "run",
        help="simulate a scenario and write DIR/summary.json (+ recorded data)",
        description="Simulate the train at constant speed over the infinite elastic guideway, "
        "starting from the levitated equilibrium on undeflected beams.",
    )
    # the groups are added in the order --help has always listed the options
    _add_scenario_options(p)
    _add_runtime_options(p)
    _add_bringup_options(p)
    _add_step_options(p)
    _add_output_options(p)
    p.set_defaults(func=main)


def _add_scenario_options(p: argparse.ArgumentParser) -> None:
    """The scenario: file, speed, duration, guideway and controller groups."""
    p.add_argument(
        "--config", help="scenario YAML file (fields of maglev_cosim.scenario.Scenario)"
    )
    p.add_argument("--speed-kmh", type=float, help="train speed [km/h] (default 600)")
    p.add_argument("--duration-s", type=float, help="simulated time [s] (default 3)")
    p.add_argument(
        "--E-factor", dest="E_factor", type=float, help="Young's modulus factor E/E0 (default 1)"
    )
    p.add_argument(
        "--guideway", choices=["elastic", "rigid"], help="guideway model (default elastic)"
    )
    p.add_argument(
        "--groups",
        help="controller groups: per-section (default), per-magnet, all, or a group size",
    )
    p.add_argument(
        "--irregularity",
        metavar="FILE|NAME|none",
        help="the rail's built geometry: a profile file, a packaged profile (tve) or none "
        "(default: the scenario's, else none: plane beams; docs/guideway.md)",
    )
    p.add_argument(
        "--irregularity-seed",
        type=int,
        metavar="N",
        help="seed of the irregularity's random parts (replaces the profile's)",
    )
    p.add_argument(
        "--magnet-model",
        choices=["coarse", "fine"],
        help="coarse (default): one force per half magnet; fine: a force at every pole from a "
        "pole-resolved reluctance network (docs/magnet.md)",
    )


def _add_runtime_options(p: argparse.ArgumentParser) -> None:
    """The runtime and the bus it runs on: mode, Zenoh router and config, ROS domain."""
    p.add_argument(
        "--mode",
        choices=["processes", "single", "direct"],
        help="processes (default): one OS process per node over Zenoh; single: the same nodes "
        "in this "
        "process on the in-process bus; direct: no bus, the scheduler calls the subsystems",
    )
    p.add_argument(
        "--zenoh-router",
        default="tcp/127.0.0.1:7447",
        help="processes mode: router endpoint; the sim clock connects to a router listening there "
        "or embeds one (default tcp/127.0.0.1:7447, loopback)",
    )
    p.add_argument(
        "--zenoh-config",
        default=None,
        metavar="FILE",
        help="processes mode: JSON5 Zenoh config (TLS, user/password) given to every process, "
        "for runs across machines (docs/security.md)",
    )
    p.add_argument(
        "--domain-id",
        type=int,
        default=None,
        help="ROS_DOMAIN_ID for the processes (default: env, else 0)",
    )


def _add_bringup_options(p: argparse.ArgumentParser) -> None:
    """How a bus run is brought up and supervised: timeouts, batching, nodes started by hand."""
    p.add_argument(
        "--discovery-timeout-s",
        type=float,
        default=60.0,
        help="processes mode: wait this long [s] for every node to appear",
    )
    p.add_argument(
        "--stall-timeout-s",
        type=float,
        default=5.0,
        help="a node that acknowledges no step for this long [s] fails the run",
    )
    p.add_argument(
        "--realtime",
        action="store_true",
        help="bus modes: pace the sim clock to wall time (RTF held at 1 where the nodes keep up) "
        "and report every node's deadline misses in summary.json (hardware or a controller in "
        "the loop: with --external; docs/runtime.md)",
    )
    p.add_argument(
        "--zenoh-express",
        action="store_true",
        help="processes mode: send each sample at once instead of letting Zenoh batch them",
    )
    p.add_argument(
        "--layout",
        default="per-node",
        metavar="per-node|composed|container|FILE",
        help="processes mode: which nodes share an OS process: per-node (default, one each), "
        "composed (clock + recorder + guideway + vehicle in one, the controllers in another), "
        "container (every node in one, the clock + recorder in another) or a layout YAML file; "
        "intra-process delivery inside each process (docs/runtime.md)",
    )
    p.add_argument(
        "--start-method",
        choices=START_METHODS,
        default=None,
        help="processes mode: fork (default) every process from this one once it has imported "
        "the node executables and loaded their kernels, or exec each as its own `python -m` "
        "executable (docs/runtime.md)",
    )
    p.add_argument(
        "--record-feed",
        choices=("on", "off"),
        default=None,
        help="processes mode: on (default): a process that publishes a topic nobody in the sim "
        "clock's process reads sends the recorder each step's messages and its acknowledgements "
        "as one message, and one whose topics another such process reads at every step (per-"
        "node: a controller's, read by the vehicle) is relayed in that one's; off: the recorder "
        "subscribes to every topic (docs/runtime.md)",
    )
    p.add_argument(
        "--external",
        action="append",
        default=[],
        metavar="NODE",
        help="processes mode: do not start this node (e.g. controller_node_2); start it by hand "
        "with "
        "scripts/start_node.sh --scenario DIR/scenario.yaml (repeatable)",
    )


def _add_step_options(p: argparse.ArgumentParser) -> None:
    """The co-simulation step, the controller's computation delay and the initial state."""
    p.add_argument("--step-s", type=float, help="co-simulation step = controller sample time [s]")
    p.add_argument(
        "--control-delay-steps",
        type=int,
        metavar="N",
        help="computation delay of the control units [steps]: the voltage computed from the "
        "samples at t_k acts from t_k+N; a multiple of the steps per controller sample "
        "(default 1; 0: none)",
    )
    p.add_argument(
        "--initial-gap-offset-m",
        type=float,
        help="start every magnet this far off the nominal gap",
    )


def _add_output_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument(
        "--record",
        action="store_true",
        help="direct mode: also record DIR/run.mcap, with the per-step messages the bus modes "
        "record (byte for byte), encoded straight from the phases (the bus modes always record)",
    )
    p.add_argument(
        "--bag-writer",
        choices=["process", "thread"],
        default=None,
        help="--mode single and direct --record: the bag is written by a child process "
        "(default: faster where a core is idle) or by the run's own thread (faster where every "
        "core is busy, e.g. sweeps with as many jobs as cores: maglev sweep chooses it); "
        "processes mode: always a child process of the sim clock",
    )
    p.add_argument(
        "--record-topics",
        metavar="PATTERNS",
        help="recorded runs: record only these per-step topics (comma separated names or shell "
        "patterns, e.g. '/vehicle/*') besides those summary.json needs (default: all)",
    )
    p.add_argument(
        "--record-every",
        type=int,
        metavar="N",
        help="recorded runs: record the per-step topics at every N-th step only; those "
        "summary.json needs at every step (default 1; the bag's metadata says so)",
    )
    p.add_argument(
        "--overwrite", action="store_true", help="allow writing into an existing run directory"
    )
    p.add_argument("--quiet", action="store_true")


def _number_option(name: str, value, lo: float, hi: float) -> None:
    if value is not None and not (np.isfinite(value) and lo < value <= hi):
        raise ValueError(f"option {name} = {value!r} is out of range ({lo:g}, {hi:g}]")


def validate_options(args: argparse.Namespace, shape: bringup.RunShape) -> RecordPlan:
    """The options of ``maglev run`` (the scenario is checked by
    :func:`maglev_cosim.bringup.validate`); the recording plan they give.
    """
    _number_option("--discovery-timeout-s", args.discovery_timeout_s, 0.0, 86400.0)
    _number_option("--stall-timeout-s", args.stall_timeout_s, 0.0, 86400.0)
    if args.zenoh_config is not None:
        from maglev_runtime.bus.router import load_config_file

        load_config_file(args.zenoh_config)
    if args.domain_id is not None and not 0 <= args.domain_id <= 232:
        raise ValueError(f"option --domain-id = {args.domain_id} is out of range [0, 232]")
    plan = record_plan(args.record_topics, args.record_every, shape)
    direct = args.mode == "direct"
    if args.record and not direct:
        raise ValueError("--record: direct mode only (the bus modes always record)")
    if (args.record_topics is not None or args.record_every is not None) and direct:
        if not args.record:
            raise ValueError("--record-topics/--record-every: direct mode records with --record")
    if args.realtime and args.mode == "direct":
        raise ValueError("--realtime: the bus modes only (direct mode has no sim clock)")
    bad = sorted(set(args.external or ()) - set(shape.node_names))
    if bad:
        raise ValueError(
            f"option --external {', '.join(bad)}: not a node of this run; allowed: "
            f"{sorted(shape.node_names)}"
        )
    return plan


def _check_out(out: Path, overwrite: bool) -> None:
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {out}: exists and is not a directory")
    if out.exists() and any(out.iterdir()) and not overwrite:
        raise ValueError(f"--out {out}: directory exists and is not empty (use --overwrite)")
    out.mkdir(parents=True, exist_ok=True)
    if overwrite:
        for name in (
            "run.mcap",
            "summary.json",
            "clock_result.json",
            "timeseries.npz",
            "metadata.yaml",
        ):
            (out / name).unlink(missing_ok=True)


#: summary entries too long for the console (in summary.json): the scenario, the nodes and
#: the 48-entry per-half-magnet tables
_NOT_PRINTED = (
    "scenario",
    "nodes",
    "max_rel_gap_error_by_half_magnet",
    "magnet_motion_amplitude_by_half_magnet_m",
)


def _print(summ: dict, quiet: bool) -> None:
    if not quiet:
        print(json.dumps({k: v for k, v in summ.items() if k not in _NOT_PRINTED}, indent=2))


def run_direct(sc: Scenario, out: Path, models: bringup.RunModels | None = None) -> dict:
    """The direct scheduler on ``models`` (built from ``sc`` if None: main has built them to
    validate the scenario, and building them again cost ~0.13 s per run).
    """
    res = run_single(sc, models=models)
    _save_series(res, out)
    return make_summary(res)


def _save_series(res, out: Path) -> None:
    """``out/timeseries.npz``: the direct run's per-step series.

    Not compressed: float series compress by ~15 % (3.9 -> 3.35 MB for 2 s at 600 km/h) at
    0.13 s, a quarter of such a direct run's own time; writing them takes 5 ms.
    """
    np.savez(
        out / "timeseries.npz",
        **{k: v for k, v in res.series.items() if isinstance(v, np.ndarray)},
    )


def run_direct_bag(
    models: bringup.RunModels, out: Path, plan: RecordPlan, interrupted, record_process: bool
) -> dict:
    """``--mode direct --record``: the direct run's summary and series (as without
    ``--record``) and ``out/run.mcap``; an interrupted run's summary is the bag's.
    """
    from maglev_app.recorded_direct import Interrupted, RecordingFailed, run_direct_recorded
    from maglev_app.results import summary_from_mcap

    mcap = out / "run.mcap"
    try:
        res = run_direct_recorded(
            models, mcap, plan, True, interrupted, record_process=record_process
        )
    except Interrupted:
        summ = summary_from_mcap(mcap, models.mech)
    except RecordingFailed as exc:  # the run stopped: what the bag holds, and why it failed
        try:
            summ = summary_from_mcap(mcap, models.mech)
        except Exception:  # noqa: BLE001 - a bag too broken to summarise
            summ = {"stable": False, "sim_steps": 0}
        summ.update(status="failed", stable=False, error=f"recording failed: {exc}")
    else:
        _save_series(res, out)
        summ = make_summary(res)
        summ["recorded_steps"] = int(res.steps_done)
    if plan.limited:
        summ["recording"] = plan.metadata(models.shape)
    return summ


def run_bus(
    sc: Scenario,
    out: Path,
    args: argparse.Namespace,
    interrupted,
    plan: RecordPlan,
    shape: bringup.RunShape,
) -> tuple[dict, LaunchResult]:
    from maglev_app import launch
    from maglev_app.results import summary_from_mcap

    if sc.mode == "single":
        res = launch.run_single_nodes(
            sc,
            out,
            overwrite=True,
            stall_timeout_s=args.stall_timeout_s,
            interrupted=interrupted,
            record=plan,
            realtime=args.realtime,
            record_process=args.bag_writer != "thread",
        )
    else:
        res = launch.run_processes(
            sc,
            out,
            router=args.zenoh_router,
            domain_id=args.domain_id,
            overwrite=True,
            stall_timeout_s=args.stall_timeout_s,
            discovery_timeout_s=args.discovery_timeout_s,
            external=tuple(args.external),
            interrupted=interrupted,
            zenoh_express=args.zenoh_express,
            zenoh_config=args.zenoh_config,
            record=plan,
            realtime=args.realtime,
            layout=args.layout,
            start_method=args.start_method or "fork",
            record_feed=args.record_feed != "off",
        )
    if res.mcap.exists():
        summ = summary_from_mcap(res.mcap)
        if plan.limited:
            summ["recording"] = plan.metadata(shape)
        if res.clock.get("realtime"):
            summ["realtime"] = res.clock["realtime"]
    else:
        summ = {"stable": False, "status": res.status, "error": res.error, "sim_steps": 0}
    summ["status"] = res.status
    summ["error"] = res.error
    if res.status != "completed":
        summ["stable"] = False
        _add_waiting_for(summ, res.counters)  # what each node still waited for when it stopped
    if res.processes:
        summ["exit_codes"] = res.processes
    if res.layout is not None:
        summ["layout"] = res.layout
    return summ, res


def _add_waiting_for(summ: dict, counters: dict[str, dict]) -> None:
    """``summ["nodes"][node]["waiting_for"]``: the step and the input topics each node had not
    received when it stopped (its exit line; none for a node that had all it needed).
    """
    for node, c in sorted(counters.items()):
        w = c.get("waiting_for")
        if isinstance(w, dict):
            summ.setdefault("nodes", {}).setdefault(node, {})["waiting_for"] = w


def _check_processes_options(args: argparse.Namespace, mode: str) -> None:
    """ValueError when an option of the processes mode is given to another mode or is bad."""
    if args.external and mode != "processes":
        raise ValueError("--external is only meaningful with --mode processes")
    if args.layout != "per-node" and mode != "processes":
        raise ValueError("--layout is only meaningful with --mode processes")
    if args.start_method is not None and mode != "processes":
        raise ValueError("--start-method is only meaningful with --mode processes")
    if args.record_feed is not None and mode != "processes":
        raise ValueError("--record-feed is only meaningful with --mode processes")
    if args.bag_writer is not None and (
        mode == "processes" or (mode == "direct" and not args.record)
    ):
        raise ValueError(
            "--bag-writer: --mode single or --mode direct --record only (processes mode: the "
            "sim clock's child process writes the bag)"
        )
    if mode == "processes":
        from maglev_runtime.bus.router import parse_tcp_endpoint

        parse_tcp_endpoint(args.zenoh_router)


def main(args: argparse.Namespace) -> int:
    sc = Scenario.from_sources(
        args.config,
        speed_kmh=args.speed_kmh,
        duration_s=args.duration_s,
        E_factor=args.E_factor,
        guideway=args.guideway,
        groups=args.groups,
        mode=None if args.mode == "direct" else args.mode,
        step_s=args.step_s,
        control_delay_steps=args.control_delay_steps,
        initial_gap_offset_m=args.initial_gap_offset_m,
        irregularity=args.irregularity,
        magnet_model=args.magnet_model,
    ).with_irregularity_seed(args.irregularity_seed)
    mode = args.mode or sc.mode
    _check_processes_options(args, mode)
    models = bringup.build_models(sc)  # = bringup.validate(sc), and the delay checked on it
    bringup.control_delay_samples(models)
    plan = validate_options(args, models.shape)
    if mode == "processes":
        from maglev_app.layout import parse_layout

        parse_layout(args.layout, models.shape, tuple(args.external))
    out = Path(args.out)
    _check_out(out, args.overwrite)
    # SIGINT/SIGTERM only set a flag: the run is stopped in order and the MCAP closed
    seen: list[str] = []
    old = {}
    for sig in (signal.SIGINT, signal.SIGTERM):
        old[sig] = signal.signal(sig, lambda s, f: seen.append(signal.Signals(s).name))
    try:
        if mode == "direct" and args.record:
            summ = run_direct_bag(
                models, out, plan, lambda: seen[0] if seen else None, args.bag_writer != "thread"
            )
        elif mode == "direct":
            signal.signal(signal.SIGINT, old[signal.SIGINT])
            summ = run_direct(sc, out, models)
        else:
            summ, _res = run_bus(
                sc, out, args, lambda: seen[0] if seen else None, plan, models.shape
            )
        # before the handlers are restored: a signal now must not lose the summary
        (out / "summary.json").write_text(json.dumps(summ, indent=2, sort_keys=False, default=str))
    finally:
        for sig, h in old.items():
            signal.signal(sig, h)
    _print(summ, args.quiet)
    return _exit_code(summ)


def _exit_code(summ: dict) -> int:
    """The exit code of a run's summary (module docstring), its reason on stderr."""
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
