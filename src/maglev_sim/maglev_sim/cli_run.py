"""``maglev run``: the train at constant speed over the infinite guideway."""
from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from maglev_sim.scenario import Scenario


def register(sub) -> None:
    p = sub.add_parser("run", help="simulate a scenario and write DIR/summary.json (+ recorded data)",
                       description="Simulate the train at constant speed over the infinite elastic guideway, "
                                   "starting from the levitated equilibrium on undeflected beams.")
    p.add_argument("--config", help="scenario YAML file (fields of maglev_sim.scenario.Scenario)")
    p.add_argument("--speed-kmh", type=float, help="train speed [km/h] (default 600)")
    p.add_argument("--duration-s", type=float, help="simulated time [s] (default 3)")
    p.add_argument("--E-factor", dest="E_factor", type=float, help="Young's modulus factor E/E0 (default 1)")
    p.add_argument("--guideway", choices=["elastic", "rigid"], help="guideway model (default elastic)")
    p.add_argument("--groups", help="controller groups: per-section (default), per-magnet, all, or a group size")
    p.add_argument("--mode", choices=["single", "processes"], help="single process or one OS process per node")
    p.add_argument("--step-s", type=float, help="co-simulation step = controller sample time [s]")
    p.add_argument("--initial-gap-offset-m", type=float, help="start every magnet this far off the nominal gap")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--overwrite", action="store_true", help="allow writing into an existing run directory")
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(func=main)


def make_summary(res) -> dict:
    from maglev_sim.metrics import reference_half_magnets, summarize

    sc, m = res.scenario, res.models
    s = res.series
    refs = reference_half_magnets(m.mech.gmu_x_m, m.mech.length_m)
    summ = {
        "speed_kmh": sc.speed_kmh,
        "duration_s": sc.duration_s,
        "E_factor": sc.E_factor,
        "guideway": sc.guideway,
        "stable": bool(res.stable),
        "unstable_cause": res.unstable_cause,
    }
    summ.update(summarize(t_s=s["t_s"], gap_gmu_m=s["gap_gmu_m"], z_gmu_m=s["z_gmu_m"], s_des_m=m.mech.s_des_m,
                          refs=refs, midspan_max_m=s["midspan_max_m"], carbody_acc_m_s2=s.get("carbody_acc_m_s2")))
    sim_time = res.steps_done * m.h_s
    summ.update({
        "sim_steps": int(res.steps_done),
        "step_s": m.h_s,
        "simulated_s": sim_time,
        "wall_time_s": res.wall_time_s,
        "real_time_factor": sim_time / res.wall_time_s if res.wall_time_s > 0 else float("inf"),
        "controller": {
            "groups": len(res.controller_stats),
            "qp_solves": int(sum(c.get("qp_solves", 0) for c in res.controller_stats)),
            "failures": int(sum(c.get("failures", 0) for c in res.controller_stats)),
        },
        "mode": sc.mode,
        "scenario": sc.to_dict(),
    })
    return summ


def main(args) -> int:
    from maglev_sim.cosim.scheduler import run_single

    sc = Scenario.from_sources(args.config, speed_kmh=args.speed_kmh, duration_s=args.duration_s,
                               E_factor=args.E_factor, guideway=args.guideway, groups=args.groups,
                               mode=args.mode, step_s=args.step_s, initial_gap_offset_m=args.initial_gap_offset_m)
    out = Path(args.out)
    if out.exists() and any(out.iterdir()) and not args.overwrite:
        raise ValueError(f"--out {out}: directory exists and is not empty (use --overwrite)")
    out.mkdir(parents=True, exist_ok=True)
    res = run_single(sc)
    summ = make_summary(res)
    (out / "summary.json").write_text(json.dumps(summ, indent=2, sort_keys=False))
    np.savez_compressed(out / "timeseries.npz", **{k: v for k, v in res.series.items() if isinstance(v, np.ndarray)})
    if not args.quiet:
        print(json.dumps({k: v for k, v in summ.items() if k != "scenario"}, indent=2))
    return 0 if summ["stable"] else 1
