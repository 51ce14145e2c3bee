"""Single-process lock-step scheduler of the co-simulation subsystems.

Order of data flow within step k (docs/cosim.md):

1. guideway.output(k)                 -> nodal coordinates/velocities at t_k      (signal 1)
2. vehicle.output(k, rail_k)          -> gaps, accelerations, currents, forces   (2-6, 8, 9, 11)
3. controller_g.output(k, meas_k)     -> voltages of group g                      (7)
4. guideway.advance(k, forces_k)      -> beams at t_{k+1}, boundaries moved
5. vehicle.advance(k, voltages_k)     -> vehicle and magnets at t_{k+1}

Steps 3 and 4 are independent (the distributed run does them in parallel).
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from maglev_guideway.subsystem import GuidewayForces, GuidewaySubsystem
from maglev_control.subsystem import ControllerSubsystem
from maglev_vehicle.subsystem import VehicleSubsystem

from maglev_sim import bringup
from maglev_sim.runtime import all_finite
from maglev_sim.scenario import Scenario


@dataclass
class StepRecord:
    """What one step produced, for recording and metrics."""

    k: int
    rail: object
    vehicle: object
    voltages: np.ndarray
    midspan: tuple


@dataclass
class RunResult:
    scenario: Scenario
    steps_done: int
    stable: bool
    unstable_cause: str | None
    wall_time_s: float
    series: dict = field(default_factory=dict)
    models: object = None
    controller_stats: list = field(default_factory=list)


def build_subsystems(sc: Scenario, models=None):
    m = models or bringup.build_models(sc)
    gsub = GuidewaySubsystem(m.guideway, m.h_s, rigid=(sc.guideway == "rigid"),
                             rigid_before_m=0.0 if sc.approach == "rigid" else None)
    substeps = sc.vehicle_substeps or 1
    loads = [(s.section, s.fraction, s.t_s) for s in sc.section_loads]
    vsub = VehicleSubsystem(m.mech, m.magnets, sc.speed_m_s, m.h_s, substeps=substeps,
                            x_front0_m=sc.x_front_start_m, initial_gap_offset_m=sc.initial_gap_offset_m,
                            section_loads=loads,
                            current_max_a=bringup.chopper_current_max_a(sc))
    every = bringup.control_every(m.mpc_params, m.h_s)
    csubs = [ControllerSubsystem(g, idx, bringup.build_mpc_group(sc, m.mech, m.magnets, m.mpc_params, idx, m.h_s),
                                 every) for g, idx in enumerate(m.groups)]
    for c in csubs:
        c.mpc.reset()
    return m, gsub, vsub, csubs


def safety_check(sc: Scenario, vo, mech) -> str | None:
    """None when the step is safe, else a message naming the half magnet, where and when."""
    gaps = vo.gap_gmu_m
    if not all_finite(gaps, vo.force_n):
        bad = int(np.flatnonzero(~np.isfinite(gaps) | ~np.isfinite(vo.force_n))[0])
        return f"numerical divergence (non-finite) at half magnet {mech.half_magnet_names[bad]} at t = {vo.t_s:.4f} s"
    lo = gaps < sc.gap_safe_min_m
    hi = gaps > sc.gap_safe_max_m
    if lo.any() or hi.any():
        contact = gaps <= getattr(sc, "gap_contact_m", 0.0)
        # contact (the mechanical limit) is named first: it is the physical cause, the window its symptom
        i = int(np.flatnonzero(contact)[0]) if contact.any() else int(np.flatnonzero(lo | hi)[0])
        where = (f"half magnet {mech.half_magnet_names[i]} (section {int(mech.half_magnet_section[i])}, "
                 f"x = {vo.x_gmu_m[i]:.2f} m) at t = {vo.t_s:.4f} s, v = {sc.speed_kmh:g} km/h")
        if contact[i]:
            return (f"contact at {where}: gap {gaps[i]*1e3:.3f} mm <= contact limit "
                    f"{getattr(sc, 'gap_contact_m', 0.0)*1e3:.3f} mm")
        what = "below" if lo[i] else "above"
        return (f"gap {gaps[i]*1e3:.2f} mm {what} the safe window [{sc.gap_safe_min_m*1e3:.1f}, "
                f"{sc.gap_safe_max_m*1e3:.1f}] mm at {where}")
    return None


SERIES_KEYS = ("t_s", "gap_gmu_m", "z_gmu_m", "current_a", "force_n", "voltage_v", "carbody_acc_m_s2",
               "x_front_m")


def measure_and_control(k: int, sc: Scenario, gsub, vsub, csubs, mech):
    """Steps 1-3 of the protocol for step k: rail state, vehicle outputs, every group's voltages.

    Returns (rail, vehicle outputs, voltages (n_hm,), safety cause or None).
    """
    rail = gsub.output(k)
    vo = vsub.output(k, rail)
    cause = safety_check(sc, vo, mech)
    volts = np.empty(mech.n_hm)
    for c in csubs:
        co = c.output(k, vo.gap_gmu_m, vo.zdd_gmu_m_s2, vo.current_a)
        volts[co.indices] = co.voltage_v
    return rail, vo, volts, cause


def append_series(series: dict, vo, volts) -> None:
    for key in SERIES_KEYS:
        series[key].append(volts if key == "voltage_v" else getattr(vo, key))


def run_single(sc: Scenario, on_step=None, models=None, keep_series: bool = True) -> RunResult:
    """Run the scenario with direct calls (no bus).  ``on_step(StepRecord)`` sees every step."""
    m, gsub, vsub, csubs = build_subsystems(sc, models)
    series = {k: [] for k in SERIES_KEYS}
    series["midspan"] = []
    stable, cause = True, None
    t0 = time.perf_counter()
    k = 0
    for k in range(m.n_steps):
        rail, vo, volts, cause = measure_and_control(k, sc, gsub, vsub, csubs, m.mech)
        stable = stable and cause is None
        mid = gsub.midspan()
        if keep_series:
            append_series(series, vo, volts)
            series["midspan"].append(mid)
        if on_step is not None:
            on_step(StepRecord(k, rail, vo, volts, mid))
        if cause is not None and sc.stop_on_unsafe:
            break
        gsub.advance(k, GuidewayForces(k, vo.x_fap_m, vo.speed_m_s, vo.force_n))
        vsub.advance(k, volts)
    wall = time.perf_counter() - t0
    done = k + 1 if m.n_steps else 0
    out = {key: np.asarray(val) for key, val in series.items() if key != "midspan"}
    out["midspan_max_m"] = gsub.midspan_max_m
    res = RunResult(sc, done, stable, cause, wall, out, m, [dict(c.mpc.stats) for c in csubs])
    return res
