"""Parameters of the coarse physical magnet model (one ODE per half magnet).

The values live in ``config/magnet.yaml`` (ROS 2 parameter file of ``vehicle_node``, all keys
under ``magnet.``); this module turns them into validated, frozen dataclasses.  A parameter file
may set any of them (``magnet: {standard: {u_max_v: 800.0}}`` or ``magnet.standard.u_max_v``):
the others keep the packaged values (:func:`maglev_vehicle.mechanics.read_node_params`).

Meaning of the lumped quantities (see ``magnet.py`` for the network):

* One *lumped half magnet* of the 2D model stands for the left and the right physical half magnet
  (both vehicle sides), whose coils are taken **in series**: the lumped coil current is the
  physical
  coil current, flux linkage, resistance and voltage bound are twice the physical ones.
* A half magnet with ``poles`` poles of area ``pole_area_m2`` (lumped left+right) is mapped onto
the
  equivalent two-gap circuit: each of the two gap faces in series has ``poles/2`` poles, i.e. the
  area ``A = poles/2 · pole_area_m2``, and the circuit is driven by ``N = 2 · turns_per_pole``
  turns
  (a chain of poles with ``n_p`` turns each has the MMF ``2 n_p i`` per pole pair).  Then the ideal
  laws are ``F = μ0 N² A i² / (4 s²)`` and ``L = μ0 N² A / (2 s)``.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any, Mapping, Sequence

from maglev_params.ros_params import NodeParams, ParamError
from maglev_vehicle.mechanics import (
    MAGNET_GROUP,
    MAGNET_PARAMS_FILE,
    NODE_NAME,
    read_node_params,
)

KINDS = ("standard", "bow")
#: a cross-checked value's error is blamed on whichever of these a file set
_RELATED = {"magnet.gap_clip_max_m": ("magnet.gap_clip_min_m",)}


def default_config_path() -> Path:
    """Path of the packaged default ``config/magnet.yaml``."""
    return MAGNET_PARAMS_FILE


def _check_range(
    name: str, value: Any, lo: float, hi: float, *, lo_open: bool = False, integer: bool = False
) -> None:
    """Raise ``ParamError`` naming field, value and allowed range unless ``lo (<)<= value <=
    hi``.
    """
    ok_type = isinstance(value, (int, float)) and not isinstance(value, bool)
    if integer:
        ok_type = isinstance(value, int) and not isinstance(value, bool)
    bracket = "(" if lo_open else "["
    rng = f"{bracket}{lo}, {hi}]"
    if not ok_type or not math.isfinite(float(value)):
        kind = "an integer" if integer else "a finite number"
        raise ParamError(f"magnet.{name}", value, f"must be {kind}; allowed {rng}")
    v = float(value)
    if (v <= lo if lo_open else v < lo) or v > hi:
        raise ParamError(f"magnet.{name}", value, f"is out of range; allowed {rng}")


def param_names() -> list[str]:
    """The magnet model's vehicle_node parameter names, ``magnet.<flag or value>`` and
    ``magnet.<kind>.<field>``.
    """
    top = [f.name for f in fields(MagnetParams) if f.name not in KINDS]
    per_kind = [f.name for f in fields(MagnetKindParams)]
    return [MAGNET_GROUP + n for n in top] + [
        f"{MAGNET_GROUP}{k}.{n}" for k in KINDS for n in per_kind
    ]


@dataclass(frozen=True)
class MagnetKindParams:
    """Geometry and circuit data of one half-magnet kind (lumped left+right, coils in series).

    Attributes
    ----------
    poles : int
        Poles per half magnet (even, >= 2); the equivalent circuit has ``poles/2`` per gap face.
    pole_area_m2 : float
        Effective pole-face area per (lumped) pole [m^2].
    turns_per_pole : int
        Turns of each pole coil; equivalent-circuit turns ``N = 2 turns_per_pole``.
    resistance_ohm : float
        Coil resistance of the lumped half magnet [Ohm].
    u_max_v : float
        Chopper voltage bound of the lumped half magnet [V], ``|u| <= u_max_v``.
    iron_path_length_m : float
        Mean iron path length of one pole-pair circuit (cores, yoke, stator) [m].
    iron_area_ratio : float
        Iron (core) cross-section over gap-face area, ``A_fe / A`` [-].
    fringe_edge_length_m : float
        Pole-face edge length per pole that fringes to the stator [m].
    fringe_reach_m : float
        Height of the pole flank from which fringing flux leaves [m].
    leakage_length_m : float
        Leakage permeance per pole divided by mu0, ``P_sigma = mu0 * poles/2 * leakage_length_m``
        [m].
    eddy_time_constant_s : float
        Eddy-current time constant ``tau_e = G_e / R_m`` at the reference gap with ideal gap
        reluctance ``R_m = 2 s_ref / (mu0 A)`` [s]; defines the eddy conductance ``G_e`` [S].
    pole_pitch_m : float
        Distance of neighbouring poles along the magnet [m]; only the fine, pole-resolved model
        (:mod:`maglev_vehicle.magnet_fine`) places forces at the poles, centred on the FAP.
    """

    poles: int
    pole_area_m2: float
    turns_per_pole: int
    resistance_ohm: float
    u_max_v: float
    iron_path_length_m: float
    iron_area_ratio: float
    fringe_edge_length_m: float
    fringe_reach_m: float
    leakage_length_m: float
    eddy_time_constant_s: float
    pole_pitch_m: float

    def validate(self, prefix: str) -> None:
        """Raise ``ValueError`` for an invalid field; ``prefix`` is e.g. ``'standard'``."""
        _check_range(f"{prefix}.poles", self.poles, 2, 64, integer=True)
        if self.poles % 2:
            raise ParamError(
                f"magnet.{prefix}.poles",
                self.poles,
                "must be even (N and S poles); allowed [2, 64]",
            )
        _check_range(f"{prefix}.pole_area_m2", self.pole_area_m2, 0.0, 1.0, lo_open=True)
        _check_range(f"{prefix}.turns_per_pole", self.turns_per_pole, 1, 100000, integer=True)
        _check_range(f"{prefix}.resistance_ohm", self.resistance_ohm, 0.0, 100.0, lo_open=True)
        _check_range(f"{prefix}.u_max_v", self.u_max_v, 0.0, 10000.0, lo_open=True)
        _check_range(f"{prefix}.iron_path_length_m", self.iron_path_length_m, 0.0, 10.0)
        _check_range(f"{prefix}.iron_area_ratio", self.iron_area_ratio, 0.0, 10.0, lo_open=True)
        _check_range(f"{prefix}.fringe_edge_length_m", self.fringe_edge_length_m, 0.0, 10.0)
        _check_range(f"{prefix}.fringe_reach_m", self.fringe_reach_m, 0.0, 1.0, lo_open=True)
        _check_range(f"{prefix}.leakage_length_m", self.leakage_length_m, 0.0, 10.0)
        _check_range(f"{prefix}.eddy_time_constant_s", self.eddy_time_constant_s, 0.0, 1.0)
        _check_range(f"{prefix}.pole_pitch_m", self.pole_pitch_m, 0.0, 2.0, lo_open=True)

    @property
    def turns(self) -> int:
        """Equivalent-circuit turns ``N = 2 turns_per_pole`` [-]."""
        return 2 * self.turns_per_pole

    @property
    def gap_area_m2(self) -> float:
        """Area ``A`` of one of the two gap faces in series, ``poles/2 * pole_area_m2`` [m^2]."""
        return 0.5 * self.poles * self.pole_area_m2


@dataclass(frozen=True)
class MagnetParams:
    """All magnet parameters: one :class:`MagnetKindParams` per kind plus shared data and flags.

    Attributes
    ----------
    standard, bow : MagnetKindParams
        Per-kind data.
    saturation, fringing, leakage, eddy_currents : bool
        Switch the effects.  ``saturation = False`` means ideal iron (no iron reluctance at all).
    mu_i, b_mu_max_t, c_a, c_b, n_exp : float
        Modelica FluxTubes B-H approximation
        ``mu_r = 1 + (mu_i - 1 + c_a B_N) / (1 + c_b B_N + B_N^n_exp)``, ``B_N = |B| /
        b_mu_max_t``.
    eddy_reference_gap_m : float
        Gap at which ``eddy_time_constant_s`` is defined [m].
    gap_clip_min_m, gap_clip_max_m : float
        The model clips the gap to this window (finite force at contact, no division by 0) [m].
    """

    standard: MagnetKindParams
    bow: MagnetKindParams
    saturation: bool = True
    fringing: bool = True
    leakage: bool = True
    eddy_currents: bool = True
    mu_i: float = 500.0
    b_mu_max_t: float = 0.7
    c_a: float = 24000.0
    c_b: float = 9.38
    n_exp: float = 9.6
    eddy_reference_gap_m: float = 0.010
    gap_clip_min_m: float = 0.001
    gap_clip_max_m: float = 0.040

    def __post_init__(self) -> None:
        for kind in KINDS:
            kp = getattr(self, kind)
            if not isinstance(kp, MagnetKindParams):
                raise ParamError(f"magnet.{kind}", kp, "must be a mapping of kind parameters")
            kp.validate(kind)
        for flag in ("saturation", "fringing", "leakage", "eddy_currents"):
            if not isinstance(getattr(self, flag), bool):
                raise ParamError(
                    f"magnet.{flag}", getattr(self, flag), "must be a boolean; allowed true, false"
                )
        _check_range("mu_i", self.mu_i, 1.0, 1e6, lo_open=True)
        _check_range("b_mu_max_t", self.b_mu_max_t, 0.0, 10.0, lo_open=True)
        _check_range("c_a", self.c_a, 0.0, 1e8)
        _check_range("c_b", self.c_b, 0.0, 1e4)
        _check_range("n_exp", self.n_exp, 1.0, 50.0, lo_open=True)
        _check_range("eddy_reference_gap_m", self.eddy_reference_gap_m, 0.0, 0.1, lo_open=True)
        _check_range("gap_clip_min_m", self.gap_clip_min_m, 0.0, 0.05, lo_open=True)
        _check_range("gap_clip_max_m", self.gap_clip_max_m, self.gap_clip_min_m, 0.2, lo_open=True)

    def kind(self, name: str) -> MagnetKindParams:
        """The parameters of kind ``name`` (``'standard'`` or ``'bow'``)."""
        if name not in KINDS:
            raise ValueError(f"magnet kind = {name!r}: allowed {list(KINDS)}")
        return getattr(self, name)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], **overrides: Any) -> "MagnetParams":
        """Build from the ``magnet`` mapping of the YAML file.

        ``overrides`` replace top-level fields (e.g. ``saturation=False``); ``standard=`` /
        ``bow=``
        may be a partial mapping (merged into the file's values) or a :class:`MagnetKindParams`.
        """
        data = dict(data)
        kind_names = {f.name for f in fields(MagnetKindParams)}
        top_names = {f.name for f in fields(cls)}
        for key in list(data) + list(overrides):
            if key not in top_names:
                raise ValueError(f"magnet.{key}: unknown parameter, allowed {sorted(top_names)}")
        kinds: dict[str, MagnetKindParams] = {}
        for kind in KINDS:
            raw = data.pop(kind, None)
            if raw is None:
                raise ValueError(f"magnet.{kind}: missing kind parameters")
            raw = dict(raw)
            ov = overrides.pop(kind, None)
            if isinstance(ov, MagnetKindParams):
                kinds[kind] = ov
                continue
            if ov is not None:
                raw.update(ov)
            for key in raw:
                if key not in kind_names:
                    raise ValueError(
                        f"magnet.{kind}.{key}: unknown parameter, allowed {sorted(kind_names)}"
                    )
            missing = kind_names - set(raw)
            if missing:
                raise ValueError(f"magnet.{kind}: missing parameters {sorted(missing)}")
            kinds[kind] = MagnetKindParams(**raw)
        data.update(overrides)
        return cls(**kinds, **data)

    @classmethod
    def from_yaml(
        cls, path: str | Path | Sequence[str | Path] | None = None, **overrides: Any
    ) -> "MagnetParams":
        """``vehicle_node``'s ``magnet.*`` parameters: the packaged file, then ``path`` (one file
        or several in order, each naming any subset), then ``overrides`` (top-level fields;
        ``standard=`` / ``bow=`` a partial mapping or a :class:`MagnetKindParams`).

        Raises
        ------
        ValueError
            ``<file>: vehicle_node.magnet.<name> = <value> ...; allowed <range>`` naming the
            file (or override) that set the value, or the file and why it cannot be used.
        """
        flat: dict[str, Any] = {}
        for key, value in overrides.items():
            if isinstance(value, MagnetKindParams):
                value = dataclasses.asdict(value)
            if key in KINDS and isinstance(value, Mapping):
                flat.update({f"{MAGNET_GROUP}{key}.{k}": v for k, v in value.items()})
            else:
                flat[f"{MAGNET_GROUP}{key}"] = value
        return cls.from_node_params(read_node_params(path, flat))

    @classmethod
    def from_node_params(cls, params: NodeParams) -> "MagnetParams":
        """The magnet parameters among vehicle_node's effective parameters
        (:func:`maglev_vehicle.mechanics.read_node_params`); errors name the file that set the
        value.
        """
        allowed = [n[len(MAGNET_GROUP) :] for n in param_names()]
        data: dict[str, Any] = {k: {} for k in KINDS}
        for name, value in params.values.items():
            if not name.startswith(MAGNET_GROUP):
                continue
            sub = name[len(MAGNET_GROUP) :]
            if sub not in allowed:
                reason = (
                    "must be a mapping of kind parameters"
                    if sub in KINDS
                    else "unknown magnet parameter"
                )
                raise ValueError(
                    f"{params.label(name)}: {NODE_NAME}.{name} = {value!r}: {reason}; allowed: "
                    f"{[MAGNET_GROUP + a for a in allowed]}"
                )
            kind, _, key = sub.rpartition(".")
            if kind:
                data[kind][key] = value
            else:
                data[key] = value
        try:
            kinds = {k: MagnetKindParams(**data.pop(k)) for k in KINDS}
            return cls(**kinds, **data)
        except ParamError as exc:
            raise params.error(exc, _RELATED.get(exc.name, ())) from None

    def replace(self, **changes: Any) -> "MagnetParams":
        """A copy with top-level fields replaced (validated again)."""
        return dataclasses.replace(self, **changes)
