"""Launch layouts of a processes run: which nodes share an OS process.

``per-node`` (default): the sim clock (with the recorder) and every node in its own process, as
``ros2 run`` starts them.  ``composed``: two processes, as two ROS 2 component containers: the
sim clock with the recorder, ``guideway_node`` and ``vehicle_node`` in one, every
``controller_node_<g>`` in the other.  ``container``: two processes, every node in one
component container and the sim clock with the recorder in the other (as ``ros2 bag record``
beside a composed system): no hop of a step crosses a process, only the recorder's copies and
the lock-step's acknowledgements and grants do.  A layout file (YAML) names the processes
itself::

    processes:
      - [sim_clock, guideway_node, vehicle_node]
      - [controller_node_0, controller_node_1]

(nodes it does not name run in their own process).  Inside a process, messages between its
nodes never enter Zenoh (intra-process delivery of
:class:`maglev_runtime.bus.zenoh_backend.ZenohBus`); between processes they travel as in the
per-node layout.  The nodes are the same in every layout
and so are the recorded bytes.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import yaml

from maglev_cosim.bringup import RunShape
from maglev_cosim.plan import STEP_PLAN
from maglev_interfaces.topics import GUIDEWAY_NODE, VEHICLE_NODE, TopicSpec, run_topics
from maglev_nodes.node_container import check_names
from maglev_nodes.signals import BEFORE_PHASE

CLOCK = "sim_clock"
LAYOUTS = ("per-node", "composed", "container")


@dataclass(frozen=True)
class Layout:
    """The processes of a run: ``processes[0]`` holds the sim clock (first) and the nodes it
    hosts; every further entry is one process (one node: its own executable; several: a
    ``node_container``).
    """

    name: str
    processes: tuple[tuple[str, ...], ...]

    def process_name(self, i: int) -> str:
        """The name of process ``i`` (its log file, its key in exit codes): the clock's process
        is ``sim_clock``, a single node's is the node's name, a container's ``container_<i>``.
        """
        p = self.processes[i]
        if i == 0:
            return CLOCK
        return p[0] if len(p) == 1 else f"container_{i}"

    def record(self) -> dict:
        """What summary.json says of the layout."""
        return {"name": self.name, "processes": [list(p) for p in self.processes]}

    def feeding(self, shape: RunShape) -> list[int]:
        """The processes that feed the recorder (``--record-feed``): every one but the clock's
        that publishes a topic that no node in the clock's process reads.

        Such topics cross to the clock's process for the recorder alone, and the process's
        acknowledgements for the clock; in a feed they cross as one message.  A topic that a
        node there reads crosses anyway (the recorder reads it from the same Zenoh subscriber),
        so a process with no other topic gains nothing.  Some of them send no feed of their
        own: another one's relays their topics (:meth:`relays`).
        """
        at_clock = self.processes[0][1:]
        topics = run_topics(shape.n_groups, shape.magnet_model)
        return [
            i
            for i, nodes in enumerate(self.processes)
            if i > 0
            and any(
                t.publisher in nodes and not any(t.read_by(n) for n in at_clock) for t in topics
            )
        ]

    def relays(self, shape: RunShape, feeding: list[int]) -> dict[int, str]:
        """The feeding processes whose topics another feeding process relays:
        {process index: the relaying node}.

        Process i qualifies when one node M of another feeding process reads every topic the
        nodes of i publish, and each of them publishes a topic once its role's last phase has
        run (:func:`_publishes_last`).  M receives those messages at every step anyway, so its
        process's record feed carries them to the recorder as received, with their publisher's
        acknowledgement of the step once all its topics of the step are in (a node publishes
        last in its step, so they prove it done).  Process i then sends its topics and nothing
        else: in the per-node
        layout each controller's process sends its voltages, and the vehicle's feed carries
        them with the controllers' acknowledgements.  A relaying node's own process is not
        relayed (one hop).
        """
        topics = run_topics(shape.n_groups, shape.magnet_model)
        host = {n: i for i, p in enumerate(self.processes) for n in p if n != CLOCK}
        last = {spec.role: spec.key for spec in STEP_PLAN}
        out: dict[int, str] = {}
        for i in feeding:
            nodes = self.processes[i]
            pub = [t for t in topics if t.publisher in nodes]
            if not all(_publishes_last(n, pub, last) for n in nodes):
                continue
            readers = None
            for t in pub:
                got = {n for n, j in host.items() if j != i and j in feeding and t.read_by(n)}
                readers = got if readers is None else readers & got
            if readers:
                out[i] = min(readers)
        return {i: m for i, m in out.items() if host[m] not in out}


def _publishes_last(node: str, topics: list[TopicSpec], last: dict[str, str]) -> bool:
    """Whether ``node`` publishes one of ``topics`` after the role method of its role's last
    phase has run (``last``: {role: the key of its last phase}; not one of ``BEFORE_PHASE``,
    which go out before it and so prove nothing of it), so that its topics of a step prove the
    step done.
    """
    return any(
        t.publisher == node
        and t.phase == last[t.phase.partition(".")[0]]
        and t.name not in BEFORE_PHASE
        for t in topics
    )


def _from_file(path: Path) -> list[list[str]]:
    try:
        data = yaml.safe_load(path.read_text())
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
        raise ValueError(f"--layout {path}: cannot read the layout file: {exc}") from exc
    procs = data.get("processes") if isinstance(data, dict) else None
    if not isinstance(procs, list) or not all(
        isinstance(p, list) and p and all(isinstance(n, str) for n in p) for p in procs
    ):
        raise ValueError(
            f"--layout {path}: needs 'processes:', a list of non-empty lists of node names"
        )
    return procs


def parse_layout(spec: str, shape: RunShape, external: tuple[str, ...] = ()) -> Layout:
    """The layout ``spec`` (per-node | composed | container | a YAML file) for a run of
    ``shape``; nodes in ``external`` are started by the user and left out.  ValueError naming
    the problem.
    """
    nodes = list(shape.node_names)
    if spec == "per-node":
        groups: list[list[str]] = [[CLOCK]] + [[n] for n in nodes]
    elif spec == "composed":
        front = [CLOCK, GUIDEWAY_NODE, VEHICLE_NODE]
        groups = [front, [n for n in nodes if n not in front]]
    elif spec == "container":
        groups = [[CLOCK], list(nodes)]
    else:
        path = Path(spec)
        if not path.is_file():
            raise ValueError(
                f"--layout {spec}: must be one of {', '.join(LAYOUTS)} or a layout YAML file"
            )
        groups = _from_file(path)
    allowed = [CLOCK] + nodes
    named = [n for g in groups for n in g]
    check_names(named, allowed, f"--layout {spec}:")
    groups = groups + [[n] for n in allowed if n not in named]
    if CLOCK in external:
        raise ValueError("--external sim_clock: the clock is always started by the run")
    groups = [[n for n in g if n not in external] for g in groups]
    clock_group = next(g for g in groups if CLOCK in g)
    rest = [tuple(g) for g in groups if g and g is not clock_group]
    first = (CLOCK,) + tuple(n for n in clock_group if n != CLOCK)
    return Layout(spec, (first, *rest))
