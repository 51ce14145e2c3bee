"""summary.json of a run, computed from its recorded MCAP file.

Both bus modes write the same topics, so the same function gives the same summary for
both; it also works on an old or truncated bag (a run can always be re-summarised).  The
fields are those of the direct path's ``cli_run.make_summary``; the run's outcome (status,
unstable cause, error, wall time) comes from the clock's final ``/maglev/run_control``
message, the controller counters from the nodes' final ``/diagnostics``.
"""
from __future__ import annotations

import json
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from maglev_sim import topics as T
from maglev_sim.metrics import reference_half_magnets, summarize
from maglev_sim.runtime import TOPIC_CONTROL, TOPIC_DIAGNOSTICS, diagnostics_values

#: summary fields that depend on the machine or the execution mode, not on the simulation
VOLATILE_FIELDS = ("wall_time_s", "real_time_factor", "mode", "nodes", "discovery_s", "exit_codes")


def _final_result(run) -> dict:
    if TOPIC_CONTROL not in run.topics or not len(run[TOPIC_CONTROL]):
        return {}
    try:
        return json.loads(run[TOPIC_CONTROL].messages[-1].data)
    except ValueError:
        return {}


def _final_diagnostics(run) -> dict[str, dict[str, str]]:
    out: dict[str, dict[str, str]] = {}
    if TOPIC_DIAGNOSTICS not in run.topics:
        return out
    for msg in run[TOPIC_DIAGNOSTICS].messages:
        out.update(diagnostics_values(msg))  # later messages of a node replace earlier ones
    return out


def _first_unsafe(sc, run, mech, k: int) -> str | None:
    """The direct scheduler's safety message for the first recorded step outside the safe window."""
    from maglev_sim.cosim.scheduler import safety_check

    gap = run.joint_state(T.T_GAP_GMU)
    g = gap.position[:k]
    bad = ~np.isfinite(g) | (g < sc.gap_safe_min_m) | (g > sc.gap_safe_max_m)
    rows = np.flatnonzero(bad.any(axis=1))
    if rows.size == 0:
        return None
    i = int(rows[0])
    force = run.joint_state(T.T_FORCE).effort[i]
    x_gmu = run.joint_state(T.T_RAIL_GMU).velocity[i]
    vo = SimpleNamespace(gap_gmu_m=g[i], force_n=force, t_s=gap.times[i] / 1e9, x_gmu_m=x_gmu)
    return safety_check(sc, vo, mech)


def summary_from_mcap(path: str | Path, mech=None) -> dict:
    """Fig. 9 metrics and the outcome of a recorded run (same fields as ``make_summary``).

    ``mech`` (VehicleMechanics) supplies the GMU offsets and the train length; without it
    they are rebuilt from the scenario stored in the file.
    """
    from maglev_sim.recording.reader import read_run
    from maglev_sim.scenario import Scenario

    run = read_run(path, topics={T.T_GAP_GMU, T.T_MOTION_GMU, T.T_MIDSPAN, T.T_STATE, T.T_FORCE, T.T_RAIL_GMU,
                                 TOPIC_CONTROL, TOPIC_DIAGNOSTICS})
    scd = dict(run.scenario)
    scd.pop("source", None)
    sc = Scenario.from_dict(scd, source=str(path))
    if mech is None:
        from maglev_sim import bringup

        mech, _ = bringup.build_vehicle(sc)
    res = _final_result(run)
    gap = run.joint_state(T.T_GAP_GMU)
    mot = run.joint_state(T.T_MOTION_GMU)
    mid = run.joint_state(T.T_MIDSPAN) if T.T_MIDSPAN in run.topics else None
    st = run.joint_state(T.T_STATE) if T.T_STATE in run.topics else None
    # only steps for which every quantity was recorded
    k = min(len(gap.times), len(mot.times))
    refs = reference_half_magnets(mech.gmu_x_m, mech.length_m)
    acc = None
    if st is not None and st.effort.size:
        acc = st.effort[:k][:, mech.carbody_heave_dofs()]
    midmax = float(np.max(np.abs(mid.position))) if mid is not None and mid.position.size else 0.0
    status = res.get("status", "completed" if run.complete else "failed")
    cause = res.get("unstable_cause")
    if cause is None and k:
        cause = _first_unsafe(sc, run, mech, k)  # stop_on_unsafe: false runs continue past the window
    h = float(sc.step_s) if sc.step_s else float(gap.times[1] - gap.times[0]) / 1e9 if k > 1 else 0.0
    diags = _final_diagnostics(run)
    ctl = {n: v for n, v in diags.items() if n.startswith("controller_node")}
    wall = float(res.get("wall_time_s", float("nan")))
    summ = {
        "speed_kmh": sc.speed_kmh,
        "duration_s": sc.duration_s,
        "E_factor": sc.E_factor,
        "guideway": sc.guideway,
        "stable": bool(status == "completed" and cause is None),
        "unstable_cause": cause,
        "status": status,
        "error": res.get("error") if res else (None if run.complete else "recording is incomplete (no end record)"),
    }
    summ.update(summarize(t_s=gap.times[:k] / 1e9, gap_gmu_m=gap.position[:k], z_gmu_m=mot.position[:k],
                          s_des_m=mech.s_des_m, refs=refs, midspan_max_m=midmax, carbody_acc_m_s2=acc))
    sim_time = k * h
    summ.update({
        "sim_steps": int(k),
        "step_s": h,
        "simulated_s": sim_time,
        "wall_time_s": wall,
        "real_time_factor": sim_time / wall if wall > 0 else float("inf"),
        "controller": {
            "groups": len(ctl),
            "qp_solves": int(sum(int(v.get("mpc_qp_solves", 0)) for v in ctl.values())),
            "failures": int(sum(int(v.get("mpc_failures", 0)) for v in ctl.values())),
        },
        "nodes": {n: {key: _num(val) for key, val in v.items()} for n, v in sorted(diags.items())},
        "mode": sc.mode,
        "scenario": sc.to_dict(),
    })
    summ["recorded_steps"] = int(k)
    return summ


def _num(v: str):
    try:
        return int(v)
    except ValueError:
        try:
            return float(v)
        except ValueError:
            return v


def comparable(summary: dict) -> dict:
    """A summary without the fields that depend on machine and mode (for equality checks)."""
    out = {k: v for k, v in summary.items() if k not in VOLATILE_FIELDS}
    if "scenario" in out:
        out["scenario"] = {k: v for k, v in out["scenario"].items() if k not in ("mode", "source")}
    return out
