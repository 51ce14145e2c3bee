"""A direct run that records its bag (``maglev run --mode direct --record``).

The direct scheduler runs the step plan with plain calls; wrapped around each phase, the topics
its node would publish after it (:mod:`maglev_interfaces.topics`) are encoded by the nodes' own
encoders and codecs (:mod:`maglev_nodes.signals`) from the same role, inputs and outputs, in
place in one buffer (:class:`maglev_interfaces.codec.CdrBlock`), and each completed step goes in
one piece to the run's :class:`LockstepRecorder` (the same ordering, recording plan
and writer process as the bus modes).  So the bag's per-step messages are byte for byte those of
``--mode single`` and ``--mode processes`` (tested), without a bus: no message is delivered,
decoded or acknowledged, only encoded once for the file.  What a bus run has and this one has
not: the nodes' ``/diagnostics`` (there are no nodes).
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any, Callable

from maglev_cosim.bringup import RunModels
from maglev_cosim.plan import CONTROLLER, GUIDEWAY, VEHICLE, PhaseSpec
from maglev_cosim.scheduler import RunResult, StepRecord, run_single
from maglev_interfaces import topics as T
from maglev_interfaces.codec import CdrBlock
from maglev_nodes.record_plan import RECORD_ALL, RecordPlan
from maglev_nodes.signals import TopicLayout, before_and_after, encoder
from maglev_nodes.sim_clock_node import open_recorder, open_writer
from maglev_runtime.bus.inproc import InprocBus
from maglev_runtime.clock import COMPLETED, FAILED, INTERRUPTED, UNSTABLE, ClockResult
from maglev_runtime.recording.lockstep_recorder import LockstepRecorder

#: the node that runs instance i of a role (what the topic table names as publisher)
_NODE_OF: dict[str, Callable[[int], str]] = {
    GUIDEWAY: lambda i: T.GUIDEWAY_NODE,
    VEHICLE: lambda i: T.VEHICLE_NODE,
    CONTROLLER: T.controller_node_name,
}


class Interrupted(Exception):
    """The run was stopped by a signal after a completed step (``args[0]``: the signal)."""


class RecordingFailed(RuntimeError):
    """The bag could not be written (``args[0]``: the writer's error); the run stopped."""


class _StepEncoder:
    """Wraps the phases of a direct run so that each also encodes its node's topics into
    :attr:`block` as the node publishes them: those ``recorder`` records at step k, each over
    its previous step's message (the step goes to the recorder in one piece).
    """

    def __init__(self, models: RunModels, recorder: LockstepRecorder) -> None:
        shape = models.shape
        table = T.run_topics(shape.n_groups, shape.magnet_model)
        self.table = [t for t in table if t.name in recorder.step_topics]
        layout = TopicLayout(models)
        self.block = CdrBlock({t.name: layout.codec(t.name) for t in self.table})
        self.recorder = recorder

    def wrap(self, spec: PhaseSpec, i: int, role: Any, fn: Callable) -> Callable:
        node = _NODE_OF[spec.role](i)
        topics = [t.name for t in self.table if t.publisher == node and t.phase == spec.key]
        if not topics:
            return fn
        before, after = before_and_after(topics)
        put, records = self.block.put, self.recorder.records
        every = self.recorder.every
        fields = {topic: encoder(topic) for topic in topics}

        def encode(topics: list[str], k: int, ins: dict, outs: dict) -> None:
            for topic in topics:
                if every == 1 or records(topic, k):
                    put(topic, *fields[topic](role, ins, outs))

        def run(k: int, ins: dict) -> dict:
            encode(before, k, ins, {})
            outs = fn(k, ins)
            encode(after, k, ins, outs)
            return outs

        return run


def run_direct_recorded(
    models: RunModels,
    mcap: Path,
    plan: RecordPlan = RECORD_ALL,
    overwrite: bool = False,
    interrupted: Callable[[], str | None] | None = None,
    record_process: bool = True,
) -> RunResult:
    """The scenario of ``models`` run directly, recorded to ``mcap`` as ``plan`` says.

    ``interrupted()`` is asked after every step: a signal name stops the run there (the bag is
    closed with the steps done and an ``interrupted`` stop record) and raises
    :class:`Interrupted`.  A bag that cannot be written (its writer failed, the disk is full)
    stops the run and raises :class:`RecordingFailed`.  ``record_process``: the bag is written
    by a child process.
    """
    sc, shape = models.scenario, models.shape
    writer = open_writer(sc, mcap, shape, overwrite, plan, process=record_process)
    recorder = open_recorder(InprocBus(), writer, shape, plan)
    enc = _StepEncoder(models, recorder)
    done = [0]
    t0 = time.perf_counter()

    block, h_ns = enc.block, shape.h_ns

    def on_step(rec: StepRecord) -> None:
        recorder.record_block(rec.k, block.layout, block.data(rec.k * h_ns))
        try:
            recorder.flush(rec.k)
        except (OSError, RuntimeError) as exc:
            raise RecordingFailed(str(exc)) from exc
        done[0] = rec.k + 1
        sig = interrupted() if interrupted is not None else None
        if sig:
            raise Interrupted(sig)

    result = ClockResult(FAILED, 0, shape.n_steps, None, 0.0)
    recording_error = None  # the writer's, once it failed: no stop record is written then
    try:
        res = run_single(sc, on_step=on_step, models=models, wrap=enc.wrap)
        result.status = COMPLETED if res.steps_done == shape.n_steps else UNSTABLE
        result.unstable_cause = res.unstable_cause
    except Interrupted as exc:
        result.status, result.error = (
            INTERRUPTED,
            f"interrupted by {exc.args[0]} at step {done[0]}",
        )
        raise
    except RecordingFailed as exc:
        recording_error = str(exc)
        result.error = f"recording failed: {exc}"
        raise
    except BaseException as exc:  # a bug or Ctrl-C in library use: the bag says so
        result.error = f"{type(exc).__name__}: {exc}"
        raise
    finally:
        result.completed_steps = done[0]
        result.wall_time_s = time.perf_counter() - t0
        result.stopped_unix_ns = time.time_ns()
        _, err = recorder.end(result.completed_steps - 1, result.as_dict(), recording_error)
    if err is not None:
        raise RecordingFailed(err)
    return res
