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


def _relay_args(relay=(), relayed_by=None, record_feed=None):
    from types import SimpleNamespace

    feed = bool(relay) if record_feed is None else record_feed
    return SimpleNamespace(relay=list(relay), relayed_by=relayed_by, record_feed=feed)


@pytest.fixture(scope="module")
def models():
    from types import SimpleNamespace

    from maglev_cosim.bringup import validate
    from maglev_cosim.scenario import Scenario

    return SimpleNamespace(shape=validate(Scenario(speed_kmh=100.0, duration_s=0.01)))


@pytest.mark.parametrize(
    "hosted,relay,error",
    [
        (["guideway_node"], ["controller_node_1"],
         r"--relay controller_node_1: no node of this process \(guideway_node\) reads "
         r"/control/group1/voltage"),
        (["vehicle_node"], ["vehicle_node"], "--relay vehicle_node: hosted in this process"),
        (["vehicle_node"], ["controller_node_0", "controller_node_0"],
         "--relay controller_node_0: given twice"),
    ],
)  # fmt: skip
def test_a_relay_needs_a_hosted_node_reading_every_topic_of_the_relayed_one(
    models, hosted, relay, error
):
    from maglev_nodes.node_main import check_relay_args, relayed_topics

    check_relay_args(
        _relay_args(["controller_node_0", "controller_node_2"]), models, ["vehicle_node"]
    )
    assert relayed_topics(["controller_node_0"], models) == {
        "controller_node_0": ["/control/group0/voltage"]
    }
    with pytest.raises(ValueError, match=error):
        check_relay_args(_relay_args(relay), models, hosted)


def test_a_relayed_process_names_a_relay_that_reads_all_its_topics(models):
    from maglev_nodes.node_main import check_relay_args

    ctl = ["controller_node_0", "controller_node_1"]
    check_relay_args(_relay_args(relayed_by="vehicle_node"), models, ctl)  # reads both voltages
    with pytest.raises(ValueError, match="--relayed-by controller_node_1: hosted in this process"
                       r"; allowed .*: \['vehicle_node'\]"):  # fmt: skip
        check_relay_args(_relay_args(relayed_by="controller_node_1"), models, ctl)
    with pytest.raises(ValueError, match="guideway_node: it does not read /control/group0/"):
        check_relay_args(_relay_args(relayed_by="guideway_node"), models, ctl)
    # the vehicle's sensors are read by controller_node_* (a pattern), its forces by the guideway
    with pytest.raises(ValueError, match="controller_node_0: it does not read /vehicle/magnet_f"):
        check_relay_args(_relay_args(relayed_by="controller_node_0"), models, ["vehicle_node"])
    with pytest.raises(ValueError, match="--relay and --relayed-by exclude each other"):
        check_relay_args(
            _relay_args(["controller_node_0"], "guideway_node"), models, ["vehicle_node"]
        )
