"""summary.json of a run, computed from its recorded MCAP file.

Both execution modes write the same topics, so the same function gives the same
summary for both; it also works on an old bag (a run can always be re-summarised).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from maglev_sim import topics as T
from maglev_sim.metrics import reference_half_magnets, summarize


def summary_from_mcap(path: str | Path, mech=None) -> dict:
    """Fig. 9 metrics of a recorded run.

    ``mech`` (VehicleMechanics) supplies the GMU offsets and the train length; without it
    they are rebuilt from the scenario stored in the file.
    """
    from maglev_sim.recording.reader import read_run
    from maglev_sim.scenario import Scenario

    run = read_run(path, topics={T.T_GAP_GMU, T.T_MOTION_GMU, T.T_MIDSPAN, T.T_STATE})
    scd = dict(run.scenario)
    scd.pop("source", None)
    sc = Scenario.from_dict(scd, source=str(path))
    if mech is None:
        from maglev_sim import bringup

        mech, _ = bringup.build_vehicle(sc)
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
    out = summarize(t_s=gap.times[:k] / 1e9, gap_gmu_m=gap.position[:k], z_gmu_m=mot.position[:k],
                    s_des_m=mech.s_des_m, refs=refs, midspan_max_m=midmax, carbody_acc_m_s2=acc)
    out["recorded_steps"] = int(k)
    return out
