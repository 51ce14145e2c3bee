"""Tightly coupled reference: guideway + vehicle + magnets as ONE ODE (scipy ``solve_ivp``).

Between two controller samples the whole plant is integrated with an adaptive high-order
method, with the rail under every FAP evaluated from the current modal state of the beams at
every function evaluation and every magnet force applied at its exact moving position.  The
measurement and control phases of a step are the step plan's own (the same role methods and run
policy as every other mode); only the two ``advance`` phases are replaced by this integration.
So the difference between this and the co-simulation is the coupling error of the step
protocol plus the fixed-step integration error (docs/cosim.md).

Meant for short runs (it is 2-3 orders of magnitude slower than the co-simulation).
"""

from __future__ import annotations

import time

import numpy as np
from scipy.integrate import solve_ivp

from maglev_cosim.plan import STEP_PLAN
from maglev_cosim.roles import build_roles
from maglev_cosim.scenario import Scenario
from maglev_cosim.scheduler import SERIES_KEYS, PlanRunner, RunResult
from maglev_guideway.guideway import Guideway
from maglev_guideway.irregularity import RailGeometry
from maglev_interfaces.lockstep import PhysicalFailure
from maglev_vehicle.subsystem import VehicleSubsystem

#: the phases the coupled integration replaces
_ADVANCE = frozenset(p.key for p in STEP_PLAN if p.name == "advance")


class _CoupledPlant:
    """Right-hand side of the coupled ODE y = [q, q̇, Φ, q_beams, q̇_beams]."""

    def __init__(
        self, vsub: VehicleSubsystem, gw: Guideway, rigid: bool, geometry: RailGeometry | None
    ) -> None:
        self.vsub, self.gw, self.rigid, self.geometry = vsub, gw, rigid, geometry
        self.mech = vsub.mech
        self.nb, self.nm = np.shape(gw.q)
        self.omega = np.asarray(gw.beam.omega, dtype=float)
        self.zeta = float(gw.beam.params.damping_ratio)
        self.nd, self.nh = self.mech.n_dof, self.mech.n_hm

    def unpack(self, y: np.ndarray) -> tuple[np.ndarray, ...]:
        nd, nh, nbm = self.nd, self.nh, self.nb * self.nm
        o = 2 * nd + nh
        return (
            y[:nd],
            y[nd : 2 * nd],
            y[2 * nd : o],
            y[o : o + nbm].reshape(self.nb, self.nm),
            y[o + nbm :].reshape(self.nb, self.nm),
        )

    def _modal_at(self, x: np.ndarray):
        """Per force: ring slot (0 where off the ring), on-ring mask, modal w-shape and
        slope-shape.
        """
        L = self.gw.beam.params.span_m
        b = np.floor(x / L).astype(np.int64)
        slot = np.full(len(x), -1)
        for s, bid in enumerate(np.asarray(self.gw.beam_ids)):
            slot[b == bid] = s
        on = slot >= 0
        shp, slope = self.gw.beam.modal_shapes(np.clip(x - b * L, 0.0, L))
        return np.where(on, slot, 0), on, shp, slope

    def x_fap(self, t: float) -> np.ndarray:
        """X [m] of the magnet force points at t: the FAPs, or the fine model's poles."""
        return self.vsub.x_front0 + self.vsub.v * t + self.vsub.force_x_m

    def rhs(self, t: float, y: np.ndarray, u: np.ndarray) -> np.ndarray:
        q, qd, phi, gq, gqd = self.unpack(y)
        x = self.x_fap(t)
        if self.rigid:
            w = wdot = np.zeros(len(x))
        else:
            s, on, shp, slope = self._modal_at(x)
            w = np.einsum("mn,mn->m", shp, gq[s]) * on
            wdot = (
                np.einsum("mn,mn->m", shp, gqd[s])
                + self.vsub.v * np.einsum("mn,mn->m", slope, gq[s])
            ) * on
        if self.geometry is not None:  # the built shape: static, seen at the train speed
            g, gx = self.geometry.rail_at(x)
            w, wdot = w + g, wdot + self.vsub.v * gx
        dq, dqd, dphi, F, _, _ = self.vsub.derivatives(t, q, qd, phi, u, w, wdot)
        gdd = np.zeros((self.nb, self.nm))
        if not self.rigid:
            modal = np.zeros((self.nb, self.nm))
            np.add.at(modal, s, shp * (F * on)[:, None])
            gdd = modal - 2 * self.zeta * self.omega * gqd - self.omega**2 * gq
        return np.concatenate([dq, dqd, dphi, gqd.ravel(), gdd.ravel()])


def run_reference(
    sc: Scenario, rtol: float = 1e-9, atol: float = 1e-12, method: str = "DOP853"
) -> RunResult:
    """The scenario with the plant integrated as one ODE between controller samples."""
    roles = build_roles(sc)
    m, vrole, grole = roles.models, roles.vehicle, roles.guideway
    vsub, gsub, gw = vrole.sub, grole.sub, m.guideway
    plant = _CoupledPlant(vsub, gw, sc.guideway == "rigid", m.rail_geometry)
    runner = PlanRunner(roles)
    series = {key: [] for key in SERIES_KEYS}
    done, cause = m.n_steps, None
    wall0 = time.perf_counter()
    for k in range(m.n_steps):
        try:
            sig = runner.step(k, skip=_ADVANCE)
        except PhysicalFailure as exc:
            done, cause = k, str(exc)
            break
        volts = np.empty(m.mech.n_hm)
        for co in sig["voltages"]:
            volts[co.indices] = co.voltage_v
        for key in SERIES_KEYS:
            series[key].append(volts if key == "voltage_v" else getattr(vrole.outputs, key))
        t0 = k * m.h_s
        y0 = np.concatenate([vsub.q, vsub.qd, vsub.phi, np.ravel(gw.q), np.ravel(gw.qd)])
        sol = solve_ivp(
            plant.rhs, (t0, t0 + m.h_s), y0, method=method, rtol=rtol, atol=atol, args=(volts,)
        )
        if not sol.success:
            raise RuntimeError(f"reference integration failed at t = {t0}: {sol.message}")
        q, qd, phi, gq, gqd = plant.unpack(sol.y[:, -1])
        vsub.set_state(k + 1, q, qd, phi, volts)
        gsub.set_state(k + 1, gq, gqd, float(np.min(plant.x_fap(t0 + m.h_s))))
    cause = cause or vrole.monitor.first_unsafe
    out = {key: np.asarray(val) for key, val in series.items()}
    return RunResult(
        sc,
        done,
        cause is None,
        cause,
        time.perf_counter() - wall0,
        out,
        m,
        [dict(c.mpc.stats) for c in roles.controllers],
    )
