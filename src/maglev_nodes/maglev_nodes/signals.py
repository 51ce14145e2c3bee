"""How the step plan's signals travel over topics: names, decoders and encoders.

The topic table (:mod:`maglev_interfaces.topics`) says which topic carries which signal and which
phase publishes it; this module turns the roles' values into the topics' JointState arrays and
back.  It is the only place where a core's data types meet the topic contract.
"""

from __future__ import annotations

from typing import Any, Callable

import numpy as np

from maglev_control.subsystem import ControllerOutputs
from maglev_cosim.bringup import RunModels
from maglev_cosim.plan import FORCES, MEASUREMENTS, RAIL, VOLTAGES, Measurements
from maglev_guideway.state import GuidewayState
from maglev_guideway.subsystem import GuidewayForces
from maglev_interfaces import topics as T
from maglev_interfaces.codec import JointStateCodec


class TopicLayout:
    """The joint names of every data topic of a run (fixed for the run: the codecs' layouts)."""

    def __init__(self, models: RunModels) -> None:
        gw, mech = models.guideway, models.mech
        self.n_slots = len(gw.beam_ids)
        self.n_elements = int(gw.beam.params.n_elements)
        self.span_m = float(gw.beam.params.span_m)
        self.rigid = models.scenario.guideway == "rigid"
        self.geometry = models.rail_geometry
        self.h_ns = models.shape.h_ns
        self.groups = [np.asarray(g, dtype=np.int64) for g in models.groups]
        hm = list(mech.half_magnet_names)
        n_nodes = self.n_elements + 1
        self._names = {
            T.T_NODAL: T.nodal_names(self.n_slots, n_nodes),
            T.T_RING: T.slot_names(self.n_slots),
            T.T_MIDSPAN: T.slot_names(self.n_slots),
            T.T_NODAL_LOADS: T.load_names(self.n_slots, n_nodes),
            T.T_STATE: list(mech.dof_names) + ["x_front"],
        }
        for g, idx in enumerate(self.groups):
            self._names[T.t_voltage(g)] = [hm[i] for i in idx]
        self._hm = hm
        #: the topic that carries the forces to the guideway (per pole with the fine model)
        self.force_topic = T.T_FORCE
        if models.magnets.model == "fine":
            self.force_topic = T.T_POLE_FORCE
            owner, start = models.magnets.pole_owner, models.magnets.pole_start
            self._names[T.T_POLE_FORCE] = [f"{hm[j]}/p{p - start[j]}" for p, j in enumerate(owner)]

    def names(self, topic: str) -> list[str]:
        """Joint names of ``topic`` (the half magnets' names where not stated otherwise)."""
        return self._names.get(topic, self._hm)

    def codec(self, topic: str) -> JointStateCodec:
        """The topic's fixed-layout codec."""
        return T.codec(topic, self.names(topic))


# ----------------------------------------------------------------------------- decoders
def decode_rail(data: dict[str, Any], k: int, layout: TopicLayout) -> GuidewayState:
    ring, nodal = data[T.T_RING], data[T.T_NODAL]
    ids = np.asarray(ring.position, dtype=float).astype(np.int64)
    starts = np.asarray(ring.velocity, dtype=float)
    if not np.array_equal(starts, ids * layout.span_m):
        # the publisher's beams are not this node's: nodes given different guideway files
        raise ValueError(
            f"{T.T_RING}: beam starts {starts[:3].tolist()} m do not match this node's "
            f"guideway (span_m = {layout.span_m} m: {(ids[:3] * layout.span_m).tolist()} m); "
            "give every node the same guideway parameter files"
        )
    nn = layout.n_elements + 1
    pos = np.asarray(nodal.position).reshape(len(ids), nn, 2)
    vel = np.asarray(nodal.velocity).reshape(len(ids), nn, 2)
    return GuidewayState(
        beam_ids=ids,
        span_m=layout.span_m,
        n_elements=layout.n_elements,
        nodal=np.concatenate([pos, vel], axis=2),
        rigid=layout.rigid,
        geometry=layout.geometry,
    )


def decode_measurements(data: dict[str, Any], k: int, layout: TopicLayout) -> Measurements:
    m = data[T.T_SENSORS]
    return Measurements(k, np.asarray(m.position), np.asarray(m.effort), np.asarray(m.velocity))


def decode_forces(data: dict[str, Any], k: int, layout: TopicLayout) -> GuidewayForces:
    m = data[layout.force_topic]
    v = float(m.velocity[0]) if len(m.velocity) else 0.0
    return GuidewayForces(k, np.asarray(m.position), v, np.asarray(m.effort))


def decode_voltages(
    data: dict[str, Any], k: int, layout: TopicLayout
) -> tuple[ControllerOutputs, ...]:
    return tuple(
        ControllerOutputs(k, g, idx, np.asarray(data[T.t_voltage(g)].position))
        for g, idx in enumerate(layout.groups)
    )


DECODERS: dict[str, Callable[[dict[str, Any], int, TopicLayout], Any]] = {
    RAIL: decode_rail,
    MEASUREMENTS: decode_measurements,
    FORCES: decode_forces,
    VOLTAGES: decode_voltages,
}


# ----------------------------------------------------------------------------- encoders
# An encoder gives the arrays of a topic's filled fields (in codec order) from the role that
# published it, the phase's inputs and outputs.


def _guideway_state(role, ins, outs):
    st = outs[RAIL]
    nodal = np.asarray(st.nodal)
    return nodal[:, :, 0:2].reshape(-1), nodal[:, :, 2:4].reshape(-1)


def _beam_ring(role, ins, outs):
    ids = np.asarray(outs[RAIL].beam_ids, dtype=float)
    return ids, ids * float(outs[RAIL].span_m)


def _midspan(role, ins, outs):
    _ids, w, rate = role.midspan
    return w, rate


def _nodal_loads(role, ins, outs):
    f = ins[FORCES]
    return (role.sub.nodal_loads(f.x_fap_m, f.force_n).reshape(-1),)


def _vehicle(field_fn):
    def enc(role, ins, outs):
        return field_fn(role.outputs, role.sub.mech)

    return enc


def _voltage(role, ins, outs):
    return (outs[VOLTAGES].voltage_v,)


ENCODERS: dict[str, Callable] = {
    T.T_NODAL: _guideway_state,
    T.T_RING: _beam_ring,
    T.T_MIDSPAN: _midspan,
    T.T_NODAL_LOADS: _nodal_loads,
    T.T_SENSORS: _vehicle(lambda vo, mech: (vo.gap_gmu_m, vo.current_a, vo.zdd_gmu_m_s2)),
    T.T_GAP_GMU: _vehicle(lambda vo, mech: (vo.gap_gmu_m, vo.gap_rate_gmu_m_s)),
    T.T_MOTION_GMU: _vehicle(lambda vo, mech: (vo.z_gmu_m, vo.zd_gmu_m_s, vo.zdd_gmu_m_s2)),
    T.T_CURRENT: _vehicle(lambda vo, mech: (vo.current_a,)),
    T.T_FORCE: _vehicle(
        lambda vo, mech: (vo.x_fap_m, np.full(mech.n_hm, vo.speed_m_s), vo.force_n)
    ),
    T.T_GAP_FAP: _vehicle(lambda vo, mech: (vo.gap_fap_m, vo.gap_rate_fap_m_s)),
    T.T_MOTION_FAP: _vehicle(lambda vo, mech: (vo.z_fap_m, vo.zd_fap_m_s)),
    T.T_RAIL_GMU: _vehicle(lambda vo, mech: (vo.z_gmu_m - vo.gap_gmu_m, vo.x_gmu_m)),
    T.T_RAIL_FAP: _vehicle(
        lambda vo, mech: (vo.z_fap_m - vo.gap_fap_m, vo.zd_fap_m_s - vo.gap_rate_fap_m_s)
    ),
    T.T_STATE: _vehicle(
        lambda vo, mech: (
            np.concatenate((vo.q, (vo.x_front_m,))),
            np.concatenate((vo.qd, (vo.speed_m_s,))),
            np.concatenate((vo.qdd, (0.0,))),
        )
    ),
    T.T_FLUX: _vehicle(lambda vo, mech: (vo.flux,)),
    T.T_POLE_FORCE: _vehicle(
        lambda vo, mech: (vo.x_force_m, np.full(len(vo.x_force_m), vo.speed_m_s), vo.force_point_n)
    ),
}
#: topics encoded before their phase's role method runs (they describe the state it changes)
BEFORE_PHASE = frozenset({T.T_NODAL_LOADS})


def encoder(topic: str) -> Callable:
    """The encoder of a data topic (the voltage topics share one)."""
    return _voltage if topic.startswith("/control/") else ENCODERS[topic]


def before_and_after(topics: list[str]) -> tuple[list[str], list[str]]:
    """A phase's topics split into those encoded before its role method runs and those after."""
    return [t for t in topics if t in BEFORE_PHASE], [t for t in topics if t not in BEFORE_PHASE]


def encode_topic(
    topic: str, codec: JointStateCodec, t_ns: int, role: Any, ins: dict, outs: dict
) -> bytes:
    """The CDR of ``topic`` stamped ``t_ns``, from the role and its phase's inputs and outputs:
    what its node publishes and what ``maglev run --mode direct --record`` records.
    """
    return codec.encode(t_ns, *encoder(topic)(role, ins, outs))
