"""Physical failure is a result, not a crash: contact, an actuator held at its limit,
and numerical divergence stop the run as *unstable*, naming half magnet, place, time and speed;
the summary says so; the recorded steps before it are intact.
"""

from __future__ import annotations

import json
import re

import numpy as np
import pytest
import reliability_helpers as H

from maglev_app import launch
from maglev_cosim.scenario import Scenario
from maglev_nodes.sim_clock_node import step_topics

#: a load *reduction* on section 1 lifts its magnets towards the stator; with the contact limit
#: set 10 µm below the nominal gap (and the safe window's lower edge with it) that is contact
CONTACT = {
    "speed_kmh": 100.0,
    "duration_s": 0.1,
    "guideway": "rigid",
    "gap_safe_min_m": 0.00999,
    "gap_contact_m": 0.00999,
    "section_loads": [{"section": 1, "fraction": -0.5, "t_s": 0.02}],
}
CAUSE = re.compile(
    r"^contact at half magnet s(\d)_m\d\d_h\d \(section (\d), x = -?[\d.]+ m\) at t = ([\d.]+) s, "
    r"v = 100 km/h: gap [\d.]+ mm <= contact limit 9\.990 mm$"
)
RESULTS: list[str] = []


def test_contact_stops_a_direct_run_as_unstable_with_the_cause(tmp_path):
    cfg = H.write_scenario(tmp_path / "contact.yaml", **CONTACT)
    r = H.run(H.maglev_cmd(cfg, tmp_path / "run", "direct"))
    assert r.returncode == 1, r.stderr
    assert (
        "Traceback" not in r.stderr and "maglev run: unstable: contact at half magnet" in r.stderr
    )
    summ = json.loads((tmp_path / "run" / "summary.json").read_text())
    m = CAUSE.match(summ["unstable_cause"])
    assert m, summ["unstable_cause"]
    assert m.group(1) == m.group(2) == "1"  # the unloaded section
    assert summ["status"] == "unstable" and summ["stable"] is False
    # the run policy is the bus modes': the contact step is not completed (steps 0..k-1 are)
    assert summ["sim_steps"] == round(float(m.group(3)) / 1e-3)
    RESULTS.append("contact (direct)")
    print(f"\ndirect: {summ['unstable_cause']}")


@pytest.mark.parametrize("stop_on_unsafe", [True, False])
def test_contact_stops_a_bus_run_even_without_stop_on_unsafe(tmp_path, stop_on_unsafe):
    sc = Scenario.from_dict({**CONTACT, "mode": "single", "stop_on_unsafe": stop_on_unsafe})
    res = launch.run_single_nodes(sc, tmp_path)
    assert res.status == "unstable", res.error
    m = CAUSE.match(res.unstable_cause)
    assert m, res.unstable_cause
    k = round(float(m.group(3)) / 1e-3)
    assert res.completed_steps == k  # steps 0..k-1: the contact step is not published
    assert H.assert_step_prefix(res.mcap) == k
    from maglev_app.results import summary_from_mcap

    summ = summary_from_mcap(res.mcap)
    assert summ["stable"] is False and summ["unstable_cause"] == res.unstable_cause
    RESULTS.append(f"contact (single, stop_on_unsafe={stop_on_unsafe})")


def test_actuator_limit_held_past_the_set_time_stops_the_run(tmp_path):
    # starting 8 mm too far away, the controller drives the coils to u_max and the chopper's
    # current
    # limit; the 5 ms hold limit is exceeded long before the gap leaves the safe window (52 ms)
    sc = Scenario.from_dict(
        {
            "speed_kmh": 100.0,
            "duration_s": 0.1,
            "guideway": "rigid",
            "mode": "single",
            "initial_gap_offset_m": 0.008,
            "actuator_limit_hold_s": 0.005,
        }
    )
    res = launch.run_single_nodes(sc, tmp_path)
    assert res.status == "unstable", res.error
    cause = res.unstable_cause
    assert re.match(
        r"^actuator limit held at half magnet s\d_m\d\d_h\d \(section \d, x = -?[\d.]+ m\) at "
        r"t = [\d.]+ s, v = 100 km/h: .* for 0\.00[5-9]\d* s > 0\.005 s$",
        cause,
    ), cause
    assert 5 <= res.completed_steps < 52
    RESULTS.append("actuator limit held")
    print(f"\nactuator: {cause} (after {res.completed_steps} steps)")


@pytest.mark.parametrize("field,k_nan", [("gap_gmu_m", 13), ("qd", 21)])
def test_nan_is_detected_at_the_step_it_appears(tmp_path, monkeypatch, field, k_nan):
    from maglev_vehicle.subsystem import VehicleSubsystem

    orig = VehicleSubsystem.output

    def poisoned(self, k, rail):
        vo = orig(self, k, rail)
        if k == k_nan:
            arr = np.array(getattr(vo, field), dtype=float)
            arr[3] = np.nan
            setattr(vo, field, arr)
            vo.finite = None  # changed after the vehicle made it: no longer known finite
        return vo

    monkeypatch.setattr(VehicleSubsystem, "output", poisoned)
    sc = Scenario.from_dict({**H.SHORT, "mode": "single"})
    res = launch.run_single_nodes(sc, tmp_path)
    assert res.status == "unstable", res.error
    assert (
        "numerical divergence" in res.unstable_cause
        and f"t = {k_nan * 1e-3:.4f} s" in res.unstable_cause
    )
    assert res.completed_steps == k_nan
    assert H.assert_step_prefix(res.mcap) == k_nan
    # nothing non-finite was published or recorded
    from maglev_runtime.recording.reader import read_run

    run = read_run(res.mcap)
    for topic, _ in step_topics(3):
        js = run.joint_state(topic)
        assert all(
            np.all(np.isfinite(getattr(js, f))) for f in ("position", "velocity", "effort")
        ), topic
    RESULTS.append(f"NaN in {field} at step {k_nan}")
    print(f"\nNaN in {field} at step {k_nan}: {res.unstable_cause}")


def test_nan_in_the_direct_scheduler_is_flagged_at_its_step(monkeypatch):
    from maglev_cosim.scheduler import run_single
    from maglev_vehicle.subsystem import VehicleSubsystem

    orig = VehicleSubsystem.output

    def poisoned(self, k, rail):
        if k == 17:  # the state itself: the output kernel's own check must see it
            self.phi = np.where(np.arange(self.phi.size) == 0, np.inf, self.phi)
        return orig(self, k, rail)

    monkeypatch.setattr(VehicleSubsystem, "output", poisoned)
    r = run_single(Scenario.from_dict(H.SHORT))
    assert not r.stable and r.steps_done == 17 and "numerical divergence" in r.unstable_cause
    assert "t = 0.0170 s" in r.unstable_cause
    RESULTS.append("inf in a flux (direct) at step 17")
