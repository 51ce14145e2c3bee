"""The rail's built geometry (maglev_guideway.irregularity) against its definitions and closed
forms: the unevenness reproduces its PSD and variance, thermal bow and camber their parabolas,
settlements and offsets their lines and steps; a beam's shape depends only on (seed, beam).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.signal import welch

from maglev_guideway.irregularity import Irregularity, RailGeometry, load_profile
from maglev_guideway.state import GuidewayState

L = 24.768


def _only(**fields) -> RailGeometry:
    return RailGeometry(Irregularity(**fields), L)


def test_unevenness_reproduces_its_psd_welch_over_the_band_many_seeds():
    """Welch estimate of the harmonic sum, averaged over 8 seeds of 3 km each, in third-octave
    bands across 2-50 m: within 10 % of the PSD's band mean (statistical scatter ≈ 3 %).
    """
    dx, n = 0.1, 30000
    x = np.arange(n) * dx + L
    psds = []
    for seed in range(8):
        g = _only(seed=seed, psd_A_m_rad=4.032e-8)
        u, _ = g.unevenness(x, with_slope=False)
        f, p = welch(u, fs=1 / dx, nperseg=4096)  # one-sided, m² per (cycle/m)
        psds.append(p / (2 * np.pi))  # per (rad/m)
    om, est = 2 * np.pi * f, np.mean(psds, axis=0)
    irr = Irregularity(psd_A_m_rad=4.032e-8)
    centres = 2 * np.pi / np.geomspace(50.0, 2.0, 15)
    worst = 0.0
    for c in centres:
        band = (om >= c / 2 ** (1 / 6)) & (om < c * 2 ** (1 / 6))
        ratio = est[band].mean() / irr.psd(om[band]).mean()
        worst = max(worst, abs(ratio - 1))
    assert worst < 0.10, f"Welch / PSD off by {worst:.1%} in a third-octave band"


def test_unevenness_variance_is_the_band_integral():
    irr = Irregularity(seed=3, psd_A_m_rad=4.032e-8)
    g = RailGeometry(irr, L)
    # the harmonics carry the band's variance exactly (their a_k^2 / 2 are the bin integrals)
    assert np.sum(g._amp**2) / 2 == pytest.approx(irr.unevenness_variance_m2(), rel=1e-4)
    # ... and a long sample has it within its scatter (long wavelengths: few periods in 20 km)
    u, _ = g.unevenness(np.arange(0.0, 15000.0, 0.37), with_slope=False)
    assert u.var() == pytest.approx(irr.unevenness_variance_m2(), rel=0.15)
    # the packaged profile: sigma = 0.74 mm over 1-100 m
    assert math.sqrt(load_profile("tve").unevenness_variance_m2()) == pytest.approx(
        0.74e-3, rel=0.01
    )


def test_interpolated_rail_equals_the_harmonic_sum_and_its_slope():
    g = _only(seed=5, psd_A_m_rad=4.032e-8)
    x = np.random.default_rng(0).uniform(L, 40 * L, 2000)
    w, wx = g.rail_at(x)
    u, ux = g.unevenness(x)
    assert np.abs(w - u).max() < 1e-5 * u.std()
    assert np.abs(wx - ux).max() < 1e-3 * ux.std()
    # at the samples the interpolation is exact
    xs = 3 * L + np.arange(0, g.n_samples + 1) * (L / g.n_samples)
    np.testing.assert_allclose(g.rail_at(xs[:-1])[0], g.unevenness(xs[:-1])[0], atol=1e-15)


def test_thermal_bow_is_the_closed_form_parabola():
    alpha, dT, h = 1.0e-5, 10.0, 2.0
    g = _only(thermal_gradient_k=dT, thermal_expansion_1_k=alpha, girder_depth_m=h)
    b = 4
    xi = np.linspace(0.0, L, 101)[:-1]
    w, wx = g.rail_at(b * L + xi)
    kappa = alpha * dT / h
    np.testing.assert_allclose(w, -kappa * xi * (L - xi) / 2, rtol=0, atol=1e-15)
    np.testing.assert_allclose(wx, -kappa * (L - 2 * xi) / 2, rtol=0, atol=1e-15)
    # mid-span: alpha dT L^2 / (8 h) upward (3.83 mm for a 10 K gradient through 2 m)
    mid = g.rail_at(np.array([b * L + L / 2]))[0][0]
    assert mid == pytest.approx(-alpha * dT * L**2 / (8 * h), rel=1e-12)
    assert mid == pytest.approx(-3.834e-3, rel=1e-3)


def test_camber_settlement_and_offset_shapes():
    c = _only(seed=2, camber_m=0.001)
    assert c.rail_at(np.array([7 * L + L / 2]))[0][0] == pytest.approx(-0.001, rel=1e-12)
    assert c.rail_at(np.array([7 * L + 1e-9]))[0][0] == pytest.approx(0.0, abs=1e-12)
    # settlements: a line between the pillars, continuous over them (a kink, no step)
    s = _only(seed=2, pillar_settlement_std_m=0.0005)
    p = s.beam_parts(7)
    xi = np.array([0.0, L / 4, L / 2])
    want = p["settlement_start_m"] + (p["settlement_end_m"] - p["settlement_start_m"]) * xi / L
    np.testing.assert_allclose(s.rail_at(7 * L + xi)[0], want, atol=1e-15)
    left, right = s.rail_at(np.array([8 * L - 1e-9, 8 * L]))[0]
    assert abs(left - right) < 1e-12
    assert s.beam_parts(8)["settlement_start_m"] == p["settlement_end_m"]
    # offsets: a step at each joint of o_b - o_(b-1)
    o = _only(seed=2, beam_offset_std_m=0.0001)
    left, right = o.rail_at(np.array([8 * L - 1e-9, 8 * L]))[0]
    step = o.beam_parts(8)["offset_m"] - o.beam_parts(7)["offset_m"]
    assert right - left == pytest.approx(step, abs=1e-12) and abs(step) > 1e-6
    # the random parts scatter with their standard deviations (500 beams)
    offs = [o.beam_parts(b)["offset_m"] for b in range(500)]
    assert np.std(offs) == pytest.approx(1e-4, rel=0.15)


def test_a_beam_has_the_same_shape_however_it_is_reached():
    irr = load_profile("tve")
    x = 300 * L + np.linspace(0, L, 333, endpoint=False)
    direct = RailGeometry(irr, L).rail_at(x)
    walked = RailGeometry(irr, L)
    for b in range(0, 300, 3):  # a long run: many beams through the cache first
        walked.rail_at(np.array([b * L + 1.0]))
    for got, want in zip(walked.rail_at(x), direct):
        np.testing.assert_array_equal(got, want)
    # another seed: another guideway
    other = RailGeometry(Irregularity(**{**irr.to_dict(), "seed": irr.seed + 1}), L).rail_at(x)
    assert not np.allclose(other[0], direct[0])


def test_the_approach_is_plane_and_the_geometry_fades_in_over_beam_0():
    g = RailGeometry(load_profile("tve"), L)
    w, wx = g.rail_at(np.array([-5.0, -1e-9, 0.0, 1e-6]))
    np.testing.assert_array_equal(w[:3], 0.0)
    np.testing.assert_array_equal(wx[:3], 0.0)
    assert abs(w[3]) < 1e-12
    # continuous into beam 1 (no offset part at the joint beyond beam 1's own)
    full = RailGeometry(load_profile("tve"), L)
    assert full.rail_at(np.array([L + 1e-9]))[0][0] == pytest.approx(
        g.beam_profile(1)[0][0], abs=1e-9
    )


def test_guideway_state_adds_the_geometry_on_elastic_and_rigid_tracks():
    geom = RailGeometry(load_profile("tve"), L)
    ids = np.arange(3, 6)
    nodal = np.zeros((3, 25, 4))
    nodal[:, :, 0] = 1e-3  # a uniform elastic sag of 1 mm
    x = np.linspace(3 * L, 6 * L - 1e-6, 50)
    g, gx = geom.rail_at(x)
    w, wx, wt = GuidewayState(ids, L, 24, nodal, geometry=geom).rail_at(x)
    np.testing.assert_allclose(w, 1e-3 + g, atol=1e-15)
    np.testing.assert_allclose(wx, gx, atol=1e-12)
    np.testing.assert_array_equal(wt, 0.0)
    w, wx, _ = GuidewayState(ids, L, 24, nodal, rigid=True, geometry=geom).rail_at(x)
    np.testing.assert_array_equal(w, g)
    np.testing.assert_array_equal(wx, gx)


@pytest.mark.parametrize(
    "fields, match",
    [
        ({"psd_A_m_rad": -1.0}, r"'psd_A_m_rad' = -1.0 is out of range \[0.0, 0.0001\]"),
        ({"seed": 1.5}, r"'seed' must be an integer"),
        ({"wavelength_min_m": 50.0, "wavelength_max_m": 20.0}, "must be below"),
        ({"sample_m": 0.2}, r"'sample_m' = 0.2 is out of range \[0.005, wavelength_min_m / 8"),
        ({"camber": 0.001}, r"unknown irregularity field\(s\) \['camber'\]"),
        ({"thermal_gradient_k": 80}, r"'thermal_gradient_k' = 80 is out of range \[-50.0, 50.0\]"),
        ({"girder_depth_m": "2 m"}, r"'girder_depth_m' must be a number"),
    ],
)
def test_invalid_irregularity_fields_are_refused_naming_field_and_range(fields, match):
    with pytest.raises(ValueError, match=match):
        Irregularity.from_mapping(fields, source="f.yaml")


def test_profile_files_named_or_packaged(tmp_path):
    assert load_profile("tve").pillar_settlement_std_m == 0.0005
    with pytest.raises(ValueError, match=r"neither a file nor a packaged profile \['tve'\]"):
        load_profile("nope")
    bad = tmp_path / "bad.yaml"
    bad.write_text("irregularity:\n  beam_offset_std_m: 0.5\n")
    with pytest.raises(ValueError, match=r"bad.yaml: field 'beam_offset_std_m' = 0.5 is out"):
        load_profile(bad)
    bad.write_text("irregularity: [1, 2\n")
    with pytest.raises(ValueError, match="not a readable YAML file"):
        load_profile(bad)
