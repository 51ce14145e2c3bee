"""The controller's design model, taken from the vehicle: what each half-magnet MPC predicts.

Per half magnet the MPC predicts a linear model x = [Δs, Δṡ, Δi] (``model.HalfMagnetLinearModel``)
linearised at the levitated equilibrium of the physical magnet model.  Its mass and stiffness are
the half magnet's share of its magnet body on the primary suspension, chassis held fixed
(:func:`magnet_on_primary`): the plant a half-magnet controller acts on above the chassis modes.
"""

from __future__ import annotations

import copy
import dataclasses
import functools

import numpy as np

from maglev_vehicle.magnet import MagnetModel
from maglev_vehicle.mechanics import VehicleMechanics

from .model import HalfMagnetLinearModel
from .mpc import MPCGroup
from .params import MPCParams

G = 9.81
DESIGN_KINDS = ("magnet_on_primary", "magnetic_wheel")


def magnet_on_primary(mech: VehicleMechanics) -> tuple[np.ndarray, np.ndarray]:
    """Per half magnet: effective mass [kg] and primary stiffness [N/m] seen at its FAP, (n_hm,)
    each.

    The magnet body's mass and primary-suspension stiffness blocks (chassis held fixed) are
    mapped to the FAP coordinates, z_fap = C_m q_m, by the pseudo-inverse of C_m (exact for a
    standard magnet: 2 FAPs, 2 DOF); the diagonal gives each half magnet's share.

    Parameters
    ----------
    mech : ``maglev_vehicle.mechanics.VehicleMechanics``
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


def design_model(
    mech: VehicleMechanics,
    magnets: MagnetModel,
    indices: np.ndarray,
    s_des: float,
    kind: str = "magnet_on_primary",
) -> HalfMagnetLinearModel:
    """Linear half-magnet prediction models (x = [s, ṡ, i]) for the half magnets ``indices``.

    Parameters
    ----------
    mech : ``maglev_vehicle.mechanics.VehicleMechanics``
    magnets : ``maglev_vehicle.magnet.MagnetModel`` of all half magnets
    indices : (n,) half-magnet indices
    s_des : design gap [m]
    kind : ``"magnet_on_primary"`` (default): the half magnet's share of its magnet body on the
        primary suspension, chassis held fixed: m = effective mass at the FAP, and the primary
        stiffness adds to the magnetic stiffness (F_s + k_p); the chassis and car-body motion enter
        as the disturbance the observer estimates.  ``"magnetic_wheel"``: a point mass
        m = F0/g per half magnet, no suspension: too optimistic about the inertia above the
        primary suspension's frequency (~14 Hz) and unstable on this vehicle at the default
        weights.
    """
    idx = np.asarray(indices, dtype=np.int64)
    F0 = np.asarray(mech.F0, dtype=float)
    lin = magnets.linearize(np.full(mech.n_hm, s_des), F0)
    eq = magnets.equilibrium(np.full(mech.n_hm, s_des), F0)
    if kind == "magnet_on_primary":
        m_eff, k_p = magnet_on_primary(mech)
    elif kind == "magnetic_wheel":
        m_eff, k_p = F0 / G, np.zeros(mech.n_hm)
    else:
        raise ValueError(f"design model kind {kind!r}; allowed: {', '.join(DESIGN_KINDS)}")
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


def integral_action(mech: VehicleMechanics) -> np.ndarray:
    """(n_hm,) bool: which half magnets integrate their gap error (offset-free).

    A magnet body with more half magnets than DOF (the bow magnet: 3 FAPs, heave and pitch)
    cannot have every gap integrate: one combination of the integrators would only shift force
    between the half magnets (an undamped closed-loop mode), and on a curved rail (three GMUs
    never on one straight line) it would wind up.  Its inner half magnets control without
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


def control_every(params: MPCParams, h_s: float) -> int:
    """Co-simulation steps per controller sample.

    The controller samples every Ts; the co-simulation may step finer (Ts/h an integer),
    holding the voltage in between (the chopper's zero-order hold).  ValueError otherwise.
    """
    ratio = params.Ts_s / h_s
    m = int(round(ratio))
    if m < 1 or abs(ratio - m) > 1e-9:
        raise ValueError(
            f"step_s = {h_s!r}: the controller sample time Ts_s = {params.Ts_s!r} must be an "
            f"integer multiple of the co-simulation step (allowed: Ts_s / n, n = 1, 2, ...)"
        )
    return m


def design_mpc_group(
    mech: VehicleMechanics,
    magnets: MagnetModel,
    params: MPCParams,
    indices: np.ndarray,
    delay: int = 0,
    aware: bool = True,
) -> MPCGroup:
    """The offset-free MPC of the half magnets ``indices``, designed on :func:`design_model`.

    Parameters
    ----------
    mech, magnets, params : the vehicle, its magnets and the controller parameters
    indices : (n,) half-magnet indices of the group
    delay : the loop's computation delay [controller samples] (``subsystem.delay_samples``)
    aware : the MPC is designed for that delay (its prediction starts ``delay`` samples ahead
        over the queued voltages; ``mpc.py``), else it is the delay-free design (delay 0; for
        comparison: what ignoring the delay costs)
    """
    idx = np.asarray(indices, dtype=np.int64)
    design = _Design(
        params,
        design_model(mech, magnets, idx, mech.s_des_m),
        float(mech.s_des_m),
        np.asarray(integral_action(mech)[idx], dtype=float),
        delay if aware else 0,
    )
    # a fresh copy of the one designed group: stepping it changes nothing of the cached one
    return copy.deepcopy(_designed(design))


@dataclasses.dataclass(frozen=True, eq=False)
class _Design:
    """The inputs of an :class:`MPCGroup`, equal when their numbers are, bit for bit."""

    params: MPCParams
    model: HalfMagnetLinearModel
    s_des_m: float
    integral: np.ndarray
    delay: int

    @functools.cached_property  # once per design: a cache lookup hashes it and compares it
    def _key(self) -> tuple:
        arrays = [getattr(self.model, f.name) for f in dataclasses.fields(self.model)]
        arrays.append(self.integral)
        numbers = tuple((a.dtype.str, a.shape, a.tobytes()) for a in map(np.asarray, arrays))
        return self.params, self.s_des_m, self.delay, numbers

    def __hash__(self) -> int:
        return hash(self._key)

    def __eq__(self, other: object) -> bool:
        return isinstance(other, _Design) and self._key == other._key


@functools.lru_cache(maxsize=32)
def _designed(design: _Design) -> MPCGroup:
    """The group designed on ``design``, never stepped.

    Designing a group (Riccati equations, condensing, the observer's gains) takes ~30 ms, its
    copy 0.25 ms; a sweep's warm worker, a study or the tests design the same groups run after
    run.  The group is a pure function of these inputs, so a run stays the same function of its
    scenario (``test_a_warm_worker_run_equals_a_fresh_maglev_run``).
    """
    return MPCGroup(
        design.params, design.model, design.s_des_m, design.integral, delay=design.delay
    )
