"""Builds the physics cores of a run from a scenario and the node parameter files.

Every node of the distributed run and the single-process scheduler call these
functions, so that both construct identical objects from identical inputs.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from maglev_sim.scenario import Scenario

G = 9.81


@dataclass
class RunModels:
    scenario: "Scenario"
    h_s: float
    n_steps: int
    beam: object
    guideway: object
    mech: object
    magnets: object
    mpc_params: object
    groups: list


def build_vehicle(sc: Scenario):
    from maglev_vehicle.magnet import MagnetModel
    from maglev_vehicle.mechanics import VehicleMechanics

    over = {}
    if sc.vehicle_file is not None:
        over["vehicle_file"] = sc.vehicle_file
    if sc.payload_factor is not None:
        over["payload_factor"] = sc.payload_factor
    mech = VehicleMechanics.from_params(**over)
    magnets = MagnetModel.from_params(list(mech.half_magnet_kind))
    return mech, magnets


def build_guideway(sc: Scenario, train_length_m: float):
    from maglev_guideway.beam import Beam
    from maglev_guideway.guideway import Guideway
    from maglev_guideway.params import GuidewayParams

    over = {"E_factor": sc.E_factor}
    if sc.n_modes is not None:
        over["n_modes"] = sc.n_modes
    if sc.damping_ratio is not None:
        over["damping_ratio"] = sc.damping_ratio
    params = GuidewayParams.from_yaml(**over)
    beam = Beam(params)
    first = int(np.floor((sc.x_front_start_m - train_length_m) / params.span_m))
    gw = Guideway.for_train(beam, train_length_m, extra_behind=sc.extra_beams_behind, first_beam=first)
    return beam, gw


def build_controller_params(sc: Scenario):
    from maglev_control.params import MPCParams

    return MPCParams.from_yaml()


def step_size(sc: Scenario, mpc_params) -> float:
    return float(sc.step_s if sc.step_s is not None else mpc_params.Ts_s)


def build_groups(sc: Scenario, mech) -> list[np.ndarray]:
    from maglev_control.groups import make_groups

    spec = sc.groups
    if isinstance(spec, str) and spec.isdigit():
        spec = int(spec)
    return make_groups(spec, mech.n_hm, np.asarray(mech.half_magnet_section))


def design_model(mech, magnets, indices: np.ndarray, s_des: float):
    """Linear half-magnet prediction models (x = [s, ṡ, i]) for the given half magnets.

    The "magnetic wheel" view: each half magnet carries the mass m = F0/g it levitates.
    """
    from maglev_control.model import HalfMagnetLinearModel

    idx = np.asarray(indices, dtype=np.int64)
    F0 = np.asarray(mech.F0, dtype=float)
    lin = magnets.linearize(np.full(mech.n_hm, s_des), F0)
    eq = magnets.equilibrium(np.full(mech.n_hm, s_des), F0)
    return HalfMagnetLinearModel(
        m=F0[idx] / G,
        F_s=np.asarray(lin["dF_ds_i"])[idx],
        F_i=np.asarray(lin["dF_di"])[idx],
        L_d=np.asarray(lin["L_d"])[idx],
        psi_s=np.asarray(lin["dpsi_ds"])[idx],
        R=np.asarray(lin["R"])[idx],
        s0=np.full(len(idx), s_des),
        i0=np.asarray(eq["current_a"])[idx],
        u0=np.asarray(eq["voltage_v"])[idx],
        u_max=np.asarray(magnets.u_max_v)[idx],
    )


def build_mpc_group(sc: Scenario, mech, magnets, mpc_params, indices: np.ndarray, h_s: float):
    from maglev_control.mpc import MPCGroup

    params = mpc_params
    if abs(params.Ts_s - h_s) > 1e-15:
        params = params.replace(Ts_s=h_s) if hasattr(params, "replace") else params
    return MPCGroup(params, design_model(mech, magnets, indices, mech.s_des_m), mech.s_des_m)


def build_models(sc: Scenario) -> RunModels:
    mech, magnets = build_vehicle(sc)
    beam, gw = build_guideway(sc, mech.length_m)
    mpc_params = build_controller_params(sc)
    h = step_size(sc, mpc_params)
    n_steps = int(round(sc.duration_s / h))
    groups = build_groups(sc, mech)
    return RunModels(sc, h, n_steps, beam, gw, mech, magnets, mpc_params, groups)
