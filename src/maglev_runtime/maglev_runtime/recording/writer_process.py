"""A run's MCAP writer in a child process: recording off the run's critical path.

Writing a step to MCAP (the mcap library's records, message indexes, zstd chunks) is pure
Python and took ~20 % of a ``--mode single`` run's wall time, all on the thread that also
drives the lock-step (py-spy, reference scenario).  :class:`McapWriterProcess` has the writer
interface the recorders use (``add_topic``, ``has_topic``, ``write``, ``write_many``, ``flush``,
``close``); it forks a child that owns a :class:`McapRunWriter` and sends it every call as one
pickled frame through a pipe, so the run's thread pays one ``pickle`` and one ``write`` per
recorded step and the file is written on the other core.  The child runs the same calls in
the same order: the file holds the same messages as an in-process writer's.

Robustness: the child ignores SIGINT/SIGTERM (the run stops in order and closes the writer);
when the run's process dies, even by SIGKILL, the child reads the pipe to its end and closes
the file with its summary, so nothing the run sent is lost.  :meth:`McapWriterProcess.close`
waits for the file to be complete and raises if the child failed (e.g. the disk filled).

Fork, not spawn: the child starts at once with what the run imported (a spawned interpreter
needs ~0.35 s to import the writer, during which the pipe would fill and stall the run).  The
child only reads the pipe and writes the file: it touches no lock of the parent's libraries.
Still, fork only where no other Python thread runs (open the writer before a middleware session
starts its threads): :func:`open_run_writer` falls back to the in-process writer otherwise.
Native threads that idle in a pool (OpenBLAS) are left behind harmlessly.
"""

from __future__ import annotations

import contextlib
import fcntl
import gc
import inspect
import os
import pickle
import signal
import threading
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

_HEAD = 4  # frame header: little-endian body length
_STOP_SIGNALS = {signal.SIGINT, signal.SIGTERM}
#: the writer methods a frame may call
_CALLS = ("add_topic", "write_many", "flush")
_F_SETPIPE_SZ = getattr(fcntl, "F_SETPIPE_SZ", 1031)
#: pipe capacity asked for [bytes] (Linux's default limit for a user): ~50 steps of a run
PIPE_BYTES = 1 << 20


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
        calls_r, self._calls = os.pipe()
        self._status, status_w = os.pipe()
        try:
            fcntl.fcntl(self._calls, _F_SETPIPE_SZ, PIPE_BYTES)
        except OSError:  # a lower system limit: the default capacity (64 KiB) still works
            pass
        # a Ctrl-C at the fork waits until the child ignores it (it is the parent's to act on)
        with _stop_signals_held() as blocked:
            try:
                self.pid = os.fork()
            except OSError:  # no fork (e.g. out of processes): nothing claimed stays behind
                for fd in (calls_r, self._calls, self._status, status_w):
                    os.close(fd)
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
                    _close_inherited(keep={0, 1, 2, calls_r, status_w})
                    code = _serve(calls_r, status_w, kwargs)
                finally:
                    os._exit(code)
        os.close(calls_r)
        os.close(status_w)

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
        for topic, msg_type, *_ in items:
            self._check_type(topic, msg_type)
        self._send("write_many", items)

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
    def _check_type(self, topic: str, msg_type: str) -> None:
        known = self._types.setdefault(topic, msg_type)
        if known != msg_type:
            raise ValueError(f"topic {topic} is recorded as {known}, got {msg_type}")

    def _send(self, call: str, *args: Any) -> None:
        if self._closed:
            raise RuntimeError(f"MCAP writer for {self.path} is closed")
        body = pickle.dumps((call, args), protocol=pickle.HIGHEST_PROTOCOL)
        view = memoryview(len(body).to_bytes(_HEAD, "little") + body)
        # a frame goes out whole: a signal's exception between two partial writes would leave
        # the stream out of step
        try:
            with _stop_signals_held():
                while view:
                    view = view[os.write(self._calls, view) :]
        except BrokenPipeError:  # the child ended early: close() raises with its error
            self.close()
            raise RuntimeError(f"MCAP writer process for {self.path} ended early") from None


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


def _read_exact(fd: int, n: int) -> bytes:
    """``n`` bytes from ``fd``, or fewer at the end of the pipe."""
    chunks, got = [], 0
    while got < n:
        b = os.read(fd, n - got)
        if not b:
            break
        chunks.append(b)
        got += len(b)
    return b"".join(chunks)


def _serve(calls: int, status: int, kwargs: dict[str, Any]) -> int:
    """The child: run the frames read from ``calls`` on a writer until the pipe's end; returns
    the exit code, with the error written to ``status`` (its traceback to stderr).
    """
    writer = None
    try:
        writer = McapRunWriter(**kwargs)
        while True:
            head = _read_exact(calls, _HEAD)
            n = int.from_bytes(head, "little") if len(head) == _HEAD else -1
            body = _read_exact(calls, n) if n > 0 else b""
            if len(body) != n:  # the pipe's end, or a frame cut short: its writer died mid-write
                break
            call, args = pickle.loads(body)
            if call not in _CALLS:
                raise ValueError(f"writer call {call!r}; allowed: {list(_CALLS)}")
            getattr(writer, call)(*args)
        writer.close()
        return 0
    except BaseException as exc:  # noqa: BLE001 - reported to the run through the status pipe
        os.write(status, "".join(traceback.format_exception_only(exc)).encode())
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
