"""Shared helpers of tests/runtime (a uniquely named module: test directories each have a conftest.py,
so `from conftest import ...` would pick whichever was imported first).

Fixtures of the runtime tests: free loopback ports, scenario files, `maglev run` subprocesses."""
from __future__ import annotations

import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

REPO = Path(__file__).resolve().parents[2]
MAGLEV = [sys.executable, "-m", "maglev_sim.cli"]

#: short, stable scenarios (the 600 km/h elastic case depends on the controller tuning)
STABLE = {"speed_kmh": 100.0, "duration_s": 0.1, "guideway": "elastic"}
#: a load step on section 1 pushes a gap out of a deliberately narrow window (±1 µm; the transient is tens of µm)
UNSTABLE = {"speed_kmh": 100.0, "duration_s": 0.1, "guideway": "rigid", "gap_safe_min_m": 0.009999,
            "gap_safe_max_m": 0.010001, "section_loads": [{"section": 1, "fraction": 0.5, "t_s": 0.02}]}


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def router_endpoint() -> str:
    """A loopback endpoint nobody listens on (the sim clock embeds its router there)."""
    return f"tcp/127.0.0.1:{free_port()}"


def write_scenario(path: Path, **fields) -> Path:
    path.write_text(yaml.safe_dump({"scenario": fields}))
    return path


def maglev_cmd(config: Path, out: Path, mode: str, *extra: str) -> list[str]:
    return [*MAGLEV, "run", "--config", str(config), "--mode", mode, "--out", str(out), "--quiet", *extra]


def run_maglev(config: Path, out: Path, mode: str, *extra: str, timeout: float = 120) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    return subprocess.run(maglev_cmd(config, out, mode, *extra), capture_output=True, text=True, timeout=timeout,
                          env=env, cwd=REPO)


def children(pid: int) -> dict[int, str]:
    """{pid: command line} of the direct children of ``pid`` (from /proc)."""
    out = {}
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            stat = (d / "stat").read_text()
            ppid = int(stat.rsplit(")", 1)[1].split()[1])
            if ppid == pid:
                out[int(d.name)] = (d / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except (OSError, ValueError, IndexError):
            continue
    return out


def pid_alive(pid: int) -> bool:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


def wait_for(pred, timeout_s: float, what: str, interval: float = 0.05):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        v = pred()
        if v:
            return v
        time.sleep(interval)
    raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")
