"""maglev_app.fork_start: a forked child is the process its command line would have started."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import threading
import time

import pytest

from maglev_app import fork_start as F

#: an executable for the children: reports what it sees, then does what argv[0] says
EXE = textwrap.dedent(
    """
    import json, os, sys, time

    def main(argv):
        what = argv[0]
        open_fds = sorted(int(f) for f in os.listdir("/proc/self/fd"))
        print(json.dumps({
            "argv": argv,
            "sys_argv": sys.argv,
            "sid_is_pid": os.getsid(0) == os.getpid(),
            "env": os.environ.get("FORK_START_TEST"),
            "other": os.environ.get("FORK_START_OTHER"),
            "fds": open_fds,
            "cmdline": open("/proc/self/cmdline", "rb").read().decode(),
            "stdin": os.read(0, 10).decode(),
        }))
        print("to stderr", file=sys.stderr)
        if what == "raise":
            raise RuntimeError("boom in main")
        if what == "exit":
            sys.exit(int(argv[1]))
        if what == "sleep":
            time.sleep(float(argv[1]))
        if what == "none":
            return None
        if what == "ctrl-c":
            raise KeyboardInterrupt
        if what == "message":
            print("bad path \\udcff", file=sys.stderr)  # as an error naming an undecodable path
            sys.exit("exit message")
        return int(argv[1]) if len(argv) > 1 else 0
    """
)


@pytest.fixture
def exe(tmp_path, monkeypatch):
    mod = tmp_path / "fork_start_exe.py"
    mod.write_text(EXE)
    monkeypatch.syspath_prepend(str(tmp_path))
    return "fork_start_exe"


def _start(tmp_path, module, args, env=None):
    log = open(tmp_path / "child.log", "wb")
    cmd = [sys.executable, "-m", module, *args]
    try:
        return F.ForkedProcess(cmd, module, list(args), log.fileno(), env or {}), cmd
    finally:
        log.close()  # the child has its own copy


def _report(tmp_path):
    text = (tmp_path / "child.log").read_text()
    return json.loads(text.splitlines()[0]), text


def test_a_child_runs_main_with_its_arguments_title_session_env_and_log(tmp_path, exe):
    keep = os.open(os.devnull, os.O_RDONLY)  # an fd of ours the child must not inherit
    try:
        p, cmd = _start(tmp_path, exe, ["code", "7"], env={"FORK_START_TEST": "yes"})
        assert p.wait(timeout=30) == 7 and p.returncode == 7 and p.poll() == 7
    finally:
        os.close(keep)
    rep, text = _report(tmp_path)
    assert rep["argv"] == ["code", "7"] and rep["sys_argv"] == [exe, "code", "7"]
    assert rep["sid_is_pid"] is True  # a session of its own
    assert rep["env"] == "yes" and rep["other"] is None  # exactly the given environment
    assert rep["stdin"] == ""  # /dev/null
    assert max(rep["fds"]) <= 3, rep["fds"]  # 0-2 and the listing's own descriptor
    assert rep["cmdline"].rstrip("\0") == " ".join(cmd)  # what ps and /proc show
    assert "to stderr" in text  # stderr in the log too


@pytest.mark.parametrize(
    "args,code,logged",
    [
        (["raise"], 1, "RuntimeError: boom in main"),
        (["exit", "3"], 3, "to stderr"),
        (["none"], 0, "to stderr"),  # as sys.exit(main()) with main returning None
        (["ctrl-c"], -signal.SIGINT, "KeyboardInterrupt"),  # as an exec'd interpreter
        (["message"], 1, "bad path \\udcff\nexit message"),  # stderr as Python's own
        (["code", str(2**8 + 3)], 3, "to stderr"),  # modulo 256, as the OS reports it
    ],
)
def test_an_exception_or_sys_exit_in_main_is_the_exit_code(tmp_path, exe, args, code, logged):
    p, _ = _start(tmp_path, exe, args)
    assert p.wait(timeout=30) == code
    assert logged in (tmp_path / "child.log").read_text()


def test_a_signal_ends_a_child_as_popen_reports_it_and_wait_times_out(tmp_path, exe):
    p, cmd = _start(tmp_path, exe, ["sleep", "30"])
    with pytest.raises(subprocess.TimeoutExpired):
        p.wait(timeout=0.2)
    assert p.poll() is None
    p.terminate()  # the default action of SIGTERM: no handler of the launcher's is inherited
    assert p.wait(timeout=30) == -signal.SIGTERM
    p.kill()  # after the end: nothing happens
    assert p.returncode == -signal.SIGTERM


def test_fork_is_refused_while_another_python_thread_runs():
    # (pytest's plugins may run threads of their own here: only ours is asserted)
    stop = threading.Event()
    t = threading.Thread(target=stop.wait, name="busy-helper")
    t.start()
    try:
        why = F.fork_unsafe()
        assert why is not None and "busy-helper" in why
    finally:
        stop.set()
        t.join()


def test_preload_runs_the_scenario_once_and_survives_a_bad_one():
    from maglev_control.design import _designed
    from maglev_cosim.bringup import resolved
    from maglev_cosim.scenario import Scenario

    sc = resolved(Scenario(speed_kmh=100.0, duration_s=3.0, groups="all"))
    _designed.cache_clear()
    assert F.preload(["json"], sc) is None  # it ran: the designs are in the cache
    assert _designed.cache_info().currsize == 1 and F.gc.get_freeze_count() > 0
    runs = F._warm.cache_info().misses
    assert F.preload([], sc) is None and F._warm.cache_info().misses == runs  # not again
    # a scenario that cannot run (the check happens in the children, which report it)
    bad = Scenario(speed_kmh=600.0, duration_s=0.01, step_s=0.01)
    error = F.preload([], bad)
    assert error is not None and "step_s" in error, error


def test_run_processes_rejects_an_unknown_start_method(tmp_path):
    from maglev_app.launch import run_processes
    from maglev_cosim.scenario import Scenario

    with pytest.raises(ValueError, match="start_method.*allowed.*fork.*exec"):
        run_processes(Scenario(duration_s=0.01), tmp_path / "o", start_method="spawn")


def test_wait_returns_at_once_for_an_ended_child(tmp_path, exe):
    p, _ = _start(tmp_path, exe, ["code", "0"])
    t0 = time.monotonic()
    assert p.wait(timeout=30) == 0
    assert p.wait(timeout=0) == 0 and time.monotonic() - t0 < 30


def test_fork_is_refused_once_a_zenoh_session_runs_here():
    """A session's runtime threads would be missing in a child (which inherits their state)."""
    code = textwrap.dedent(
        """
        import json
        import time
        import zenoh
        from maglev_app import fork_start as F
        before = F.fork_unsafe()
        conf = zenoh.Config()
        for k, v in (
            ("mode", '"peer"'),
            ("listen/endpoints", "[]"),
            ("connect/endpoints", "[]"),
            ("scouting/multicast/enabled", "false"),
            ("scouting/gossip/enabled", "false"),
        ):
            conf.insert_json5(k, v)
        s = zenoh.open(conf)
        # a Rust thread names itself once it runs: on a loaded machine give it the time
        deadline = time.monotonic() + 5.0
        while (after := F.fork_unsafe()) is None and time.monotonic() < deadline:
            time.sleep(0.01)
        s.close()
        print(json.dumps([before, after]))
        """
    )
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert p.returncode == 0, p.stderr[-2000:]
    before, after = json.loads(p.stdout.splitlines()[-1])
    assert before is None  # imports alone (numpy's and scipy's OpenBLAS pools): safe
    assert after is not None and "native threads" in after, after


def test_a_child_has_default_handlers_for_the_signals_the_launcher_caught(tmp_path, exe):
    caught = []
    old = signal.signal(signal.SIGUSR1, lambda s, f: caught.append(s))
    try:
        p, _ = _start(tmp_path, exe, ["sleep", "30"])
        F.time.sleep(0.5)  # into main
        p.send_signal(signal.SIGUSR1)
        assert p.wait(timeout=30) == -signal.SIGUSR1  # the default action, not our handler
    finally:
        signal.signal(signal.SIGUSR1, old)
    assert caught == []


def test_processes_fall_back_to_exec_when_forking_becomes_unsafe(tmp_path, exe, monkeypatch):
    import maglev_app.launch as L

    monkeypatch.setenv("PYTHONPATH", os.pathsep.join(sys.path))  # the exec'd child finds exe
    # safe for the first process, then a thread started (fork_unsafe itself is tested above;
    # pytest's own plugins may run threads here)
    verdicts = iter([None, "Python threads run in the launcher: late-thread"])
    monkeypatch.setattr(L, "fork_unsafe", lambda: next(verdicts))
    ps = L._Processes(tmp_path, [], "fork")
    try:
        ps.start("first", [sys.executable, "-m", exe, "code", "0"])
        ps.start("second", [sys.executable, "-m", exe, "code", "0"])
        ps.start("third", [sys.executable, "-m", exe, "code", "0"])  # asks no more
        assert isinstance(ps.procs["first"], F.ForkedProcess)
        assert all(isinstance(ps.procs[n], subprocess.Popen) for n in ("second", "third"))
        assert all(p.wait(30) == 0 for p in ps.procs.values())
        assert ps.started_by == "mixed" and "late-thread" in ps.fork_refused
        assert ps.start_method == "exec"
    finally:
        ps.close()


def test_a_stop_signal_raising_during_the_fork_leaves_no_child_behind(tmp_path, exe):
    """A handler that raises (Python's SIGINT default) runs once the mask is restored, before
    the launcher has the child: it is killed and reaped, not orphaned in its own session.  In a
    fresh interpreter: a launcher forks only without other threads (pytest may run some), and
    a process-directed signal would go to one of them.
    """
    code = textwrap.dedent(
        f"""
        import json, os, signal, sys
        sys.path.insert(0, {str(tmp_path)!r})
        from maglev_app import fork_start as F
        real_fork, pids = os.fork, []

        def fork():
            pid = real_fork()
            if pid:  # the parent: a Ctrl-C arrives now, held by the mask until it is restored
                pids.append(pid)
                os.kill(os.getpid(), signal.SIGINT)
            return pid

        F.os.fork = fork
        log = os.open({str(tmp_path / "child.log")!r}, os.O_WRONLY | os.O_CREAT)
        try:
            F.ForkedProcess(["python", "-m", "{exe}", "sleep", "30"], "{exe}",
                            ["sleep", "30"], log, {{}})
            raised = False
        except KeyboardInterrupt:
            raised = True
        try:
            os.kill(pids[0], 0)
            gone = False
        except ProcessLookupError:  # killed and reaped: no such process
            gone = True
        print(json.dumps([raised, gone]))
        """
    )
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert p.returncode == 0, p.stderr[-2000:]
    assert json.loads(p.stdout.splitlines()[-1]) == [True, True], p.stdout


def test_the_launcher_the_nodes_and_a_run_with_its_summary_do_not_import_scipy_signal():
    """scipy.signal took ~0.6 s to import, for the summary's comfort filter alone: the filter is
    our compiled cascade now, and neither the launcher, the nodes, nor a run and its summary
    import scipy.signal.
    """
    code = (
        "import sys, maglev_app.cli.main, maglev_app.cli.run, maglev_app.launch\n"
        "from maglev_app.launch import NODE_EXECUTABLES\n"
        "import importlib\n"
        "for m in NODE_EXECUTABLES.values(): importlib.import_module(m)\n"
        "from maglev_cosim.scenario import Scenario\n"
        "from maglev_cosim.scheduler import run_single\n"
        "from maglev_cosim.scheduler import make_summary\n"
        "s = make_summary(run_single(Scenario(speed_kmh=300.0, duration_s=0.05)))\n"
        "print(s['carbody_wk_rms_acc_m_s2'][0] > 0)\n"
        "print('scipy.signal' in sys.modules)\n"
    )
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    assert p.stdout.split()[-2:] == ["True", "False"]


def test_a_direct_run_imports_neither_the_launcher_nor_the_middleware(tmp_path):
    """``maglev run --mode direct`` (no bus, no bag) loads no launcher, no Zenoh, no recorder
    and no ROS 2 type store: ~0.15 s of its start-up, measured.
    """
    code = (
        "import sys\n"
        "from maglev_app.cli.main import main\n"
        "rc = main(['run', '--mode', 'direct', '--duration-s', '0.02', '--quiet',\n"
        f"           '--out', {str(tmp_path)!r}])\n"
        "bad = ['maglev_app.launch', 'zenoh', 'maglev_runtime.recording.recorder',\n"
        "       'maglev_runtime.bus.zenoh_backend', 'rosbags.typesys.stores.ros2_jazzy']\n"
        "print(rc, [m for m in bad if m in sys.modules])\n"
    )
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    assert p.stdout.splitlines()[-1] == "0 []", p.stdout
    assert (tmp_path / "summary.json").is_file()
