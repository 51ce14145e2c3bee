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

The transform of a biquad is closed form (:func:`bilinear_biquad`) and the cascade is a compiled
loop (:func:`sos_filter`), scipy.signal's ``bilinear`` and ``sosfilt`` written out for second
order sections: importing scipy.signal took 0.6-0.8 s of every run's ~2 s start-up (it is the
only user of it in a run), for two formulas.  The package's tests hold both to scipy.signal.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit


@njit(cache=True, error_model="numpy")
def _cascade(sos: np.ndarray, x: np.ndarray, y: np.ndarray) -> None:
    """Write into y (K, n) the sections of ``sos`` (n_sections, 6) applied in turn along axis 0
    of x (K, n), from rest; direct form II transposed, in scipy.signal.sosfilt's order.
    """
    n_s = sos.shape[0]
    z = np.zeros((n_s, 2))
    for j in range(x.shape[1]):
        z[:] = 0.0
        for k in range(x.shape[0]):
            v = x[k, j]
            for s in range(n_s):
                out = sos[s, 0] * v + z[s, 0]
                z[s, 0] = sos[s, 1] * v - sos[s, 4] * out + z[s, 1]
                z[s, 1] = sos[s, 2] * v - sos[s, 5] * out
                v = out
            y[k, j] = v


def sos_filter(sos: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Second-order sections applied along axis 0, from rest (``scipy.signal.sosfilt(sos, x,
    axis=0)``).

    Parameters
    ----------
    sos : (n_sections, 6) rows [b0, b1, b2, a0, a1, a2] with a0 = 1
    x : (K,) or (K, n) signal

    Returns
    -------
    ndarray, the shape of ``x``
    """
    if np.iscomplexobj(sos):
        raise ValueError("sos: complex coefficients; allowed real (n_sections, 6)")
    sos = np.require(sos, dtype=float, requirements=["C", "W"])  # one compiled signature
    if sos.ndim != 2 or sos.shape[1] != 6:
        raise ValueError(f"sos: shape {sos.shape}; allowed (n_sections, 6)")
    if not np.all(sos[:, 3] == 1.0):
        raise ValueError(f"sos[:, 3] (a0) = {sos[:, 3].tolist()}; allowed 1.0 in every section")
    x = np.asarray(x)
    if x.ndim not in (1, 2) or np.iscomplexobj(x):
        raise ValueError(f"x: a real array of shape {x.shape}; allowed (K,) or (K, n)")
    x2 = np.require(x[:, None] if x.ndim == 1 else x, dtype=float, requirements=["C", "W"])
    y = np.empty_like(x2)
    _cascade(sos, x2, y)
    return y.reshape(x.shape)


def load() -> None:
    """Load the compiled filter now: for a process that filters later and waits now."""
    sos_filter(np.array([[1.0, 0.0, 0.0, 1.0, 0.0, 0.0]]), np.zeros(1))


def bilinear_biquad(b: np.ndarray, a: np.ndarray, fs_hz: float) -> tuple[np.ndarray, np.ndarray]:
    """Bilinear transform s = 2 fs (z - 1)/(z + 1) of the analog section b(s)/a(s)
    (``scipy.signal.bilinear(b, a, fs)`` for second order).

    Parameters
    ----------
    b, a : (3,) coefficients of s², s, 1
    fs_hz : sample rate [Hz]

    Returns
    -------
    (bz, az), each (3,): coefficients of 1, z⁻¹, z⁻², scaled so that az[0] = 1
    """
    if not (np.isfinite(fs_hz) and fs_hz > 0):
        raise ValueError(f"fs_hz = {fs_hz!r}; allowed a finite rate > 0")
    c = 2.0 * fs_hz

    def digital(p: np.ndarray) -> np.ndarray:
        p2, p1, p0 = p[0] * c * c, p[1] * c, p[2]
        return np.array([p2 + p1 + p0, 2.0 * (p0 - p2), p2 - p1 + p0])

    b, a = np.asarray(b, dtype=float), np.asarray(a, dtype=float)
    if b.shape != (3,) or a.shape != (3,):
        raise ValueError(f"b, a: shapes {b.shape}, {a.shape}; allowed (3,) each (s², s, 1)")
    bz, az = digital(b), digital(a)
    if az[0] == 0.0:
        raise ValueError(f"a = {a.tolist()}: a(s) has a pole at s = 2 fs (no digital section)")
    return bz / az[0], az / az[0]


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
        rows.append(np.concatenate(bilinear_biquad(b, a, fs_hz)))
    return np.vstack(rows)


def wk_filter(acc_m_s2: np.ndarray, fs_hz: float, p: WkParams = WK) -> np.ndarray:
    """Wk-weighted acceleration, shape of ``acc_m_s2`` ((K,) or (K, n)); filtered along axis 0."""
    return sos_filter(wk_sos(fs_hz, p), acc_m_s2)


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
