"""A run's MCAP writer in a child process: recording off the run's critical path.

Writing a step to MCAP (the mcap library's records, message indexes, zstd chunks) is pure
Python and took ~20 % of a ``--mode single`` run's wall time, all on the thread that also
drives the lock-step (py-spy, reference scenario).  :class:`McapWriterProcess` has the writer
interface the recorders use (``add_topic``, ``has_topic``, ``write``, ``write_many``,
``add_block``, ``write_block``, ``flush``, ``close``); it forks a child that owns a
:class:`McapRunWriter` and sends it every call as one pickled frame, so the run's thread pays one
``pickle`` and one copy per recorded step and the file is written on the other core.  The child
runs the same calls in the same order: the file holds the same messages as an in-process
writer's.

The frames go through a ring in shared memory (:class:`_Ring`), not through the pipe itself:
a ~40 kB step written into a pipe cost the run's thread 35-110 us (the kernel's copy and the
wake-up of the reader on the other core; a 16-byte write that wakes the reader alone cost
~40 us on this VM), a copy into the ring ~3 us.  The pipes carry only control: the run's
"bell" (how far the ring is written) every ``RING_BYTES / 8``, at least every half
``max_chunk_age_s`` and at ``flush``, and the child's "credit" (how far it has read).  Both
sides act on a position only once a pipe (a system call, so a memory barrier on any CPU) has
carried it, except the child at the run's end: there the run's process is gone or has closed
the pipe, so the ring's own header holds the last frame.

Robustness: the child ignores SIGINT/SIGTERM (the run stops in order and closes the writer);
when the run's process dies, even by SIGKILL, the child sees the pipe's end, writes every frame
the ring holds and closes the file with its summary, so nothing the run sent is lost.
:meth:`McapWriterProcess.close` waits for the file to be complete and raises if the child
failed (e.g. the disk filled).

Fork, not spawn: the child starts at once with what the run imported (a spawned interpreter
needs ~0.35 s to import the writer, during which the pipe would fill and stall the run).  The
child only reads the pipe and writes the file: it touches no lock of the parent's libraries.
Still, fork only where no other Python thread runs (open the writer before a middleware session
starts its threads): :func:`open_run_writer` falls back to the in-process writer otherwise.
Native threads that idle in a pool (OpenBLAS) are left behind harmlessly.
"""

from __future__ import annotations

import contextlib
import gc
import inspect
import mmap
import os
import pickle
import select
import signal
import struct
import threading
import time
import traceback
from pathlib import Path
from typing import Any, Callable, Iterator

from maglev_runtime.bus.base import QoS
from maglev_runtime.recording.mcap_writer import (
    McapRunWriter,
    RunWriter,
    check_options,
    claim_output,
)

_STOP_SIGNALS = {signal.SIGINT, signal.SIGTERM}
#: the writer methods a frame may call
_CALLS = ("add_topic", "write_many", "add_block", "write_block", "flush")
#: shared ring for the frames [bytes]: ~200 steps of the reference run (touched pages only)
RING_BYTES = 8 << 20
_U32 = struct.Struct("<I")
_U64 = struct.Struct("<Q")
#: ring frame header: body length; _WRAP: the rest of the ring is unused, go on at its start
_WRAP = 0xFFFFFFFF
#: control messages run -> child: bell (ring written up to a position), inline frame
_BELL, _INLINE = b"B", b"F"


class McapWriterProcess(RunWriter):
    """:class:`McapRunWriter` (same parameters, keyword options after ``metadata``) writing in a
    forked child process.

    ``add_topic`` and ``has_topic`` are answered here (a different type on a known topic raises
    ``ValueError`` at once, as in the writer); ``add_topic`` returns nothing.  Options and the
    output file are checked and claimed here, so their errors are raised by the constructor.
    """

    def __init__(
        self, path: str | os.PathLike, metadata: dict[str, Any] | None = None, **options: Any
    ) -> None:
        # McapRunWriter's parameters with its defaults: one signature for both writers
        bound = inspect.signature(McapRunWriter).bind(path, metadata, **options)
        bound.apply_defaults()
        kwargs = dict(bound.arguments)
        check_options(kwargs["chunk_size"], kwargs["compression"], kwargs["max_chunk_age_s"])
        self.path = kwargs["path"] = Path(path)
        claim_output(self.path, kwargs["overwrite"], kwargs["metadata_yaml"]).close()
        kwargs["overwrite"] = True  # claimed above
        self._types: dict[str, str] = {}
        self._closed = False
        self._blocks: set[int] = set()
        self._ring = _Ring(RING_BYTES)
        #: last bell at / the child has read up to (absolute ring positions)
        self._bell_at = self._tail = 0
        # a bell at least every half chunk age too, so that the file lags the run by no more
        # wall time than with the writer in the run's process (slow or decimated runs)
        age = kwargs["max_chunk_age_s"]
        self._bell_every_s = None if age is None else age / 2
        self._bell_time = time.monotonic()
        calls_r, self._calls = os.pipe()
        self._credits, credits_w = os.pipe()
        self._status, status_w = os.pipe()
        os.set_blocking(credits_w, False)  # the child never waits for the run to read a credit
        # a Ctrl-C at the fork waits until the child ignores it (it is the parent's to act on)
        with _stop_signals_held() as blocked:
            try:
                self.pid = os.fork()
            except OSError:  # no fork (e.g. out of processes): nothing claimed stays behind
                for fd in (calls_r, self._calls, self._credits, credits_w, self._status, status_w):
                    os.close(fd)
                self._ring.close()
                self._closed = True
                self.path.unlink(missing_ok=True)
                raise
            if self.pid == 0:  # the child: never returns
                code = 1
                try:
                    # the parent's objects are not the child's to collect (a finaliser could
                    # close an fd number the child reuses)
                    gc.freeze()
                    for s in _STOP_SIGNALS:  # the run stops in order and closes the pipe
                        signal.signal(s, signal.SIG_IGN)
                    signal.pthread_sigmask(signal.SIG_SETMASK, blocked)
                    _close_inherited(keep={0, 1, 2, calls_r, credits_w, status_w})
                    code = _serve(self._ring, calls_r, credits_w, status_w, kwargs)
                finally:
                    os._exit(code)
        for fd in (calls_r, credits_w, status_w):
            os.close(fd)

    # ------------------------------------------------------------------ the writer interface
    def add_topic(self, topic: str, msg_type: str, qos: QoS | None = None) -> None:
        """Register a topic (see :meth:`McapRunWriter.add_topic`)."""
        self._check_type(topic, msg_type)
        self._send("add_topic", topic, msg_type, qos)

    def has_topic(self, topic: str) -> bool:
        return topic in self._types

    def write_many(self, items) -> None:
        """Append messages in order, one frame for the batch (see
        :meth:`McapRunWriter.write_many`).
        """
        items = list(items)
        self._check_types(items)
        self._send("write_many", items)

    def add_block(self, block_id: int, entries: tuple[tuple[str, str, int, int], ...]) -> None:
        """Name a block layout (see :meth:`McapRunWriter.add_block`), checked here."""
        entries = tuple(entries)
        for topic, msg_type, _start, _size in entries:
            if self._types.get(topic) != msg_type:
                raise ValueError(
                    f"block {block_id}: topic {topic} is not registered as {msg_type}"
                )
        self._blocks.add(block_id)
        self._send("add_block", block_id, entries)

    def write_block(self, block_id: int, blob: bytes, log_time_ns: int, more=()) -> None:
        """A step's messages in one piece (see :meth:`McapRunWriter.write_block`): the child
        cuts them out of ``blob``.
        """
        if block_id not in self._blocks:
            raise ValueError(f"block {block_id} has no layout (add_block first)")
        more = list(more)
        self._check_types(more)
        self._send("write_block", block_id, blob, int(log_time_ns), more)

    def flush(self) -> None:
        """Finish the open chunk and push everything to the OS (in the child, in order)."""
        self._send("flush")

    @property
    def closed(self) -> bool:
        return self._closed

    def close(self) -> None:
        """End the child once it wrote everything sent and closed the file; idempotent.

        Raises ``RuntimeError`` with the child's error if it failed.
        """
        if self._closed:
            return
        self._closed = True
        os.close(self._calls)  # EOF: the child writes what is left and closes the file
        with _stop_signals_held():  # a Ctrl-C must not leave the child's error unread (a zombie)
            _, status = os.waitpid(self.pid, 0)
        os.close(self._credits)
        self._ring.close()
        code = os.waitstatus_to_exitcode(status)
        with os.fdopen(self._status, "rb") as f:
            err = f.read().decode(errors="replace").strip()
        if code != 0 or err:
            how = f"killed by {signal.Signals(-code).name}" if code < 0 else f"exit code {code}"
            raise RuntimeError(
                f"MCAP writer process for {self.path} failed ({how}): {err or 'no message'}"
            )

    def __del__(self) -> None:  # last resort, e.g. an owner that forgot close()
        try:
            self.close()
        except Exception:  # noqa: BLE001 - never raise from a finaliser
            pass

    # ------------------------------------------------------------------ internals
    def _check_types(self, items: list) -> None:
        """:meth:`_check_type` of every item ``(topic, msg_type, ...)`` not known as such."""
        types = self._types
        for topic, msg_type, *_ in items:
            if types.get(topic) != msg_type:
                self._check_type(topic, msg_type)

    def _check_type(self, topic: str, msg_type: str) -> None:
        known = self._types.setdefault(topic, msg_type)
        if known != msg_type:
            raise ValueError(f"topic {topic} is recorded as {known}, got {msg_type}")

    def _send(self, call: str, *args: Any) -> None:
        if self._closed:
            raise RuntimeError(f"MCAP writer for {self.path} is closed")
        body = pickle.dumps((call, args), protocol=pickle.HIGHEST_PROTOCOL)
        ring = self._ring
        try:
            if len(body) > ring.size // 4:  # a frame too big for the ring: in the pipe
                self._bell()  # after what the ring holds
                # a frame goes out whole: a signal's exception between two partial writes would
                # leave the pipe out of step
                with _stop_signals_held():
                    _write_all(self._calls, _INLINE + _U32.pack(len(body)) + body)
                return
            # no signal mask here (two system calls, ~20 us per frame in a run): the ring's
            # header is the only record of its position, written last, so a signal's exception
            # at any point leaves the frame either not sent or sent whole
            head = ring.written()
            while head + ring.extent(head, len(body)) - self._tail > ring.size:
                self._wait_for_credit()
            head = ring.put(head, body)
            if call == "flush" or self._bell_due(head):
                self._bell()
        except BrokenPipeError:  # the child ended early: close() raises with its error
            self.close()
            raise RuntimeError(f"MCAP writer process for {self.path} ended early") from None

    def _bell_due(self, head: int) -> bool:
        """An eighth of the ring, or half the chunk age, since the last bell."""
        if head - self._bell_at >= self._ring.size // 8:
            return True
        every = self._bell_every_s
        return every is not None and time.monotonic() - self._bell_time >= every

    def _bell(self, again: bool = False) -> None:
        """Tell the child how far the ring is written (``again``: even if it was told so)."""
        head = self._ring.written()
        if again or self._bell_at < head:
            # 9 bytes: one atomic pipe write; a bell repeated after a signal's exception is
            # harmless (the child has read up to there and credits it once more)
            os.write(self._calls, _BELL + _U64.pack(head))
            self._bell_at, self._bell_time = head, time.monotonic()

    def _wait_for_credit(self) -> None:
        """Block until the child reports that it has read further (the ring is full)."""
        self._bell(again=True)  # a credit lost to a signal's exception is asked for again
        got = os.read(self._credits, 8 * 1024)  # whole 8-byte credits: atomic pipe writes
        while got and select.select([self._credits], [], [], 0)[0]:  # to the newest
            more = os.read(self._credits, 8 * 1024)
            if not more:
                break
            got = more
        if not got:
            raise BrokenPipeError
        self._tail = _U64.unpack_from(got, len(got) - 8)[0]


class _Ring:
    """Frames in anonymous shared memory (the forked child inherits the mapping).

    Positions are absolute byte counts.  A frame is a 4-byte length and its body and never
    straddles the ring's end (a ``_WRAP`` length, or fewer than 4 bytes left, skips to the
    start).  The header's first 8 bytes hold the run's last written position, written after
    the frame: the run's record of its position, which the child reads only after the run's end
    (see the module's docstring).
    """

    HEADER = 64

    def __init__(self, size: int) -> None:
        self.size = size
        self.mem = mmap.mmap(-1, self.HEADER + size)

    def extent(self, head: int, n: int) -> int:
        """Bytes a frame of ``n`` body bytes takes from position ``head`` (skip included)."""
        rest = self.size - head % self.size
        return 4 + n + (rest if rest < 4 + n else 0)

    def put(self, head: int, body: bytes) -> int:
        """Write ``body`` as the frame at ``head``; returns the position after it."""
        pos, n, mem = head % self.size, len(body), self.mem
        if self.size - pos < 4 + n:
            if self.size - pos >= 4:
                _U32.pack_into(mem, self.HEADER + pos, _WRAP)
            head, pos = head + self.size - pos, 0
        at = self.HEADER + pos
        _U32.pack_into(mem, at, n)
        mem[at + 4 : at + 4 + n] = body
        head += 4 + n
        _U64.pack_into(mem, 0, head)
        return head

    def read(self, tail: int, end: int, run: Callable[[bytes], None]) -> int:
        """``run(body)`` for every frame from position ``tail`` to ``end``; returns ``end``."""
        mem, size = self.mem, self.size
        while tail < end:
            pos = tail % size
            n = _U32.unpack_from(mem, self.HEADER + pos)[0] if size - pos >= 4 else _WRAP
            if n == _WRAP:
                tail += size - pos
                continue
            at = self.HEADER + pos + 4
            run(mem[at : at + n])
            tail += 4 + n
        return tail

    def written(self) -> int:
        """The run's last written position (valid once the run has ended or closed its pipe)."""
        return _U64.unpack_from(self.mem, 0)[0]

    def close(self) -> None:
        self.mem.close()


def _write_all(fd: int, data: bytes) -> None:
    view = memoryview(data)
    while view:
        view = view[os.write(fd, view) :]


@contextlib.contextmanager
def _stop_signals_held() -> Iterator[set]:
    """SIGINT/SIGTERM held (delivered at the end) for the block; yields the previous mask."""
    blocked = signal.pthread_sigmask(signal.SIG_BLOCK, _STOP_SIGNALS)
    try:
        yield blocked
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, blocked)


def _close_inherited(keep: set[int]) -> None:
    """Close the fds the child inherited but ``keep``: above all other pipes' write ends (another
    writer's, a sweep's), whose readers would otherwise never see their end.
    """
    try:
        fds = [int(fd) for fd in os.listdir("/proc/self/fd")]
    except OSError:
        fds = list(range(3, os.sysconf("SC_OPEN_MAX")))
    for fd in fds:
        if fd not in keep:
            try:
                os.close(fd)
            except OSError:
                pass


def _frame_runner(writer: McapRunWriter) -> Callable[[bytes], None]:
    def run(body: bytes) -> None:
        call, args = pickle.loads(body)
        if call not in _CALLS:
            raise ValueError(f"writer call {call!r}; allowed: {list(_CALLS)}")
        getattr(writer, call)(*args)

    return run


def _serve_calls(ring: _Ring, calls: int, credits: int, writer: McapRunWriter) -> None:
    """Run the frames of the ring (up to each bell; to its last frame at the pipe's end) and
    the inline frames, in the order sent; report each bell's position as a credit.
    """
    tail, buf, run, run_alive = 0, bytearray(), _frame_runner(writer), True
    while data := os.read(calls, 1 << 16):
        buf += data
        while (size := _message_size(buf)) is not None:  # None: the rest is still in the pipe
            if buf[:1] == _BELL:
                tail = ring.read(tail, _U64.unpack_from(buf, 1)[0], run)
                try:
                    if run_alive:
                        os.write(credits, _U64.pack(tail))
                except BlockingIOError:  # unread credits: a newer one follows the next bell
                    pass
                except BrokenPipeError:  # the run died after its bell: write what it sent
                    run_alive = False
            else:
                run(bytes(buf[5:size]))
            del buf[:size]
    # the run has ended or closed the pipe (an inline frame cut short: it died mid-write)
    ring.read(tail, ring.written(), run)


def _message_size(buf: bytearray) -> int | None:
    """Bytes of the control message at the start of ``buf`` (a bell: 9; an inline frame: 5 + its
    body), or None if ``buf`` does not hold all of it yet (a pipe read may end anywhere).
    """
    if not buf:
        return None
    kind = buf[:1]
    if kind == _BELL:
        return 9 if len(buf) >= 9 else None
    if kind != _INLINE:
        raise ValueError(f"writer control byte {bytes(kind)!r}")
    if len(buf) < 5:
        return None
    size = 5 + _U32.unpack_from(buf, 1)[0]
    return size if len(buf) >= size else None


def _serve(ring: _Ring, calls: int, credits: int, status: int, kwargs: dict[str, Any]) -> int:
    """The child: run the frames sent on a writer until the pipe's end; returns the exit code,
    with the error written to ``status`` (its traceback to stderr).
    """
    writer = None
    try:
        writer = McapRunWriter(**kwargs)
        _serve_calls(ring, calls, credits, writer)
        writer.close()
        return 0
    except BaseException as exc:  # noqa: BLE001 - reported to the run through the status pipe
        try:
            os.write(status, "".join(traceback.format_exception_only(exc)).encode())
        except OSError:  # the run is gone: the file is still closed below
            pass
        try:
            traceback.print_exc()
        except Exception:  # noqa: BLE001 - a stderr that is gone (closed as inherited)
            pass
        if writer is not None:
            try:
                writer.close()
            except BaseException:  # noqa: BLE001 - the first error is the one reported
                pass
        return 1


def open_run_writer(path: str | os.PathLike, process: bool = True, **kwargs: Any) -> RunWriter:
    """The run's writer for ``path`` (:class:`McapRunWriter` parameters in ``kwargs``): in a
    child process if ``process`` and no other thread runs in this one (fork is safe then),
    else in this process.
    """
    factory: Callable[..., Any] = McapWriterProcess
    if not process or threading.active_count() > 1:
        factory = McapRunWriter
    return factory(path, **kwargs)
