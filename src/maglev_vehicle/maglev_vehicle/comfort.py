"""Ride comfort of the car bodies: RMS and ISO 2631-1 Wk-weighted vertical acceleration.

The Wk weighting (ISO 2631-1:1997, Annex A, Table A.2 parameters for Wk) is the product of

- band limiting: 2nd-order Butterworth high pass at f1 = 0.4 Hz and low pass at f2 = 100 Hz
  (Q1 = Q2 = 1/sqrt(2)),
- the acceleration-velocity transition  H_t(s) = (1 + s/w3) / (1 + s/(Q4 w4) + s^2/w4^2),
  f3 = f4 = 12.5 Hz, Q4 = 0.63,
- the upward step  H_s(s) = (1 + s/(Q5 w5) + s^2/w5^2) / (1 + s/(Q6 w6) + s^2/w6^2) * (w5/w6)^2,
  f5 = 2.37 Hz, Q5 = 0.91, f6 = 3.35 Hz, Q6 = 0.91.

Time series are filtered with the bilinear transform of each second-order section (cascaded,
so the 0.4 Hz high pass stays well conditioned at a 1 kHz sample rate).  The weighted RMS
``a_w`` (ISO 2631-1 eq. 1) is compared with the comfort scale of ISO 2631-1 Annex C.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass

import numpy as np


def _signal():
    """``scipy.signal``, imported at first use: it takes ~0.6 s (scipy.stats with it), which a
    process that never filters (a node, a launcher before it starts the run) need not pay.
    """
    return importlib.import_module("scipy.signal")


def load() -> None:
    """Import the Wk filter's library now: for a process that filters later and waits now."""
    _signal()


@dataclass(frozen=True)
class WkParams:
    """Transfer-function parameters of ISO 2631-1 Wk (frequencies in Hz)."""

    f1: float = 0.4
    f2: float = 100.0
    f3: float = 12.5
    f4: float = 12.5
    q4: float = 0.63
    f5: float = 2.37
    q5: float = 0.91
    f6: float = 3.35
    q6: float = 0.91


#: ISO 2631-1 Annex C: (upper bound of a_w [m/s^2], reaction); the standard's bands overlap,
#: we use the lower edge of the next band as the bound
COMFORT_SCALE = (
    (0.315, "not uncomfortable"),
    (0.63, "a little uncomfortable"),
    (1.0, "fairly uncomfortable"),
    (1.6, "uncomfortable"),
    (2.5, "very uncomfortable"),
    (float("inf"), "extremely uncomfortable"),
)


#: the ISO 2631-1 Wk parameters
WK = WkParams()


def wk_analog_sections(p: WkParams = WK) -> list[tuple[np.ndarray, np.ndarray]]:
    """Analog second-order sections (b, a) in s whose product is Wk; coefficients highest power
    first.
    """
    w = {k: 2 * np.pi * getattr(p, k) for k in ("f1", "f2", "f3", "f4", "f5", "f6")}
    q12 = 1.0 / np.sqrt(2.0)
    hp = (np.array([1.0, 0.0, 0.0]), np.array([1.0, w["f1"] / q12, w["f1"] ** 2]))
    lp = (np.array([0.0, 0.0, w["f2"] ** 2]), np.array([1.0, w["f2"] / q12, w["f2"] ** 2]))
    # (1 + s/w3)/(1 + s/(Q4 w4) + s^2/w4^2), multiplied through by w4^2
    av = (
        np.array([0.0, w["f4"] ** 2 / w["f3"], w["f4"] ** 2]),
        np.array([1.0, w["f4"] / p.q4, w["f4"] ** 2]),
    )
    # (1 + s/(Q5 w5) + s^2/w5^2)/(1 + s/(Q6 w6) + s^2/w6^2) (w5/w6)^2 = (s^2 + s w5/Q5 + w5^2)/(s^2
    # + s w6/Q6 + w6^2)
    st = (
        np.array([1.0, w["f5"] / p.q5, w["f5"] ** 2]),
        np.array([1.0, w["f6"] / p.q6, w["f6"] ** 2]),
    )
    return [hp, lp, av, st]


def wk_gain(f_hz: np.ndarray, p: WkParams = WK) -> np.ndarray:
    """|Wk(j 2 pi f)| [-] of the analog filter, shape of ``f_hz``."""
    s = 2j * np.pi * np.asarray(f_hz, dtype=float)
    h = np.ones_like(s)
    for b, a in wk_analog_sections(p):
        h = h * np.polyval(b, s) / np.polyval(a, s)
    return np.abs(h)


def wk_sos(fs_hz: float, p: WkParams = WK) -> np.ndarray:
    """Digital second-order sections (bilinear transform) of Wk at sample rate ``fs_hz``.

    The low pass at 100 Hz is pre-warped so its corner stays at 100 Hz; the other corners are
    far below fs/2 and need none.  Requires fs > 2 f2.
    """
    if not (np.isfinite(fs_hz) and fs_hz > 2 * p.f2):
        raise ValueError(
            f"fs_hz = {fs_hz!r} is out of range (> {2 * p.f2} Hz, twice the Wk band limit)"
        )
    rows = []
    for i, (b, a) in enumerate(wk_analog_sections(p)):
        if i == 1:  # pre-warp the 100 Hz low pass
            wd = 2 * fs_hz * np.tan(np.pi * p.f2 / fs_hz)
            q12 = 1.0 / np.sqrt(2.0)
            b, a = np.array([0.0, 0.0, wd**2]), np.array([1.0, wd / q12, wd**2])
        bz, az = _signal().bilinear(b, a, fs=fs_hz)
        rows.append(np.concatenate([bz, az]) / az[0])
    return np.vstack(rows)


def wk_filter(acc_m_s2: np.ndarray, fs_hz: float, p: WkParams = WK) -> np.ndarray:
    """Wk-weighted acceleration, shape of ``acc_m_s2`` ((K,) or (K, n)); filtered along axis 0."""
    return _signal().sosfilt(wk_sos(fs_hz, p), np.asarray(acc_m_s2, dtype=float), axis=0)


def comfort_label(a_w_m_s2: float) -> str:
    """ISO 2631-1 Annex C reaction for a weighted RMS acceleration [m/s^2]."""
    for bound, label in COMFORT_SCALE:
        if a_w_m_s2 < bound:
            return label
    return COMFORT_SCALE[-1][1]


@dataclass(frozen=True)
class ComfortResult:
    """Per car body (one entry per section, front to rear)."""

    rms_acc_m_s2: list[float]
    wk_rms_acc_m_s2: list[float]
    labels: list[str]

    def as_summary(self) -> dict:
        return {
            "carbody_rms_acc_m_s2": self.rms_acc_m_s2,
            "carbody_wk_rms_acc_m_s2": self.wk_rms_acc_m_s2,
            "carbody_comfort_iso2631": self.labels,
        }


def carbody_comfort(acc_m_s2: np.ndarray, dt_s: float) -> ComfortResult:
    """RMS and Wk-weighted RMS of the car bodies' vertical accelerations.

    Parameters
    ----------
    acc_m_s2 : (K, n_sections) car-body heave accelerations [m/s^2] (z down; the sign does not
    matter)
    dt_s : sample interval [s]
    """
    acc = np.asarray(acc_m_s2, dtype=float)
    if acc.ndim == 1:
        acc = acc[:, None]
    if acc.shape[0] == 0:
        nan = [float("nan")] * acc.shape[1]
        return ComfortResult(nan, nan, ["n/a"] * acc.shape[1])
    rms = np.sqrt(np.mean(acc**2, axis=0))
    aw = np.sqrt(np.mean(wk_filter(acc, 1.0 / dt_s) ** 2, axis=0))
    return ComfortResult(
        [float(v) for v in rms], [float(v) for v in aw], [comfort_label(float(v)) for v in aw]
    )
