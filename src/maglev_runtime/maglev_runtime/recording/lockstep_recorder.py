"""The lock-step recorder: a run's MCAP written step by step, deterministically."""

from __future__ import annotations

import time
from typing import Callable

from maglev_interfaces import msgs
from maglev_interfaces.lockstep import (
    STRING,
    TOPIC_CLOCK,
    TOPIC_CONTROL,
    TOPIC_DIAGNOSTICS,
    TOPIC_DONE,
    control_msg,
)
from maglev_interfaces.qos import QOS_CLOCK, QOS_LOCKSTEP
from maglev_interfaces.record_feed import TOPIC_RECORD_FEED, UINT8_MULTI_ARRAY, FeedReader
from maglev_runtime.bus.base import Bus
from maglev_runtime.recording.mcap_writer import RunWriter, default_qos
from maglev_runtime.recording.recorder import Recorder, stamp_ns_from_cdr

#: more completed steps than this left unwritten while a fed topic has never come in a feed fail
#: the run
FEED_SILENCE_STEPS = 100
#: bytes of the shortest stamped CDR message: encapsulation header and builtin_interfaces/Time
_STAMPED_CDR_MIN = 12


class MissingFeed(RuntimeError):
    """A fed topic never came in a record feed (its node does not feed): the run cannot be
    recorded whole, though the bag can still be closed with what it has.
    """


class LockstepRecorder(Recorder):
    """Records a lock-stepped run step by step, deterministically.

    Messages of the per-step topics are buffered by their stamp and written when the clock
    has completed the step and every per-step topic has its message for it, topic by topic
    in a fixed order, followed by ``/clock``.  So the file holds exactly the steps every node
    completed, in the same order whatever order the bus delivered them in, and a run's
    files from ``--mode single`` and ``--mode processes`` carry the same messages.
    ``/clock`` is written by the clock itself (its bus topic is best effort and may drop).
    Other topics (``/diagnostics``) are written in stamp order with the step they belong to,
    or at once if they arrive later.

    ``fed``: per-step topics whose publishers feed the recorder
    (:mod:`maglev_runtime.recording.feed`): they are taken from the feed messages on
    ``/maglev/record_feed`` instead of their own keys.

    ``every`` > 1 records the per-step topics only at steps k with k % every == 0, except those
    in ``every_step`` (default: all of them), which are recorded at every step; ``/clock`` is
    written for every step.
    """

    def __init__(
        self,
        bus: Bus,
        writer: RunWriter,
        step_topics: list[tuple[str, str]],
        other_topics: list[tuple[str, str]],
        h_ns: int,
        every: int = 1,
        every_step: set[str] | None = None,
        fed: set[str] | frozenset[str] = frozenset(),
    ) -> None:
        self.h_ns = int(h_ns)
        self.step_topics = [t for t, _ in step_topics]
        self._types = dict(step_topics + other_topics)
        self._step_set = set(self.step_topics)
        if not isinstance(every, int) or every < 1:
            raise ValueError(f"every = {every!r}: must be an integer >= 1")
        self.every = every
        self._every_step = self._step_set if every_step is None else self._step_set & every_step
        #: messages of decimated steps dropped (``every`` > 1)
        self.decimated = 0
        self._buf: dict[int, dict[str, bytes]] = {}
        #: step -> (block layout id, messages, bytes) of the steps recorded in one piece
        self._blocks: dict[int, tuple[int, int, bytes]] = {}
        self._block_ids: dict[tuple, tuple[int, int]] = {}
        #: steps with a message stamped off the step's time (kept apart: its own log time)
        self._off_grid: set[int] = set()
        self._other: dict[int, list[tuple[str, str, bytes]]] = {}
        self.flushed = -1
        self.discarded = 0
        self.duplicates: list[str] = []
        self.diag_from: set[str] = set()
        #: wall time spent writing completed steps to the MCAP file [s]
        self.write_s = 0.0
        #: the writer's error on a message written from a bus callback, else None
        self.write_error: str | None = None
        #: the per-step topics that come in record feeds, not on their own keys
        self.fed = self._step_set & set(fed)
        #: the fed topics some feed message has carried so far
        self.fed_seen: set[str] = set()
        self._missing_feed_raised = False
        self._feed = FeedReader()
        #: receives the ``/maglev/step_done`` CDR that a feed message carries (the sim clock's
        #: acknowledgement handler), else None: ignored
        self.on_step_done: Callable[[bytes], None] | None = None
        # every topic's channel in the order given, fed or not: the same channel ids in every
        # mode and layout (the subscriptions below register them again, idempotently)
        for topic, msg_type in step_topics + other_topics:
            writer.add_topic(topic, msg_type, default_qos(topic, msg_type))
        own = [(t, m) for t, m in step_topics + other_topics if t not in self.fed]
        super().__init__(bus, writer, topics=own)
        #: whether this recorder reads the record feeds (then their acknowledgements come
        #: through :attr:`on_step_done`)
        self.reads_feed = bool(self.fed)
        if self.reads_feed:
            self._node.create_subscription(
                TOPIC_RECORD_FEED, UINT8_MULTI_ARRAY, self._on_feed, qos=QOS_LOCKSTEP, raw=True
            )
        writer.add_topic(TOPIC_CLOCK, msgs.CLOCK, QOS_CLOCK)
        writer.add_topic(TOPIC_CONTROL, STRING, QOS_LOCKSTEP)

    def _on_feed(self, data: bytes) -> None:
        """A record feed's message: each of its fed topics' messages as if it came on its own
        (a bus callback: a malformed message is a recording problem, not raised).
        """
        try:
            items = self._feed.unpack(data)
        except ValueError as exc:
            self.duplicates.append(str(exc))
            return
        fed, types = self.fed, self._types
        for topic, cdr in items:
            if topic == TOPIC_DONE and self.on_step_done is not None:
                self.on_step_done(cdr)
                continue
            if topic not in fed:
                continue
            if len(cdr) < _STAMPED_CDR_MIN or cdr[0] != 0:
                self.duplicates.append(f"{TOPIC_RECORD_FEED}: {topic}: not a stamped CDR message")
                continue
            self.fed_seen.add(topic)
            self.record_cdr(topic, types[topic], cdr)

    def record_cdr(self, topic: str, msg_type: str, data: bytes) -> None:
        t = stamp_ns_from_cdr(data)
        k = t // self.h_ns
        if topic == TOPIC_DIAGNOSTICS:
            self._note_diag(data)
        if topic not in self._step_set:
            if k <= self.flushed:
                self._write_now(topic, msg_type, data)
            else:
                self._other.setdefault(k, []).append((topic, msg_type, bytes(data)))
            return
        if not self.records(topic, k):
            # a decimated step's other topics: dropped (its step may be written already)
            self.decimated += 1
            return
        if k <= self.flushed:
            self.duplicates.append(f"{topic} for step {k} arrived after that step was written")
            return
        box = self._buf.setdefault(k, {})
        if topic in box or k in self._blocks:
            self.duplicates.append(f"second message on {topic} for step {k}")
            return
        box[topic] = bytes(data)
        if t != k * self.h_ns:  # stamped inside the step: written message by message
            self._off_grid.add(k)

    def record_block(self, k: int, layout: tuple[tuple[str, int, int], ...], blob: bytes) -> None:
        """Step k's per-step messages in one piece, each stamped k h: ``layout``
        ``((topic, start, size), ...)`` says where each lies in ``blob`` (a
        ``maglev_interfaces.codec.CdrBlock``'s).  The file gets what :meth:`record_cdr` of each
        message the plan records at k would give it; the writer gets one call for the step.

        Raises ValueError when step k is recorded already, a message is not stamped k h, or the
        block lacks a topic the plan records at k.
        """
        if k <= self.flushed or k in self._buf or k in self._blocks:
            raise ValueError(f"step {k} is recorded already")
        full = k % self.every == 0
        bid, n = self._block_ids.get((layout, full)) or self._add_block(layout, k)
        if n:
            _topic, start, size = layout[0]
            t = stamp_ns_from_cdr(memoryview(blob)[start : start + size])
            if t != k * self.h_ns:
                raise ValueError(f"step {k}: the block's messages are stamped {t} ns")
        self._blocks[k] = (bid, n, blob)

    def _add_block(self, layout: tuple[tuple[str, int, int], ...], k: int) -> tuple[int, int]:
        """Register with the writer the block layout of the messages recorded at step k (in the
        per-step topics' order); returns (its id, its messages).
        """
        at = {topic: (start, size) for topic, start, size in layout}
        strange = sorted(set(at) - self._step_set)
        if strange:
            raise ValueError(f"block of step {k}: not per-step topics {strange}")
        due = [t for t in self.step_topics if self.records(t, k)]
        missing = [t for t in due if t not in at]
        if missing:
            raise ValueError(f"block of step {k}: no message on {', '.join(missing)}")
        entries = tuple((t, self._types[t]) + at[t] for t in due)
        return self._register_block((layout, k % self.every == 0), entries)

    def _register_block(self, key: tuple, entries: tuple) -> tuple[int, int]:
        """Name a block layout ``entries`` ``(topic, msg_type, start, size)`` to the writer
        (its topics are registered since the constructor) under ``key``; (its id, messages).
        """
        known = (len(self._block_ids), len(entries))
        self.writer.add_block(known[0], entries)
        self._block_ids[key] = known
        return known

    def records(self, topic: str, k: int) -> bool:
        """True if the per-step ``topic`` is recorded at step ``k`` (its topics, ``every``)."""
        return topic in self._step_set and (k % self.every == 0 or topic in self._every_step)

    def _write_now(self, topic: str, msg_type: str, data: bytes) -> None:
        """Write a late message of a written step; in a bus callback, so a writer that failed is
        remembered (the next :meth:`flush` raises it) instead of raised into the bus.
        """
        if self.write_error is not None:
            return
        try:
            Recorder.record_cdr(self, topic, msg_type, data)
        except (OSError, RuntimeError) as exc:
            self.write_error = str(exc)

    def _note_diag(self, data: bytes) -> None:
        try:
            m = msgs.deserialize(data, msgs.DIAGNOSTIC_ARRAY)
        except Exception:
            return
        for st in m.status:
            if any(kv.key == "final" and kv.value == "True" for kv in st.values):
                self.diag_from.add(st.name)

    def _expected(self, k: int) -> int:
        return len(self.step_topics) if k % self.every == 0 else len(self._every_step)

    def step_complete(self, k: int) -> bool:
        if k in self._blocks:
            return True
        box = self._buf.get(k)
        if box is None:
            return self._expected(k) == 0
        return len(box) == self._expected(k)

    def _write_step(self, k: int) -> None:
        if k in self._blocks:
            self._write_block(k)
            return
        box = self._buf.pop(k, {})
        if box and k not in self._off_grid:
            self._join(k, box)
            self._write_block(k)
            return
        self._off_grid.discard(k)
        t = k * self.h_ns
        items = [
            (topic, self._types[topic], box[topic]) for topic in self.step_topics if topic in box
        ]
        items += self._other.pop(k, [])
        # /clock in the same batch: a step reaches the file whole (one frame to a writer process)
        items.append((TOPIC_CLOCK, msgs.CLOCK, msgs.clock_cdr(t)))
        self.record_many(items)
        self.flushed = k

    def _join(self, k: int, box: dict[str, bytes]) -> None:
        """Step k's messages, each stamped k h, joined into a block (its layout registered with
        the writer once per set of topics and sizes): one writer call for the step.
        """
        topics = tuple(t for t in self.step_topics if t in box)
        datas = [box[t] for t in topics]
        key = (topics, tuple(len(d) for d in datas))
        known = self._block_ids.get(key)
        if known is None:
            entries, start = [], 0
            for topic, data in zip(topics, datas):
                entries.append((topic, self._types[topic], start, len(data)))
                start += len(data)
            known = self._register_block(key, tuple(entries))
        self._blocks[k] = (known[0], known[1], b"".join(datas))

    def _write_block(self, k: int) -> None:
        """Step k recorded in one piece: its block, then what :meth:`_write_step` writes after
        the per-step messages, at the same log times.
        """
        bid, n, blob = self._blocks.pop(k)
        t = k * self.h_ns
        if n and t > self.last_t_ns:  # as if the block's messages had been written one by one
            self.last_t_ns = t
        more = self._other.pop(k, [])
        more.append((TOPIC_CLOCK, msgs.CLOCK, msgs.clock_cdr(t)))
        more = self._timed(more)
        self.writer.write_block(bid, blob, t, more)
        self.count += n + len(more)
        self.flushed = k

    def flush(self, completed: int) -> int:
        """Write every complete step up to ``completed`` (in order); returns the last written.

        Raises ``RuntimeError`` if the writer failed on a message written from a bus callback.
        """
        if self.write_error is not None:
            raise RuntimeError(self.write_error)
        t0 = time.perf_counter()
        while self.flushed < completed and self.step_complete(self.flushed + 1):
            self._write_step(self.flushed + 1)
        self.write_s += time.perf_counter() - t0
        if (
            not self._missing_feed_raised
            and completed - self.flushed > FEED_SILENCE_STEPS
            and self.fed - self.fed_seen
        ):
            self._missing_feed_raised = True  # once: the run fails, its draining goes on
            raise MissingFeed(
                f"no record feed carried {', '.join(sorted(self.fed - self.fed_seen))} while "
                f"{completed + 1} steps completed: their nodes were named with --fed-by but do "
                "not feed (start them with --record-feed)"
            )
        return self.flushed

    def end(
        self, completed: int, result: dict | None, failed: str | None = None
    ) -> tuple[list[str], str | None]:
        """:meth:`finish` (unless the writer failed already: ``failed``) and close the file;
        returns (the problems found, the recording's error or None).
        """
        err, problems = failed, []
        if err is None:
            try:
                problems = self.finish(completed, result)
            except (OSError, RuntimeError) as exc:
                err = str(exc)
        try:
            self.close()
        except (OSError, RuntimeError) as exc:
            err = err or f"closing the bag: {exc}"
        return problems, err

    def finish(self, completed: int, result: dict | None = None) -> list[str]:
        """Write what is left of the steps up to ``completed`` (even if incomplete), drop later
        steps, write the final run-control message; returns the problems found.
        """
        if self.write_error is not None:
            raise RuntimeError(self.write_error)
        problems = list(self.duplicates)
        never_fed = self.fed - self.fed_seen
        unfed_steps: list[int] = []
        while self.flushed < completed:
            k = self.flushed + 1
            due = self.step_topics if k % self.every == 0 else self._every_step
            missing = [t for t in self.step_topics if t in due and t not in self._buf.get(k, {})]
            if missing and k not in self._blocks:
                if never_fed.issuperset(missing):  # one line for them all, below
                    unfed_steps.append(k)
                else:
                    problems.append(f"step {k}: no message on {', '.join(missing)}")
            self._write_step(k)
        if unfed_steps:
            problems.append(
                f"steps {unfed_steps[0]}-{unfed_steps[-1]} ({len(unfed_steps)}): no message on "
                f"{', '.join(sorted(never_fed))}: no record feed carried them"
            )
        for k in sorted(self._buf):
            self.discarded += len(self._buf[k])
        self._buf.clear()
        self.discarded += sum(n for _bid, n, _blob in self._blocks.values())
        self._blocks.clear()
        for k in sorted(self._other):
            for topic, mt, data in self._other[k]:
                Recorder.record_cdr(self, topic, mt, data)
        self._other.clear()
        if result is not None:
            t = max(completed, 0) * self.h_ns
            self.record(TOPIC_CONTROL, STRING, msgs.serialize(control_msg(**result), STRING), t)
        return problems
