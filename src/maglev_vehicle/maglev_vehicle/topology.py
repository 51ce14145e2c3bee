"""Vehicle topology as data: a YAML file describing sections, bodies, springs and half magnets.

The file is *compact* (types + per-section lists); :func:`load_topology` validates it and
expands it into a flat, generic :class:`VehicleTopology` (bodies, vertical spring-dampers
between attachment points, half magnets with FAP/GMU positions). The equations of motion are
assembled from the flat form only (:mod:`maglev_vehicle.mechanics`), so a 2-section TR07 or a
5-section Shanghai train is a new file, not new code.

File format ``maglev_vehicle_topology/1`` (all lengths in m, masses in kg)::

    format: maglev_vehicle_topology/1
    name: str
    gravity_m_s2: float                  # > 0
    length_m: float                      # check value: sum of section lengths
    empty_mass_kg: float                 # check value: sum of all body masses
    default_payload_factor: float        # payload = factor x empty mass, carried by the car bodies
    spring_types:   {name: {stiffness_n_per_m: >0, damping_n_s_per_m: >=0}}
    magnet_types:   {name: {kind: standard|bow, length_m, mass_kg, [pitch_inertia_kg_m2],
                            half_magnets: [{fap_x_m, gmu_x_m}, ...]  front to rear, x rel. to
                            centre,
                            attachments:  [{x_m, spring}, ...]}}     primary suspension points
    chassis_types:  {name: {mass_kg, length_m, [pitch_inertia_kg_m2],
                            air_springs: [{x_m, spring}, ...]}}      x rel. to chassis reference
    carbody_types:  {name: {mass_kg, [pitch_inertia_kg_m2]}}         length = its section's length
    section_types:  {name: {carbody, length_m, magnet_row_start_m,
                            chassis: [chassis_type, ...]              front to rear,
                            magnets: [{type, carried_by: [i, j, ...], [gap_before_m]}, ...]}}
    sections: [section_type, ...]        # front to rear
    extends: file                        # optional: take every top-level key not given from that
    file

Geometry rules (documented design choices, not code paths specific to one vehicle):

* x is measured along the train, positive forward, origin at the nose (front end of the first
  car body), so every point of the train has x <= 0. Sections follow each other without gaps.
* Within a section, magnets are placed front to rear starting ``magnet_row_start_m`` behind the
  section front, contiguous unless ``gap_before_m`` is given. Magnet ``carried_by[a]`` names the
  chassis (index within the section) that holds the magnet's ``a``-th attachment point.
* A chassis' reference x is the centroid of the magnet attachment points it holds
  (a chassis sits where its load comes from); its air springs are at offsets from it.
* Car body reference x = its section's centre; default pitch inertias are m l^2/12.

Errors raise :class:`ValueError` naming the file, the field, the value and the allowed range.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

_SAFE_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)

FORMAT = "maglev_vehicle_topology/1"
MAGNET_KINDS = ("standard", "bow")
VEHICLES_DIR = Path(__file__).resolve().parent / "config" / "vehicles"
_TOL_M = 1e-9


# ---------------------------------------------------------------------------------- data
@dataclass(frozen=True)
class BodySpec:
    """One rigid body with heave and pitch DOF.

    ``x_m`` is the reference point (centre of mass) relative to the nose [m, <= 0].
    """

    name: str
    kind: str  # 'carbody' | 'chassis' | 'magnet'
    section: int
    mass_kg: float
    pitch_inertia_kg_m2: float
    x_m: float
    length_m: float
    type_name: str


@dataclass(frozen=True)
class SpringSpec:
    """Vertical linear spring-damper between a *carried* and a *carrier* body.

    Compression ``c = z_carried(x_carried) - z_carrier(x_carrier)`` (z down); the spring pushes
    the carried body up and the carrier down with ``preload + k c + d ċ``.
    """

    name: str
    role: str  # 'primary' (magnet <-> chassis) | 'secondary' (chassis <-> car body)
    carried: int
    carried_x_m: float
    carrier: int
    carrier_x_m: float
    stiffness_n_per_m: float
    damping_n_s_per_m: float
    type_name: str


@dataclass(frozen=True)
class HalfMagnetSpec:
    """One half magnet: its magnet body, FAP and GMU x relative to the nose [m]."""

    name: str
    magnet: int
    section: int
    kind: str
    fap_x_m: float
    gmu_x_m: float


@dataclass(frozen=True)
class VehicleTopology:
    """Flat, validated vehicle topology (see module docstring).

    Bodies are ordered section by section, each section as: car body, chassis front to rear,
    magnets front to rear. Half magnets are ordered front to rear of the train.
    """

    name: str
    source: str
    gravity_m_s2: float
    length_m: float
    empty_mass_kg: float
    default_payload_factor: float
    section_names: tuple[str, ...]
    section_length_m: tuple[float, ...]
    section_front_x_m: tuple[float, ...]
    bodies: tuple[BodySpec, ...]
    springs: tuple[SpringSpec, ...]
    half_magnets: tuple[HalfMagnetSpec, ...]

    @property
    def n_bodies(self) -> int:
        return len(self.bodies)

    @property
    def n_dof(self) -> int:
        return 2 * len(self.bodies)

    @property
    def n_hm(self) -> int:
        return len(self.half_magnets)

    @property
    def n_sections(self) -> int:
        return len(self.section_names)


# ---------------------------------------------------------------------------- validation
class _Ctx:
    """Carries the file name so that every error names file and field."""

    def __init__(self, source: str) -> None:
        self.source = source

    def fail(self, field: str, value: Any, allowed: str) -> ValueError:
        return ValueError(f"{self.source}: {field} = {value!r}: {allowed}")

    def mapping(
        self, d: Any, field: str, required: tuple[str, ...], optional: tuple[str, ...] = ()
    ) -> dict:
        if not isinstance(d, dict):
            raise self.fail(field, d, "must be a mapping")
        unknown = sorted(set(d) - set(required) - set(optional))
        if unknown:
            allowed = ", ".join(required + optional)
            raise self.fail(
                f"{field}.{unknown[0]}", d[unknown[0]], f"unknown key (allowed keys: {allowed})"
            )
        for key in required:
            if key not in d:
                raise self.fail(f"{field}.{key}", None, "missing required key")
        return d

    def number(
        self,
        d: dict,
        key: str,
        field: str,
        lo: float | None = None,
        hi: float | None = None,
        lo_open: bool = False,
        default: Any = "__required__",
    ) -> float:
        full = f"{field}.{key}"
        if key not in d or d[key] is None:
            if default == "__required__":
                raise self.fail(full, None, "missing required number")
            return default
        v = d[key]
        if isinstance(v, str):
            # PyYAML (YAML 1.1) reads exponent floats without a sign ("4.0e6") as strings
            try:
                v = float(v)
            except ValueError:
                raise self.fail(full, v, "must be a number") from None
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise self.fail(full, v, "must be a number")
        v = float(v)
        lb = "(" if lo_open else "["
        rng = f"{lb}{'-inf' if lo is None else lo}, {'inf' if hi is None else hi}]"
        if (
            v != v
            or (lo is not None and (v < lo or (lo_open and v == lo)))
            or (hi is not None and v > hi)
        ):
            raise self.fail(full, v, f"out of range, allowed {rng}")
        return v

    def list_of(self, d: dict, key: str, field: str, min_len: int = 1) -> list:
        v = d.get(key)
        if not isinstance(v, list) or len(v) < min_len:
            raise self.fail(f"{field}.{key}", v, f"must be a list with at least {min_len} entries")
        return v

    def ref(self, name: Any, table: dict, field: str, what: str) -> str:
        if not isinstance(name, str) or name not in table:
            raise self.fail(
                field, name, f"must name one of the {what}: {', '.join(sorted(table))}"
            )
        return name


def resolve_vehicle_file(path_or_name: str | Path) -> Path:
    """Resolve a topology file: an existing path, or a name in ``config/vehicles/``.

    ``"tr08_3sections"`` and ``"tr08_3sections.yaml"`` both name the packaged default.
    """
    p = Path(path_or_name).expanduser()
    if p.is_file():
        return p
    for cand in (VEHICLES_DIR / str(path_or_name), VEHICLES_DIR / f"{path_or_name}.yaml"):
        if cand.is_file():
            return cand
    avail = sorted(f.stem for f in VEHICLES_DIR.glob("*.yaml"))
    raise ValueError(
        f"vehicle_file = {str(path_or_name)!r}: no such file; give a path or one of {avail}"
    )


def load_topology(path_or_name: str | Path = "tr08_3sections") -> VehicleTopology:
    """Load, validate and expand a topology file (path, or name in ``config/vehicles/``)."""
    path = resolve_vehicle_file(path_or_name)
    return parse_topology(_read_raw(path, ()), source=str(path))


def _read_raw(path: Path, chain: tuple[str, ...]) -> dict:
    """Parsed file; ``extends: <file>`` takes every top-level key not given here from that file."""
    try:
        # libyaml where PyYAML has it: the same document, ~10x faster (~30 ms of a run's start)
        raw = yaml.load(path.read_text(), Loader=_SAFE_LOADER)  # noqa: S506 (a SafeLoader)
    except yaml.YAMLError as exc:
        raise ValueError(f"{path}: not valid YAML: {exc}") from None
    if not isinstance(raw, dict):
        raise ValueError(f"{path}: <root> = {type(raw).__name__}: must be a mapping")
    base = raw.pop("extends", None)
    if base is None:
        return raw
    if str(path) in chain:
        raise ValueError(f"{path}: extends = {base!r}: circular 'extends' chain {list(chain)}")
    cand = path.parent / str(base)
    base_path = cand if cand.is_file() else resolve_vehicle_file(base)
    merged = _read_raw(base_path, chain + (str(path),))
    merged.update(raw)
    return merged


#: top-level keys of a topology file (all required but ``description``)
_ROOT_KEYS = (
    "format",
    "name",
    "gravity_m_s2",
    "length_m",
    "empty_mass_kg",
    "default_payload_factor",
    "spring_types",
    "magnet_types",
    "chassis_types",
    "carbody_types",
    "section_types",
    "sections",
)


def parse_topology(raw: Any, source: str = "<topology>") -> VehicleTopology:
    """Validate a topology given as a parsed YAML mapping and expand it (see module docstring)."""
    c = _Ctx(source)
    top = c.mapping(raw, "<root>", _ROOT_KEYS, ("description",))
    if top["format"] != FORMAT:
        raise c.fail("format", top["format"], f"must be {FORMAT!r}")
    g = c.number(top, "gravity_m_s2", "<root>", 0.0, 100.0, lo_open=True)
    length = c.number(top, "length_m", "<root>", 0.0, None, lo_open=True)
    empty_mass = c.number(top, "empty_mass_kg", "<root>", 0.0, None, lo_open=True)
    payload = c.number(top, "default_payload_factor", "<root>", 0.0, 2.0)

    springs = _parse_spring_types(c, top["spring_types"])
    magnets = _parse_magnet_types(c, top["magnet_types"], springs)
    chassis = _parse_chassis_types(c, top["chassis_types"], springs)
    carbodies = _parse_carbody_types(c, top["carbody_types"])
    sec_types = _parse_section_types(c, top["section_types"], magnets, chassis, carbodies)
    secs = _parse_sections(c, top["sections"], sec_types, length)
    topo = _expand(
        c,
        top,
        g,
        length,
        empty_mass,
        payload,
        springs,
        magnets,
        chassis,
        carbodies,
        sec_types,
        secs,
    )
    _check_empty_mass(c, topo, empty_mass)
    return topo


def _parse_sections(c: _Ctx, secs: Any, sec_types: dict, length: float) -> list:
    """The train's section type names, front to rear; their lengths [m] must add up to
    ``length`` [m] (relative tolerance 1e-6).
    """
    if not isinstance(secs, list) or not secs:
        raise c.fail("sections", secs, "must be a non-empty list of section type names")
    for i, s in enumerate(secs):
        c.ref(s, sec_types, f"sections[{i}]", "section_types")
    total_len = sum(sec_types[s]["length_m"] for s in secs)
    if abs(total_len - length) > 1e-6 * length:
        raise c.fail(
            "length_m", length, f"must equal the sum of the section lengths ({total_len:.6f} m)"
        )
    return secs


def _check_empty_mass(c: _Ctx, topo: VehicleTopology, empty_mass: float) -> None:
    """The file's ``empty_mass_kg`` [kg] against the sum of the expanded body masses [kg]."""
    total_mass = sum(b.mass_kg for b in topo.bodies)
    if abs(total_mass - empty_mass) > 1e-9 * empty_mass + 1e-6:
        raise c.fail(
            "empty_mass_kg",
            empty_mass,
            f"must equal the sum of all body masses ({total_mass:.3f} kg)",
        )


def _parse_spring_types(c: _Ctx, d: Any) -> dict:
    if not isinstance(d, dict) or not d:
        raise c.fail("spring_types", d, "must be a non-empty mapping")
    out = {}
    for name, s in d.items():
        f = f"spring_types.{name}"
        c.mapping(s, f, ("stiffness_n_per_m", "damping_n_s_per_m"))
        out[name] = (
            c.number(s, "stiffness_n_per_m", f, 0.0, None, lo_open=True),
            c.number(s, "damping_n_s_per_m", f, 0.0, None),
        )
    return out


def _inertia(c: _Ctx, d: dict, f: str, mass: float, length: float) -> float:
    return c.number(
        d, "pitch_inertia_kg_m2", f, 0.0, None, lo_open=True, default=mass * length**2 / 12.0
    )


def _parse_magnet_types(c: _Ctx, d: Any, springs: dict) -> dict:
    if not isinstance(d, dict) or not d:
        raise c.fail("magnet_types", d, "must be a non-empty mapping")
    out = {}
    for name, m in d.items():
        f = f"magnet_types.{name}"
        c.mapping(
            m,
            f,
            ("kind", "length_m", "mass_kg", "half_magnets", "attachments"),
            ("pitch_inertia_kg_m2",),
        )
        if m["kind"] not in MAGNET_KINDS:
            raise c.fail(f"{f}.kind", m["kind"], f"must be one of {MAGNET_KINDS}")
        length = c.number(m, "length_m", f, 0.0, None, lo_open=True)
        mass = c.number(m, "mass_kg", f, 0.0, None, lo_open=True)
        half = length / 2.0
        hms = []
        for j, h in enumerate(c.list_of(m, "half_magnets", f)):
            fh = f"{f}.half_magnets[{j}]"
            c.mapping(h, fh, ("fap_x_m", "gmu_x_m"))
            fap = c.number(h, "fap_x_m", fh, -half, half)
            gmu = c.number(h, "gmu_x_m", fh, -half, half)
            hms.append((fap, gmu))
        faps = [h[0] for h in hms]
        if any(b >= a for a, b in zip(faps, faps[1:])):
            raise c.fail(
                f"{f}.half_magnets", faps, "fap_x_m must decrease strictly (list front to rear)"
            )
        att = []
        for j, a in enumerate(c.list_of(m, "attachments", f)):
            fa = f"{f}.attachments[{j}]"
            c.mapping(a, fa, ("x_m", "spring"))
            att.append(
                (
                    c.number(a, "x_m", fa, -half, half),
                    c.ref(a["spring"], springs, f"{fa}.spring", "spring_types"),
                )
            )
        out[name] = dict(
            kind=m["kind"],
            length_m=length,
            mass_kg=mass,
            inertia=_inertia(c, m, f, mass, length),
            half_magnets=hms,
            attachments=att,
        )
    return out


def _parse_chassis_types(c: _Ctx, d: Any, springs: dict) -> dict:
    if not isinstance(d, dict) or not d:
        raise c.fail("chassis_types", d, "must be a non-empty mapping")
    out = {}
    for name, ch in d.items():
        f = f"chassis_types.{name}"
        c.mapping(ch, f, ("mass_kg", "length_m", "air_springs"), ("pitch_inertia_kg_m2",))
        mass = c.number(ch, "mass_kg", f, 0.0, None, lo_open=True)
        length = c.number(ch, "length_m", f, 0.0, None, lo_open=True)
        air = []
        for j, a in enumerate(c.list_of(ch, "air_springs", f)):
            fa = f"{f}.air_springs[{j}]"
            c.mapping(a, fa, ("x_m", "spring"))
            air.append(
                (
                    c.number(a, "x_m", fa, -length / 2, length / 2),
                    c.ref(a["spring"], springs, f"{fa}.spring", "spring_types"),
                )
            )
        out[name] = dict(
            mass_kg=mass,
            length_m=length,
            inertia=_inertia(c, ch, f, mass, length),
            air_springs=air,
        )
    return out


def _parse_carbody_types(c: _Ctx, d: Any) -> dict:
    if not isinstance(d, dict) or not d:
        raise c.fail("carbody_types", d, "must be a non-empty mapping")
    out = {}
    for name, cb in d.items():
        f = f"carbody_types.{name}"
        c.mapping(cb, f, ("mass_kg",), ("pitch_inertia_kg_m2",))
        out[name] = dict(
            mass_kg=c.number(cb, "mass_kg", f, 0.0, None, lo_open=True),
            inertia=c.number(cb, "pitch_inertia_kg_m2", f, 0.0, None, lo_open=True, default=None),
        )
    return out


def _parse_section_types(c: _Ctx, d: Any, magnets: dict, chassis: dict, carbodies: dict) -> dict:
    if not isinstance(d, dict) or not d:
        raise c.fail("section_types", d, "must be a non-empty mapping")
    out = {}
    for name, s in d.items():
        f = f"section_types.{name}"
        c.mapping(s, f, ("carbody", "length_m", "magnet_row_start_m", "chassis", "magnets"))
        length = c.number(s, "length_m", f, 0.0, None, lo_open=True)
        start = c.number(s, "magnet_row_start_m", f, 0.0, length)
        cb = c.ref(s["carbody"], carbodies, f"{f}.carbody", "carbody_types")
        chs = [
            c.ref(t, chassis, f"{f}.chassis[{i}]", "chassis_types")
            for i, t in enumerate(c.list_of(s, "chassis", f))
        ]
        mags = []
        x = start  # distance of the next magnet's front end behind the section front
        for j, m in enumerate(c.list_of(s, "magnets", f)):
            mag, x = _parse_section_magnet(c, m, f"{f}.magnets[{j}]", magnets, len(chs), x, length)
            mags.append(mag)
        used = {ci for m in mags for ci in m["carried_by"]}
        for i in range(len(chs)):
            if i not in used:
                raise c.fail(
                    f"{f}.chassis[{i}]",
                    chs[i],
                    "carries no magnet attachment point (it would float)",
                )
        out[name] = dict(carbody=cb, length_m=length, chassis=chs, magnets=mags)
    return out


def _parse_section_magnet(
    c: _Ctx, m: Any, fm: str, magnets: dict, n_chassis: int, x: float, length: float
) -> tuple[dict, float]:
    """One magnet of a section's row placed at ``x`` [m] behind the section front (plus its
    ``gap_before_m``); returns it (type, centre [m] behind the section front, carrying chassis)
    and where the next magnet may start [m].  ``length``: the section's length [m].
    """
    c.mapping(m, fm, ("type", "carried_by"), ("gap_before_m",))
    mt = c.ref(m["type"], magnets, f"{fm}.type", "magnet_types")
    x += c.number(m, "gap_before_m", fm, 0.0, length, default=0.0)
    carried = m["carried_by"]
    n_att = len(magnets[mt]["attachments"])
    if not isinstance(carried, list) or len(carried) != n_att:
        raise c.fail(
            f"{fm}.carried_by",
            carried,
            f"must list one chassis index per attachment point ({n_att})",
        )
    for a, ci in enumerate(carried):
        if isinstance(ci, bool) or not isinstance(ci, int) or not 0 <= ci < n_chassis:
            raise c.fail(
                f"{fm}.carried_by[{a}]",
                ci,
                f"must be a chassis index in [0, {n_chassis - 1}]",
            )
    centre = x + magnets[mt]["length_m"] / 2.0
    x += magnets[mt]["length_m"]
    if x > length + _TOL_M:
        raise c.fail(
            f"{fm}",
            mt,
            f"magnet ends {x:.4f} m behind the section front, "
            f"outside the section (length {length} m)",
        )
    return dict(type=mt, centre=centre, carried_by=list(carried)), x


class _Build:
    """The bodies, springs and half magnets of the vehicle as the sections are expanded."""

    def __init__(self, c, springs: dict, magnets: dict, chassis: dict) -> None:
        self.c, self.springs, self.magnets, self.chassis = c, springs, magnets, chassis
        self.bodies: list[BodySpec] = []
        self.spr: list[SpringSpec] = []
        self.hms: list[HalfMagnetSpec] = []

    def carbody(self, si: int, st: dict, cbt: dict, x_front: float) -> int:
        L = st["length_m"]
        inertia = cbt["inertia"] if cbt["inertia"] is not None else cbt["mass_kg"] * L**2 / 12.0
        self.bodies.append(
            BodySpec(
                f"s{si}_cb",
                "carbody",
                si,
                cbt["mass_kg"],
                inertia,
                x_front - L / 2.0,
                L,
                st["carbody"],
            )
        )
        return len(self.bodies) - 1

    def chassis_bodies(self, si: int, st_name: str, st: dict, x_front: float, i_cb: int) -> int:
        """The section's chassis at the centroid of the attachment points they hold, with their
        air springs to the car body; returns the body index of the first chassis.
        """
        L = st["length_m"]
        pts: dict[int, list[float]] = {i: [] for i in range(len(st["chassis"]))}
        for m in st["magnets"]:
            for (ax, _), ci in zip(self.magnets[m["type"]]["attachments"], m["carried_by"]):
                pts[ci].append(x_front - m["centre"] + ax)
        i_ch0 = len(self.bodies)
        for ci, ct_name in enumerate(st["chassis"]):
            ct = self.chassis[ct_name]
            xc = sum(pts[ci]) / len(pts[ci])
            self.bodies.append(
                BodySpec(
                    f"s{si}_c{ci}",
                    "chassis",
                    si,
                    ct["mass_kg"],
                    ct["inertia"],
                    xc,
                    ct["length_m"],
                    ct_name,
                )
            )
            for j, (ax, sp) in enumerate(ct["air_springs"]):
                xa = xc + ax
                if not (x_front - L - _TOL_M <= xa <= x_front + _TOL_M):
                    raise self.c.fail(
                        f"section_types.{st_name}.chassis[{ci}] ({ct_name}).air_springs[{j}].x_m",
                        ax,
                        f"puts the air spring at x = {xa:.4f} m, outside its car body "
                        f"[{x_front - L:.4f}, {x_front:.4f}] m",
                    )
                k, d = self.springs[sp]
                self.spr.append(
                    SpringSpec(
                        f"s{si}_c{ci}_as{j}", "secondary", i_cb, xa, i_ch0 + ci, xa, k, d, sp
                    )
                )
        return i_ch0

    def magnet_bodies(self, si: int, st: dict, x_front: float, i_ch0: int) -> None:
        """The section's magnets on their primary springs, and their half magnets."""
        for mj, m in enumerate(st["magnets"]):
            mt = self.magnets[m["type"]]
            xm = x_front - m["centre"]
            im = len(self.bodies)
            name = f"s{si}_m{mj:02d}"
            self.bodies.append(
                BodySpec(
                    name, "magnet", si, mt["mass_kg"], mt["inertia"], xm, mt["length_m"], m["type"]
                )
            )
            for a, ((ax, sp), ci) in enumerate(zip(mt["attachments"], m["carried_by"])):
                k, d = self.springs[sp]
                self.spr.append(
                    SpringSpec(
                        f"{name}_p{a}", "primary", i_ch0 + ci, xm + ax, im, xm + ax, k, d, sp
                    )
                )
            for h, (fx, gx) in enumerate(mt["half_magnets"]):
                self.hms.append(
                    HalfMagnetSpec(f"{name}_h{h}", im, si, mt["kind"], xm + fx, xm + gx)
                )

    def ordered_half_magnets(self) -> list[HalfMagnetSpec]:
        # front-to-rear order of the half magnets is the project-wide index convention
        hms = sorted(self.hms, key=lambda h: -h.fap_x_m)
        faps = [h.fap_x_m for h in hms]
        for a, b in zip(faps, faps[1:]):
            if abs(a - b) < _TOL_M:
                raise self.c.fail(
                    "section_types", "...", f"two FAPs at the same x = {a:.4f} m (magnets overlap)"
                )
        return hms


def _expand(
    c, top, g, length, empty_mass, payload, springs, magnets, chassis, carbodies, sec_types, secs
):
    """The vehicle's bodies, springs and half magnets, section by section from the front."""
    b = _Build(c, springs, magnets, chassis)
    fronts = []
    x_front = 0.0
    for si, st_name in enumerate(secs):
        st = sec_types[st_name]
        fronts.append(x_front)
        i_cb = b.carbody(si, st, carbodies[st["carbody"]], x_front)
        i_ch0 = b.chassis_bodies(si, st_name, st, x_front, i_cb)
        b.magnet_bodies(si, st, x_front, i_ch0)
        x_front -= st["length_m"]
    return VehicleTopology(
        name=str(top["name"]),
        source=c.source,
        gravity_m_s2=g,
        length_m=length,
        empty_mass_kg=empty_mass,
        default_payload_factor=payload,
        section_names=tuple(secs),
        section_length_m=tuple(sec_types[s]["length_m"] for s in secs),
        section_front_x_m=tuple(fronts),
        bodies=tuple(b.bodies),
        springs=tuple(b.spr),
        half_magnets=tuple(b.ordered_half_magnets()),
    )
