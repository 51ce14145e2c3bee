"""summary.json of a run, computed from its recorded MCAP file.

Both bus modes write the same topics, so the same function gives the same summary for
both; it also works on an old or truncated bag (a run can always be re-summarised).  The
fields are those of the direct path's ``maglev_cosim.scheduler.make_summary``; the run's outcome
(status,
unstable cause, error, wall time) comes from the clock's final ``/maglev/run_control``
message, the controller counters from the nodes' final ``/diagnostics``.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from maglev_cosim import bringup
from maglev_cosim.metrics import HalfMagnetLayout, summarize
from maglev_cosim.scenario import Scenario
from maglev_interfaces import topics as T
from maglev_interfaces.lockstep import TOPIC_CONTROL, TOPIC_DIAGNOSTICS, diagnostics_values
from maglev_interfaces.topics import CONTROLLER_NODE, VEHICLE_NODE
from maglev_runtime.recording.reader import read_run
from maglev_vehicle.mechanics import VehicleMechanics

#: summary fields that depend on the machine or the execution mode, not on the simulation
VOLATILE_FIELDS = (
    "wall_time_s",
    "real_time_factor",
    "mode",
    "nodes",
    "discovery_s",
    "exit_codes",
    "layout",
)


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


def _outcome(run, res: dict, diags: dict) -> tuple[str, str | None, str | None]:
    """(status, unstable cause, error) of a recorded run: the clock's final stop message, and for
    a run that went on past an unsafe step (``stop_on_unsafe: false``) the vehicle's report of it.
    """
    status = res.get("status", "completed" if run.complete else "failed")
    cause = res.get("unstable_cause") or diags.get(VEHICLE_NODE, {}).get("first_unsafe")
    if res:
        error = res.get("error")
    else:
        error = None if run.complete else "recording is incomplete (no end record)"
    return status, cause, error


def _controller_totals(diags: dict) -> dict:
    ctl = {n: v for n, v in diags.items() if n.startswith(CONTROLLER_NODE)}
    return {
        "groups": len(ctl),
        "qp_solves": int(sum(int(v.get("mpc_qp_solves", 0)) for v in ctl.values())),
        "failures": int(sum(int(v.get("mpc_failures", 0)) for v in ctl.values())),
    }


def _metrics(run, mech, k: int) -> dict:
    """The Fig. 9 quantities of the first ``k`` recorded steps."""
    gap, mot = run.joint_state(T.T_GAP_GMU), run.joint_state(T.T_MOTION_GMU)
    mid = run.joint_state(T.T_MIDSPAN) if T.T_MIDSPAN in run.topics else None
    st = run.joint_state(T.T_STATE) if T.T_STATE in run.topics else None
    acc = (
        st.effort[:k][:, mech.carbody_heave_dofs()] if st is not None and st.effort.size else None
    )
    midmax = float(np.max(np.abs(mid.position))) if mid is not None and mid.position.size else 0.0
    return summarize(
        t_s=gap.times[:k] / 1e9,
        gap_gmu_m=gap.position[:k],
        z_gmu_m=mot.position[:k],
        s_des_m=mech.s_des_m,
        layout=HalfMagnetLayout.of(mech),
        midspan_max_m=midmax,
        carbody_acc_m_s2=acc,
    )


def summary_from_mcap(path: str | Path, mech: VehicleMechanics | None = None) -> dict:
    """Fig. 9 metrics and the outcome of a recorded run (the fields of a direct run's summary).

    ``mech`` (VehicleMechanics) supplies the GMU offsets and the train length; without it
    they are rebuilt from the scenario stored in the file.
    """
    run = read_run(
        path,
        topics={
            T.T_GAP_GMU,
            T.T_MOTION_GMU,
            T.T_MIDSPAN,
            T.T_STATE,
            TOPIC_CONTROL,
            TOPIC_DIAGNOSTICS,
        },
    )
    sc = Scenario.from_record(run.scenario, source=str(path))
    if mech is None:
        mech, _ = bringup.build_vehicle(sc)
    res, diags = _final_result(run), _final_diagnostics(run)
    status, cause, error = _outcome(run, res, diags)
    gap = run.joint_state(T.T_GAP_GMU)
    # only steps for which every quantity was recorded
    k = min(len(gap.times), len(run.joint_state(T.T_MOTION_GMU).times))
    h = (
        float(sc.step_s)
        if sc.step_s
        else float(gap.times[1] - gap.times[0]) / 1e9
        if k > 1
        else 0.0
    )
    wall = float(res.get("wall_time_s", float("nan")))
    summ = {
        "speed_kmh": sc.speed_kmh,
        "duration_s": sc.duration_s,
        "E_factor": sc.E_factor,
        "guideway": sc.guideway,
        "stable": bool(status == "completed" and cause is None),
        "unstable_cause": cause,
        "status": status,
        "error": error,
    }
    summ.update(_metrics(run, mech, k))
    summ.update(
        {
            "sim_steps": int(k),
            "step_s": h,
            "simulated_s": k * h,
            "wall_time_s": wall,
            "real_time_factor": k * h / wall if wall > 0 else float("inf"),
            "controller": _controller_totals(diags),
            "nodes": {
                n: {key: _num(val) for key, val in v.items()} for n, v in sorted(diags.items())
            },
            "mode": sc.mode,
            "magnet_model": sc.magnet_model,
            "scenario": sc.to_dict(),
            "recorded_steps": int(k),
        }
    )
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
