"""Compiled vehicle step (``kernels.py``) = its numpy formulation (``vehicle_oracles.py``), to
round-off; the public state jump ``set_state``.
"""

import dataclasses

import numpy as np
import pytest
import vehicle_oracles as oracle

from maglev_vehicle.magnet import MagnetModel
from maglev_vehicle.mechanics import VehicleMechanics
from maglev_vehicle.subsystem import VehicleSubsystem


class WavyRail:
    """A rail with a travelling wave: w = a sin(2 pi (x / lam - f t)), positive down."""

    def __init__(self, t_s, a=2e-3, lam=31.0, f=6.0):
        self.t, self.a, self.lam, self.f = t_s, a, lam, f

    def rail_at(self, x):
        ph = 2 * np.pi * (x / self.lam - self.f * self.t)
        return (
            self.a * np.sin(ph),
            self.a * 2 * np.pi / self.lam * np.cos(ph),
            -self.a * 2 * np.pi * self.f * np.cos(ph),
        )


#: the output kernel's kinematics and gaps at the FAPs and GMUs
_KINEMATICS = (
    "z_fap_m",
    "zd_fap_m_s",
    "gap_fap_m",
    "gap_rate_fap_m_s",
    "z_gmu_m",
    "zd_gmu_m_s",
    "zdd_gmu_m_s2",
    "gap_rate_gmu_m_s",
)


@pytest.fixture(scope="module")
def parts():
    mech = VehicleMechanics.from_params()
    return mech, MagnetModel.from_params(mech.half_magnet_kind)


@pytest.mark.parametrize("substeps,i_max", [(1, 75.0), (2, None)])
def test_compiled_step_equals_numpy_path(parts, substeps, i_max):
    mech, mag = parts
    h = 1e-3
    kw = dict(
        substeps=substeps,
        initial_gap_offset_m=1e-3,
        section_loads=[(1, 0.2, 0.0305)],
        current_max_a=i_max,
    )
    subs = {
        True: VehicleSubsystem(mech, mag, 100.0, h, **kw),
        False: oracle.NumpyVehicle(mech, mag, 100.0, h, **kw),
    }
    rng = np.random.default_rng(5)
    u_eq = subs[True].u_eq
    i_range = [np.inf, -np.inf]
    worst = dict.fromkeys(("q", "qd", "phi", "gap", "force", "current") + _KINEMATICS, 0.0)
    scale = {}
    for k in range(60):
        u = u_eq + 900.0 * np.sign(
            rng.uniform(-1, 1, u_eq.size)
        )  # drives currents to the chopper's limits
        outs = {c: s.output(k, WavyRail(k * h)) for c, s in subs.items()}
        for c, s in subs.items():
            s.advance(k, u)
        a, b = subs[True], subs[False]
        i_range = [
            min(i_range[0], outs[False].current_a.min()),
            max(i_range[1], outs[False].current_a.max()),
        ]
        pairs = {
            "q": (a.q, b.q),
            "qd": (a.qd, b.qd),
            "phi": (a.phi, b.phi),
            "gap": (outs[True].gap_gmu_m, outs[False].gap_gmu_m),
            "force": (outs[True].force_n, outs[False].force_n),
            "current": (outs[True].current_a, outs[False].current_a),
        }
        for f in _KINEMATICS:
            pairs[f] = (getattr(outs[True], f), getattr(outs[False], f))
        for key, (x, y) in pairs.items():
            scale[key] = max(scale.get(key, 0.0), np.abs(y).max())
            worst[key] = max(worst[key], np.abs(x - y).max())
    rel = {k: worst[k] / scale[k] for k in worst}
    print(
        f"\nsubsteps {substeps}, i_max {i_max}, currents {i_range[0]:.1f}..{i_range[1]:.1f} A: "
        "max relative difference " + ", ".join(f"{k} {v:.1e}" for k, v in rel.items())
    )
    assert all(v < 1e-11 for v in rel.values()), rel
    assert scale["q"] > 1e-4  # the bodies really moved
    if i_max is not None:
        assert i_range[1] >= i_max  # the chopper's current limit was reached


def test_compiled_chopper_and_magnets_equal_public_methods(parts):
    """The compiled right-hand side's force, flux rate (chopper at its limits) and current =
    MagnetModel.force / rhs / current with the numpy chopper, and = the fused numpy evaluation.
    """
    mech, mag = parts
    sub = VehicleSubsystem(mech, mag, 100.0, 1e-3, current_max_a=40.0)
    rng = np.random.default_rng(9)
    s = mech.s_des_m + rng.uniform(-3e-3, 3e-3, mech.n_hm)
    phi = sub.phi * rng.uniform(0.0, 1.6, mech.n_hm)  # currents from 0 to above the limit
    u = sub.u_eq + rng.uniform(-600.0, 600.0, mech.n_hm)
    w = mech.s_des_m - s  # bodies at rest: the rail sets gaps s
    rest = np.zeros(mech.n_dof)
    qdd, phid, F, s_k, _, cur = sub._rhs(0.0, rest, rest, phi, u, w, 0 * w, u)
    assert np.allclose(s_k, s, rtol=0, atol=1e-17)
    i = mag.current(phi, s)
    assert np.any(i >= 40.0) and np.any(i < 40.0)
    u_applied = oracle.chopper(mag, 40.0, phi, s, u)
    for a, b in (
        (F, mag.force(phi, s)),
        (phid, mag.rhs(phi, u_applied, s)),
        (cur, mag.current(phi, s, u=u)),
    ):
        assert np.abs(a - b).max() <= 1e-15 * np.abs(b).max()
    for a, b in zip((F, phid, cur), oracle.evaluate(mag, phi, s, u, 40.0, u)):
        assert np.abs(a - b).max() <= 1e-15 * np.abs(b).max()


def _random_voltages(sub, rng):
    return sub.u_eq + 900.0 * np.sign(rng.uniform(-1, 1, sub.u_eq.size))


def test_set_state_copies_the_vehicle_into_a_fresh_subsystem(parts):
    """Advance one subsystem, copy its state into a fresh one (set_state): identical outputs."""
    mech, mag = parts
    h = 1e-3
    kw = dict(
        substeps=2, initial_gap_offset_m=1e-3, section_loads=[(1, 0.2, 0.012)], current_max_a=75.0
    )
    a = VehicleSubsystem(mech, mag, 100.0, h, **kw)
    rng = np.random.default_rng(3)
    for k in range(20):
        a.output(k, WavyRail(k * h))
        a.advance(k, _random_voltages(a, rng))
    b = VehicleSubsystem(mech, mag, 100.0, h, **kw)
    q = a.q.copy()
    b.set_state(a.k, q, a.qd, a.phi, a.u_prev)
    q[:] = 0.0  # set_state copied
    with pytest.raises(RuntimeError, match="output first"):
        b.advance(a.k, a.u_prev)
    for k in range(a.k, a.k + 20):  # the section load starts in between
        oa, ob = a.output(k, WavyRail(k * h)), b.output(k, WavyRail(k * h))
        for f in dataclasses.fields(oa):
            assert np.array_equal(getattr(oa, f.name), getattr(ob, f.name)), f.name
        u = _random_voltages(a, rng)
        a.advance(k, u)
        b.advance(k, u)
    assert np.abs(a.q).max() > 1e-4


def test_set_state_checks_shapes(parts):
    mech, mag = parts
    sub = VehicleSubsystem(mech, mag, 100.0, 1e-3)
    good = dict(q=sub.q, qd=sub.qd, phi=sub.phi, u_prev=sub.u_prev)
    for name in good:
        bad = {**good, name: np.zeros(3)}
        with pytest.raises(ValueError, match=name):
            sub.set_state(5, **bad)
    assert sub.k == 0


def test_outputs_say_finite_only_when_every_array_is(parts):
    """The output kernel's finite flag: True for a finite step, unknown (None) once the state
    holds a NaN, and the arrays then show it (the run policy checks them).
    """
    mech, mag = parts
    sub = VehicleSubsystem(mech, mag, 100.0, 1e-3)
    vo = sub.output(0, WavyRail(0.0))
    assert vo.finite is True
    assert all(np.isfinite(getattr(vo, f)).all() for f in _KINEMATICS)
    sub.set_state(
        0, sub.q, sub.qd, np.where(np.arange(mech.n_hm) == 3, np.nan, sub.phi), sub.u_prev
    )
    bad = sub.output(0, WavyRail(0.0))
    assert bad.finite is None
    assert not np.isfinite(bad.force_n[3]) and not np.isfinite(bad.flux[3])


def test_fine_model_outputs_are_those_of_the_fap_gmu_and_pole_rows(parts):
    """With the forces at the poles (fine model) the output kernel reads the rail of the poles
    (after the FAPs' and GMUs') for the forces and that of the FAPs and GMUs for their gaps:
    every gap and rate = its rows' z - w of the moving train, to round-off, on a wavy rail.
    """
    from maglev_vehicle.magnet_fine import FineMagnetModel
    from maglev_vehicle.magnet_params import MagnetParams

    mech, _ = parts
    f = FineMagnetModel(MagnetParams.from_yaml(), mech.half_magnet_kind)
    v = 100.0
    sub = VehicleSubsystem(mech, f, v, 1e-3, initial_gap_offset_m=1e-3, current_max_a=70.0)
    rng = np.random.default_rng(2)
    for k in range(20):
        rail = WavyRail(k * 1e-3)
        vo = sub.output(k, rail)
        sub.advance(k, sub.u_eq + 200.0 * rng.uniform(-1, 1, mech.n_hm))
    q, qd = vo.q, vo.qd
    C_pole = mech.point_rows(f.pole_owner, f.pole_offset_m)
    for C, x, gap, rate in (
        (mech.C_fap, vo.x_fap_m, vo.gap_fap_m, vo.gap_rate_fap_m_s),
        (mech.C_gmu, vo.x_gmu_m, vo.gap_gmu_m, vo.gap_rate_gmu_m_s),
        (C_pole, vo.x_force_m, vo.gap_force_m, None),
    ):
        w, wx, wt = rail.rail_at(x)
        np.testing.assert_allclose(gap, mech.s_des_m + C @ q - w, rtol=0, atol=1e-15)
        if rate is not None:
            np.testing.assert_allclose(rate, C @ qd - (wt + v * wx), rtol=0, atol=1e-13)
    np.testing.assert_allclose(vo.force_n, np.add.reduceat(vo.force_point_n, f.pole_start[:-1]))
    assert vo.finite is True and np.abs(q).max() > 1e-4
