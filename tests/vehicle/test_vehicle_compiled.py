"""Compiled vehicle step (``kernels.py``) = the numpy reference path, to round-off."""
import numpy as np
import pytest

from maglev_vehicle.magnet import MagnetModel
from maglev_vehicle.mechanics import VehicleMechanics
from maglev_vehicle.subsystem import VehicleSubsystem


class WavyRail:
    """A rail with a travelling wave: w = a sin(2 pi (x / lam - f t)), positive down."""

    def __init__(self, t_s, a=2e-3, lam=31.0, f=6.0):
        self.t, self.a, self.lam, self.f = t_s, a, lam, f

    def rail_at(self, x):
        ph = 2 * np.pi * (x / self.lam - self.f * self.t)
        return (self.a * np.sin(ph), self.a * 2 * np.pi / self.lam * np.cos(ph),
                -self.a * 2 * np.pi * self.f * np.cos(ph))


@pytest.fixture(scope="module")
def parts():
    mech = VehicleMechanics.from_params()
    return mech, MagnetModel.from_params(mech.half_magnet_kind)


@pytest.mark.parametrize("substeps,i_max", [(1, 75.0), (2, None)])
def test_compiled_step_equals_numpy_path(parts, substeps, i_max):
    mech, mag = parts
    h = 1e-3
    kw = dict(substeps=substeps, initial_gap_offset_m=1e-3, section_loads=[(1, 0.2, 0.0305)],
              current_max_a=i_max)
    subs = {c: VehicleSubsystem(mech, mag, 100.0, h, compiled=c, **kw) for c in (True, False)}
    rng = np.random.default_rng(5)
    u_eq = subs[True].u_eq
    i_range = [np.inf, -np.inf]
    worst = {"q": 0.0, "qd": 0.0, "phi": 0.0, "gap": 0.0, "force": 0.0, "current": 0.0}
    scale = {}
    for k in range(60):
        u = u_eq + 900.0 * np.sign(rng.uniform(-1, 1, u_eq.size))  # drives currents to the chopper's limits
        outs = {c: s.output(k, WavyRail(k * h)) for c, s in subs.items()}
        for c, s in subs.items():
            s.advance(k, u)
        a, b = subs[True], subs[False]
        i_range = [min(i_range[0], outs[False].current_a.min()), max(i_range[1], outs[False].current_a.max())]
        pairs = {"q": (a.q, b.q), "qd": (a.qd, b.qd), "phi": (a.phi, b.phi),
                 "gap": (outs[True].gap_gmu_m, outs[False].gap_gmu_m),
                 "force": (outs[True].force_n, outs[False].force_n),
                 "current": (outs[True].current_a, outs[False].current_a)}
        for key, (x, y) in pairs.items():
            scale[key] = max(scale.get(key, 0.0), np.abs(y).max())
            worst[key] = max(worst[key], np.abs(x - y).max())
    rel = {k: worst[k] / scale[k] for k in worst}
    print(f"\nsubsteps {substeps}, i_max {i_max}, currents {i_range[0]:.1f}..{i_range[1]:.1f} A: max relative difference " +
          ", ".join(f"{k} {v:.1e}" for k, v in rel.items()))
    assert all(v < 1e-11 for v in rel.values()), rel
    assert scale["q"] > 1e-4                               # the bodies really moved
    if i_max is not None:
        assert i_range[1] >= i_max                         # the chopper's current limit was reached
