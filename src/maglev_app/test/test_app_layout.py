"""Launch layouts (``maglev run --layout``): which nodes share an OS process."""

import pytest

from maglev_app.layout import parse_layout
from maglev_cosim.bringup import validate
from maglev_cosim.scenario import Scenario

CONTROLLERS = ("controller_node_0", "controller_node_1", "controller_node_2")


@pytest.fixture(scope="module")
def shape():
    return validate(Scenario(speed_kmh=100.0, duration_s=0.01))


def test_per_node_is_one_process_per_node(shape):
    lay = parse_layout("per-node", shape)
    assert lay.processes == (
        ("sim_clock",),
        ("guideway_node",),
        ("vehicle_node",),
        *((c,) for c in CONTROLLERS),
    )
    assert all(len(p) == 1 for p in lay.processes)
    assert [lay.process_name(i) for i in range(len(lay.processes))] == [
        "sim_clock",
        "guideway_node",
        "vehicle_node",
        *CONTROLLERS,
    ]


def test_composed_is_two_containers(shape):
    lay = parse_layout("composed", shape)
    assert lay.processes == (("sim_clock", "guideway_node", "vehicle_node"), CONTROLLERS)
    assert lay.process_name(1) == "container_1"
    assert lay.record() == {
        "name": "composed",
        "processes": [["sim_clock", "guideway_node", "vehicle_node"], list(CONTROLLERS)],
    }


def test_container_is_every_node_in_one_process_beside_the_clock(shape):
    lay = parse_layout("container", shape)
    assert lay.processes == (("sim_clock",), ("guideway_node", "vehicle_node", *CONTROLLERS))
    assert lay.process_name(0) == "sim_clock" and lay.process_name(1) == "container_1"
    # a node left to the user is left out of the container
    ext = parse_layout("container", shape, external=("controller_node_1",))
    assert ext.processes[1] == ("guideway_node", "vehicle_node", *CONTROLLERS[::2])


def test_layout_file_names_processes_and_the_rest_run_alone(shape, tmp_path):
    f = tmp_path / "layout.yaml"
    f.write_text(
        "processes:\n  - [guideway_node, sim_clock]\n  - [controller_node_0, controller_node_2]\n"
    )
    lay = parse_layout(str(f), shape)
    # the clock first in its process; unnamed nodes each in their own
    assert lay.processes == (
        ("sim_clock", "guideway_node"),
        ("controller_node_0", "controller_node_2"),
        ("vehicle_node",),
        ("controller_node_1",),
    )


def test_external_nodes_are_left_out(shape):
    lay = parse_layout("composed", shape, external=("vehicle_node", *CONTROLLERS))
    assert lay.processes == (("sim_clock", "guideway_node"),)


@pytest.mark.parametrize(
    "text, words",
    [
        ("processes:\n  - [sim_clock, tram_node]\n", ["tram_node", "not a node of this run"]),
        (
            "processes:\n  - [sim_clock, vehicle_node]\n  - [vehicle_node]\n",
            ["vehicle_node", "given more than once"],
        ),
        ("processes: [sim_clock]\n", ["non-empty lists of node names"]),
        ("nodes: []\n", ["needs 'processes:'"]),
        ("processes: [[]]\n", ["non-empty lists"]),
        ("processes: [\n", ["cannot read"]),
    ],
)
def test_bad_layout_files_are_refused_naming_the_problem(shape, tmp_path, text, words):
    f = tmp_path / "layout.yaml"
    f.write_text(text)
    with pytest.raises(ValueError) as exc:
        parse_layout(str(f), shape)
    assert str(f) in str(exc.value)
    for w in words:
        assert w in str(exc.value)


def test_unknown_layout_name_lists_the_choices(shape):
    with pytest.raises(ValueError, match="per-node, composed, container or a layout YAML file"):
        parse_layout("everything-in-one", shape)
    with pytest.raises(ValueError, match="--external sim_clock"):
        parse_layout("composed", shape, external=("sim_clock",))


@pytest.mark.parametrize(
    "spec,feeding",
    [
        # a controller's one topic (its voltage): the vehicle's process relays it (below)
        ("per-node", ["guideway_node", "vehicle_node", *CONTROLLERS]),
        ("composed", []),  # the vehicle beside the clock reads every voltage anyway
        ("container", ["container_1"]),
    ],
)
def test_the_processes_that_feed_the_recorder(shape, spec, feeding):
    lay = parse_layout(spec, shape)
    assert [lay.process_name(i) for i in lay.feeding(shape)] == feeding


def test_a_process_feeds_only_with_a_topic_that_no_node_beside_the_clock_reads(shape, tmp_path):
    f = tmp_path / "layout.yaml"
    # beside the clock the vehicle reads nodal_state and beam_ring: the guideway's midspan and
    # nodal loads are left (it feeds); the controllers' voltages are all read there (they do not)
    controllers = ", ".join(CONTROLLERS)
    f.write_text(f"processes:\n  - [sim_clock, vehicle_node]\n  - [{controllers}]\n")
    lay = parse_layout(str(f), shape)
    assert [lay.process_name(i) for i in lay.feeding(shape)] == ["guideway_node"]


def _relays(lay, shape):
    return {lay.process_name(i): by for i, by in lay.relays(shape, lay.feeding(shape)).items()}


def test_the_vehicle_relays_the_controllers_of_their_own_processes(shape, tmp_path):
    """A feeding process whose every topic one node of another feeding process reads, each of
    its nodes publishing in its last phase, is relayed by that node: per-node, each
    controller's voltages (the vehicle reads them all); a container of controllers too.
    """
    assert _relays(parse_layout("per-node", shape), shape) == dict.fromkeys(
        CONTROLLERS, "vehicle_node"
    )
    for spec in ("composed", "container"):  # no feeding process / one: nothing to relay
        assert _relays(parse_layout(spec, shape), shape) == {}
    f = tmp_path / "layout.yaml"
    f.write_text(
        "processes:\n  - [sim_clock]\n  - [controller_node_0, controller_node_1]\n"
        "  - [guideway_node, controller_node_2]\n"
    )
    lay = parse_layout(str(f), shape)
    # the guideway's midspan and nodal loads are read by no node: its process sends its feed
    assert _relays(lay, shape) == {"container_1": "vehicle_node"}
    assert [lay.process_name(i) for i in lay.feeding(shape)] == [
        "container_1",
        "container_2",
        "vehicle_node",
    ]


def test_a_relay_needs_a_feeding_reader_and_leaves_external_nodes_alone(shape, tmp_path):
    # the vehicle beside the clock: the controllers do not feed, so nothing is relayed
    f = tmp_path / "layout.yaml"
    f.write_text("processes:\n  - [sim_clock, vehicle_node]\n")
    assert _relays(parse_layout(str(f), shape), shape) == {}
    # an external controller is the user's process: it acknowledges on its own
    lay = parse_layout("per-node", shape, external=("controller_node_1",))
    assert _relays(lay, shape) == {
        "controller_node_0": "vehicle_node",
        "controller_node_2": "vehicle_node",
    }
    # the vehicle in a feeding container with the guideway: still the one reader of the voltages
    f.write_text("processes:\n  - [sim_clock]\n  - [guideway_node, vehicle_node]\n")
    assert _relays(parse_layout(str(f), shape), shape) == dict.fromkeys(
        CONTROLLERS, "vehicle_node"
    )


def test_a_process_is_relayed_only_if_its_topics_come_after_its_last_phase(shape, monkeypatch):
    """A topic table (stubbed) in which the vehicle reads every guideway topic: the guideway's
    process would qualify but for its last phase (advance), which publishes nothing after its
    role method (nodal loads go out before it), so its topics of a step do not prove the step
    done and it is not relayed; with a topic published after advance it is.
    """
    import dataclasses

    import maglev_app.layout as L
    from maglev_interfaces import topics as T

    table = T.run_topics(shape.n_groups, shape.magnet_model)

    def stub(after_advance: bool):
        out = []
        for t in table:
            if t.publisher == T.GUIDEWAY_NODE:
                t = dataclasses.replace(t, subscribers=(T.VEHICLE_NODE,))
                if after_advance and t.name == T.T_MIDSPAN:
                    t = dataclasses.replace(t, phase="guideway.advance")
            out.append(t)
        return lambda *_a: out

    lay = parse_layout("per-node", shape)
    assert [t.phase for t in table if t.name == T.T_NODAL_LOADS] == ["guideway.advance"]
    monkeypatch.setattr(L, "run_topics", stub(after_advance=False))
    assert "guideway_node" not in _relays(lay, shape)
    monkeypatch.setattr(L, "run_topics", stub(after_advance=True))
    assert _relays(lay, shape)["guideway_node"] == "vehicle_node"


def test_the_launcher_starts_the_relayed_processes_and_their_relay_with_their_flags(shape):
    from pathlib import Path

    from maglev_app.launch import node_commands

    lay = parse_layout("per-node", shape)
    feeding = lay.feeding(shape)
    cmds = node_commands(Path("s.yaml"), "tcp/127.0.0.1:1", None, lay, feeding,
                         lay.relays(shape, feeding))  # fmt: skip

    def tail(name):  # the options after the common ones
        cmd = cmds[name]
        return cmd[next(i for i, a in enumerate(cmd) if a in ("--record-feed", "--relayed-by")) :]

    assert tail("guideway_node") == ["--record-feed"]
    assert tail("vehicle_node") == ["--record-feed"] + [
        a for n in CONTROLLERS for a in ("--relay", n)
    ]
    for n in CONTROLLERS:
        assert tail(n) == ["--relayed-by", "vehicle_node"]
    plain = node_commands(Path("s.yaml"), "tcp/127.0.0.1:1", None, lay)  # --record-feed off
    assert not any(a.startswith(("--record-feed", "--relay")) for c in plain.values() for a in c)


def test_a_stall_s_error_names_what_the_earliest_nodes_waited_for(tmp_path):
    """The nodes' exit lines say what they waited for; a stall's error adds those of the
    stalled step (the clock's ``stalled_step``; a relaying vehicle's missing voltage names the
    hung controller), and leaves other errors alone.
    """
    import json

    from maglev_app.launch import _read_counters, _stall_detail

    log = tmp_path / "vehicle_node.log"
    wait = {"step": 812, "topics": ["/control/group1/voltage"]}
    log.write_text(
        "vehicle_node: run failed at step 812: ...\n"
        + json.dumps({"node": "vehicle_node", "counters": {"steps": 812}, "waiting_for": wait})
        + "\n"
        + json.dumps({"node": "controller_node_0", "counters": {"steps": 813}})
        + "\n"
    )
    counters = _read_counters(log)
    assert counters["vehicle_node"] == {"steps": 812, "waiting_for": wait}
    counters["controller_node_0"]["waiting_for"] = {"step": 813, "topics": ["/vehicle/x"]}
    err = "node(s) vehicle_node, controller_node_1 stalled at step 812 (t = 0.8120 s): ..."
    assert _stall_detail(err, 812, counters) == (
        err + "; vehicle_node waited for /control/group1/voltage at step 812"
    )
    # not a stall (the clock's result has no stalled_step): the error as it is
    assert _stall_detail("node controller_node_1 failed at step 3", None, counters).endswith(
        "step 3"
    )
    assert _stall_detail(err, 812, {"vehicle_node": {"steps": 812}}) == err
