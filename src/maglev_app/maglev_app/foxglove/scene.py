"""The 3D scene of a run at one instant: a pure function of the topics' values.

Data in (the vehicle's geometry, the guideway's nodal state and beam ring, the magnets' z at the
FAPs, the vehicle state), plain entities out (boxes, polylines, filled bands and labels with
their colours).  Nothing here knows a server or a Foxglove type: :mod:`.scene_msgs` turns the
entities into ``foxglove.SceneUpdate`` messages, :mod:`.preview` draws them with matplotlib, and
the unit tests check the geometry directly.

Display frame ``maglev_train`` (the picture of the paper's Fig. 7-8, moving): x [m] along the
track measured from the train's nose (``x - x_front``, so the camera rides with the train and
the guideway passes under it), y [m] lateral, z [m] **up** (the architecture's z is down, so
every vertical coordinate is negated).  Vertical displacements — the beams' deflection w, the
magnets' z, the car bodies' heave and pitch — are multiplied by ``scale`` (default 100, shown as
a label); lengths along the track are true.  The rail is the guideway's reaction surface
(``z_up = -scale * w``); a half magnet's top face is its pole face (``z_up = -scale * z_fap``),
so the gap shows as the distance between them, ``scale`` times the true one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from maglev_guideway.irregularity import RailGeometry
from maglev_guideway.state import GuidewayState
from maglev_interfaces import topics as T
from maglev_interfaces.msgs import JOINT_STATE, deserialize, stamp_ns

#: the frame every entity is drawn in
FRAME_ID = "maglev_train"
#: default vertical exaggeration
DEFAULT_SCALE = 100.0
#: |Δs|/s_des at which a magnet is drawn fully red (green at 0)
GAP_ERROR_RED = 0.5

# schematic sizes of the drawing [m, display]; only the vertical motions are to scale (x scale)
BEAM_DEPTH_M = 0.8  # the beam drawn as a band above its reaction surface
PILLAR_WIDTH_M = 1.2
PILLAR_HEIGHT_M = 6.0  # down from the supports to the ground line
PILLAR_Y_M = 1.0  # behind the beam (y > 0 is away from a camera looking from -y)
MAGNET_HEIGHT_M = 0.35
MAGNET_Y_M = -1.0  # the magnet row in front of the beam
CARBODY_BOTTOM_M = BEAM_DEPTH_M + 0.6  # car bodies ride above the beam
CARBODY_HEIGHT_M = 2.2
CARBODY_WIDTH_M = 3.0
LABEL_Z_M = CARBODY_BOTTOM_M + CARBODY_HEIGHT_M + 1.2

Color = tuple[float, float, float, float]
BEAM_COLOR: Color = (0.45, 0.55, 0.70, 0.95)
RAIL_COLOR: Color = (0.15, 0.25, 0.45, 1.0)
REFERENCE_COLOR: Color = (0.55, 0.55, 0.55, 0.8)
PILLAR_COLOR: Color = (0.60, 0.58, 0.55, 1.0)
GROUND_COLOR: Color = (0.35, 0.30, 0.25, 1.0)
CARBODY_COLOR: Color = (0.85, 0.85, 0.90, 0.35)
TEXT_COLOR: Color = (0.10, 0.10, 0.10, 1.0)


# ------------------------------------------------------------------------------ entities
@dataclass(frozen=True)
class Box:
    """A cuboid: centre (3,) and size (3,) [m], pitched by ``pitch_rad`` about y (nose up +)."""

    center: tuple[float, float, float]
    size: tuple[float, float, float]
    color: Color
    pitch_rad: float = 0.0


@dataclass(frozen=True)
class Polyline:
    """Connected line segments through ``points`` (n, 3) [m]."""

    points: np.ndarray
    color: Color
    thickness_m: float = 0.05


@dataclass(frozen=True)
class Band:
    """A filled strip between two polylines ``lower`` and ``upper`` (n, 3) [m] of one length."""

    lower: np.ndarray
    upper: np.ndarray
    color: Color

    def triangles(self) -> np.ndarray:
        """The strip as triangles: (2 (n-1), 3, 3) vertices."""
        lo, up = self.lower, self.upper
        a = np.stack([lo[:-1], lo[1:], up[:-1]], axis=1)
        b = np.stack([up[:-1], lo[1:], up[1:]], axis=1)
        return np.concatenate([a, b], axis=0)


@dataclass(frozen=True)
class Label:
    """Text at ``position`` (3,) [m], ``size_m`` high."""

    position: tuple[float, float, float]
    text: str
    color: Color = TEXT_COLOR
    size_m: float = 0.8


@dataclass(frozen=True)
class Entity:
    """One named group of primitives (one ``foxglove.SceneEntity``)."""

    id: str
    boxes: tuple[Box, ...] = ()
    lines: tuple[Polyline, ...] = ()
    bands: tuple[Band, ...] = ()
    labels: tuple[Label, ...] = ()
    metadata: dict[str, str] = field(default_factory=dict)


# ------------------------------------------------------------------------------ inputs
@dataclass(frozen=True)
class VehicleGeometry:
    """What the drawing needs of the vehicle (from :class:`maglev_vehicle.mechanics.
    VehicleMechanics`, see :meth:`from_mechanics`).

    Attributes
    ----------
    half_magnet_names : (n_hm,) names, front to rear
    fap_x_m : (n_hm,) FAP x relative to the nose [m, <= 0]
    half_length_m : (n_hm,) length of each half magnet along the track [m]
    half_magnet_section : (n_hm,) section index of each half magnet
    section_names : (n_sec,) names
    carbody_x_m, carbody_length_m : (n_sec,) car body centre relative to the nose and length [m]
    carbody_dofs : (n_sec, 2) indices of the car body's z and θ in the vehicle state q
    s_des_m : nominal air gap [m]
    length_m : train length [m]
    """

    half_magnet_names: tuple[str, ...]
    fap_x_m: np.ndarray
    half_length_m: np.ndarray
    half_magnet_section: np.ndarray
    section_names: tuple[str, ...]
    carbody_x_m: np.ndarray
    carbody_length_m: np.ndarray
    carbody_dofs: np.ndarray
    s_des_m: float
    length_m: float

    @classmethod
    def from_mechanics(cls, mech) -> "VehicleGeometry":
        """The geometry of a :class:`~maglev_vehicle.mechanics.VehicleMechanics`."""
        topo = mech.topology
        bodies = topo.bodies
        mag = np.asarray(mech.half_magnet_magnet, dtype=int)
        halves = np.bincount(mag, minlength=len(bodies))
        half_len = np.array([bodies[m].length_m / halves[m] for m in mag])
        cb = [i for i, b in enumerate(bodies) if b.kind == "carbody"]
        cb_by_section = sorted(cb, key=lambda i: bodies[i].section)
        dofs = np.array([[2 * i, 2 * i + 1] for i in cb_by_section], dtype=int)
        return cls(
            half_magnet_names=tuple(mech.half_magnet_names),
            fap_x_m=np.asarray(mech.fap_x_m, dtype=float),
            half_length_m=half_len,
            half_magnet_section=np.asarray(mech.half_magnet_section, dtype=int),
            section_names=tuple(topo.section_names),
            carbody_x_m=np.array([bodies[i].x_m for i in cb_by_section]),
            carbody_length_m=np.array([bodies[i].length_m for i in cb_by_section]),
            carbody_dofs=dofs,
            s_des_m=float(mech.s_des_m),
            length_m=float(mech.length_m),
        )


@dataclass(frozen=True)
class SceneFrame:
    """The values of one instant that the scene is drawn from.

    Attributes
    ----------
    t_ns : sim time [ns]
    rail : the guideway's nodal state (``/guideway/nodal_state`` + ``/guideway/beam_ring``)
    x_front_m : the nose's x [m]; speed_m_s : the train's speed [m/s] (``/vehicle/state``)
    q : (n_dof,) the vehicle's generalised coordinates [m, rad] (``/vehicle/state``)
    z_fap_m : (n_hm,) magnet z at each FAP [m, down +] (``/vehicle/magnet_motion_fap``)
    """

    t_ns: int
    rail: GuidewayState
    x_front_m: float
    speed_m_s: float
    q: np.ndarray
    z_fap_m: np.ndarray


# ------------------------------------------------------------------------------ geometry
def gap_error_color(rel_error: np.ndarray | float) -> np.ndarray:
    """RGBA (..., 4) from green (|Δs|/s_des = 0) over yellow to red (>= :data:`GAP_ERROR_RED`)."""
    f = np.clip(np.abs(np.asarray(rel_error, dtype=float)) / GAP_ERROR_RED, 0.0, 1.0)
    r = np.minimum(1.0, 2.0 * f)
    g = np.minimum(1.0, 2.0 * (1.0 - f))
    return np.stack([r, g, np.zeros_like(f), np.ones_like(f)], axis=-1)


def pitch_quaternion(pitch_rad: float) -> tuple[float, float, float, float]:
    """(x, y, z, w) of a nose-up pitch in the display frame (x forward, z up: about -y)."""
    a = -0.5 * pitch_rad
    return (0.0, math.sin(a), 0.0, math.cos(a))


def magnet_gaps(geom: VehicleGeometry, frame: SceneFrame) -> tuple[np.ndarray, np.ndarray]:
    """Air gap s = z_fap - w(x_fap) [m] at every FAP and its relative error |s - s_des| / s_des."""
    x_fap = frame.x_front_m + geom.fap_x_m
    w, _, _ = frame.rail.rail_at(x_fap)
    s = np.asarray(frame.z_fap_m, dtype=float) - w
    return s, np.abs(s - geom.s_des_m) / geom.s_des_m


def beam_entities(frame: SceneFrame, scale: float, samples_per_element: int = 2) -> list[Entity]:
    """The ring's beams (reaction surface deflected by ``scale`` w, Hermite-interpolated from the
    nodal values, eq. 2-3), the undeformed reference, the pillars at the supports and the ground.
    """
    rail, x0 = frame.rail, frame.x_front_m
    L = float(rail.span_m)
    n = max(1, int(rail.n_elements)) * max(1, int(samples_per_element)) + 1
    ids = sorted(int(b) for b in np.asarray(rail.beam_ids))
    # the ring, and one beam at rest ahead of it: the train's nose is always over the ring
    drawn = sorted(set(ids) | {ids[-1] + 1}) if ids else []
    bands, lines = [], []
    for b in drawn:
        x = np.linspace(b * L, (b + 1) * L, n)
        xe = x.copy()
        # both supports are evaluated on this beam (1 nm inside), not on its neighbours
        xe[0] += 1e-9
        xe[-1] -= 1e-9
        w, _, _ = rail.rail_at(xe)
        z = -scale * w
        xr = x - x0
        lower = np.column_stack([xr, np.zeros(n), z])
        upper = np.column_stack([xr, np.zeros(n), z + BEAM_DEPTH_M])
        bands.append(Band(lower, upper, BEAM_COLOR))
        lines.append(Polyline(lower, RAIL_COLOR, 0.06))
    lo, hi = (drawn[0] * L - x0, (drawn[-1] + 1) * L - x0) if drawn else (0.0, 0.0)
    reference = Polyline(np.array([[lo, -0.05, 0.0], [hi, -0.05, 0.0]]), REFERENCE_COLOR, 0.02)
    ground_z = -PILLAR_HEIGHT_M
    ground = Polyline(
        np.array([[lo, PILLAR_Y_M, ground_z], [hi, PILLAR_Y_M, ground_z]]), GROUND_COLOR, 0.08
    )
    supports = sorted({b * L for b in drawn} | {(b + 1) * L for b in drawn})
    pillars = tuple(
        Box(
            (xs - x0, PILLAR_Y_M, -0.5 * PILLAR_HEIGHT_M),
            (PILLAR_WIDTH_M, PILLAR_WIDTH_M, PILLAR_HEIGHT_M),
            PILLAR_COLOR,
        )
        for xs in supports
    )
    meta = {"beams": ",".join(str(b) for b in drawn), "span_m": f"{L:.3f}"}
    return [
        Entity("guideway/beams", lines=tuple(lines), bands=tuple(bands), metadata=meta),
        Entity("guideway/reference", lines=(reference, ground)),
        Entity("guideway/pillars", boxes=pillars),
    ]


def magnet_entity(geom: VehicleGeometry, frame: SceneFrame, scale: float) -> Entity:
    """Every half magnet at its FAP x, its top face at its pole face (``-scale z_fap``), coloured
    by its gap error.
    """
    _s, rel = magnet_gaps(geom, frame)
    colors = gap_error_color(rel)
    z_top = -scale * np.asarray(frame.z_fap_m, dtype=float)
    boxes = tuple(
        Box(
            (float(geom.fap_x_m[i]), MAGNET_Y_M, float(z_top[i]) - 0.5 * MAGNET_HEIGHT_M),
            (0.92 * float(geom.half_length_m[i]), 0.5, MAGNET_HEIGHT_M),
            tuple(float(c) for c in colors[i]),
        )
        for i in range(len(geom.half_magnet_names))
    )
    worst = int(np.argmax(rel)) if len(rel) else 0
    meta = {
        "max_rel_gap_error": f"{float(rel.max()) if len(rel) else 0.0:.4f}",
        "worst_half_magnet": geom.half_magnet_names[worst] if len(rel) else "",
    }
    return Entity("vehicle/magnets", boxes=boxes, metadata=meta)


def section_entity(geom: VehicleGeometry, frame: SceneFrame, scale: float) -> Entity:
    """The car body of every section, heaving and pitching (both ``scale`` times), named."""
    q = np.asarray(frame.q, dtype=float)
    boxes, labels = [], []
    for k, name in enumerate(geom.section_names):
        iz, ith = geom.carbody_dofs[k]
        z = float(q[iz]) if iz < len(q) else 0.0
        th = float(q[ith]) if ith < len(q) else 0.0
        cz = CARBODY_BOTTOM_M + 0.5 * CARBODY_HEIGHT_M - scale * z
        x = float(geom.carbody_x_m[k])
        boxes.append(
            Box(
                (x, 0.0, cz),
                (0.98 * float(geom.carbody_length_m[k]), CARBODY_WIDTH_M, CARBODY_HEIGHT_M),
                CARBODY_COLOR,
                pitch_rad=scale * th,
            )
        )
        labels.append(Label((x, 0.0, cz + 0.5 * CARBODY_HEIGHT_M + 0.4), f"s{k} {name}"))
    return Entity("vehicle/sections", boxes=tuple(boxes), labels=tuple(labels))


def label_entity(geom: VehicleGeometry, frame: SceneFrame, scale: float) -> Entity:
    """The scale, the time, position and speed, and the worst gap error, as text."""
    _s, rel = magnet_gaps(geom, frame)
    worst = int(np.argmax(rel)) if len(rel) else 0
    mid = -0.5 * geom.length_m
    lines = (
        f"vertical displacements x{scale:g} (beam deflection, magnet z, car body heave/pitch)",
        f"t = {frame.t_ns / 1e9:.3f} s   x_front = {frame.x_front_m:.1f} m   "
        f"v = {frame.speed_m_s * 3.6:.0f} km/h",
        f"magnets: |ds|/s_des 0 -> {GAP_ERROR_RED:g} green -> red; max "
        f"{100 * float(rel.max()) if len(rel) else 0.0:.1f} % at "
        f"{geom.half_magnet_names[worst] if len(rel) else '-'}",
    )
    labels = tuple(
        Label((mid, 0.0, LABEL_Z_M + 1.1 * (len(lines) - 1 - i)), text, size_m=0.8)
        for i, text in enumerate(lines)
    )
    return Entity("labels", labels=labels, metadata={"scale": f"{scale:g}"})


def build_scene(
    geom: VehicleGeometry,
    frame: SceneFrame,
    scale: float = DEFAULT_SCALE,
    samples_per_element: int = 2,
) -> list[Entity]:
    """The whole scene at ``frame``: beams, reference and pillars, the sections, every half
    magnet and the labels (ids ``guideway/*``, ``vehicle/*``, ``labels``).
    """
    if not (scale > 0 and math.isfinite(scale)):
        raise ValueError(f"scene scale must be > 0, got {scale!r}")
    if len(frame.z_fap_m) != len(geom.half_magnet_names):
        raise ValueError(
            f"magnet_motion_fap has {len(frame.z_fap_m)} half magnets, the vehicle "
            f"{len(geom.half_magnet_names)}: is the scenario the run's (--scenario)?"
        )
    return [
        *beam_entities(frame, scale, samples_per_element),
        section_entity(geom, frame, scale),
        magnet_entity(geom, frame, scale),
        label_entity(geom, frame, scale),
    ]


# ------------------------------------------------------------------------------ from the topics
#: the topics a scene frame is decoded from (one message of each, of one stamp)
SCENE_TOPICS = (T.T_NODAL, T.T_RING, T.T_STATE, T.T_MOTION_FAP)


def rail_from_messages(
    nodal, ring, span_m: float | None = None, geometry: RailGeometry | None = None
) -> GuidewayState:
    """The guideway state of ``/guideway/nodal_state`` and ``/guideway/beam_ring`` (decoded).

    The span is the ring's beam start x over its beam index (``span_m`` if given, or when every
    slot holds beam 0); the elements per beam follow from the number of nodal values.
    """
    ids = np.asarray(ring.position, dtype=float).astype(np.int64)
    n_slots = len(ids)
    if n_slots == 0:
        raise ValueError("/guideway/beam_ring has no slots")
    pos = np.asarray(nodal.position, dtype=float)
    vel = np.asarray(nodal.velocity, dtype=float)
    if pos.size % (2 * n_slots) or pos.size < 4 * n_slots:
        raise ValueError(
            f"/guideway/nodal_state has {pos.size} values, not 2 per node of {n_slots} slots"
        )
    n_nodes = pos.size // (2 * n_slots)
    if span_m is None:
        start = np.asarray(ring.velocity, dtype=float)
        nz = np.flatnonzero(ids)
        if len(start) != n_slots or nz.size == 0:
            raise ValueError("cannot tell the beam span from /guideway/beam_ring: give span_m")
        span_m = float(start[nz[0]] / ids[nz[0]])
    vel = vel if vel.size == pos.size else np.zeros_like(pos)
    nodal_arr = np.concatenate(
        [pos.reshape(n_slots, n_nodes, 2), vel.reshape(n_slots, n_nodes, 2)], axis=2
    )
    return GuidewayState(ids, float(span_m), n_nodes - 1, nodal_arr, geometry=geometry)


def frame_from_cdr(
    messages: dict[str, bytes],
    span_m: float | None = None,
    geometry: RailGeometry | None = None,
) -> SceneFrame:
    """A :class:`SceneFrame` from the CDR bytes of :data:`SCENE_TOPICS` (one stamp); the rail
    carries the run's built ``geometry`` (its irregularity; None: plane beams).
    """
    missing = [t for t in SCENE_TOPICS if t not in messages]
    if missing:
        raise ValueError(f"scene frame lacks {missing}")
    m = {t: deserialize(messages[t], JOINT_STATE) for t in SCENE_TOPICS}
    state = m[T.T_STATE]
    names = list(state.name)
    if not names or names[-1] != "x_front":
        raise ValueError("/vehicle/state does not end with x_front")
    q = np.asarray(state.position, dtype=float)
    qd = np.asarray(state.velocity, dtype=float)
    return SceneFrame(
        t_ns=stamp_ns(state.header.stamp),
        rail=rail_from_messages(m[T.T_NODAL], m[T.T_RING], span_m, geometry),
        x_front_m=float(q[-1]),
        speed_m_s=float(qd[-1]) if len(qd) == len(q) else 0.0,
        q=q[:-1],
        z_fap_m=np.asarray(m[T.T_MOTION_FAP].position, dtype=float),
    )
