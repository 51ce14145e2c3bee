"""Topic contract of the distributed run: names, types, field meanings, and codecs.

Every data message is a common_interfaces type stamped with the step's sim time in
``header.stamp``.  JointState is used for named per-half-magnet and per-node vectors; the
table below says what position/velocity/effort carry on each topic (SI units).
"""

from __future__ import annotations

import dataclasses
import fnmatch
import functools
from dataclasses import dataclass

from maglev_interfaces import msgs
from maglev_interfaces.codec import JointStateCodec

JS = msgs.JOINT_STATE


@dataclass(frozen=True)
class TopicSpec:
    """One data topic of the contract.

    ``phase`` is the step-plan phase that publishes it (``role.name``, see
    :mod:`maglev_cosim.plan`); ``signal`` the plan signal it carries to other roles, or None for
    a topic published for observation and recording only.  ``subscribers`` names the nodes
    (and the recorder) that subscribe.
    """

    name: str
    msg_type: str
    publisher: str
    subscribers: tuple[str, ...]
    fields: str  # what position / velocity / effort carry
    phase: str
    signal: str | None

    def read_by(self, node: str) -> bool:
        """Whether node ``node`` subscribes to this topic (``subscribers`` may hold patterns,
        e.g. ``controller_node_*``).
        """
        return any(fnmatch.fnmatchcase(node, pat) for pat in self.subscribers)


T_NODAL = "/guideway/nodal_state"
T_RING = "/guideway/beam_ring"
T_MIDSPAN = "/guideway/midspan_deflection"
T_NODAL_LOADS = "/guideway/nodal_loads"
T_SENSORS = "/vehicle/magnet_sensors"
T_GAP_GMU = "/vehicle/air_gap_gmu"
T_GAP_FAP = "/vehicle/air_gap_fap"
T_MOTION_GMU = "/vehicle/magnet_motion_gmu"
T_MOTION_FAP = "/vehicle/magnet_motion_fap"
T_CURRENT = "/vehicle/magnet_current"
T_FORCE = "/vehicle/magnet_force_fap"
T_RAIL_GMU = "/vehicle/rail_deflection_gmu"
T_RAIL_FAP = "/vehicle/rail_deflection_fap"
T_STATE = "/vehicle/state"
T_FLUX = "/vehicle/magnet_flux"
T_POLE_FORCE = "/vehicle/pole_forces"

#: node names of the roles (a controller group g runs as ``controller_node_<g>``)
GUIDEWAY_NODE, VEHICLE_NODE, CONTROLLER_NODE = "guideway_node", "vehicle_node", "controller_node"
#: signal names of the step plan (maglev_cosim.plan)
RAIL, MEASUREMENTS, FORCES, VOLTAGES = "rail", "measurements", "forces", "voltages"


def controller_node_name(group: int) -> str:
    """Node name of controller group ``group``."""
    return f"{CONTROLLER_NODE}_{int(group)}"


def t_voltage(group: int) -> str:
    """The voltage topic of controller group ``group``."""
    return f"/control/group{group}/voltage"


_G, _V = GUIDEWAY_NODE, VEHICLE_NODE
_REC = ("recorder",)
TOPIC_TABLE = [
    TopicSpec(
        T_NODAL,
        JS,
        _G,
        (_V, *_REC),
        "names slot<i>/n<jj>/w and /phi: position = w [m] or φ [rad], velocity = their rates",
        "guideway.output",
        RAIL,
    ),
    TopicSpec(
        T_RING,
        JS,
        _G,
        (_V, *_REC),
        "names slot<i>: position = global beam index held by the slot, velocity = beam start x "
        "[m]",
        "guideway.output",
        RAIL,
    ),
    TopicSpec(
        T_MIDSPAN,
        JS,
        _G,
        _REC,
        "names slot<i>: position = mid-span deflection [m] (down +), velocity = its rate [m/s]",
        "guideway.output",
        None,
    ),
    TopicSpec(
        T_NODAL_LOADS,
        JS,
        _G,
        _REC,
        "names slot<i>/n<jj>/Fz and /My: effort = equivalent nodal force [N] / torque [N m] "
        "(eq. 5) over the step",
        "guideway.advance",
        None,
    ),
    TopicSpec(
        T_SENSORS,
        JS,
        _V,
        ("controller_node_*", *_REC),
        "names = half magnets: the control units' inputs at the GMUs, position = air gap [m], "
        "velocity = coil current [A], effort = magnet z̈ [m/s²] (down +); true values, a "
        "controller applies its sensor model (docs/cosim.md)",
        "vehicle.output",
        MEASUREMENTS,
    ),
    TopicSpec(
        T_FORCE,
        JS,
        _V,
        (_G, *_REC),
        "position = FAP x [m], velocity = FAP speed [m/s], effort = magnet force [N] "
        "(attractive, ≥ 0)",
        "vehicle.output",
        FORCES,
    ),
    TopicSpec(
        T_GAP_GMU,
        JS,
        _V,
        _REC,
        "names = half magnets: position = air gap at the GMU [m], velocity = gap rate [m/s]",
        "vehicle.output",
        None,
    ),
    TopicSpec(
        T_MOTION_GMU,
        JS,
        _V,
        _REC,
        "position = magnet z at the GMU [m] (down +), velocity = ż [m/s], effort = z̈ [m/s²]",
        "vehicle.output",
        None,
    ),
    TopicSpec(
        T_CURRENT,
        JS,
        _V,
        _REC,
        "position = coil current [A]",
        "vehicle.output",
        None,
    ),
    TopicSpec(
        T_GAP_FAP,
        JS,
        _V,
        _REC,
        "position = air gap at the FAP [m], velocity = its rate [m/s]",
        "vehicle.output",
        None,
    ),
    TopicSpec(
        T_MOTION_FAP,
        JS,
        _V,
        _REC,
        "position = magnet z at the FAP [m], velocity = ż [m/s]",
        "vehicle.output",
        None,
    ),
    TopicSpec(
        T_RAIL_GMU,
        JS,
        _V,
        _REC,
        "position = rail position at the GMU [m] (down +): elastic deflection + built geometry "
        "(docs/guideway.md), velocity = GMU x [m]",
        "vehicle.output",
        None,
    ),
    TopicSpec(
        T_RAIL_FAP,
        JS,
        _V,
        _REC,
        "position = rail position at the FAP [m] (elastic + built geometry), velocity = dw/dt "
        "seen by the magnet [m/s]",
        "vehicle.output",
        None,
    ),
    TopicSpec(
        T_STATE,
        JS,
        _V,
        _REC,
        "names = DOFs (+ x_front): position = q [m | rad], velocity = q̇, effort = q̈",
        "vehicle.output",
        None,
    ),
    TopicSpec(
        T_FLUX, JS, _V, _REC, "position = magnet state (gap flux) [Wb]", "vehicle.output", None
    ),
]


def voltage_topic_spec(group: int) -> TopicSpec:
    """The voltage topic of controller group ``group`` (one per group)."""
    return TopicSpec(
        t_voltage(group),
        JS,
        controller_node_name(group),
        (_V, *_REC),
        "names = the group's half magnets: position = coil voltage [V] over the step (ZOH)",
        "controller.control",
        VOLTAGES,
    )


#: the fine magnet model's force points: one per pole; it carries the forces to the guideway
POLE_FORCE_SPEC = TopicSpec(
    T_POLE_FORCE,
    JS,
    _V,
    (_G, *_REC),
    "names <half magnet>/p<k> (fine magnet model): position = pole x [m], velocity = its speed "
    "[m/s], effort = pole force [N] (attractive, ≥ 0)",
    "vehicle.output",
    FORCES,
)
MAGNET_MODELS = ("coarse", "fine")


def run_topics(n_groups: int, magnet_model: str = "coarse") -> list[TopicSpec]:
    """Every data topic of a run with ``n_groups`` controller groups (each carries one message per
    step).

    With the fine magnet model the forces reach the guideway per pole on
    :data:`T_POLE_FORCE`; :data:`T_FORCE` then carries each half magnet's sum of its pole
    forces, for observation and recording.
    """
    if magnet_model not in MAGNET_MODELS:
        raise ValueError(f"magnet_model = {magnet_model!r}; allowed: {list(MAGNET_MODELS)}")
    table = list(TOPIC_TABLE)
    if magnet_model == "fine":
        i = next(i for i, t in enumerate(table) if t.name == T_FORCE)
        table[i] = dataclasses.replace(table[i], subscribers=_REC, signal=None)
        table.insert(i + 1, POLE_FORCE_SPEC)
    return table + [voltage_topic_spec(g) for g in range(n_groups)]


#: which JointState vectors each topic fills
FIELDS = {
    T_NODAL: ("position", "velocity"),
    T_RING: ("position", "velocity"),
    T_MIDSPAN: ("position", "velocity"),
    T_NODAL_LOADS: ("effort",),
    T_SENSORS: ("position", "velocity", "effort"),
    T_GAP_GMU: ("position", "velocity"),
    T_MOTION_GMU: ("position", "velocity", "effort"),
    T_CURRENT: ("position",),
    T_FORCE: ("position", "velocity", "effort"),
    T_GAP_FAP: ("position", "velocity"),
    T_MOTION_FAP: ("position", "velocity"),
    T_RAIL_GMU: ("position", "velocity"),
    T_RAIL_FAP: ("position", "velocity"),
    T_STATE: ("position", "velocity", "effort"),
    T_FLUX: ("position",),
    T_POLE_FORCE: ("position", "velocity", "effort"),
}
VOLTAGE_FIELDS = ("position",)


def codec(topic: str, names: list[str]) -> JointStateCodec:
    """The fixed-layout JointState codec of a data topic: one instance per layout and process,
    shared by its nodes (so a message the in-process bus delivers to several is decoded once).
    """
    fields = VOLTAGE_FIELDS if topic.startswith("/control/") else FIELDS[topic]
    return _shared_codec(tuple(names), fields)


@functools.lru_cache(maxsize=1024)
def _shared_codec(names: tuple[str, ...], fields: tuple[str, ...]) -> JointStateCodec:
    return JointStateCodec(list(names), fields)


# ---------------------------------------------------------------------- names
def nodal_names(n_slots: int, n_nodes: int) -> list[str]:
    """Joint names of /guideway/nodal_state: ``slot<i>/n<jj>/w`` and ``/phi`` of every node."""
    return [
        f"slot{i}/n{j:02d}/{q}"
        for i in range(n_slots)
        for j in range(n_nodes)
        for q in ("w", "phi")
    ]


def slot_names(n_slots: int) -> list[str]:
    """Joint names of the per-slot guideway topics: ``slot<i>``."""
    return [f"slot{i}" for i in range(n_slots)]


def load_names(n_slots: int, n_nodes: int) -> list[str]:
    """Joint names of /guideway/nodal_loads: ``slot<i>/n<jj>/Fz`` and ``/My``."""
    return [
        f"slot{i}/n{j:02d}/{q}"
        for i in range(n_slots)
        for j in range(n_nodes)
        for q in ("Fz", "My")
    ]
