"""Node processes forked from the launcher: a run's processes start without re-importing.

Each node process of a ``--mode processes`` run used to start as ``python -m <executable>``:
~1.5 s of CPU before its first step (imports ~1.0 s, numba's cache ~0.3 s, its role ~0.1 s), six
or seven of them on two cores, so a 0.1 s run took ~7 s.  With ``start_method="fork"`` (the
launcher's default) the launcher imports the node executables once, runs two steps of the
scenario directly (numba loads every kernel, the MPC designs land in their cache) and forks
every process of the run from that state: a child runs its executable's ``main`` with the
arguments it would have had on its command line, so it is the same program with the same
arguments (the numbers are those of an exec'd process, tested bit for bit).

What a child gets, as ``subprocess.Popen(..., start_new_session=True)`` would give it: a session
of its own, stdin from ``/dev/null``, stdout and stderr into its log, no other inherited file
descriptor, the run's environment, default signal handlers, and the command line it would have
had as its process title (``/proc/<pid>/cmdline``, what ``ps`` and the tests read; via
``setproctitle``).  It ends with ``os._exit`` and its main's exit code (1 for an uncaught
exception, whose traceback is in its log), and is the launcher's own child:
:class:`ForkedProcess` has the part of ``Popen``'s interface the launcher uses (``pid``,
``poll``, ``wait``, ``send_signal``, ``terminate``, ``kill``, ``returncode``).

Forking is safe only where no other thread runs that a child would need (another Python
thread, a Zenoh session's runtime): :func:`fork_unsafe` says why not, and the launcher then
starts the processes by ``exec`` (also ``--start-method exec``).  The idle native thread pools
that numpy's and scipy's OpenBLAS start at import handle ``fork`` themselves.
"""

from __future__ import annotations

import dataclasses
import faulthandler
import fcntl
import functools
import gc
import importlib
import io
import json
import os
import signal
import subprocess
import sys
import threading
import time
import traceback
from typing import Sequence

import setproctitle

#: how a run's processes are started: forked from the launcher, or exec'd executables
START_METHODS = ("fork", "exec")
_POLL_S = 0.005


def fork_unsafe() -> str | None:
    """None where forking this process is safe, else why not.

    Unsafe: another Python thread runs, or a native thread with a name of its own (a Zenoh
    session opened here starts its runtime's ``app-0``, ``rx-0``, ... threads, which a child
    would lack while it inherits their state).  Unnamed native threads, which carry the
    process's own name, are the idle pools of OpenBLAS (numpy, scipy), safe across ``fork``.
    """
    if not hasattr(os, "fork"):
        return "this platform has no fork"
    others = [t.name for t in threading.enumerate() if t is not threading.main_thread()]
    if others:
        return f"Python threads run in the launcher: {', '.join(others)}"
    named = _named_native_threads()
    if named:
        return f"native threads run in the launcher: {', '.join(named)}"
    return None


def _named_native_threads() -> list[str]:
    """Names of this process's threads other than the process's own (Linux /proc): the main
    thread's, or the executable's, which the pools started before a rename of the main thread
    (e.g. by pytest-xdist) still carry.
    """
    task = f"/proc/{os.getpid()}/task"
    try:
        own = {open(f"/proc/{os.getpid()}/comm").read().strip()}
        names = [open(f"{task}/{t}/comm").read().strip() for t in os.listdir(task)]
    except OSError:  # no /proc: nothing to tell
        return []
    own.add(os.path.basename(sys.executable)[:15])
    return sorted(n for n in names if n not in own)


def preload(modules: Sequence[str], scenario=None) -> str | None:
    """Import ``modules`` and, for ``scenario`` (a :class:`maglev_cosim.scenario.Scenario`), run
    its first two steps directly: every compiled kernel is loaded and its MPC designs are cached
    before the children are forked.  At the first call in a process, what exists then moves to
    the garbage collector's permanent generation (``gc.freeze``), so no child's collections
    touch (and copy) the shared pages; later calls freeze nothing, and a scenario warmed once in
    this process is not run again.

    The warm-up computes nothing a child uses but the cached designs, which are deep-copied and
    bit for bit those of a fresh design (:func:`maglev_control.design.design_mpc_group`).  A
    scenario that cannot be run is not an error here: the children report it.  Returns None, or
    why the scenario's steps did not run.
    """
    for m in modules:
        importlib.import_module(m)
    from maglev_interfaces.msgs import typestore

    typestore()  # built at first use (~0.08 s): once here, not in every child
    error = None
    if scenario is not None:  # its record (no ``source``) is what the nodes read back
        error = _warm(json.dumps(scenario.record(), sort_keys=True, default=str))
    _freeze_once()
    return error


@functools.lru_cache(maxsize=16)
def _warm(scenario_json: str) -> str | None:
    """The first two steps of the scenario ``Scenario.record`` gave as ``scenario_json``; None,
    or why they did not run.
    """
    from maglev_cosim.bringup import resolved
    from maglev_cosim.scenario import Scenario
    from maglev_cosim.scheduler import run_single

    try:
        sc = resolved(Scenario.from_dict(json.loads(scenario_json)))
        h = sc.step_s if sc.step_s else 1e-3
        run_single(dataclasses.replace(sc, duration_s=2.0 * h), keep_series=False)
    except Exception as exc:  # noqa: BLE001 - the children start the run and report its errors
        return f"{type(exc).__name__}: {exc}"
    return None


@functools.cache
def _freeze_once() -> None:
    gc.collect()
    gc.freeze()


class ForkedProcess:
    """A child forked from this process that runs ``module.main(args)``; a ``Popen`` to the
    launcher.

    Parameters
    ----------
    cmd : the command line the process would have had (``python -m module *args``): its title
    module : the executable's module (it has ``main(argv) -> int``); imported in the child
    args : its arguments
    log_fd : file descriptor of its log (stdout and stderr)
    env : its environment
    """

    def __init__(
        self, cmd: list[str], module: str, args: list[str], log_fd: int, env: dict[str, str]
    ) -> None:
        self.args = cmd
        self.returncode: int | None = None
        sys.stdout.flush()
        sys.stderr.flush()
        # every signal waits while the child is made: a launcher's handler must not run there,
        # and one that raises here must not leave a child nobody owns
        held = signal.pthread_sigmask(signal.SIG_BLOCK, signal.valid_signals())
        try:
            pid = os.fork()
        except BaseException:
            signal.pthread_sigmask(signal.SIG_SETMASK, held)
            raise
        if pid == 0:  # pragma: no cover - the child; covered by the runs that use it
            try:
                _child(cmd, module, args, log_fd, env, held)
            finally:  # whatever happens, the child never returns into the launcher's code
                os._exit(1)
        self.pid = pid
        try:
            signal.pthread_sigmask(signal.SIG_SETMASK, held)
            _run_pending_handlers()
        except BaseException:  # a signal held during the fork raised in its handler just now
            os.kill(pid, signal.SIGKILL)
            os.waitpid(pid, 0)
            raise

    def poll(self) -> int | None:
        """The exit code once the child has ended (negative: killed by that signal), else None."""
        if self.returncode is None:
            try:
                pid, status = os.waitpid(self.pid, os.WNOHANG)
            except ChildProcessError:  # reaped already (SIGCHLD ignored): as Popen, code 0
                self.returncode = 0
                return self.returncode
            if pid:
                self.returncode = os.waitstatus_to_exitcode(status)
        return self.returncode

    def wait(self, timeout: float | None = None) -> int:
        """Wait for the child's end (at most ``timeout`` s: else ``subprocess.TimeoutExpired``)."""
        deadline = None if timeout is None else time.monotonic() + timeout
        while self.poll() is None:
            if deadline is not None and time.monotonic() >= deadline:
                raise subprocess.TimeoutExpired(self.args, timeout)
            time.sleep(_POLL_S)
        return self.returncode

    def send_signal(self, sig: int) -> None:
        if self.poll() is None:
            try:
                os.kill(self.pid, sig)
            except ProcessLookupError:  # ended just now: as Popen, nothing to do
                pass

    def terminate(self) -> None:
        self.send_signal(signal.SIGTERM)

    def kill(self) -> None:
        self.send_signal(signal.SIGKILL)


def _run_pending_handlers() -> None:
    """Nothing: calling a Python function makes CPython run the Python handlers of signals that
    arrived meanwhile (at the call's start), so they raise here rather than a little later.
    """


def _unbuffered(fd: int, errors: str = "strict") -> io.TextIOWrapper:
    return io.TextIOWrapper(
        io.FileIO(fd, "w", closefd=False),
        line_buffering=True,
        write_through=True,
        errors=errors,
    )


def _default_signals() -> None:
    """Every signal with a Python handler (the launcher's) back to Python's default."""
    for sig in signal.valid_signals():
        try:
            handler = signal.getsignal(sig)
        except (OSError, ValueError):
            continue
        if callable(handler) and handler is not signal.default_int_handler:
            signal.signal(sig, signal.SIG_DFL)
    signal.signal(signal.SIGINT, signal.default_int_handler)


def _child(cmd: list[str], module: str, args: list[str], log_fd: int, env: dict, held) -> None:
    """The forked child: become the process ``cmd`` would have started, run its main, exit.

    Every signal is blocked on entry (``held``: the mask to restore once the launcher's handlers
    are reset).
    """
    code: int = 1
    try:
        os.setsid()
        if log_fd <= 2:  # fds 0-2 were closed in the launcher: keep the log clear of them
            log_fd = fcntl.fcntl(log_fd, fcntl.F_DUPFD, 3)
        # stderr first, so that whatever fails next is in the log; new text streams on fds 0-2
        # (the inherited ones may be a caller's replacements, e.g. pytest's capture), unbuffered
        # as with PYTHONUNBUFFERED, stderr as Python's own
        os.dup2(log_fd, 2)
        sys.stderr = sys.__stderr__ = _unbuffered(2, "backslashreplace")
        os.dup2(log_fd, 1)
        sys.stdout = sys.__stdout__ = _unbuffered(1)
        null = os.open(os.devnull, os.O_RDONLY)
        os.dup2(null, 0)
        sys.stdin = sys.__stdin__ = open(0, closefd=False)
        fault = faulthandler.is_enabled()
        faulthandler.disable()  # it may write to a descriptor closed next
        os.closerange(3, os.sysconf("SC_OPEN_MAX"))
        if fault:
            faulthandler.enable(sys.stderr)
        _default_signals()
        # a signal sent meanwhile acts now, with its default action, as on an exec'd process
        # signalled before its main
        signal.pthread_sigmask(signal.SIG_SETMASK, held)
        # the title first: setproctitle takes its room from the environment's original memory
        setproctitle.setproctitle(" ".join(cmd))
        setproctitle.setthreadtitle(os.path.basename(cmd[0])[:15])  # comm: as exec'd
        os.environ.clear()
        os.environ.update(env)
        sys.argv = [module, *args]
        code = _exit_code(importlib.import_module(module).main(list(args)))
    except SystemExit as exc:
        code = _exit_code(exc.code)
    except KeyboardInterrupt:  # as an exec'd interpreter: the traceback, then death by SIGINT
        code = 130
        traceback.print_exc()
        _flush()
        signal.signal(signal.SIGINT, signal.SIG_DFL)
        os.kill(os.getpid(), signal.SIGINT)
    except BaseException:  # noqa: BLE001 - a crash ends this process with code 1, logged
        traceback.print_exc()
        code = 1
    finally:
        signal.pthread_sigmask(signal.SIG_BLOCK, signal.valid_signals())  # no handler now
        _flush()
        os._exit(code)


def _exit_code(value) -> int:
    """The exit status of ``sys.exit(value)``: None 0, an int modulo 256 (255 beyond a C long),
    anything else printed, 1.
    """
    if value is None:
        return 0
    if isinstance(value, int):
        return value & 0xFF if -(2**63) <= value < 2**63 else 255
    print(value, file=sys.stderr)
    return 1


def _flush() -> None:
    for s in (sys.stdout, sys.stderr):
        try:
            s.flush()
        except (OSError, ValueError):
            pass
