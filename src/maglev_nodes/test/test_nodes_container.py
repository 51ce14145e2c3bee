"""node_container: several nodes in one process; their exit codes combine to the worst."""

import subprocess
import sys

import pytest

from maglev_nodes.node_main import worst_exit_code


@pytest.mark.parametrize(
    "codes, rc", [([0, 0], 0), ([0, 2], 2), ([2, 130], 130), ([130, 1, 0], 1), ([], 0)]
)
def test_a_container_exits_with_its_worst_node(codes, rc):
    assert worst_exit_code(codes) == rc


@pytest.mark.parametrize(
    "nodes, words",
    [
        (["guideway_node", "tram_node"], ["--node tram_node", "not a node of this run"]),
        (["vehicle_node", "vehicle_node"], ["--node vehicle_node", "more than once"]),
        (["controller_node_7"], ["controller_node_7", "controller_node_2"]),
    ],
)
def test_container_refuses_unknown_or_repeated_nodes(tmp_path, nodes, words):
    scen = tmp_path / "s.yaml"
    scen.write_text("scenario: {speed_kmh: 100, duration_s: 0.01}\n")
    args = [a for n in nodes for a in ("--node", n)]
    p = subprocess.run(
        [sys.executable, "-m", "maglev_nodes.node_container", "--scenario", str(scen), *args]
        + ["--zenoh-router", "tcp/127.0.0.1:1", "--connect-timeout-s", "0"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    # refused before connecting: no router listens at port 1, so a later refusal would be
    # "cannot open a Zenoh client session" with exit code 1
    assert p.returncode == 2, p.stderr
    for w in words:
        assert w in p.stderr, p.stderr
