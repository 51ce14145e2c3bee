"""The direct scheduler: the step plan's phases called in one process, without a bus.

The fastest mode (``maglev run --mode direct``, the studies): the same role methods as the
nodes, in the order of :data:`maglev_cosim.plan.STEP_PLAN`, with the same run policy, so it gives
the same numbers as the distributed run, step for step.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from maglev_cosim.bringup import RunModels
from maglev_cosim.metrics import HalfMagnetLayout, summarize
from maglev_cosim.plan import GATHERED, STEP_PLAN, PhaseSpec
from maglev_cosim.roles import Roles, Signals, build_roles, phase_method
from maglev_cosim.scenario import Scenario
from maglev_interfaces.lockstep import PhysicalFailure

#: per-step series a direct run keeps (VehicleOutputs fields, plus the applied voltages)
SERIES_KEYS = (
    "t_s",
    "gap_gmu_m",
    "z_gmu_m",
    "current_a",
    "force_n",
    "voltage_v",
    "carbody_acc_m_s2",
    "x_front_m",
)


#: a phase method in, the function to run instead out: ``wrap(spec, instance, role, method)``
PhaseWrap = Callable[[PhaseSpec, int, Any, Callable[[int, Signals], Signals]], Callable]


@dataclass
class StepRecord:
    """What one completed step produced (``run_single(on_step=...)``)."""

    k: int
    rail: object
    vehicle: object
    voltages: np.ndarray
    midspan: tuple


@dataclass
class RunResult:
    """Outcome of a direct run: ``steps_done`` completed steps (an unsafe step is not one)."""

    scenario: Scenario
    steps_done: int
    stable: bool
    unstable_cause: str | None
    wall_time_s: float
    series: dict = field(default_factory=dict)
    models: RunModels | None = None
    controller_stats: list = field(default_factory=list)
    #: wall time of every phase [s] (``run_single(timed=True)``; see :class:`PlanRunner`)
    phase_s: dict = field(default_factory=dict)


class PlanRunner:
    """Runs the step plan on a set of roles, one step at a time.

    ``timed``: accumulate the wall time of every phase of every role instance in
    :attr:`phase_s` (``{"vehicle.output": s, "controller.control[1]": s, ...}``); for profiling.
    ``wrap(spec, i, role, fn)``: a function that runs instead of the phase method ``fn`` of
    instance ``i`` of the role (same signature, e.g. one that also encodes what the phase
    produced); None: the methods themselves.
    """

    def __init__(self, roles: Roles, timed: bool = False, wrap: PhaseWrap | None = None) -> None:
        self.roles = roles
        self.phase_s: dict[str, float] = {}
        bound = []
        for spec in STEP_PLAN:
            objs = roles.of(spec.role)
            fns = [phase_method(r, spec) for r in objs]
            if wrap is not None:
                fns = [wrap(spec, i, r, f) for i, (r, f) in enumerate(zip(objs, fns))]
            if timed:
                names = (
                    [spec.key] if len(fns) == 1 else [f"{spec.key}[{i}]" for i in range(len(fns))]
                )
                fns = [self._timed(f, name) for f, name in zip(fns, names)]
            bound.append((spec, fns))
        self._bound = bound

    def _timed(self, fn, name: str):
        self.phase_s[name] = 0.0

        def run(k: int, ins: Signals) -> Signals:
            t0 = time.perf_counter()
            out = fn(k, ins)
            self.phase_s[name] += time.perf_counter() - t0
            return out

        return run

    def step(self, k: int, skip: frozenset[str] = frozenset()) -> Signals:
        """Every phase of step k in plan order (except the phase keys in ``skip``); returns the
        step's signals.

        Raises PhysicalFailure (from the run policy) when step k is unsafe and the run stops.
        """
        sig: Signals = {}
        for spec, fns in self._bound:
            if spec.key in skip:
                continue
            ins = {s: sig[s] for s in spec.consumes}
            if len(fns) == 1 and not GATHERED.intersection(spec.produces):
                sig.update(fns[0](k, ins))
                continue
            outs = [f(k, ins) for f in fns]
            for s in spec.produces:
                sig[s] = tuple(o[s] for o in outs)
        return sig


def run_single(
    sc: Scenario,
    on_step: Callable[[StepRecord], None] | None = None,
    models: RunModels | None = None,
    keep_series: bool = True,
    timed: bool = False,
    wrap: PhaseWrap | None = None,
) -> RunResult:
    """Run the scenario with direct calls (no bus).  ``on_step(StepRecord)`` sees every completed
    step; ``timed`` times every phase (:attr:`RunResult.phase_s`); ``wrap``: see
    :class:`PlanRunner`.
    """
    roles = build_roles(sc, models)
    m, veh, gw = roles.models, roles.vehicle, roles.guideway
    runner = PlanRunner(roles, timed, wrap)
    series = {key: [] for key in SERIES_KEYS}
    midspan_max, cause, done = 0.0, None, m.n_steps
    t0 = time.perf_counter()
    for k in range(m.n_steps):
        try:
            sig = runner.step(k)
        except PhysicalFailure as exc:
            done, cause = k, str(exc)
            break
        vo, mid = veh.outputs, gw.midspan
        if mid[1].size:
            midspan_max = max(midspan_max, float(np.abs(mid[1]).max()))
        if keep_series:
            for key in SERIES_KEYS:
                series[key].append(veh.voltages if key == "voltage_v" else getattr(vo, key))
        if on_step is not None:
            on_step(StepRecord(k, sig, vo, veh.voltages, mid[:2]))
    wall = time.perf_counter() - t0
    cause = cause or veh.monitor.first_unsafe
    out = {key: np.asarray(val) for key, val in series.items()}
    out["midspan_max_m"] = midspan_max
    return RunResult(
        sc,
        done,
        cause is None,
        cause,
        wall,
        out,
        m,
        [dict(c.mpc.stats) for c in roles.controllers],
        dict(runner.phase_s),
    )


def make_summary(res: RunResult) -> dict:
    """summary.json of a direct run (the fields of a recorded run's summary)."""
    sc, m, s = res.scenario, res.models, res.series
    summ = {
        "speed_kmh": sc.speed_kmh,
        "duration_s": sc.duration_s,
        "E_factor": sc.E_factor,
        "guideway": sc.guideway,
        "stable": bool(res.stable),
        "unstable_cause": res.unstable_cause,
        # as in the bus modes: "unstable" when the run policy stopped the run, else "completed"
        "status": "completed" if res.steps_done == m.n_steps else "unstable",
    }
    summ.update(
        summarize(
            t_s=s["t_s"],
            gap_gmu_m=s["gap_gmu_m"],
            z_gmu_m=s["z_gmu_m"],
            s_des_m=m.mech.s_des_m,
            layout=HalfMagnetLayout.of(m.mech),
            midspan_max_m=s["midspan_max_m"],
            carbody_acc_m_s2=s.get("carbody_acc_m_s2"),
        )
    )
    sim_time = res.steps_done * m.h_s
    summ.update(
        {
            "sim_steps": int(res.steps_done),
            "step_s": m.h_s,
            "simulated_s": sim_time,
            "wall_time_s": res.wall_time_s,
            "real_time_factor": sim_time / res.wall_time_s
            if res.wall_time_s > 0
            else float("inf"),
            "controller": {
                "groups": len(res.controller_stats),
                "qp_solves": int(sum(c.get("qp_solves", 0) for c in res.controller_stats)),
                "failures": int(sum(c.get("failures", 0) for c in res.controller_stats)),
            },
            "mode": "direct",
            "magnet_model": sc.magnet_model,
            "scenario": sc.to_dict(),
        }
    )
    return summ
