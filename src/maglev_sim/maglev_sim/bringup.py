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
    vfile, mfile = vehicle_param_files(sc)
    mech = VehicleMechanics.from_params(vfile, **over)
    magnets = MagnetModel.from_params(list(mech.half_magnet_kind), mfile)
    return mech, magnets


def vehicle_param_files(sc: Scenario) -> tuple[str | None, str | None]:
    """(vehicle_node file, magnet file) among the scenario's vehicle parameter files.

    Both are ``vehicle_node`` ROS 2 parameter files; the magnet one has ``magnet.*`` parameters.
    """
    import yaml

    vfile = mfile = None
    for f in sc.vehicle_params:
        try:
            doc = yaml.safe_load(open(f)) or {}
        except (OSError, yaml.YAMLError) as exc:
            raise ValueError(f"{f}: cannot read vehicle parameter file ({exc})") from None
        params = (doc.get("vehicle_node") or {}).get("ros__parameters") or {}
        if any(str(k).startswith("magnet") for k in params):
            mfile = f
        else:
            vfile = f
    return vfile, mfile


def chopper_current_max_a(sc: Scenario) -> float | None:
    from maglev_vehicle.mechanics import read_node_params

    p = read_node_params(vehicle_param_files(sc)[0])
    v = p.get("chopper_current_max_a")
    if v is None:
        return None
    v = float(v)
    if not (v > 0 and np.isfinite(v)):
        raise ValueError(f"vehicle_node.chopper_current_max_a = {v!r} is out of range (0, inf)")
    return v


def build_guideway(sc: Scenario, train_length_m: float):
    from maglev_guideway.beam import Beam
    from maglev_guideway.guideway import Guideway
    from maglev_guideway.params import GuidewayParams

    over = {"E_factor": sc.E_factor}
    if sc.n_modes is not None:
        over["n_modes"] = sc.n_modes
    if sc.damping_ratio is not None:
        over["damping_ratio"] = sc.damping_ratio
    params = GuidewayParams.from_yaml(sc.guideway_params, **over)
    beam = Beam(params)
    x_rear = sc.x_front_start_m - train_length_m
    if sc.approach == "rigid":
        x_rear = max(x_rear, 0.0)
    first = int(np.floor(x_rear / params.span_m)) - sc.extra_beams_behind
    gw = Guideway.for_train(beam, train_length_m, extra_behind=sc.extra_beams_behind, first_beam=first)
    return beam, gw


def build_controller_params(sc: Scenario):
    from maglev_control.params import MPCParams

    return MPCParams.from_yaml(sc.controller_params)


def step_size(sc: Scenario, mpc_params) -> float:
    return float(sc.step_s if sc.step_s is not None else mpc_params.Ts_s)


def build_groups(sc: Scenario, mech) -> list[np.ndarray]:
    from maglev_control.groups import make_groups

    spec = sc.groups
    if isinstance(spec, str) and spec.isdigit():
        spec = int(spec)
    return make_groups(spec, mech.n_hm, np.asarray(mech.half_magnet_section))


def magnet_on_primary(mech) -> tuple[np.ndarray, np.ndarray]:
    """Per half magnet: effective mass [kg] and primary stiffness [N/m] seen at its FAP.

    The magnet body's mass and primary-suspension stiffness blocks (chassis held fixed)
    are mapped to the FAP coordinates, z_fap = C_m q_m, by the pseudo-inverse of C_m
    (exact for a standard magnet: 2 FAPs, 2 DOF); the diagonal gives each half magnet's
    share.  This is the plant a half-magnet controller acts on above the chassis modes.
    """
    n = mech.n_hm
    m_eff = np.zeros(n)
    k_eff = np.zeros(n)
    mag = np.asarray(mech.half_magnet_magnet)
    for b in np.unique(mag):
        hm = np.flatnonzero(mag == b)
        dofs = np.flatnonzero(np.abs(mech.C_fap[hm]).sum(axis=0) > 0)
        Cm = mech.C_fap[np.ix_(hm, dofs)]
        P = np.linalg.pinv(Cm)  # (dofs, hm)
        m_eff[hm] = np.diag(P.T @ mech.M[np.ix_(dofs, dofs)] @ P)
        k_eff[hm] = np.diag(P.T @ mech.K[np.ix_(dofs, dofs)] @ P)
    return m_eff, k_eff


def design_model(mech, magnets, indices: np.ndarray, s_des: float, kind: str = "magnet_on_primary"):
    """Linear half-magnet prediction models (x = [s, ṡ, i]) for the given half magnets.

    ``kind``:
    * ``"magnet_on_primary"`` (default): the half magnet's share of its magnet body on the
      primary suspension, chassis held fixed: m = effective mass at the FAP, and the
      primary stiffness adds to the magnetic stiffness (F_s + k_p).  The chassis and car
      body motion enter as the disturbance the observer estimates.
    * ``"magnetic_wheel"``: a point mass m = F0/g per half magnet (the levitated share),
      no suspension — too optimistic about the inertia above the primary suspension's
      frequency (~14 Hz) and unstable on this vehicle at the default weights.
    """
    from maglev_control.model import HalfMagnetLinearModel

    idx = np.asarray(indices, dtype=np.int64)
    F0 = np.asarray(mech.F0, dtype=float)
    lin = magnets.linearize(np.full(mech.n_hm, s_des), F0)
    eq = magnets.equilibrium(np.full(mech.n_hm, s_des), F0)
    if kind == "magnet_on_primary":
        m_eff, k_p = magnet_on_primary(mech)
    elif kind == "magnetic_wheel":
        m_eff, k_p = F0 / G, np.zeros(mech.n_hm)
    else:
        raise ValueError(f"design model kind {kind!r}; allowed: magnet_on_primary, magnetic_wheel")
    return HalfMagnetLinearModel(
        m=m_eff[idx],
        F_s=np.asarray(lin["dF_ds_i"])[idx] + k_p[idx],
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

    control_every(mpc_params, h_s)  # validates the step ratio
    integral = integral_action(mech)[np.asarray(indices, dtype=np.int64)]
    return MPCGroup(mpc_params, design_model(mech, magnets, indices, mech.s_des_m), mech.s_des_m, integral)


def integral_action(mech) -> np.ndarray:
    """(n_hm,) bool: which half magnets integrate their gap error (offset-free).

    A magnet body with more half magnets than DOF (the bow magnet: 3 FAPs, heave and pitch)
    cannot have every gap integrate: one combination of the integrators would only shift force
    between the half magnets (an undamped closed-loop mode), and on a curved rail — three GMUs
    never on one straight line — it would wind up.  Its inner half magnets control without
    integral action; the two outer ones remove the offset of the body's heave and pitch.
    """
    out = np.ones(mech.n_hm, dtype=bool)
    mag = np.asarray(mech.half_magnet_magnet)
    for b in np.unique(mag):
        hm = np.flatnonzero(mag == b)
        if len(hm) > 2:
            order = hm[np.argsort(np.asarray(mech.fap_x_m)[hm])]
            out[order[1:-1]] = False
    return out


def control_every(mpc_params, h_s: float) -> int:
    """Macro steps per controller sample: the controller samples every Ts, the co-simulation
    may step finer (Ts/h an integer), holding the voltage in between (the chopper's ZOH)."""
    ratio = mpc_params.Ts_s / h_s
    m = int(round(ratio))
    if m < 1 or abs(ratio - m) > 1e-9:
        raise ValueError(f"step_s = {h_s!r}: the controller sample time Ts_s = {mpc_params.Ts_s!r} must be "
                         f"an integer multiple of the co-simulation step (allowed: Ts_s / n, n = 1, 2, ...)")
    return m


def build_models(sc: Scenario) -> RunModels:
    mech, magnets = build_vehicle(sc)
    beam, gw = build_guideway(sc, mech.length_m)
    mpc_params = build_controller_params(sc)
    h = step_size(sc, mpc_params)
    n_steps = int(round(sc.duration_s / h))
    groups = build_groups(sc, mech)
    return RunModels(sc, h, n_steps, beam, gw, mech, magnets, mpc_params, groups)
