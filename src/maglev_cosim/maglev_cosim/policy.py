"""The run policy: when a step is unsafe and when the run stops, the same in every mode.

A step k is checked by the vehicle's output phase, before anything of it is passed on:

* a non-finite value in the vehicle's outputs (numerical divergence) stops the run;
* a gap at or below ``gap_contact_m`` (contact, the mechanical limit) stops the run, whatever
  ``stop_on_unsafe`` says;
* a gap outside the safe window ``[gap_safe_min_m, gap_safe_max_m]`` makes the run unstable; it
  stops the run when ``stop_on_unsafe`` (default), otherwise the run goes on and the first such
  step is reported as the unstable cause;
* with ``actuator_limit_hold_s`` set, a half magnet whose current sits at the chopper limit, or
  whose voltage at ``u_max``, for longer than that stops the run (the magnet cannot be
  controlled any more).

A stop raises :class:`~maglev_interfaces.lockstep.PhysicalFailure` with the cause: the step is
not completed (completed are steps 0..k-1), the run ends as ``unstable``.  Causes name the half
magnet, its section, x, t and the speed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from maglev_cosim.scenario import Scenario
from maglev_interfaces.lockstep import PhysicalFailure, all_finite
from maglev_vehicle.mechanics import VehicleMechanics
from maglev_vehicle.subsystem import VehicleOutputs

#: relative tolerance of "at the limit" for currents and voltages
LIMIT_RTOL = 1e-6
#: the vehicle outputs checked for finiteness, with the names a cause uses
_CHECKED = (
    ("gap_gmu_m", "gap"),
    ("gap_rate_gmu_m_s", "gap rate"),
    ("gap_fap_m", "gap FAP"),
    ("z_gmu_m", "z"),
    ("zdd_gmu_m_s2", "z acc"),
    ("current_a", "current"),
    ("force_n", "force"),
    ("q", "q"),
    ("qd", "qd"),
    ("qdd", "qdd"),
    ("flux", "flux"),
)


@dataclass(frozen=True)
class RunPolicy:
    """The stop rules of a run (fields of :class:`~maglev_cosim.scenario.Scenario`)."""

    gap_safe_min_m: float
    gap_safe_max_m: float
    gap_contact_m: float
    stop_on_unsafe: bool
    actuator_limit_hold_s: float | None
    speed_kmh: float

    @classmethod
    def of(cls, sc: Scenario) -> "RunPolicy":
        return cls(
            sc.gap_safe_min_m,
            sc.gap_safe_max_m,
            sc.gap_contact_m,
            sc.stop_on_unsafe,
            sc.actuator_limit_hold_s,
            sc.speed_kmh,
        )


class SafetyMonitor:
    """Applies a :class:`RunPolicy` to the vehicle's outputs, step by step.

    Parameters
    ----------
    policy : the stop rules
    mech : ``maglev_vehicle.mechanics.VehicleMechanics`` (half-magnet names and sections)
    h_s : step [s]
    current_max_a : chopper current limit [A] (None: none)
    u_max_v : (n_hm,) voltage limits [V]
    pole_owner : (n_poles,) half magnet of every pole of the fine magnet model (None: coarse)
    """

    def __init__(
        self,
        policy: RunPolicy,
        mech: VehicleMechanics,
        h_s: float,
        current_max_a: float | None,
        u_max_v: np.ndarray,
        pole_owner: np.ndarray | None = None,
    ) -> None:
        self.policy = policy
        self._pole_owner = None if pole_owner is None else np.asarray(pole_owner)
        self.names = list(mech.half_magnet_names)
        self.sections = np.asarray(mech.half_magnet_section)
        self.h_s = float(h_s)
        self.i_max = current_max_a
        n = len(self.names)
        self.u_max = np.asarray(u_max_v, dtype=float) * np.ones(n)
        self._u_at_limit = np.zeros(n, dtype=bool)
        self._limit_steps = np.zeros(n, dtype=np.int64)
        #: the first unsafe step's cause in a run that goes on (``stop_on_unsafe: false``)
        self.first_unsafe: str | None = None

    def _where(self, i: int, vo: VehicleOutputs) -> str:
        return (
            f"half magnet {self.names[i]} (section {int(self.sections[i])}, x = "
            f"{vo.x_gmu_m[i]:.2f} m) "
            f"at t = {vo.t_s:.4f} s, v = {self.policy.speed_kmh:g} km/h"
        )

    def _pole_contact(self, vo: VehicleOutputs) -> str | None:
        """Contact at a pole of the fine magnet model (its end poles are 0.645 m from the GMU's
        half-magnet centre: a pitched magnet can touch there first), or None.
        """
        owner, poles = self._pole_owner, vo.gap_force_m
        if owner is None or poles.min() > self.policy.gap_contact_m:
            return None
        j = int(np.argmin(poles))
        hm = int(owner[j])
        first = int(np.searchsorted(owner, hm))  # poles are ordered by half magnet
        return (
            f"contact at pole {j - first} of {self._where(hm, vo)}: pole gap "
            f"{poles[j] * 1e3:.3f} mm <= contact limit {self.policy.gap_contact_m * 1e3:.3f} mm"
        )

    def gap_cause(self, vo: VehicleOutputs, finite: bool | None = None) -> str | None:
        """The cause if the gaps or forces at step ``vo.k`` are non-finite or outside the window.

        ``finite``: whether every output of the step is known finite already (None: not checked).
        """
        gaps, p = vo.gap_gmu_m, self.policy
        if not finite and not all_finite(gaps, vo.force_n):
            bad = int(np.flatnonzero(~np.isfinite(gaps) | ~np.isfinite(vo.force_n))[0])
            return (
                f"numerical divergence (non-finite) at half magnet {self.names[bad]} "
                f"at t = {vo.t_s:.4f} s"
            )
        pole = self._pole_contact(vo)
        if pole is not None:
            return pole
        if gaps.min() >= p.gap_safe_min_m and gaps.max() <= p.gap_safe_max_m:
            return None
        lo, hi = gaps < p.gap_safe_min_m, gaps > p.gap_safe_max_m
        contact = gaps <= p.gap_contact_m
        # contact (the mechanical limit) is named first: it is the physical cause, the window its
        # symptom
        i = int(np.flatnonzero(contact)[0]) if contact.any() else int(np.flatnonzero(lo | hi)[0])
        if contact[i]:
            return (
                f"contact at {self._where(i, vo)}: gap {gaps[i] * 1e3:.3f} mm <= contact limit "
                f"{p.gap_contact_m * 1e3:.3f} mm"
            )
        what = "below" if lo[i] else "above"
        return (
            f"gap {gaps[i] * 1e3:.2f} mm {what} the safe window [{p.gap_safe_min_m * 1e3:.1f}, "
            f"{p.gap_safe_max_m * 1e3:.1f}] mm at {self._where(i, vo)}"
        )

    def check(self, vo: VehicleOutputs) -> None:
        """Check the vehicle's outputs of one step; PhysicalFailure if the run must stop there.

        ``vo`` is a ``maglev_vehicle.subsystem.VehicleOutputs``.
        """
        nonfinite = not (vo.finite or all_finite(*(getattr(vo, f) for f, _ in _CHECKED)))
        cause = self.gap_cause(vo, finite=not nonfinite)
        if cause is None and nonfinite:
            bad = [name for f, name in _CHECKED if not np.all(np.isfinite(getattr(vo, f)))]
            cause = (
                f"numerical divergence (non-finite {', '.join(bad)}) at step {vo.k} "
                f"(t = {vo.t_s:.4f} s), v = {self.policy.speed_kmh:g} km/h"
            )
        if cause is not None:
            if self.policy.stop_on_unsafe or nonfinite or cause.startswith("contact at"):
                raise PhysicalFailure(cause)
            if self.first_unsafe is None:
                self.first_unsafe = cause
        self._check_actuator_limits(vo)

    def note_voltages(self, u: np.ndarray) -> None:
        """The voltages applied over the step just checked (for the actuator-limit watch)."""
        if self.policy.actuator_limit_hold_s is not None:
            self._u_at_limit = np.abs(u) >= (1 - LIMIT_RTOL) * self.u_max

    def _check_actuator_limits(self, vo: VehicleOutputs) -> None:
        hold = self.policy.actuator_limit_hold_s
        if hold is None:
            return
        at_i = (
            np.zeros_like(self._u_at_limit)
            if self.i_max is None
            else vo.current_a >= (1 - LIMIT_RTOL) * self.i_max
        )
        at = at_i | self._u_at_limit
        self._limit_steps = np.where(at, self._limit_steps + 1, 0)
        i = int(np.argmax(self._limit_steps))
        held_s = self._limit_steps[i] * self.h_s
        if held_s > hold:
            what = (
                f"current {vo.current_a[i]:.1f} A at the chopper limit {self.i_max:g} A"
                if at_i[i]
                else f"voltage at its limit {self.u_max[i]:g} V"
            )
            raise PhysicalFailure(
                f"actuator limit held at {self._where(i, vo)}: {what} "
                f"for {held_s:.4f} s > {hold:g} s"
            )
