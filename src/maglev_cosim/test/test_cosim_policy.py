"""The run policy: when a step is unsafe and when the run stops, one rule for every mode."""

from types import SimpleNamespace

import numpy as np
import pytest

from maglev_cosim.bringup import build_models
from maglev_cosim.policy import RunPolicy, SafetyMonitor
from maglev_cosim.scenario import Scenario
from maglev_cosim.scheduler import run_single
from maglev_interfaces.lockstep import PhysicalFailure

N = 4


def _mech():
    return SimpleNamespace(
        half_magnet_names=[f"s0_m00_h{i}" for i in range(N)],
        half_magnet_section=np.zeros(N, dtype=int),
    )


def _outputs(gap, k=3, **over):
    """A VehicleOutputs-like step with every checked array finite."""
    z = np.zeros(N)
    fields = dict(
        k=k,
        t_s=k * 1e-3,
        x_gmu_m=np.arange(N, dtype=float),
        gap_gmu_m=np.asarray(gap, float),
        gap_rate_gmu_m_s=z,
        gap_fap_m=z + 0.01,
        gap_force_m=z + 0.01,
        z_gmu_m=z,
        zdd_gmu_m_s2=z,
        current_a=z + 30.0,
        force_n=z + 3e4,
        q=np.zeros(6),
        qd=np.zeros(6),
        qdd=np.zeros(6),
        flux=z + 0.01,
        finite=None,  # not known: the monitor checks the arrays
    )
    fields.update(over)
    return SimpleNamespace(**fields)


def _monitor(stop_on_unsafe=True, hold=None, i_max=None, pole_owner=None):
    pol = RunPolicy(0.003, 0.020, 0.0005, stop_on_unsafe, hold, 600.0)
    return SafetyMonitor(pol, _mech(), 1e-3, i_max, np.full(N, 400.0), pole_owner)


def test_safe_step_passes():
    m = _monitor()
    m.check(_outputs([0.01] * N))
    assert m.first_unsafe is None


@pytest.mark.parametrize(
    "gaps,cause",
    [
        ([0.01, 0.01, 0.021, 0.01], r"gap 21\.00 mm above the safe window"),
        ([0.01, 0.0004, 0.01, 0.01], r"contact at half magnet s0_m00_h1"),
    ],
)
def test_a_step_known_finite_is_still_checked_against_the_window_and_contact(gaps, cause):
    """The vehicle's ``finite`` flag spares the finiteness check only: gaps are checked."""
    with pytest.raises(PhysicalFailure, match=cause):
        _monitor().check(_outputs(gaps, finite=True))
    _monitor().check(_outputs([0.01] * N, finite=True))


def test_window_stops_the_run_naming_half_magnet_where_and_when():
    with pytest.raises(
        PhysicalFailure,
        match=r"gap 21\.00 mm above the safe window \[3\.0, 20\.0\] mm at "
        r"half magnet s0_m00_h2 \(section 0, x = 2\.00 m\) at t = 0\.0030 s, v = 600 km/h",
    ):
        _monitor().check(_outputs([0.01, 0.01, 0.021, 0.01]))


def test_without_stop_on_unsafe_the_run_goes_on_and_the_first_unsafe_step_is_kept():
    m = _monitor(stop_on_unsafe=False)
    m.check(_outputs([0.01, 0.0025, 0.01, 0.01], k=5))
    m.check(_outputs([0.01, 0.025, 0.01, 0.01], k=6))
    assert (
        m.first_unsafe.startswith("gap 2.50 mm below the safe window")
        and "t = 0.0050 s" in m.first_unsafe
    )


@pytest.mark.parametrize("stop", [True, False])
def test_contact_and_divergence_always_stop(stop):
    with pytest.raises(
        PhysicalFailure,
        match=r"contact at half magnet s0_m00_h1 .*: gap 0\.400 mm <= contact "
        r"limit 0\.500 mm",
    ):
        _monitor(stop).check(_outputs([0.01, 0.0004, 0.021, 0.01]))
    with pytest.raises(
        PhysicalFailure, match=r"numerical divergence \(non-finite\) at half magnet s0_m00_h3"
    ):
        _monitor(stop).check(_outputs([0.01, 0.01, 0.01, np.nan]))
    with pytest.raises(
        PhysicalFailure, match=r"numerical divergence \(non-finite qd, flux\) at step 3"
    ):
        _monitor(stop).check(_outputs([0.01] * N, qd=np.full(6, np.inf), flux=np.full(N, np.nan)))


def test_contact_at_a_pole_of_the_fine_model_stops_the_run():
    """Fine magnet model (6 force points per half magnet): an end pole touching stops the run
    even while every GMU gap is inside the window; with one force point per half magnet the
    force points are the FAPs and nothing changes.
    """
    poles = np.full(6 * N, 0.01)
    poles[2 * 6 + 5] = 0.0003  # the rear pole of half magnet 2
    with pytest.raises(
        PhysicalFailure,
        match=r"contact at pole 5 of half magnet s0_m00_h2 .*: pole gap 0\.300 mm <= contact",
    ):
        _monitor(pole_owner=np.repeat(np.arange(N), 6)).check(
            _outputs([0.01] * N, gap_force_m=poles)
        )
    m = _monitor()
    m.check(_outputs([0.01] * N, gap_force_m=np.full(N, 0.01)))
    assert m.first_unsafe is None


def test_actuator_limit_held_longer_than_allowed_stops():
    m = _monitor(hold=0.0025, i_max=70.0)
    cur = np.array([30.0, 70.0, 30.0, 30.0])
    for k in range(2):
        m.check(_outputs([0.01] * N, k=k, current_a=cur))
    with pytest.raises(
        PhysicalFailure,
        match=r"actuator limit held at half magnet s0_m00_h1 .*current 70\.0 A "
        r"at the chopper limit 70 A for 0\.0030 s > 0\.0025 s",
    ):
        m.check(_outputs([0.01] * N, k=2, current_a=cur))
    m = _monitor(hold=0.0015)
    m.note_voltages(np.array([0.0, 0.0, -400.0, 0.0]))
    m.check(_outputs([0.01] * N, k=0))
    with pytest.raises(
        PhysicalFailure, match=r"s0_m00_h2 .*voltage at its limit 400 V for 0\.0020 s"
    ):
        m.check(_outputs([0.01] * N, k=1))


def test_direct_run_reports_the_first_unsafe_step_when_it_goes_on():
    """stop_on_unsafe: false: the run completes, is not stable, and names its first unsafe step."""
    sc = Scenario.from_dict(
        {
            "speed_kmh": 100.0,
            "duration_s": 0.05,
            "guideway": "rigid",
            "gap_safe_min_m": 0.009999,
            "gap_safe_max_m": 0.010001,
            "stop_on_unsafe": False,
            "section_loads": [{"section": 1, "fraction": 0.5, "t_s": 0.02}],
        }
    )
    r = run_single(sc)
    assert r.steps_done == build_models(sc).n_steps
    assert not r.stable and "the safe window" in r.unstable_cause
    stopped = run_single(sc.replace(stop_on_unsafe=True))
    assert stopped.unstable_cause == r.unstable_cause and stopped.steps_done < r.steps_done
    # the stopped run holds exactly the completed steps, equal to the continuing run's first ones
    k = stopped.steps_done
    np.testing.assert_array_equal(stopped.series["gap_gmu_m"], r.series["gap_gmu_m"][:k])
