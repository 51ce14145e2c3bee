"""``scripts/multihost_demo.sh``: the distributed run across network namespaces ("hosts") that the
test creates itself (10.77.0.0/24, which exists only inside them) — with mutual TLS and the
refused clients, and with a partition.  Skipped, with the reason, where namespaces cannot be
created (not root, no iproute2).  Each case checks that every namespace the demo created (named
by its tag, the demo's pid: other demos may run at the same time on another test worker) and every
process is gone.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / "scripts" / "multihost"))

import netns  # noqa: E402

try:
    netns.check_allowed()
    SKIP = None
except netns.NetnsError as exc:
    SKIP = str(exc)

pytestmark = pytest.mark.skipif(SKIP is not None, reason=f"multihost demo: {SKIP}")


def _demo(out: Path, *args: str) -> tuple[subprocess.CompletedProcess, dict]:
    """Run the demo; (its result with ``pid``, its summary)."""
    cmd = [sys.executable, str(REPO / "scripts" / "multihost" / "demo.py"), str(out), *args]
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    stdout, stderr = p.communicate(timeout=600)
    cp = subprocess.CompletedProcess(cmd, p.returncode, stdout, stderr)
    cp.pid = p.pid
    f = out / "summary.json"
    return cp, (json.loads(f.read_text()) if f.exists() else {})


def _nothing_left(out: Path, cp: subprocess.CompletedProcess) -> None:
    """No namespace of this demo (its tag: its pid, as the demo names them) and no process."""
    assert netns.left_behind(f"{cp.pid % 100000}") == []
    ps = subprocess.run(["ps", "-eo", "args"], capture_output=True, text=True).stdout
    assert str(out) not in ps, "a process of the demo is still running"


def test_tls_run_across_six_hosts_equals_single_mode_and_refuses_other_clients(tmp_path):
    out = tmp_path / "tls"
    cp, s = _demo(out, "--tls")
    assert cp.returncode == 0, cp.stderr[-3000:] + cp.stdout[-2000:]
    assert s["status"] == "completed" and s["completed_steps"] == 1000
    assert s["hosts"] == 6 and len(set(s["host_addresses"].values())) == 6
    assert all(ip.startswith("10.77.0.") for ip in s["host_addresses"].values())
    assert s["router_endpoint"].startswith("tls/10.77.0.")
    assert s["matches_single_mode"] is True and s["mcap_complete"] is True
    assert s["mcap_steps_per_topic"] == [1000]
    assert s["unauthenticated_client_refused"] is True
    clients = s["tls_clients"]
    assert not clients["no_certificate"]["connected"]
    assert not clients["foreign_ca_certificate"]["connected"]
    assert clients["valid_certificate"]["connected"]
    assert s["netns_tag"] == f"{cp.pid % 100000}" and s["netns_left"] == []
    assert s["stopped_by_demo"] == []
    _nothing_left(out, cp)
    print(f"\ntls run over {s['hosts']} hosts: RTF {s['real_time_factor']:.3f}")


def test_a_partition_stops_the_run_within_5_s_naming_node_and_step(tmp_path):
    out = tmp_path / "partition"
    cp, s = _demo(out, "--fault", "partition:vehicle_node@0.3")
    assert cp.returncode == 1, cp.stderr[-3000:]
    assert "partition" in s, f"the partition was never applied: {cp.stderr[-2000:]}"
    assert s["status"] == "failed"
    part = s["partition"]
    assert part["node"] == "vehicle_node" and part["at_sim_s"] >= 0.3
    assert 0 < part["failure_declared_after_s"] <= part["run_stopped_after_s"] < 5.0
    k = s["completed_steps"]
    assert 300 <= k < 1000
    # steps 0 .. k - 1 completed; step k (0-based) is the one that could not finish
    assert "vehicle_node" in s["error"] and f"at step {k} " in s["error"]
    # the bag holds exactly the completed steps, and they are the single run's
    assert s["mcap_complete"] is True and s["mcap_steps_per_topic"] == [k]
    assert s["matches_single_mode"] is True
    assert s["netns_tag"] == f"{cp.pid % 100000}" and s["netns_left"] == []
    _nothing_left(out, cp)
    declared, stopped = part["failure_declared_after_s"], part["run_stopped_after_s"]
    print(f"\npartition at {part['at_sim_s']} s: declared after {declared} s, stopped {stopped} s")


def test_bad_options_are_refused_before_anything_is_created(tmp_path):
    cp, _ = _demo(tmp_path / "bad", "--fault", "partition:sim_clock@0.5")
    assert cp.returncode == 2 and "expected partition:NODE@T with NODE in" in cp.stderr
    _nothing_left(tmp_path / "bad", cp)
    cp, _ = _demo(tmp_path / "bad", "--delay-ms", "5000")
    assert cp.returncode == 2 and "--delay-ms 5000 is out of range [0, 1000]" in cp.stderr
    _nothing_left(tmp_path / "bad", cp)
    assert not (tmp_path / "bad").exists() or not any((tmp_path / "bad").iterdir())
