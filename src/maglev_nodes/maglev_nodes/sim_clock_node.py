"""sim_clock: the run's coordinator (with the recorder as a component).

Connects to the Zenoh router at the endpoint (default tcp/127.0.0.1:7447) if one is listening,
otherwise embeds one there (loopback only, multicast scouting off).  Waits for every expected
node (guideway_node, vehicle_node, controller_node_<g>), runs the steps, records every topic to
MCAP, and ends the run.

Exit codes: 0 completed; 1 unstable (physical failure) or failed; 2 bad input; 130 interrupted.
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
from pathlib import Path

from maglev_cosim.bringup import RunModels, RunShape, build_models, validate
from maglev_cosim.scenario import Scenario
from maglev_interfaces import msgs
from maglev_interfaces import topics as T
from maglev_interfaces.lockstep import TOPIC_DIAGNOSTICS
from maglev_nodes.node_container import build_nodes, check_names
from maglev_nodes.node_main import (
    add_bus_args,
    bus_kwargs,
    check_bus_args,
    report_exit,
    split_ros_args,
    worst_exit_code,
)
from maglev_nodes.record_plan import RECORD_ALL, SUMMARY_TOPICS, RecordPlan, record_plan
from maglev_runtime.bus import create_bus
from maglev_runtime.bus.base import Bus
from maglev_runtime.bus.router import DEFAULT_ROUTER, RouterHandle, ensure_router
from maglev_runtime.clock import (
    COMPLETED,
    DEFAULT_WINDOW,
    FAILED,
    INTERRUPTED,
    UNSTABLE,
    SimClock,
)
from maglev_runtime.executor import Executor
from maglev_runtime.heap import process_main
from maglev_runtime.recording.lockstep_recorder import LockstepRecorder
from maglev_runtime.recording.mcap_writer import RunWriter
from maglev_runtime.recording.writer_process import open_run_writer

NODE_NAME = "sim_clock"


def step_topics(n_groups: int, magnet_model: str = "coarse") -> list[tuple[str, str]]:
    """Topics that carry exactly one message per step (what the recorder checks step by step)."""
    return [(s.name, s.msg_type) for s in T.run_topics(n_groups, magnet_model)]


def recorded_topics(n_groups: int, magnet_model: str = "coarse") -> list[tuple[str, str]]:
    """Everything a run records: the per-step topics, /diagnostics and /clock."""
    return step_topics(n_groups, magnet_model) + [
        (TOPIC_DIAGNOSTICS, msgs.DIAGNOSTIC_ARRAY),
        ("/clock", msgs.CLOCK),
    ]


def open_writer(
    sc: Scenario,
    path: Path,
    shape: RunShape,
    overwrite: bool = False,
    plan: RecordPlan = RECORD_ALL,
    process: bool = True,
) -> RunWriter:
    """The run's MCAP writer for ``path`` (the scenario and the recording plan as metadata); in
    a child process if ``process`` (:func:`open_run_writer`: open it before the bus starts its
    threads).
    """
    # zstd chunks: ~5x smaller files; rosbag2's MCAP reader decompresses them
    return open_run_writer(
        path,
        process,
        metadata=sc.record(),
        overwrite=overwrite,
        compression="zstd",
        recording=plan.metadata(shape),
    )


def fed_topics(shape: RunShape, fed_by: list[str]) -> set[str]:
    """The data topics that the nodes ``fed_by`` publish (they come in record feeds)."""
    check_names(fed_by, shape.node_names, "--fed-by")
    return {
        t.name for t in T.run_topics(shape.n_groups, shape.magnet_model) if t.publisher in fed_by
    }


def open_recorder(
    bus: Bus,
    writer: RunWriter,
    shape: RunShape,
    plan: RecordPlan = RECORD_ALL,
    fed_by: list[str] = (),
) -> LockstepRecorder:
    """A :class:`LockstepRecorder` writing with ``writer`` what ``plan`` says (default: every
    topic at every step), the topics of the nodes ``fed_by`` from their record feeds; closes
    ``writer`` if it cannot be made.
    """
    try:
        return LockstepRecorder(
            bus,
            writer,
            plan.step_topics(shape),
            [(TOPIC_DIAGNOSTICS, msgs.DIAGNOSTIC_ARRAY)],
            shape.h_ns,
            every=plan.every,
            every_step=set(SUMMARY_TOPICS),
            fed=fed_topics(shape, list(fed_by)),
        )
    except Exception:
        writer.close()
        raise


class SimClockNode:
    """The sim clock of a run with its recorder (an executor node, see :class:`SimClock`).

    Parameters
    ----------
    bus : the run's bus
    sc, shape : the run's scenario and shape (step, steps, groups)
    record : MCAP file to record to (None: no recording)
    overwrite : replace an existing ``record`` file
    writer : the writer of ``record`` if already opened (:func:`open_writer`; the node closes
        it), else the node opens one
    window, stall_timeout_s, discovery_timeout_s, drain_s : see :class:`SimClock`
    plan : what the recorder records (default: every topic at every step)
    realtime : pace the run to wall time and report deadline misses (see :class:`SimClock`)
    fed_by : the nodes that feed the recorder (``--record-feed``): their topics are recorded
        from their feed messages
    """

    def __init__(
        self,
        bus: Bus,
        sc: Scenario,
        shape: RunShape,
        record: Path | None = None,
        overwrite: bool = False,
        window: int = DEFAULT_WINDOW,
        stall_timeout_s: float = 5.0,
        discovery_timeout_s: float = 60.0,
        drain_s: float = 3.0,
        plan: RecordPlan = RECORD_ALL,
        realtime: bool = False,
        writer: RunWriter | None = None,
        fed_by: list[str] = (),
    ) -> None:
        #: how long the executor may wait idle: a real-time clock wakes every quarter step
        self.idle_wait_s = min(0.05, shape.h_s / 4) if realtime else 0.05
        if writer is None and record is not None:
            writer = open_writer(sc, Path(record), shape, overwrite, plan)
        self.recorder = (
            open_recorder(bus, writer, shape, plan, fed_by) if writer is not None else None
        )
        try:
            self.clock = SimClock(
                bus,
                shape.h_ns,
                shape.n_steps,
                shape.node_names,
                window=window,
                stall_timeout_s=stall_timeout_s,
                discovery_timeout_s=discovery_timeout_s,
                recorder=self.recorder,
                drain_s=drain_s,
                realtime=realtime,
            )
        except Exception:
            self.close()
            raise
        self.name = self.clock.name

    # the executor's interface, delegated to the clock
    @property
    def done(self) -> bool:
        return self.clock.done

    def work(self) -> bool:
        return self.clock.work()

    def interrupt(self, signal_name: str) -> None:
        self.clock.interrupt(signal_name)

    def note_wait(self, dt_s: float) -> None:
        pass

    def finish(self) -> dict:
        """After the run: the clock's result with the recording's problems, the file closed.

        A recording that failed (while running, while writing the last steps or closing the
        file) fails a run that had completed or gone unstable: its bag is not whole.
        """
        if self.clock.result is None:  # the executor did not run the clock to its end
            self.clock.abort(INTERRUPTED, f"interrupted at step {self.clock.completed + 1}")
        res = self.clock.result
        if self.recorder is None:
            return res.as_dict()
        problems, err = self.recorder.end(
            res.completed_steps - 1, res.as_dict(), self.clock.recording_error
        )
        if err is not None:
            problems = [f"recording failed: {err}"]
            if res.status in (COMPLETED, UNSTABLE):
                res.status, res.error, res.failed_node = FAILED, problems[0], None
        out = res.as_dict()
        out["recording_problems"] = problems
        out["recorded_messages"] = self.recorder.count
        return out

    def close(self) -> None:
        if self.recorder is not None:
            self.recorder.close()


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="sim_clock", description="lock-step sim clock of a maglev co-simulation run"
    )
    p.add_argument("--scenario", required=True, help="scenario YAML of the run")
    p.add_argument(
        "--params-file", action="append", default=[], help="accepted for symmetry; unused"
    )
    p.add_argument("--record", help="write every topic to this MCAP file")
    p.add_argument("--overwrite", action="store_true", help="replace an existing --record file")
    p.add_argument(
        "--record-topics",
        metavar="PATTERNS",
        help="record only these per-step topics (comma separated names or shell patterns) and "
        "those the summary needs; default all",
    )
    p.add_argument(
        "--record-every",
        type=int,
        metavar="N",
        help="record the per-step topics every N-th step (the summary's at every step)",
    )
    p.add_argument(
        "--stall-timeout-s",
        type=float,
        default=5.0,
        help="no step acknowledged for this long [s] = the run fails naming the stalled nodes",
    )
    p.add_argument(
        "--discovery-timeout-s",
        type=float,
        default=60.0,
        help="wait this long [s] for every expected node before failing",
    )
    p.add_argument(
        "--window",
        type=int,
        default=DEFAULT_WINDOW,
        help=f"steps granted ahead of the slowest node (default {DEFAULT_WINDOW})",
    )
    p.add_argument(
        "--realtime",
        action="store_true",
        help="pace the run to wall time (step k granted at k h) and report deadline misses",
    )
    p.add_argument("--result", help="write the clock's result as JSON here")
    p.add_argument(
        "--compose",
        action="append",
        default=[],
        metavar="NODE",
        help="also host this node of the run in this process (repeatable; a composed layout: "
        "messages among the hosted nodes, the clock and the recorder stay in the process)",
    )
    p.add_argument(
        "--fed-by",
        action="append",
        default=[],
        metavar="NODE",
        help="this node's process feeds the recorder (it runs with --record-feed): its topics "
        "are recorded from its feed messages, which carry its acknowledgements (repeatable)",
    )
    add_bus_args(p)
    return p


def _load(
    args: argparse.Namespace,
) -> tuple[Scenario, RunShape, RecordPlan, RunModels | None]:
    """Scenario, shape, recording plan, and the cores when the clock hosts nodes."""
    sc = Scenario.from_sources(args.scenario)
    shape = validate(sc)
    if args.window < 1:
        raise ValueError(f"--window {args.window} must be >= 1")
    check_bus_args(args)
    check_names(args.compose, shape.node_names, "--compose")
    check_names(args.fed_by, shape.node_names, "--fed-by")
    hosted_fed = sorted(set(args.fed_by) & set(args.compose))
    if hosted_fed:
        raise ValueError(
            f"--fed-by {', '.join(hosted_fed)}: hosted here (--compose), so recorded in-process"
        )
    models = build_models(sc) if args.compose else None
    return sc, shape, record_plan(args.record_topics, args.record_every, shape), models


def _flag_signals() -> list[str]:
    """SIGINT/SIGTERM only append their name to the returned list (the run stops in order)."""
    signals: list[str] = []
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda s, _f: signals.append(signal.Signals(s).name))
    return signals


def _connect(args: argparse.Namespace, endpoint: str) -> tuple[RouterHandle | None, Bus]:
    """(embedded router or None, bus); raises ConnectionError/ValueError when neither reaching
    nor embedding a router works (an embedded router is closed again then).
    """
    router = ensure_router(endpoint, args.zenoh_config)
    kw = bus_kwargs(args, intra_process=bool(args.compose))
    try:
        bus = create_bus(args.backend, domain_id=args.domain_id, router=endpoint, **kw)
    except Exception:
        if router is not None:
            router.close()
        raise
    return router, bus


def _open_node(
    bus: Bus,
    sc: Scenario,
    shape: RunShape,
    args: argparse.Namespace,
    plan: RecordPlan,
    writer: RunWriter | None,
) -> SimClockNode:
    return SimClockNode(
        bus,
        sc,
        shape,
        args.record,
        args.overwrite,
        args.window,
        args.stall_timeout_s,
        args.discovery_timeout_s,
        plan=plan,
        realtime=args.realtime,
        writer=writer,
        fed_by=args.fed_by,
    )


def _spin(bus: Bus, node: SimClockNode, signals: list[str], hosted: list) -> dict:
    """Run the clock (and the ``hosted`` nodes, before it in each round) to its end (or the
    first signal); its result, the recorder closed.
    """
    try:
        Executor(
            bus,
            [h.ls for h in hosted] + [node],
            idle_wait_s=node.idle_wait_s,
            interrupted=lambda: signals[0] if signals else None,
            settle_heap=True,  # the clock waits for the nodes' discovery first
        ).spin()
    finally:
        out = node.finish()
    return out


def _report(node: SimClockNode) -> int:
    """Print the run's outcome; the exit code (see module docstring)."""
    res = node.clock.result
    if res.status == COMPLETED:
        print(
            f"sim_clock: run completed: {res.completed_steps} steps in {res.wall_time_s:.3f} s",
            file=sys.stderr,
        )
        return 0
    print(
        f"sim_clock: run {res.status} after {res.completed_steps} steps: "
        f"{res.error or res.unstable_cause}",
        file=sys.stderr,
    )
    return 130 if res.status == INTERRUPTED else 1


@process_main
def main(argv: list[str] | None = None) -> int:
    own, _ros = split_ros_args(list(sys.argv[1:] if argv is None else argv))
    args = _parser().parse_args(own)
    try:
        sc, shape, plan, models = _load(args)
    except ValueError as exc:
        print(f"sim_clock: error: {exc}", file=sys.stderr)
        return 2
    # a signal only sets a flag: the clock stops the run and the recorder is closed in order
    signals = _flag_signals()
    # the writer's process is forked before the middleware starts its threads
    try:
        writer = (
            open_writer(sc, Path(args.record), shape, args.overwrite, plan)
            if args.record
            else None
        )
    except FileExistsError as exc:
        print(f"sim_clock: error: {exc}", file=sys.stderr)
        return 2
    try:
        return _serve(args, sc, shape, plan, models, signals, writer)
    finally:
        # every path closes the bag, an unexpected error's too: at the process's end nothing
        # is left to a finaliser (heap.process_main skips the final collections)
        if writer is not None and not writer.closed:
            writer.close()


def _serve(
    args: argparse.Namespace,
    sc: Scenario,
    shape: RunShape,
    plan: RecordPlan,
    models: RunModels | None,
    signals: list[str],
    writer: RunWriter | None,
) -> int:
    """Connect, run the clock (and the nodes it hosts) to its end; the exit code."""
    endpoint = args.zenoh_router or DEFAULT_ROUTER
    try:
        router, bus = _connect(args, endpoint)
    except (ConnectionError, ValueError) as exc:
        if writer is not None:  # nothing was recorded: no bag is left behind
            writer.close()
            Path(args.record).unlink(missing_ok=True)
        print(
            f"sim_clock: error: cannot reach or embed the Zenoh router at {endpoint}: {exc}",
            file=sys.stderr,
        )
        return 1
    print(
        f"sim_clock: router {endpoint} ({'embedded' if router is not None else 'external'}); "
        "waiting for "
        f"{', '.join(shape.node_names)}",
        file=sys.stderr,
        flush=True,
    )
    try:
        node = _open_node(bus, sc, shape, args, plan, writer)
        try:
            hosted = build_nodes(args.compose, bus, models) if args.compose else []
        except ValueError as exc:
            node.finish()
            print(f"sim_clock: error: {exc}", file=sys.stderr)
            return 2
        out = _spin(bus, node, signals, hosted)
        hosted_rc = report_exit(hosted)
    finally:
        bus.close()
        if router is not None:
            router.close()
    if args.result:
        Path(args.result).write_text(json.dumps(out, indent=2))
    # the clock's own code, unless a node hosted here ended worse (e.g. no stop within linger)
    return worst_exit_code([_report(node), hosted_rc])


if __name__ == "__main__":
    sys.exit(main())
