"""node_container: several nodes in one process; their exit codes combine to the worst."""

import subprocess
import sys

import pytest

from maglev_nodes.node_container import check_names
from maglev_nodes.node_main import worst_exit_code

NODES = ["guideway_node", "vehicle_node", "controller_node_0", "controller_node_1"]


@pytest.mark.parametrize(
    "codes, rc", [([0, 0], 0), ([0, 2], 2), ([2, 130], 130), ([130, 1, 0], 1), ([], 0)]
)
def test_a_container_exits_with_its_worst_node(codes, rc):
    assert worst_exit_code(codes) == rc


@pytest.mark.parametrize(
    "names, words",
    [
        (["guideway_node", "tram_node"], ["--node tram_node", "not a node of this run"]),
        (["vehicle_node", "vehicle_node"], ["--node vehicle_node", "more than once"]),
        (["controller_node_7"], ["controller_node_7", "controller_node_1"]),
    ],
)
def test_unknown_or_repeated_nodes_are_refused_naming_them(names, words):
    with pytest.raises(ValueError) as exc:
        check_names(names, NODES)
    for w in words:
        assert w in str(exc.value)
    check_names(["vehicle_node", "controller_node_1"], NODES)  # fine


def test_container_refuses_before_connecting(tmp_path):
    scen = tmp_path / "s.yaml"
    scen.write_text("scenario: {speed_kmh: 100, duration_s: 0.01}\n")
    p = subprocess.run(
        [sys.executable, "-m", "maglev_nodes.node_container", "--scenario", str(scen)]
        + ["--node", "vehicle_node", "--node", "tram_node"]
        + ["--zenoh-router", "tcp/127.0.0.1:1", "--connect-timeout-s", "0"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    # no router listens at port 1: a refusal after connecting would be "cannot open a Zenoh
    # client session" with exit code 1
    assert p.returncode == 2 and "--node tram_node: not a node of this run" in p.stderr, p.stderr


@pytest.mark.parametrize(
    "args,error",
    [
        (["--fed-by", "tram_node"], "--fed-by tram_node: not a node of this run"),
        (
            ["--compose", "vehicle_node", "--fed-by", "vehicle_node"],
            "--fed-by vehicle_node: hosted here (--compose), so recorded in-process",
        ),
    ],
)
def test_the_clock_refuses_a_feed_it_cannot_have_before_connecting(tmp_path, args, error):
    scen = tmp_path / "s.yaml"
    scen.write_text("scenario: {speed_kmh: 100, duration_s: 0.01}\n")
    p = subprocess.run(
        [sys.executable, "-m", "maglev_nodes.sim_clock_node", "--scenario", str(scen), *args]
        + ["--zenoh-router", "tcp/127.0.0.1:1", "--connect-timeout-s", "0"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert p.returncode == 2 and error in p.stderr, p.stderr


@pytest.mark.parametrize(
    "exe,args,error",
    [
        (
            "vehicle_node",
            ["--relay", "controller_node_0"],
            "--relay: the relayed topics travel in this process's record feed: add --record-feed",
        ),
        (
            "vehicle_node",
            ["--record-feed", "--relay", "tram_node"],
            "--relay tram_node: not a node of this run",
        ),
        (
            "controller_node",
            ["--group", "0", "--record-feed", "--relayed-by", "vehicle_node"],
            "--relayed-by vehicle_node: this process's topics travel in that node's record feed",
        ),
    ],
)
def test_a_node_refuses_a_relay_it_cannot_have_before_connecting(tmp_path, exe, args, error):
    scen = tmp_path / "s.yaml"
    scen.write_text("scenario: {speed_kmh: 100, duration_s: 0.01}\n")
    p = subprocess.run(
        [sys.executable, "-m", f"maglev_nodes.{exe}", "--scenario", str(scen), *args]
        + ["--zenoh-router", "tcp/127.0.0.1:1", "--connect-timeout-s", "0"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert p.returncode == 2 and error in p.stderr, p.stderr


def test_a_relay_needs_a_hosted_node_reading_every_topic_of_the_relayed_one():
    from types import SimpleNamespace

    from maglev_cosim.bringup import validate
    from maglev_cosim.scenario import Scenario
    from maglev_nodes.node_main import relayed_topics

    models = SimpleNamespace(shape=validate(Scenario(speed_kmh=100.0, duration_s=0.01)))
    vehicle = SimpleNamespace(
        subscriptions=["/control/group0/voltage", "/guideway/nodal_state"],
        ls=SimpleNamespace(name="vehicle_node"),
    )
    assert relayed_topics([vehicle], ["controller_node_0"], models) == {
        "controller_node_0": ["/control/group0/voltage"]
    }
    with pytest.raises(ValueError, match="--relay controller_node_1: no node of this process "
                       "reads /control/group1/voltage"):  # fmt: skip
        relayed_topics([vehicle], ["controller_node_1"], models)
    with pytest.raises(ValueError, match="--relay vehicle_node: hosted in this process"):
        relayed_topics([vehicle], ["vehicle_node"], models)
    with pytest.raises(ValueError, match="--relay controller_node_0: given twice"):
        relayed_topics([vehicle], ["controller_node_0", "controller_node_0"], models)


def test_a_relayed_process_names_a_relay_that_reads_all_its_topics():
    from types import SimpleNamespace

    from maglev_cosim.bringup import validate
    from maglev_cosim.scenario import Scenario
    from maglev_nodes.node_main import check_relayed_by

    models = SimpleNamespace(shape=validate(Scenario(speed_kmh=100.0, duration_s=0.01)))
    ctl = [SimpleNamespace(ls=SimpleNamespace(name=f"controller_node_{g}")) for g in (0, 1)]
    check_relayed_by(ctl, "vehicle_node", models)  # it reads both groups' voltages
    with pytest.raises(ValueError, match="--relayed-by controller_node_1: hosted in this"):
        check_relayed_by(ctl, "controller_node_1", models)
    with pytest.raises(ValueError, match="guideway_node: it does not read /control/group0/"):
        check_relayed_by(ctl, "guideway_node", models)
