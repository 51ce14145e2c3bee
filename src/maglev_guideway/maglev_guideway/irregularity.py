"""Guideway geometry: the rail's built shape, added to its elastic deflection.

A real guideway is not the paper's perfectly plane beam (the paper's assumption, section II). This
module describes how the rail deviates from the plane when unloaded, as a static vertical
position ``g(x)`` [m, positive down like the deflection w], the sum of

- **random unevenness** with a one-sided power spectral density (PSD) of the form of the German
  high-speed track spectra [S] (ORE B176, used in SIMPACK and most railway/maglev dynamics
  studies)::

      S(Ω) = A Ω_c² / ((Ω² + Ω_r²) (Ω² + Ω_c²))      [m² / (rad/m)],  Ω = 2π / λ

  over a wavelength band [λ_min, λ_max], as a sum of harmonics (the spectral representation
  method) whose frequencies are jittered within log-spaced bins and whose phases are random from
  ``seed``: a continuous rail, Gaussian, with exactly the band's variance;
- **pillar settlement**: pillar p (at x = p L) sits d_p lower; beam b follows the line between
  its two supports (a kink over each pillar, no step);
- **beam offsets**: beam b sits o_b lower as a whole (a step at every joint);
- **pre-camber error**: a residual parabolic camber c_b (mid-span, positive up),
  g = −4 c_b ξ (L − ξ) / L²;
- **thermal bow** from a linear temperature gradient ΔT (top warmer than bottom) through a
  girder of depth h, free to rotate at its supports: constant curvature α ΔT / h, so
  g = −α ΔT ξ (L − ξ) / (2 h), mid-span α ΔT L² / (8 h) upward.

Every random quantity of beam b or pillar p comes from ``(seed, b)`` or ``(seed, p)`` and the
harmonics from ``seed`` alone, so a beam has the same shape however a run reached it (its length,
its mode, which process evaluates it).  The guideway starts at x = 0 (the at-grade approach
before it is plane); the geometry fades in over beam 0 with a raised cosine so a run starts
without a step.  Memory is O(1): the harmonics plus a bounded cache of sampled beams.
"""

from __future__ import annotations

import dataclasses
import math
from collections import OrderedDict
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from numba import njit

from maglev_params.checks import check_number

#: the packaged irregularity profiles (``--irregularity NAME``)
PROFILE_DIR = Path(str(resources.files("maglev_guideway") / "config"))
PROFILE_PREFIX = "irregularity_"
#: random streams of a seed (SeedSequence spawn keys)
_HARMONICS, _PILLAR, _OFFSET, _CAMBER = 0, 1, 2, 3
#: sampled beams kept (a ring holds ~5 beams; many more only after very long jumps)
_CACHE_BEAMS = 64

#: field: (low, high, low bound open, integer, unit and meaning)
_FIELDS: dict[str, tuple[float, float, bool, bool]] = {
    "seed": (0, 2**32 - 1, False, True),
    "psd_A_m_rad": (0.0, 1e-4, False, False),
    "psd_omega_c_rad_m": (0.0, 100.0, True, False),
    "psd_omega_r_rad_m": (0.0, 10.0, True, False),
    "wavelength_min_m": (0.1, 1000.0, False, False),
    "wavelength_max_m": (0.1, 10000.0, False, False),
    "n_harmonics": (1, 20000, False, True),
    "sample_m": (0.005, 0.5, False, False),
    "pillar_settlement_std_m": (0.0, 0.01, False, False),
    "beam_offset_std_m": (0.0, 0.01, False, False),
    "camber_m": (-0.02, 0.02, False, False),
    "camber_std_m": (0.0, 0.01, False, False),
    "thermal_gradient_k": (-50.0, 50.0, False, False),
    "thermal_expansion_1_k": (0.0, 1e-4, False, False),
    "girder_depth_m": (0.1, 10.0, False, False),
}


@dataclass(frozen=True)
class Irregularity:
    """What the rail's built geometry is made of (all zero: the paper's plane beams).

    Attributes
    ----------
    seed : int
        Seed of every random part (harmonic phases and frequencies, settlements, offsets, cambers).
    psd_A_m_rad, psd_omega_c_rad_m, psd_omega_r_rad_m : float
        A [m·rad], Ω_c, Ω_r [rad/m] of the unevenness PSD (module docstring); A = 0: none.
    wavelength_min_m, wavelength_max_m : float
        The unevenness band [m].
    n_harmonics : int
        Harmonics of the spectral representation (log-spaced bins over the band).
    sample_m : float
        Spacing [m] at which a beam's unevenness is sampled (value and slope; cubic Hermite
        between samples, exact at them).
    pillar_settlement_std_m, beam_offset_std_m : float
        Standard deviations [m] of the pillar settlements and the beams' offsets.
    camber_m, camber_std_m : float
        Mean and standard deviation [m] of the residual mid-span pre-camber (positive up).
    thermal_gradient_k : float
        Linear temperature difference top minus bottom of the girder [K] (positive: top warmer,
        the beam bows up).
    thermal_expansion_1_k, girder_depth_m : float
        α [1/K] and h [m] of the thermal bow.
    """

    seed: int = 0
    psd_A_m_rad: float = 0.0
    psd_omega_c_rad_m: float = 0.8246
    psd_omega_r_rad_m: float = 0.0206
    wavelength_min_m: float = 1.0
    wavelength_max_m: float = 100.0
    n_harmonics: int = 400
    sample_m: float = 0.05
    pillar_settlement_std_m: float = 0.0
    beam_offset_std_m: float = 0.0
    camber_m: float = 0.0
    camber_std_m: float = 0.0
    thermal_gradient_k: float = 0.0
    thermal_expansion_1_k: float = 1.0e-5
    girder_depth_m: float = 2.0

    @classmethod
    def from_mapping(cls, data: Any, source: str = "irregularity") -> "Irregularity":
        """The irregularity of a mapping of its fields (a file's ``irregularity:`` section);
        ValueError naming ``source``, the field, the value and the allowed range.
        """
        if not isinstance(data, dict):
            raise ValueError(f"{source}: must be a mapping of irregularity fields, got {data!r}")
        unknown = sorted(set(map(str, data)) - set(_FIELDS))
        if unknown:
            raise ValueError(
                f"{source}: unknown irregularity field(s) {unknown}; allowed: {sorted(_FIELDS)}"
            )
        irr = cls(**{str(k): v for k, v in data.items()})
        irr.validate(source)
        return irr

    def validate(self, source: str = "irregularity") -> None:
        """ValueError naming the first field out of its range (and the band's order)."""
        for name, (lo, hi, lo_open, integer) in _FIELDS.items():
            check_number(source, name, getattr(self, name), lo, hi, lo_open, integer)
        if not self.wavelength_min_m < self.wavelength_max_m:
            raise ValueError(
                f"{source}: field 'wavelength_min_m' = {self.wavelength_min_m!r} must be below "
                f"'wavelength_max_m' = {self.wavelength_max_m!r}"
            )
        if self.sample_m > self.wavelength_min_m / 8:
            raise ValueError(
                f"{source}: field 'sample_m' = {self.sample_m!r} is out of range "
                f"[0.005, wavelength_min_m / 8 = {self.wavelength_min_m / 8:g}] (the shortest "
                "wavelength needs 8 samples)"
            )

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @property
    def is_plane(self) -> bool:
        """True when every part is zero (the rail is the paper's plane beam)."""
        return not (
            self.psd_A_m_rad
            or self.pillar_settlement_std_m
            or self.beam_offset_std_m
            or self.camber_m
            or self.camber_std_m
            or self.thermal_gradient_k
        )

    def psd(self, omega: np.ndarray) -> np.ndarray:
        """One-sided PSD S(Ω) [m²/(rad/m)] at spatial angular frequencies Ω [rad/m], zero outside
        the band.
        """
        om = np.asarray(omega, dtype=float)
        lo, hi = self.band_rad_m
        return np.where((om >= lo) & (om <= hi), self._spectrum(om), 0.0)

    def _spectrum(self, om: np.ndarray) -> np.ndarray:
        wc, wr = self.psd_omega_c_rad_m, self.psd_omega_r_rad_m
        return self.psd_A_m_rad * wc**2 / ((om**2 + wr**2) * (om**2 + wc**2))

    @property
    def band_rad_m(self) -> tuple[float, float]:
        """(Ω_min, Ω_max) [rad/m] of the unevenness band."""
        return 2 * math.pi / self.wavelength_max_m, 2 * math.pi / self.wavelength_min_m

    def unevenness_variance_m2(self) -> float:
        """σ² [m²] of the unevenness: ∫ S dΩ over the band (closed form of the PSD's integral)."""
        lo, hi = self.band_rad_m
        wc, wr = self.psd_omega_c_rad_m, self.psd_omega_r_rad_m

        def prim(om: float) -> float:  # partial fractions of S
            return (math.atan(om / wr) / wr - math.atan(om / wc) / wc) / (wc**2 - wr**2)

        return self.psd_A_m_rad * wc**2 * (prim(hi) - prim(lo))


def load_profile(name_or_path: str | Path) -> Irregularity:
    """An irregularity profile file: a path, or the name of a packaged one (``tve``:
    ``config/irregularity_tve.yaml``).  The file holds an ``irregularity:`` mapping (or the
    fields at its top level).  ValueError naming the file for a missing, unreadable or invalid
    one.
    """
    p = Path(name_or_path)
    if not p.is_file():
        packaged = PROFILE_DIR / f"{PROFILE_PREFIX}{name_or_path}.yaml"
        if not packaged.is_file():
            names = sorted(
                f.stem.removeprefix(PROFILE_PREFIX)
                for f in PROFILE_DIR.glob(f"{PROFILE_PREFIX}*.yaml")
            )
            raise ValueError(
                f"irregularity: {name_or_path!s} is neither a file nor a packaged profile {names}"
            )
        p = packaged
    try:
        doc = yaml.safe_load(p.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
        raise ValueError(f"{p}: not a readable YAML file ({' '.join(str(exc).split())})") from None
    if isinstance(doc, dict) and "irregularity" in doc:
        doc = doc["irregularity"]
    return Irregularity.from_mapping(doc if doc is not None else {}, source=str(p))


class RailGeometry:
    """The rail's built vertical position g(x) and its slope along an infinite guideway.

    Parameters
    ----------
    irregularity : Irregularity
        What the geometry is made of.
    span_m : float
        Beam length L [m] (beam b spans [b L, (b + 1) L), pillar p stands at x = p L).
    """

    def __init__(self, irregularity: Irregularity, span_m: float) -> None:
        irregularity.validate()
        self.irr = irregularity
        self.L = float(span_m)
        self.n_samples = max(8, int(math.ceil(self.L / irregularity.sample_m)))
        self._xi = np.linspace(0.0, self.L, self.n_samples + 1)
        self._omega, self._amp, self._phase = _harmonics(irregularity)
        self._cache: OrderedDict[int, tuple[np.ndarray, np.ndarray]] = OrderedDict()
        self._range: tuple | None = None

    @classmethod
    def of(cls, irregularity: Irregularity | None, span_m: float) -> "RailGeometry | None":
        """The geometry of ``irregularity`` on beams of ``span_m`` [m]; None for none or a plane
        one (the rail then needs no geometry at all).
        """
        if irregularity is None or irregularity.is_plane:
            return None
        return cls(irregularity, span_m)

    # ------------------------------------------------------------------ parts
    def unevenness(
        self, x: np.ndarray, with_slope: bool = True
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """The harmonic sum u(x) [m] and u'(x) (None unless ``with_slope``) at positions x [m],
        evaluated exactly.
        """
        x = np.asarray(x, dtype=float)
        arg = np.multiply.outer(x, self._omega) + self._phase
        u = np.cos(arg) @ self._amp
        return u, (-(np.sin(arg) @ (self._amp * self._omega)) if with_slope else None)

    def beam_parts(self, b: int) -> dict[str, float]:
        """Beam b's deterministic parts: the settlements of its pillars, its offset, its camber
        [m] and its thermal curvature [1/m].
        """
        irr = self.irr
        return {
            "settlement_start_m": _normal(irr.seed, _PILLAR, b) * irr.pillar_settlement_std_m,
            "settlement_end_m": _normal(irr.seed, _PILLAR, b + 1) * irr.pillar_settlement_std_m,
            "offset_m": _normal(irr.seed, _OFFSET, b) * irr.beam_offset_std_m,
            "camber_m": irr.camber_m + _normal(irr.seed, _CAMBER, b) * irr.camber_std_m,
            "thermal_curvature_1_m": (
                irr.thermal_expansion_1_k * irr.thermal_gradient_k / irr.girder_depth_m
            ),
        }

    def beam_profile(self, b: int) -> tuple[np.ndarray, np.ndarray]:
        """Beam b's geometry g and slope g' [m, -] at its sample points ξ = j L / n (cached)."""
        hit = self._cache.get(b)
        if hit is not None:
            return hit
        xi, L = self._xi, self.L
        g, gx = self.unevenness(b * L + xi) if self._amp.size else (0 * xi, 0 * xi)
        p = self.beam_parts(b)
        d0, d1 = p["settlement_start_m"], p["settlement_end_m"]
        bend = 4 * p["camber_m"] / L**2 + p["thermal_curvature_1_m"] / 2  # g = -bend ξ (L - ξ)
        g = g + d0 + (d1 - d0) * xi / L + p["offset_m"] - bend * xi * (L - xi)
        gx = gx + (d1 - d0) / L - bend * (L - 2 * xi)
        if b == 0:  # the fade-in from the plane approach: w and slope continuous at x = 0
            r = 0.5 * (1 - np.cos(np.pi * xi / L))
            rx = 0.5 * np.pi / L * np.sin(np.pi * xi / L)
            g, gx = r * g, r * gx + rx * g
        out = (g, gx)
        self._cache[b] = out
        if len(self._cache) > _CACHE_BEAMS:
            self._cache.popitem(last=False)
        return out

    # ------------------------------------------------------------------ evaluation
    def rail_at(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """g(x) [m, down] and ∂g/∂x [-] at global positions x [m] (any shape); zero for x < 0.

        Cubic Hermite interpolation of the beam's samples (value and slope), exact at them; the
        interpolation error is below 1e-4 of the amplitude for 8 samples per shortest wavelength.
        """
        x = np.asarray(x, dtype=float)
        flat = np.ascontiguousarray(x.ravel())
        if flat.size == 0:
            return np.zeros(x.shape), np.zeros(x.shape)
        b0 = max(int(np.floor(flat.min() / self.L)), 0)
        b1 = max(int(np.floor(flat.max() / self.L)), 0)
        vals, slopes = self._table(b0, b1)
        g, gx = _interpolate(flat, self.L, self.n_samples, b0, vals, slopes)
        return g.reshape(x.shape), gx.reshape(x.shape)

    def _table(self, b0: int, b1: int) -> tuple[np.ndarray, np.ndarray]:
        """Beams b0..b1's samples back to back, (n_beams (n + 1),) each (the last range kept)."""
        if self._range is None or self._range[0] != (b0, b1):
            prof = [self.beam_profile(b) for b in range(b0, b1 + 1)]
            self._range = (
                (b0, b1),
                np.concatenate([p[0] for p in prof]),
                np.concatenate([p[1] for p in prof]),
            )
        return self._range[1], self._range[2]


@njit(cache=True, error_model="numpy")
def _interpolate(x, L, n, b0, vals, slopes):
    """g, g' at x (m,) from beams b0...'s samples back to back (n + 1 per beam): cubic Hermite on
    each sample interval; zero for x < 0 (the plane approach).
    """
    h = L / n
    g = np.zeros(x.shape[0])
    gx = np.zeros(x.shape[0])
    for a in range(x.shape[0]):
        b = np.floor(x[a] / L)
        if b < 0:
            continue
        t = (x[a] - b * L) / h
        j = min(max(int(np.floor(t)), 0), n - 1)
        s = min(max(t - j, 0.0), 1.0)
        i = (int(b) - b0) * (n + 1) + j
        s2 = s * s
        s3 = s2 * s
        v0, d0, v1, d1 = vals[i], slopes[i], vals[i + 1], slopes[i + 1]
        g[a] = (2 * s3 - 3 * s2 + 1) * v0 + (s3 - 2 * s2 + s) * h * d0 + (-2 * s3 + 3 * s2) * v1
        g[a] += (s3 - s2) * h * d1
        gx[a] = (6 * s2 - 6 * s) / h * v0 + (3 * s2 - 4 * s + 1) * d0 + (-6 * s2 + 6 * s) / h * v1
        gx[a] += (3 * s2 - 2 * s) * d1
    return g, gx


def _normal(seed: int, stream: int, index: int) -> float:
    """One standard normal number of ``(seed, stream, index)``, whatever else was drawn."""
    if index < 0:
        return 0.0
    return float(np.random.default_rng([int(seed), stream, int(index)]).standard_normal())


def _harmonics(irr: Irregularity) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(Ω_k [rad/m], amplitude a_k [m], phase φ_k) of u(x) = Σ a_k cos(Ω_k x + φ_k).

    One harmonic per log-spaced bin of the band: a_k² / 2 = ∫ S over the bin (so the variance is
    the band's exactly), Ω_k uniform within the bin (no periodicity), φ_k uniform.
    """
    if irr.psd_A_m_rad == 0:
        return np.zeros(0), np.zeros(0), np.zeros(0)
    lo, hi = irr.band_rad_m
    edges = np.geomspace(lo, hi, irr.n_harmonics + 1)
    fine = np.geomspace(edges[:-1], edges[1:], 17, axis=1)  # (n, 17) per bin
    # imported here: scipy.integrate is ~0.15 s of every node process's start-up otherwise
    from scipy.integrate import trapezoid

    power = trapezoid(irr._spectrum(fine), fine, axis=1)
    rng = np.random.default_rng([int(irr.seed), _HARMONICS])
    omega = edges[:-1] + rng.random(irr.n_harmonics) * np.diff(edges)
    phase = rng.random(irr.n_harmonics) * 2 * np.pi
    return omega, np.sqrt(2 * power), phase
