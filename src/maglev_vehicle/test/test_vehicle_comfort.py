"""ISO 2631-1 Wk weighting against the standard's tabulated factors; comfort of sines."""

from __future__ import annotations

import numpy as np
import pytest

from maglev_vehicle import comfort as C

#: ISO 2631-1:1997 Table 3, Wk weighting factors x 1000 at the one-third-octave centre frequencies
ISO_WK = {
    0.5: 418,
    0.8: 477,
    1.0: 482,
    1.6: 494,
    2.0: 531,
    3.15: 804,
    4.0: 967,
    5.0: 1039,
    6.3: 1054,
    8.0: 1036,
    10.0: 988,
    16.0: 768,
    31.5: 405,
    50.0: 246,
    80.0: 132,
}


def test_wk_analog_gain_matches_iso_table():
    f = np.array(list(ISO_WK))
    tab = np.array(list(ISO_WK.values())) / 1000.0
    err = C.wk_gain(f) / tab - 1
    print("\nWk |H| / ISO table - 1:", dict(zip(f, err.round(4))))
    # the table is rounded to 3 digits (and 1 % realisation tolerance): 0.5 % is a tight bound
    assert np.max(np.abs(err)) < 5e-3


@pytest.mark.parametrize("f_hz", [0.8, 2.0, 5.0, 12.5, 40.0])
def test_digital_filter_rms_of_sine(f_hz):
    fs = 1000.0
    t = np.arange(0, 30.0, 1 / fs)
    a = 0.5 * np.sin(2 * np.pi * f_hz * t)
    y = C.wk_filter(a, fs)[int(10 * fs) :]  # after the 0.4 Hz high pass settled
    ratio = np.sqrt(np.mean(y**2)) / (0.5 / np.sqrt(2))
    # bilinear transform: frequency warping below 40 Hz at 1 kHz is < 1.4 %
    assert ratio == pytest.approx(C.wk_gain(f_hz), rel=0.015)


def test_carbody_comfort_per_section():
    fs = 1000.0
    t = np.arange(0, 20.0, 1 / fs)
    acc = np.column_stack(
        [0.2 * np.sin(2 * np.pi * 5 * t), 1.0 * np.sin(2 * np.pi * 5 * t), 0 * t]
    )
    c = C.carbody_comfort(acc, 1 / fs)
    assert c.rms_acc_m_s2[0] == pytest.approx(0.2 / np.sqrt(2), rel=1e-3)
    assert c.wk_rms_acc_m_s2[1] == pytest.approx(1.0 / np.sqrt(2) * C.wk_gain(5.0), rel=0.03)
    assert c.labels == ["not uncomfortable", "fairly uncomfortable", "not uncomfortable"]
    with pytest.raises(ValueError, match="fs_hz"):
        C.wk_sos(150.0)


def test_sos_filter_is_scipy_sosfilt():
    """The compiled cascade performs sosfilt's operations in its order: the same bits."""
    import platform

    signal = pytest.importorskip("scipy.signal")
    x = np.random.default_rng(3).standard_normal((5000, 3))
    sos = C.wk_sos(1000.0)
    # the same bits where neither side fuses multiply-adds (x86-64: scipy's wheels, numba's
    # default target); elsewhere rounding may differ in the last bits
    same = np.array_equal if platform.machine() in ("x86_64", "AMD64") else np.allclose
    assert same(C.sos_filter(sos, x), signal.sosfilt(sos, x, axis=0))
    assert same(C.sos_filter(sos, x[:, 1]), signal.sosfilt(sos, x[:, 1]))
    x_ro = x.copy()
    x_ro.flags.writeable = False  # a read-only view (a decoded message) filters the same
    assert np.array_equal(C.sos_filter(sos, x_ro), C.sos_filter(sos, x))
    assert len(C._cascade.signatures) == 1  # the read-only input was copied, not compiled for
    assert C.sos_filter(sos, np.zeros((0, 3))).shape == (0, 3)
    assert C.sos_filter(sos, np.zeros(0)).shape == (0,)
    with pytest.raises(ValueError, match="sos: complex coefficients"):
        C.sos_filter(sos + 0j, x)
    with pytest.raises(ValueError, match=r"sos: shape \(4, 5\); allowed \(n_sections, 6\)"):
        C.sos_filter(sos[:, :5], x)
    with pytest.raises(ValueError, match=r"sos\[:, 3\] \(a0\) = \[2.0, 2.0, 2.0, 2.0\]"):
        C.sos_filter(2 * sos, x)
    for bad in (np.float64(1.0), np.zeros((2, 2, 2)), x + 1j):
        with pytest.raises(ValueError, match="allowed \\(K,\\) or \\(K, n\\)"):
            C.sos_filter(sos, bad)


@pytest.mark.parametrize("fs_hz", [250.0, 1000.0, 4000.0])
def test_bilinear_biquad_is_scipy_bilinear(fs_hz):
    signal = pytest.importorskip("scipy.signal")
    rng = np.random.default_rng(int(fs_hz))
    sections = C.wk_analog_sections() + [
        (rng.uniform(-3, 3, 3) * [1, 50, 2500], rng.uniform(0.5, 3, 3) * [1, 50, 2500])
        for _ in range(20)
    ]
    for b, a in sections:
        bz, az = C.bilinear_biquad(b, a, fs_hz)
        bs, as_ = signal.bilinear(b, a, fs=fs_hz)
        scale = max(np.abs(bs).max(), np.abs(as_).max()) / abs(as_[0])
        # the closed form and scipy's polynomial expansion round differently: a few ulp
        assert np.max(np.abs(bz - bs / as_[0])) <= 1e-14 * scale
        assert np.max(np.abs(az - as_ / as_[0])) <= 1e-14 * scale
        assert az[0] == 1.0
    with pytest.raises(ValueError, match="fs_hz = 0.0; allowed a finite rate > 0"):
        C.bilinear_biquad([1, 0, 0], [1, 1, 1], 0.0)
    with pytest.raises(ValueError, match=r"shapes \(2,\), \(3,\); allowed \(3,\) each"):
        C.bilinear_biquad([1, 0], [1, 1, 1], fs_hz)
