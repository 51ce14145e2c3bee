"""The fine, pole-resolved magnet model against closed forms, the coarse model and an
independent solve of its reluctance network: uniform gap = coarse (force, split, current,
energy) over the operating range, an ideal network in closed form on a non-uniform gap, virtual
work, a power balance along a trajectory, a voltage step against the coarse model, Newton's
robustness, and the vehicle at its equilibrium with forces at the poles.
"""

import dataclasses

import numpy as np
import pytest
from scipy.constants import mu_0
from scipy.integrate import solve_ivp
from scipy.optimize import root

from maglev_vehicle.magnet import MagnetModel
from maglev_vehicle.magnet_fine import FineMagnetModel, magnet_model
from maglev_vehicle.magnet_params import MagnetParams
from maglev_vehicle.mechanics import VehicleMechanics
from maglev_vehicle.subsystem import VehicleSubsystem

OFF = dict(saturation=False, fringing=False, leakage=False, eddy_currents=False)
FLAGS = [{}, OFF, dict(saturation=False), dict(leakage=False), dict(eddy_currents=False)]


class FlatRail:
    """A plane rail at rest: w = w_x = w_t = 0 at every x."""

    def rail_at(self, x):
        z = np.zeros(len(x))
        return z, z.copy(), z.copy()


def models(kinds=("standard",), **flags):
    p = MagnetParams.from_yaml(**flags)
    return MagnetModel(p, list(kinds)), FineMagnetModel(p, list(kinds))


def tilted(f, s, slope):
    """Pole gaps of a magnet at mean gap ``s`` [m] pitched by ``slope`` [m/m] (front up)."""
    return f.uniform_gaps(s) + slope * f.pole_offset_m


@pytest.mark.parametrize("flags", FLAGS)
def test_uniform_gap_is_the_coarse_model_over_the_operating_range(flags):
    """Gap 6–14 mm, current 0–70 A: the pole forces split evenly and sum to the coarse force,
    the magnetising current is the coarse static current, the energy the coarse energy (1e-12).
    """
    s = np.repeat(np.linspace(0.006, 0.014, 9), 8)
    i = np.tile(np.linspace(0.0, 70.0, 8), 9)
    c, f = models(["standard"] * s.size, **flags)
    phi = c.flux_from_current(i, s)
    sol = f.pole_solution(phi, f.uniform_gaps(s))
    Fp = sol["force_n"].reshape(s.size, 6)
    Fc = c.force(phi, s)
    np.testing.assert_allclose(Fp.sum(axis=1), Fc, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(Fp, Fp[:, :1] * np.ones(6), rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(sol["magnetising_current_a"], i, rtol=1e-12, atol=1e-10)
    np.testing.assert_allclose(
        f.stored_energy_poles(phi, f.uniform_gaps(s)), c.stored_energy(phi, s), rtol=1e-12
    )
    u = c.resistance_ohm * i + 5.0
    np.testing.assert_allclose(
        f.rhs_poles(phi, u, f.uniform_gaps(s)), c.rhs(phi, u, s), rtol=1e-12, atol=1e-15
    )
    np.testing.assert_allclose(
        f.current_poles(phi, f.uniform_gaps(s), u), c.current(phi, s, u=u), rtol=1e-12, atol=1e-10
    )
    assert np.max(sol["iterations"]) <= 1  # the start is the uniform solution


def test_ideal_network_on_a_non_uniform_gap_in_closed_form():
    """No leakage, fringing or iron: the poles only share the yoke potential, so
    V_k = V_y + σ_k n_p i with Σ P_k V_k = 0 and Σ σ_k P_k V_k = 2 Φ_c (a 2×2 system), and
    F_k = μ0 a V_k² / (2 s_k²).
    """
    _, f = models(**OFF)
    kp = f.params.standard
    s = tilted(f, 0.010, 0.002)  # ±1.3 mm over the half magnet
    s[2] += 0.0007
    phi = np.array([0.05])
    a, n_p, sg = kp.pole_area_m2, kp.turns_per_pole, f.pole_sign
    P = mu_0 * a / s
    A = np.array([[P.sum(), n_p * (sg * P).sum()], [(sg * P).sum(), n_p * P.sum()]])
    vy, i = np.linalg.solve(A, [0.0, 2 * phi[0]])
    V = vy + sg * n_p * i
    sol = f.pole_solution(phi, s)
    np.testing.assert_allclose(sol["force_n"], mu_0 * a * V**2 / (2 * s**2), rtol=1e-12)
    np.testing.assert_allclose(sol["magnetising_current_a"], [i], rtol=1e-12)
    assert sol["iterations"][0] == 1  # linear: one Newton step


def _network_residual(f, phi_c, s):
    """The network of one half magnet in numpy (the oracle: same equations, written as node
    potentials, solved by scipy's hybrid method).
    """
    kp, p = f.params.standard, f.params
    m, sg = kp.poles, f.pole_sign
    w = kp.fringe_edge_length_m * p.fringing
    P = mu_0 * kp.pole_area_m2 / s + mu_0 * w / np.pi * np.log1p(np.pi * kp.fringe_reach_m / s)
    pl = 0.5 * mu_0 * kp.leakage_length_m * p.leakage
    a_fe, ell = kp.iron_area_ratio * kp.pole_area_m2, 0.5 * kp.iron_path_length_m

    def res(z):
        flux, vy, i = z[:m], z[m], z[m + 1]
        h = f.h_iron(flux / a_fe)[0] if p.saturation else 0.0
        V = vy + sg * kp.turns_per_pole * i - ell * h
        leak = np.zeros(m)
        leak[:-1] += pl * (V[:-1] - V[1:])
        leak[1:] += pl * (V[1:] - V[:-1])
        leak[[0, -1]] += 2 * pl * V[[0, -1]]  # the ends' half links to potential 0
        return np.concatenate((flux - P * V - leak, [flux.sum()], [(sg * flux).sum() - 2 * phi_c]))

    return res, P


@pytest.mark.parametrize("seed", range(4))
def test_pole_forces_match_an_independent_network_solve(seed):
    rng = np.random.default_rng(seed)
    c, f = models()
    phi = c.flux_from_current(rng.uniform(10, 60), 0.010)
    s = np.clip(0.010 + rng.normal(0, 0.002, 6), 0.004, 0.02)
    res, P = _network_residual(f, phi[0], s)
    start = np.concatenate((f.pole_sign * 2 * phi[0] / 6, [0.0, 25.0]))
    ref = root(res, start, method="hybr", tol=1e-13)
    assert np.abs(res(ref.x)).max() < 1e-15  # Wb (fluxes ~0.02 Wb)
    sol = f.pole_solution(phi, s)
    np.testing.assert_allclose(sol["flux_wb"], ref.x[:6], rtol=1e-9)
    np.testing.assert_allclose(sol["magnetising_current_a"], ref.x[7:], rtol=1e-9)


@pytest.mark.parametrize("flags", [{}, OFF])
def test_pole_forces_are_the_virtual_work_of_the_network_energy(flags):
    """F_k = ∂W/∂s_k at constant coil flux (central differences, 1e-6)."""
    c, f = models(**flags)
    phi = c.flux_from_current(np.array([35.0]), 0.010)
    s = tilted(f, 0.010, 0.0015)
    s[3] -= 0.0004
    F = f.force_poles(phi, s)
    d = 1e-7
    for k in range(6):
        e = np.zeros(6)
        e[k] = d
        dW = (f.stored_energy_poles(phi, s + e) - f.stored_energy_poles(phi, s - e))[0] / (2 * d)
        assert dW == pytest.approx(F[k], rel=1e-6), k


def test_power_balance_along_a_trajectory():
    """U i = R i² + (G_e/N²) ψ̇² + dW/dt − Σ F_k ṡ_k, integrated over 50 ms of moving,
    pitching gaps and a varying voltage (1e-6 of the input energy).
    """
    c, f = models()
    eq = c.equilibrium(0.010, 30e3)
    N, R, Ge = f.turns[0], f.resistance_ohm[0], f.eddy_conductance_s[0]
    off = f.pole_offset_m

    def gaps(t):
        return 0.010 + 0.002 * np.sin(40 * t) + 0.003 * np.sin(25 * t) * off

    def gap_rates(t):
        return 0.08 * np.cos(40 * t) + 0.075 * np.cos(25 * t) * off

    def volt(t):
        return eq["voltage_v"] + 300 * np.sin(60 * t)

    def rhs(t, y):
        return f.rhs_poles(y[:1], volt(t), gaps(t))

    t = np.linspace(0, 0.05, 2001)
    sol = solve_ivp(rhs, (0, t[-1]), eq["state"], t_eval=t, rtol=1e-11, atol=1e-15)
    assert sol.success
    p_in, p_loss, p_mech = [], [], []
    for tk, phik in zip(t, sol.y[0]):
        u = volt(tk)
        i = f.current_poles([phik], gaps(tk), u)[0]
        psid = N * f.rhs_poles([phik], u, gaps(tk))[0]
        F = f.force_poles([phik], gaps(tk))
        p_in.append(u[0] * i)
        p_loss.append(R * i**2 + Ge / N**2 * psid**2)
        p_mech.append(-(F * gap_rates(tk)).sum())
    W0 = f.stored_energy_poles(sol.y[0][:1], gaps(0.0))[0]
    W1 = f.stored_energy_poles(sol.y[0][-1:], gaps(t[-1]))[0]
    e_in = np.trapezoid(p_in, t)
    rhs_e = np.trapezoid(p_loss, t) + (W1 - W0) + np.trapezoid(p_mech, t)
    assert abs(e_in - rhs_e) <= 1e-6 * np.trapezoid(np.abs(p_in), t)


def test_voltage_step_on_a_level_magnet_is_the_coarse_response_and_a_pitched_one_differs():
    c, f = models()
    eq = c.equilibrium(0.010, 30e3)
    u = eq["voltage_v"] + 100.0
    t = np.linspace(0, 0.05, 51)
    kw = dict(t_eval=t, rtol=1e-11, atol=1e-15)
    yc = solve_ivp(lambda _t, y: c.rhs(y, u, 0.010), (0, t[-1]), eq["state"], **kw).y[0]
    level = f.uniform_gaps(0.010)
    yf = solve_ivp(lambda _t, y: f.rhs_poles(y, u, level), (0, t[-1]), eq["state"], **kw).y[0]
    np.testing.assert_allclose(yf, yc, rtol=1e-9)
    Fc = MagnetModel(c.params, ["standard"] * t.size).force(yc, 0.010)
    assert Fc[-1] > 1.3 * Fc[0]  # the step did something (+36 % in 50 ms)
    pitched = tilted(f, 0.010, 0.002)
    yp = solve_ivp(lambda _t, y: f.rhs_poles(y, u, pitched), (0, t[-1]), eq["state"], **kw).y[0]
    F = f.force_poles(yp[-1:], pitched)
    assert F[-1] > F[0] * 1.3  # the rear poles (smaller gap) pull harder
    moment = (F * f.pole_offset_m).sum()
    assert moment < 0  # ... a nose-down moment about the FAP, which the coarse model lacks


def test_newton_converges_in_3000_random_states():
    """Gaps 0.5–45 mm (clipped to the model's 1–40 mm) per pole and fluxes up to ±6× nominal."""
    c, f = models()
    phi0 = c.equilibrium(0.010, 30e3)["state"][0]
    rng = np.random.default_rng(1)
    n = 3000
    fw = FineMagnetModel(f.params, ["standard"] * n)
    phi = phi0 * rng.uniform(-6, 6, n)
    s = rng.uniform(0.0005, 0.045, fw.n_poles)
    sol = fw.pole_solution(phi, s)  # raises if one does not converge
    assert np.percentile(sol["iterations"], 99) <= 12 and sol["iterations"].max() <= 30
    assert np.all(np.isfinite(sol["force_n"])) and np.all(sol["force_n"] >= 0)


def test_pole_network_is_a_pure_function_of_its_inputs():
    """No warm start: the same inputs give the same bits whatever was solved before."""
    c, f = models(["standard", "bow"])
    phi = c.flux_from_current(np.array([30.0, 40.0]), 0.010)
    s = np.r_[tilted(FineMagnetModel(f.params, ["standard"]), 0.011, 0.001), np.full(6, 0.009)]
    a = f.pole_solution(phi, s)["force_n"]
    f.pole_solution(phi * 3, s * 0.5)
    np.testing.assert_array_equal(f.pole_solution(phi, s)["force_n"], a)


def test_bad_model_name_and_poles_off_the_magnet_are_refused():
    p = MagnetParams.from_yaml()
    with pytest.raises(
        ValueError, match=r"magnet_model = 'medium'; allowed: \['coarse', 'fine'\]"
    ):
        magnet_model("medium", p, ["standard"])
    mech = VehicleMechanics.from_params()
    wide = dataclasses.replace(p.standard, pole_pitch_m=0.4)
    f = FineMagnetModel(p.replace(standard=wide), mech.half_magnet_kind)
    with pytest.raises(ValueError, match="lies off the magnet.*pole_pitch_m"):
        mech.point_rows(f.pole_owner, f.pole_offset_m)
    with pytest.raises(ValueError, match=r"magnet.standard.pole_pitch_m.*allowed \(0.0, 2.0\]"):
        MagnetParams.from_yaml(standard={"pole_pitch_m": -1.0})


def test_vehicle_with_forces_at_the_poles_rests_at_its_equilibrium():
    """Level magnets on a flat rail at the nominal gap: the pole forces are F0/6 each, their
    sums the coarse model's F0, and the train does not move (q̈ = 0 to 1e-9 m/s²).
    """
    mech = VehicleMechanics.from_params()
    p = MagnetParams.from_yaml()
    f = FineMagnetModel(p, mech.half_magnet_kind)

    v = VehicleSubsystem(mech, f, 100.0, 5e-4, current_max_a=70.0)
    vo = v.output(0, FlatRail())
    assert vo.x_force_m.shape == (288,) and vo.force_point_n.shape == (288,)
    np.testing.assert_allclose(vo.force_n, mech.F0, rtol=1e-12)
    np.testing.assert_allclose(vo.force_point_n, mech.F0[f.pole_owner] / 6, rtol=1e-12)
    assert np.abs(vo.qdd).max() < 1e-9
    v.advance(0, v.u_eq)
    vo = v.output(1, FlatRail())
    assert np.abs(vo.gap_gmu_m - 0.010).max() < 1e-12
    # the pole x: 6 per half magnet, one pitch apart, centred on the FAP
    x = vo.x_force_m.reshape(48, 6)
    np.testing.assert_allclose(np.diff(x, axis=1), -0.258, atol=1e-12)
    np.testing.assert_allclose(x.mean(axis=1), vo.x_fap_m, atol=1e-12)


def test_small_signal_dynamics_on_a_level_magnet_are_the_coarse_linearisation():
    """∂F/∂s, ∂F/∂Φ and ∂Φ̇/∂Φ, ∂Φ̇/∂s of the fine model (central differences, uniform gap
    shifts) equal the coarse model's analytic linearisation at 30 and 37 kN (1e-6).
    """
    for F0 in (30e3, 37e3):
        c, f = models()
        lin = c.linearize(0.010, F0)
        phi, u = lin["state"], lin["voltage_v"]
        ds, dphi = 1e-8, 1e-9

        def total(p, s):
            return f.force_per_half_magnet(p, f.uniform_gaps(s))

        def rate(p, s):
            return f.rhs_poles(p, u, f.uniform_gaps(s))

        for fn, key_s, key_phi in (
            (total, "dF_ds", "dF_dstate"),
            (rate, "dstatedot_ds", "dstatedot_dstate"),
        ):
            d_s = (fn(phi, 0.010 + ds) - fn(phi, 0.010 - ds)) / (2 * ds)
            d_p = (fn(phi + dphi, 0.010) - fn(phi - dphi, 0.010)) / (2 * dphi)
            np.testing.assert_allclose(d_s, lin[key_s], rtol=1e-6)
            np.testing.assert_allclose(d_p, lin[key_phi], rtol=1e-6)


def test_a_non_finite_flux_is_reported_as_not_converged():
    """A NaN flux in one half magnet: its pole network does not converge (counted in
    ``newton``, its forces NaN, which the run policy reports as divergence), however ``max``
    treats the NaN residuals (a kernel's division by zero gives NaN too); the others solve as
    before.
    """
    mech = VehicleMechanics.from_params()
    f = FineMagnetModel(MagnetParams.from_yaml(), mech.half_magnet_kind)

    v = VehicleSubsystem(mech, f, 100.0, 5e-4, current_max_a=70.0)
    good = v.output(0, FlatRail())
    assert v.newton[0] == 0 and good.finite
    phi = v.phi.copy()
    phi[5] = np.nan
    v.set_state(0, v.q, v.qd, phi, v.u_prev)
    bad = v.output(0, FlatRail())
    assert v.newton[0] == 1 and bad.finite is None
    assert not np.isfinite(bad.force_n[5]) and np.isfinite(np.delete(bad.force_n, 5)).all()
    np.testing.assert_array_equal(np.delete(bad.force_n, 5), np.delete(good.force_n, 5))


def test_the_network_residual_of_a_non_finite_state_is_infinite():
    """The Newton loop's convergence test sees NaN residuals as infinite (``max`` would keep
    0.0 over a NaN): a singular step, now NaN rather than an exception, is never converged.
    """
    from maglev_vehicle.magnet_fine import _network

    m = 6
    args = dict(
        m=m, phi_c=0.02, P=np.full(m, 1e-6), sg=np.array([1.0, -1, 1, -1, 1, -1]), pl=1e-8,
        a_fe=0.02, ell=0.2, n_p=270.0, sat=True, bh=np.array([1.8, 2.0, 1.0, 5000.0, 10.0]),
    )  # fmt: skip
    bufs = dict(V=np.empty(m), r=np.empty(m + 2), J=np.empty((m + 2, m + 2)), want_j=True)
    fine = _network(np.full(m + 2, 1e-3), *args.values(), *bufs.values())
    assert np.isfinite(fine)
    assert _network(np.full(m + 2, np.nan), *args.values(), *bufs.values()) == np.inf
