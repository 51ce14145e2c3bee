"""The three roles of the step plan, each a physics core's subsystem behind the plan's phases.

A role's phase method ``phase(k, inputs) -> outputs`` takes the signals the phase consumes
(``{signal: value}``, :mod:`maglev_cosim.plan`) and returns those it produces.  The direct
scheduler and the nodes call exactly these methods, so every mode computes the same numbers;
the vehicle's output phase applies the run policy (:mod:`maglev_cosim.policy`) to every step.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from maglev_control.design import control_every
from maglev_control.mpc import MPCGroup
from maglev_control.subsystem import ControllerOutputs, ControllerSubsystem
from maglev_cosim.bringup import (
    RunModels,
    build_models,
    chopper_current_max_a,
    design_controller,
    gmu_sensor,
)
from maglev_cosim.plan import (
    CONTROLLER,
    FORCES,
    GUIDEWAY,
    MEASUREMENTS,
    RAIL,
    VEHICLE,
    VOLTAGES,
    Measurements,
    PhaseSpec,
)
from maglev_cosim.policy import RunPolicy, SafetyMonitor
from maglev_cosim.scenario import Scenario
from maglev_guideway.subsystem import GuidewayForces, GuidewaySubsystem
from maglev_vehicle.subsystem import VehicleOutputs, VehicleSubsystem

Signals = dict[str, Any]


class GuidewayRole:
    """The guideway (paper Fig. 6, the beam blocks): ``output`` -> rail, ``advance`` <- forces."""

    role = GUIDEWAY

    def __init__(self, models: RunModels) -> None:
        sc = models.scenario
        self.sub = GuidewaySubsystem(
            models.guideway,
            models.h_s,
            rigid=(sc.guideway == "rigid"),
            rigid_before_m=0.0 if sc.approach == "rigid" else None,
            geometry=models.rail_geometry,
        )
        #: (ring beam ids, mid-span deflections [m], their rates [m/s]) at the last output's t_k
        self.midspan: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None

    def output(self, k: int, inputs: Signals) -> Signals:
        rail = self.sub.output(k)
        self.midspan = self.sub.midspan_with_rate()
        return {RAIL: rail}

    def advance(self, k: int, inputs: Signals) -> Signals:
        self.sub.advance(k, inputs[FORCES])
        return {}


class VehicleRole:
    """Vehicle mechanics and magnets (Fig. 6, yellow and green): ``output`` <- rail ->
    measurements and forces, checked by the run policy; ``advance`` <- voltages.
    """

    role = VEHICLE

    def __init__(self, models: RunModels) -> None:
        sc, mech = models.scenario, models.mech
        i_max = chopper_current_max_a(sc)
        loads = [(s.section, s.fraction, s.t_s) for s in sc.section_loads]
        self.sub = VehicleSubsystem(
            mech,
            models.magnets,
            sc.speed_m_s,
            models.h_s,
            substeps=sc.vehicle_substeps or 1,
            x_front0_m=sc.x_front_start_m,
            initial_gap_offset_m=sc.initial_gap_offset_m,
            section_loads=loads,
            current_max_a=i_max,
        )
        self.monitor = SafetyMonitor(
            RunPolicy.of(sc),
            mech,
            models.h_s,
            i_max,
            models.magnets.u_max_v,
            getattr(models.magnets, "pole_owner", None),
        )
        self.n_hm = mech.n_hm
        #: the last output phase's full outputs (for observation and recording)
        self.outputs: VehicleOutputs | None = None
        #: (n_hm,) the voltages of the last advance [V]
        self.voltages: np.ndarray | None = None

    def output(self, k: int, inputs: Signals) -> Signals:
        vo = self.sub.output(k, inputs[RAIL])
        self.outputs = vo
        self.monitor.check(vo)
        return {
            MEASUREMENTS: Measurements(k, vo.gap_gmu_m, vo.zdd_gmu_m_s2, vo.current_a),
            FORCES: GuidewayForces(k, vo.x_force_m, vo.speed_m_s, vo.force_point_n),
        }

    def advance(self, k: int, inputs: Signals) -> Signals:
        u = np.empty(self.n_hm)
        for co in inputs[VOLTAGES]:
            u[co.indices] = co.voltage_v
        self.voltages = u
        self.monitor.note_voltages(u)
        self.sub.advance(k, u)
        return {}


class ControllerRole:
    """One controller group (Fig. 6, blue): ``control`` <- measurements -> the group's voltages.

    The voltages are those applied over the step: the scenario's computation delay
    (``control_delay_steps``) is the controller's own queue (``ControllerSubsystem``). The
    controller reads the GMU signals through the scenario's sensor model (``gmu_sensor``):
    the measurement topics carry the true values (the record of the physics), and the sensor
    reading of a step is a function of the seed and the step alone, so every mode and every
    grouping reads the same numbers.
    """

    role = CONTROLLER

    def __init__(self, models: RunModels, group: int) -> None:
        mpc = design_controller(models, group)
        self.group = int(group)
        self.sub = ControllerSubsystem(
            group,
            models.groups[group],
            mpc,
            control_every(models.mpc_params, models.h_s),
            delay_steps=models.scenario.control_delay_steps,
        )
        self.sensor = gmu_sensor(models.scenario)

    @property
    def mpc(self) -> MPCGroup:
        return self.sub.mpc

    def control(self, k: int, inputs: Signals) -> Signals:
        m: Measurements = inputs[MEASUREMENTS]
        gap, acc = self.sensor.read(k, m.gap_gmu_m, m.acc_gmu_m_s2)
        out: ControllerOutputs = self.sub.output(k, gap, acc, m.current_a)
        return {VOLTAGES: out}


def phase_method(role_obj: Any, spec: PhaseSpec) -> Callable[[int, Signals], Signals]:
    """The bound method of ``role_obj`` that runs phase ``spec``."""
    if role_obj.role != spec.role:
        raise ValueError(f"phase {spec.key} belongs to role {spec.role}, not {role_obj.role}")
    return getattr(role_obj, spec.name)


@dataclass
class Roles:
    """Every role of a run in one process (the direct scheduler's set-up)."""

    models: RunModels
    guideway: GuidewayRole
    vehicle: VehicleRole
    controllers: list[ControllerRole]

    def of(self, role: str) -> list:
        """The instances of ``role`` (one guideway, one vehicle, one controller per group)."""
        return {GUIDEWAY: [self.guideway], VEHICLE: [self.vehicle], CONTROLLER: self.controllers}[
            role
        ]


def build_roles(sc: Scenario, models: RunModels | None = None) -> Roles:
    """All roles of the scenario, on ``models`` (built from ``sc`` if None)."""
    m = models or build_models(sc)
    return Roles(
        m, GuidewayRole(m), VehicleRole(m), [ControllerRole(m, g) for g in range(len(m.groups))]
    )
