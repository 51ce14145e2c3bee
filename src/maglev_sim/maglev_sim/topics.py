"""Topic contract of the distributed run: names, types, field meanings, and codecs.

Every data message is a common_interfaces type stamped with the step's sim time in
``header.stamp``.  JointState is used for named per-half-magnet and per-node vectors; the
table below says what position/velocity/effort carry on each topic (SI units).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from maglev_sim import msgs

JS = msgs.JOINT_STATE


@dataclass(frozen=True)
class TopicSpec:
    name: str
    msg_type: str
    publisher: str
    subscribers: tuple[str, ...]
    fields: str  # what position / velocity / effort carry


T_NODAL = "/guideway/nodal_state"
T_RING = "/guideway/beam_ring"
T_MIDSPAN = "/guideway/midspan_deflection"
T_NODAL_LOADS = "/guideway/nodal_loads"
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


def t_voltage(group: int) -> str:
    return f"/control/group{group}/voltage"


TOPIC_TABLE = [
    TopicSpec(T_NODAL, JS, "guideway_node", ("vehicle_node", "recorder"),
              "names slot<i>/n<jj>/w and /phi: position = w [m] or φ [rad], velocity = their rates"),
    TopicSpec(T_RING, JS, "guideway_node", ("vehicle_node", "recorder"),
              "names slot<i>: position = global beam index held by the slot, velocity = beam start x [m]"),
    TopicSpec(T_MIDSPAN, JS, "guideway_node", ("recorder",),
              "names slot<i>: position = mid-span deflection [m] (down +), velocity = its rate [m/s]"),
    TopicSpec(T_NODAL_LOADS, JS, "guideway_node", ("recorder",),
              "names slot<i>/n<jj>/Fz and /My: effort = equivalent nodal force [N] / torque [N m] (eq. 5) over the step"),
    TopicSpec(T_GAP_GMU, JS, "vehicle_node", ("controller_node_*", "recorder"),
              "names = half magnets: position = air gap at the GMU [m], velocity = gap rate [m/s]"),
    TopicSpec(T_MOTION_GMU, JS, "vehicle_node", ("controller_node_*", "recorder"),
              "position = magnet z at the GMU [m] (down +), velocity = ż [m/s], effort = z̈ [m/s²]"),
    TopicSpec(T_CURRENT, JS, "vehicle_node", ("controller_node_*", "recorder"),
              "position = coil current [A]"),
    TopicSpec(T_FORCE, JS, "vehicle_node", ("guideway_node", "recorder"),
              "position = FAP x [m], velocity = FAP speed [m/s], effort = magnet force [N] (attractive, ≥ 0)"),
    TopicSpec(T_GAP_FAP, JS, "vehicle_node", ("recorder",),
              "position = air gap at the FAP [m], velocity = its rate [m/s]"),
    TopicSpec(T_MOTION_FAP, JS, "vehicle_node", ("recorder",),
              "position = magnet z at the FAP [m], velocity = ż [m/s]"),
    TopicSpec(T_RAIL_GMU, JS, "vehicle_node", ("recorder",),
              "position = rail deflection at the GMU [m] (down +), velocity = GMU x [m]"),
    TopicSpec(T_RAIL_FAP, JS, "vehicle_node", ("recorder",),
              "position = rail deflection at the FAP [m], velocity = dw/dt seen by the magnet [m/s]"),
    TopicSpec(T_STATE, JS, "vehicle_node", ("recorder",),
              "names = DOFs (+ x_front): position = q [m | rad], velocity = q̇, effort = q̈"),
    TopicSpec(T_FLUX, JS, "vehicle_node", ("recorder",),
              "position = magnet state (gap flux) [Wb]"),
]


def group_topic_spec(group: int, names: list[str]) -> TopicSpec:
    return TopicSpec(t_voltage(group), JS, f"controller_node_{group}", ("vehicle_node", "recorder"),
                     "names = the group's half magnets: position = coil voltage [V] over the step (ZOH)")


#: which JointState vectors each topic fills
FIELDS = {
    T_NODAL: ("position", "velocity"), T_RING: ("position", "velocity"), T_MIDSPAN: ("position", "velocity"),
    T_NODAL_LOADS: ("effort",), T_GAP_GMU: ("position", "velocity"),
    T_MOTION_GMU: ("position", "velocity", "effort"), T_CURRENT: ("position",),
    T_FORCE: ("position", "velocity", "effort"), T_GAP_FAP: ("position", "velocity"),
    T_MOTION_FAP: ("position", "velocity"), T_RAIL_GMU: ("position", "velocity"),
    T_RAIL_FAP: ("position", "velocity"), T_STATE: ("position", "velocity", "effort"), T_FLUX: ("position",),
}
VOLTAGE_FIELDS = ("position",)


def codec(topic: str, names: list[str]):
    """The fixed-layout JointState codec of a data topic."""
    from maglev_sim.jointstate_cdr import JointStateCodec

    fields = VOLTAGE_FIELDS if topic.startswith("/control/") else FIELDS[topic]
    return JointStateCodec(names, fields)


# ---------------------------------------------------------------------- codecs
def nodal_names(n_slots: int, n_nodes: int) -> list[str]:
    return [f"slot{i}/n{j:02d}/{q}" for i in range(n_slots) for j in range(n_nodes) for q in ("w", "phi")]


def slot_names(n_slots: int) -> list[str]:
    return [f"slot{i}" for i in range(n_slots)]


def load_names(n_slots: int, n_nodes: int) -> list[str]:
    return [f"slot{i}/n{j:02d}/{q}" for i in range(n_slots) for j in range(n_nodes) for q in ("Fz", "My")]


def encode_guideway_state(t_ns: int, st, nodal_codec, ring_codec, span_m: float) -> tuple[bytes, bytes]:
    """CDR of /guideway/nodal_state and /guideway/beam_ring for a GuidewayState."""
    nodal = np.asarray(st.nodal)
    pos = nodal[:, :, 0:2].reshape(-1)
    vel = nodal[:, :, 2:4].reshape(-1)
    ids = np.asarray(st.beam_ids, dtype=float)
    return nodal_codec.encode(t_ns, pos, vel), ring_codec.encode(t_ns, ids, ids * span_m)


def decode_guideway_state(nodal_msg, ring_msg, span_m: float, n_elements: int, rigid: bool):
    from maglev_guideway.state import GuidewayState

    ids = np.asarray(ring_msg.position, dtype=float).astype(np.int64)
    n_slots = len(ids)
    nn = n_elements + 1
    pos = np.asarray(nodal_msg.position).reshape(n_slots, nn, 2)
    vel = np.asarray(nodal_msg.velocity).reshape(n_slots, nn, 2)
    return GuidewayState(beam_ids=ids, span_m=span_m, n_elements=n_elements,
                         nodal=np.concatenate([pos, vel], axis=2), rigid=rigid)
