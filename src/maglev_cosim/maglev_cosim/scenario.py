"""Scenario of a run: what is simulated, for how long, and how it is executed.

A scenario is a pure configuration: a run is a function of it (plus the node
parameter files it names).  It is read from a YAML file (``--config``) and/or
CLI options, validated before anything starts; an invalid field raises
``ValueError`` naming the file, the field, the value and the allowed range.
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from maglev_guideway.irregularity import Irregularity, load_profile
from maglev_params.checks import check_number
from maglev_vehicle.magnet_fine import MAGNET_MODELS

#: the packaged scenario files of the paper's cases (``paper_v<speed>.yaml``)
SCENARIO_DIR = Path(__file__).resolve().parent / "config" / "scenarios"
GUIDEWAY_KINDS = ("elastic", "rigid")
MODES = ("single", "processes")


APPROACHES = ("rigid", "elastic")
#: the fields naming the nodes' ROS 2 parameter files (each a tuple of file names)
PARAMS_FIELDS = ("guideway_params", "vehicle_params", "controller_params")
#: numeric fields: (low, high, low bound open, integer, may be null)
_NUMBER_FIELDS: dict[str, tuple[float, float, bool, bool, bool]] = {
    "speed_kmh": (0.0, 1000.0, True, False, False),
    "duration_s": (0.0, 3600.0, True, False, False),
    "E_factor": (0.0, 10.0, True, False, False),
    "step_s": (0.0, 0.01, True, False, True),
    "payload_factor": (0.0, 1.0, False, False, True),
    "n_modes": (1, 24, False, True, True),
    "damping_ratio": (0.0, 0.5, False, False, True),
    "extra_beams_behind": (0, 50, False, True, False),
    "initial_gap_offset_m": (-0.006, 0.008, False, False, False),
    "x_front_start_m": (-1e6, 1e6, False, False, False),
    "gap_safe_min_m": (0.0, 0.01, False, False, False),
    "gap_safe_max_m": (0.01, 0.05, True, False, False),
    "vehicle_substeps": (1, 100, False, True, True),
    "gap_contact_m": (0.0, 0.01, False, False, False),
    "actuator_limit_hold_s": (0.0, 60.0, True, False, True),
    # a multiple of the controller's steps per sample (checked at bring-up:
    # maglev_control.subsystem.delay_samples); at most 1000 steps (1 s at 1 ms)
    "control_delay_steps": (0, 1000, False, True, False),
    # the GMU as a sensor (maglev_vehicle.sensors.GmuSensor; all 0: ideal)
    "gap_sensor_noise_m": (0.0, 0.005, False, False, False),
    "gap_sensor_quantum_m": (0.0, 0.001, False, False, False),
    "acc_sensor_noise_m_s2": (0.0, 100.0, False, False, False),
    "acc_sensor_quantum_m_s2": (0.0, 10.0, False, False, False),
    "sensor_seed": (0, 2**32 - 1, False, True, False),
}


def _check_section_load(src: str, i: int, ld: "SectionLoadStep") -> None:
    for fname, kind in (("section", int), ("fraction", float), ("t_s", float)):
        val = getattr(ld, fname)
        if (
            isinstance(val, bool)
            or not isinstance(val, (int, float))
            or (kind is int and not isinstance(val, int))
        ):
            raise ValueError(
                f"{src}: field 'section_loads[{i}].{fname}' = {val!r} must be "
                f"{'an integer' if kind is int else 'a number'}"
            )
    if ld.section < 0:
        raise ValueError(
            f"{src}: field 'section_loads[{i}].section' = {ld.section!r} is out of range "
            f"[0, number of sections - 1]"
        )
    if not (math.isfinite(ld.fraction) and -1.0 < ld.fraction <= 1.0):
        raise ValueError(
            f"{src}: section_loads[{i}].fraction = {ld.fraction} is out of range (-1, 1]"
        )
    if not (math.isfinite(ld.t_s) and ld.t_s >= 0):
        raise ValueError(f"{src}: section_loads[{i}].t_s = {ld.t_s} must be >= 0")


#: the top-level keys of a scenario file that holds a ``scenario:`` mapping
FILE_SECTIONS = ("scenario", "sweep")


def scenario_fields(raw: Any, source: str | Path) -> dict[str, Any]:
    """The scenario fields of a parsed scenario file: its ``scenario:`` mapping, or the whole
    file when it has none.  Beside ``scenario:`` only ``sweep:`` may stand at the top level: a
    field written there (not indented under ``scenario:``) would otherwise be ignored.
    """
    if raw is None:
        return {}
    if not isinstance(raw, dict):
        raise ValueError(f"{source}: top level must be a mapping of scenario fields")
    if "scenario" not in raw:
        return dict(raw)
    stray = sorted(set(raw) - set(FILE_SECTIONS))
    if stray:
        raise ValueError(
            f"{source}: top-level key(s) {stray} beside 'scenario:' (allowed there: "
            f"{', '.join(FILE_SECTIONS)}); indent scenario fields under 'scenario:'"
        )
    fields = raw["scenario"] or {}
    if not isinstance(fields, dict):
        raise ValueError(f"{source}: 'scenario:' must be a mapping of scenario fields")
    return dict(fields)


def irregularity_of(source: str, value: Any) -> Irregularity | None:
    """The scenario's ``irregularity``: none, a mapping of its fields, or a profile file or
    packaged profile name (read now, so a run's record holds the fields themselves).
    """
    if value is None or isinstance(value, Irregularity):
        return value
    if isinstance(value, str) and value.strip().lower() in ("", "none", "off"):
        return None
    if isinstance(value, (str, Path)):
        return load_profile(value)
    return Irregularity.from_mapping(value, source=f"{source}: field 'irregularity'")


def _as_file_tuple(value: Any) -> Any:
    """A params field's value as a tuple of file names: ``None`` and ``[]`` are none, a string
    is one file, a list several; anything else is left for the validation to refuse.
    """
    if value is None:
        return ()
    if isinstance(value, str):
        return (value,)
    return tuple(value) if isinstance(value, (list, tuple)) else value


def _section_loads(source: str, loads: Any) -> tuple["SectionLoadStep", ...]:
    """The scenario's ``section_loads`` (a list of ``{section, fraction[, t_s]}``) parsed."""
    loads = loads or ()
    if not isinstance(loads, (list, tuple)):
        raise ValueError(f"{source}: section_loads must be a list of {{section, fraction, t_s}}")
    parsed = []
    for i, item in enumerate(loads):
        if isinstance(item, SectionLoadStep):
            parsed.append(item)
            continue
        if (
            not isinstance(item, dict)
            or set(item) - {"section", "fraction", "t_s"}
            or not ({"section", "fraction"} <= set(item))
        ):
            raise ValueError(
                f"{source}: section_loads[{i}] must have keys section, fraction[, t_s]; "
                f"got {item!r}"
            )
        parsed.append(SectionLoadStep(item["section"], item["fraction"], item.get("t_s", 0.0)))
    return tuple(parsed)


@dataclass(frozen=True)
class SectionLoadStep:
    """Extra constant load on one vehicle section, applied as a step (offset-free test).

    ``fraction`` is relative to the section's weight; the extra force acts on the
    section's car body (downward).
    """

    section: int
    fraction: float
    t_s: float


@dataclass(frozen=True)
class Scenario:
    speed_kmh: float = 600.0
    duration_s: float = 3.0
    E_factor: float = 1.0
    guideway: str = "elastic"
    # : controller groups: per-section, per-magnet, all, a group size, or explicit half-magnet
    # index lists
    groups: str | int | tuple = "per-section"
    mode: str = "processes"
    #: macro (co-simulation) step = controller sample time; None: the controller's Ts
    step_s: float | None = None
    #: computation delay of the magnet control units [co-simulation steps]: the voltage computed
    #: from the samples at t_k acts from t_{k+d}; a multiple of the steps per controller sample
    #: (default 1: a digital controller acts at the earliest one sample later; 0: no delay)
    control_delay_steps: int = 1
    #: the MPC is designed for that delay (True) or is the delay-free design (False: comparison)
    control_delay_aware: bool = True
    #: the gap measurement units as sensors: white noise (standard deviation) and resolution of
    #: the gap [m] and acceleration [m/s²] the controllers read, seeded (0: ideal sensors)
    gap_sensor_noise_m: float = 0.0
    gap_sensor_quantum_m: float = 0.0
    acc_sensor_noise_m_s2: float = 0.0
    acc_sensor_quantum_m_s2: float = 0.0
    sensor_seed: int = 0
    vehicle_file: str | None = None
    payload_factor: float | None = None
    n_modes: int | None = None
    damping_ratio: float | None = None
    extra_beams_behind: int = 0
    #: every magnet starts this far from the nominal gap (positive: larger gap)
    initial_gap_offset_m: float = 0.0
    #: front of the train at t = 0 (0: the foremost force enters beam 0)
    x_front_start_m: float = 0.0
    #: track behind x = 0: "rigid" (an at-grade approach: the train starts levitated on it and
    #: enters undeflected beams, as in the paper's Fig. 7) or "elastic" (the train starts on
    #: undeflected elastic beams, which then sag under it: a drop-load transient)
    approach: str = "rigid"
    section_loads: tuple[SectionLoadStep, ...] = ()
    #: the rail's built geometry (unevenness, settlements, offsets, camber, thermal bow;
    #: maglev_guideway.irregularity): a mapping of its fields, a profile file or packaged
    #: profile name (read when the scenario is), or none (the paper's plane beams)
    irregularity: Irregularity | None = None
    #: the magnet model: "coarse" (one force and one ODE per half magnet, the paper's runs) or
    #: "fine" (a force at every pole from a pole-resolved reluctance network; docs/magnet.md)
    magnet_model: str = "coarse"
    #: safe gap window; leaving it marks the run unstable
    gap_safe_min_m: float = 0.003
    gap_safe_max_m: float = 0.020
    # : mechanical limit: a gap at or below this is contact (reported as "contact at half magnet
    # ...");
    #: contact always stops the run, also with ``stop_on_unsafe: false``
    gap_contact_m: float = 0.0
    #: a half magnet whose current (chopper limit) or voltage (u_max) stays at its limit for longer
    #: than this [s] stops the run as unstable (bus modes); None: not checked
    actuator_limit_hold_s: float | None = None
    #: stop the run at the first unsafe step (else run to the end and report)
    stop_on_unsafe: bool = True
    #: vehicle integrator sub-steps per macro step
    vehicle_substeps: int | None = None
    #: ROS 2 parameter files of the nodes, applied in order after the packages' defaults (a
    #: file may name any subset; a later value wins); a file name or a list of them
    guideway_params: tuple[str, ...] = ()
    vehicle_params: tuple[str, ...] = ()
    controller_params: tuple[str, ...] = ()
    source: str = "<defaults>"

    # ------------------------------------------------------------------ build
    @classmethod
    def from_sources(cls, config: str | Path | None = None, **overrides: Any) -> "Scenario":
        data: dict[str, Any] = {}
        source = "<defaults>"
        if config is not None:
            source = str(config)
            try:
                raw = yaml.safe_load(Path(config).read_text())
            except FileNotFoundError:
                raise ValueError(f"{config}: scenario file not found") from None
            except yaml.YAMLError as exc:
                raise ValueError(
                    f"{config}: not valid YAML ({' '.join(str(exc).split())})"
                ) from None
            data.update(scenario_fields(raw, config))
        given = {k: v for k, v in overrides.items() if v is not None}
        if config is not None and given:
            cls.from_dict(data, source=source)  # the file alone: its errors name the file
            # the options on top: their errors name the option's field
            cls.from_dict({**data, **given}, source="command line")
        data.update(given)
        return cls.from_dict(
            data, source=source if config is not None or not given else "command line"
        )

    @classmethod
    def from_dict(cls, data: dict[str, Any], source: str = "<dict>") -> "Scenario":
        names = {f.name for f in dataclasses.fields(cls)} - {"source"}
        unknown = sorted(set(data) - names)
        if unknown:
            raise ValueError(
                f"{source}: unknown scenario field(s) {unknown}; allowed: {sorted(names)}"
            )
        kwargs = dict(data)
        if "section_loads" in kwargs:
            kwargs["section_loads"] = _section_loads(source, kwargs["section_loads"])
        if "irregularity" in kwargs:
            kwargs["irregularity"] = irregularity_of(source, kwargs["irregularity"])
        if isinstance(kwargs.get("groups"), list):
            # explicit groups: a list of half-magnet index lists (coverage is checked against the
            # vehicle)
            g = kwargs["groups"]
            if not all(isinstance(x, (list, tuple)) for x in g):
                raise ValueError(
                    f"{source}: field 'groups' = {g!r}; allowed: per-section, per-magnet, all, "
                    "a group "
                    f"size, or a list of half-magnet index lists"
                )
            kwargs["groups"] = tuple(tuple(x) for x in g)
        for name in PARAMS_FIELDS:
            if name in kwargs:
                kwargs[name] = _as_file_tuple(kwargs[name])
        sc = cls(**kwargs, source=source)
        sc.validate()
        return sc

    @staticmethod
    def field_names() -> list[str]:
        """Names of the fields a scenario file may set."""
        return sorted(f.name for f in dataclasses.fields(Scenario) if f.name != "source")

    # --------------------------------------------------------------- validate
    def validate(self) -> None:
        """ValueError naming the source, the field, the value and the allowed range of the first
        field out of range (the cross-field rules and the file names included).
        """
        for name, rng in _NUMBER_FIELDS.items():
            check_number(self.source, name, getattr(self, name), *rng)
        self._validate_relations()
        self._validate_names()
        self._validate_groups()
        for i, ld in enumerate(self.section_loads):
            _check_section_load(self.source, i, ld)
        if self.irregularity is not None:
            if not isinstance(self.irregularity, Irregularity):
                raise ValueError(
                    f"{self.source}: field 'irregularity' = {self.irregularity!r} must be none, "
                    "a mapping of irregularity fields or a profile file"
                )
            self.irregularity.validate(f"{self.source}: field 'irregularity'")

    def _validate_relations(self) -> None:
        src = self.source
        if not self.gap_safe_min_m < self.gap_safe_max_m:
            raise ValueError(
                f"{src}: field 'gap_safe_min_m' = {self.gap_safe_min_m!r} must be below "
                f"'gap_safe_max_m' = {self.gap_safe_max_m!r}"
            )
        if not self.gap_contact_m <= self.gap_safe_min_m:
            raise ValueError(
                f"{src}: field 'gap_contact_m' = {self.gap_contact_m!r} is out of range "
                f"[0, gap_safe_min_m = {self.gap_safe_min_m!r}] (contact lies below the safe "
                "window)"
            )
        for name in ("stop_on_unsafe", "control_delay_aware"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(
                    f"{src}: field '{name}' = {getattr(self, name)!r} must be true or false"
                )

    def _validate_names(self) -> None:
        src = self.source
        v = self.vehicle_file
        if v is not None and (not isinstance(v, str) or not v.strip()):
            raise ValueError(
                f"{src}: field 'vehicle_file' = {v!r} must be a file name (string) or null"
            )
        for name in PARAMS_FIELDS:
            files = getattr(self, name)
            if not isinstance(files, tuple):
                raise ValueError(
                    f"{src}: field '{name}' = {files!r} must be a file name or a list of them"
                )
            for i, v in enumerate(files):
                if not isinstance(v, str) or not v.strip():
                    raise ValueError(
                        f"{src}: field '{name}'[{i}] = {v!r} must be a file name (string)"
                    )
        for name, allowed in (
            ("guideway", GUIDEWAY_KINDS),
            ("approach", APPROACHES),
            ("magnet_model", MAGNET_MODELS),
            ("mode", MODES),
        ):
            if getattr(self, name) not in allowed:
                raise ValueError(
                    f"{src}: field '{name}' = {getattr(self, name)!r}; allowed: {list(allowed)}"
                )

    def _validate_groups(self) -> None:
        src = self.source
        if isinstance(self.groups, tuple):
            for j, grp in enumerate(self.groups):
                if not grp or not all(isinstance(i, int) and not isinstance(i, bool) for i in grp):
                    raise ValueError(
                        f"{src}: field 'groups'[{j}] = {list(grp)!r} must be a non-empty list of "
                        f"half-magnet indices (integers)"
                    )
        elif not isinstance(self.groups, (str, int)) or isinstance(self.groups, bool):
            raise ValueError(
                f"{src}: field 'groups' = {self.groups!r}; allowed: per-section, per-magnet, all, "
                f"or a group size"
            )

    def with_params_files(self, node_name: str, files: list[str]) -> "Scenario":
        """The scenario with the ``--params-file`` files of node ``node_name`` added, as ROS 2
        applies several ``--params-file``.

        Each file is a ROS 2 parameter file for the nodes of a run: sections ``guideway_node``,
        ``vehicle_node``, ``controller_node`` (read by every controller group) or ``/**``
        (``/<node>`` and ``/**/<node>`` too); another section is refused. A node builds the
        run's models, its own core and the others it needs (the vehicle node decodes the rail
        with the guideway's model): each core reads its own sections, so the files with one for
        a core (or ``/**``) are added after the scenario's files for that core, in order (a
        later value wins; each file may name any subset). The same file(s) given to every node
        keep the nodes' models alike.
        """
        fields = {
            "guideway_node": "guideway_params",
            "vehicle_node": "vehicle_params",
            "controller_node": "controller_params",
        }
        added: dict[str, list[str]] = {name: [] for name in fields}
        for f in map(str, files):
            for core in self._params_file_nodes(f, node_name, list(fields)):
                if f not in added[core]:
                    added[core].append(f)
        changes = {
            fields[core]: (*getattr(self, fields[core]), *fs) for core, fs in added.items() if fs
        }
        return self.replace(**changes) if changes else self

    @staticmethod
    def _params_file_nodes(f: str, node_name: str, nodes: list[str]) -> list[str]:
        """The nodes among ``nodes`` with a section in the ROS 2 parameter file ``f`` (all of
        them for ``/**``); ValueError naming the file for a missing or unreadable file, a
        non-mapping or a section that is no node of a run.
        """
        if not Path(f).is_file():
            raise ValueError(f"--params-file {f}: file not found")
        try:
            doc = yaml.safe_load(Path(f).read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
            msg = " ".join(str(exc).split())
            raise ValueError(f"--params-file {f}: not a readable YAML file ({msg})") from None
        if not isinstance(doc, dict):
            raise ValueError(f"--params-file {f}: not a ROS 2 parameter file (top level: nodes)")
        found: list[str] = []
        for key in map(str, doc):
            name = key.removeprefix("/**/").removeprefix("/")
            if key != "/**" and name not in nodes:
                raise ValueError(
                    f"--params-file {f} of {node_name}: section {key!r} is not a node of a run; "
                    f"allowed: {[*nodes, '/**']}"
                )
            found += nodes if key == "/**" else [name]
        return found

    # ------------------------------------------------------------------ misc
    @property
    def speed_m_s(self) -> float:
        return self.speed_kmh / 3.6

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["section_loads"] = [dataclasses.asdict(s) for s in self.section_loads]
        for name in PARAMS_FIELDS:
            d[name] = list(getattr(self, name))
        if isinstance(self.groups, tuple):
            d["groups"] = [list(g) for g in self.groups]
        return d

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), sort_keys=True)

    def record(self) -> dict[str, Any]:
        """The fields a run stores (a bag's metadata, the nodes' ``scenario.yaml``): those of
        :meth:`to_dict` without ``source``, which says where this copy was read from.
        """
        d = self.to_dict()
        d.pop("source", None)
        return d

    @classmethod
    def from_record(cls, fields: dict[str, Any], source: str) -> "Scenario":
        """The scenario of a recorded run from its stored fields (a bag's metadata or a
        ``summary.json``'s ``scenario``, which also holds the ``source`` it was read from).
        """
        d = dict(fields)
        d.pop("source", None)
        return cls.from_dict(d, source=source)

    def with_irregularity_seed(self, seed: int | None) -> "Scenario":
        """The scenario with its irregularity's seed replaced (None: unchanged); ValueError when
        it has no irregularity or the seed is out of range.
        """
        if seed is None:
            return self
        if self.irregularity is None:
            raise ValueError(
                "--irregularity-seed: the scenario has no irregularity (give --irregularity "
                "FILE|NAME or the scenario field 'irregularity')"
            )
        return self.replace(irregularity=dataclasses.replace(self.irregularity, seed=seed))

    def replace(self, **changes: Any) -> "Scenario":
        for name in PARAMS_FIELDS:
            if name in changes:
                changes[name] = _as_file_tuple(changes[name])
        sc = dataclasses.replace(self, **changes)
        sc.validate()
        return sc
