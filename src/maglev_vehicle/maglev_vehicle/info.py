"""The vehicle model's data as a JSON-ready dict (``maglev vehicle info``)."""

from __future__ import annotations

import numpy as np

from maglev_vehicle.mechanics import VehicleMechanics
from maglev_vehicle.stability import open_loop_analysis


def _rng(a: np.ndarray, digits: int = 6) -> dict:
    a = np.asarray(a, dtype=float)
    return {
        "min": round(float(a.min()), digits),
        "max": round(float(a.max()), digits),
        "mean": round(float(a.mean()), digits),
    }


def _by_kind(values: np.ndarray, kinds: list[str], digits: int) -> dict:
    k = np.array(kinds)
    return {
        kind: _rng(values[k == kind], digits) for kind in ("standard", "bow") if np.any(k == kind)
    }


def magnet_on_primary_hz(mech: VehicleMechanics) -> dict:
    """Eigenfrequencies [Hz] of each magnet body on its primary springs with the chassis clamped.

    Returns ``{kind: [heave-like, pitch-like] ranges}`` over the magnets of each kind.
    """
    out: dict[str, list] = {}
    kinds = {}
    for h, b in enumerate(mech.half_magnet_magnet):
        kinds[int(b)] = mech.half_magnet_kind[h]
    for b, kind in kinds.items():
        dof = [2 * b, 2 * b + 1]
        Kb = mech.K[np.ix_(dof, dof)]
        Mb = np.diag(np.diag(mech.M)[dof])
        lam = np.sort(np.linalg.eigvals(np.linalg.solve(Mb, Kb)).real)
        out.setdefault(kind, []).append(np.sqrt(np.clip(lam, 0, None)) / (2 * np.pi))
    return {
        k: {"low_hz": _rng([v[0] for v in vals], 3), "high_hz": _rng([v[1] for v in vals], 3)}
        for k, vals in out.items()
    }


def vehicle_info(mech: VehicleMechanics, magnets, per_half_magnet: bool = True) -> dict:
    """Model data: counts, masses, equilibrium, suspension frequencies, open-loop poles.

    Parameters
    ----------
    mech : the mechanics
    magnets : :class:`maglev_vehicle.magnet.MagnetModel` of ``mech.half_magnet_kind``
    per_half_magnet : include per-half-magnet arrays (forces, currents, voltages, positions)
    """
    return {
        **model_section(mech, per_half_magnet),
        "magnet_model": magnet_model_section(mech, magnets),
        "equilibrium": equilibrium_section(mech, magnets, per_half_magnet),
        "suspension_frequencies_hz": suspension_section(mech),
        "open_loop_unstable_poles": open_loop_section(mech, magnets),
    }


def magnet_model_section(mech: VehicleMechanics, magnets) -> dict:
    """Which magnet model, and for the fine one its poles: count, per kind, pitch, x of the
    poles relative to their half magnet's FAP [m] (front to rear).
    """
    out: dict = {"name": getattr(magnets, "model", "coarse")}
    if out["name"] != "fine":
        out["force_points"] = "one per half magnet, at its FAP"
        return out
    kinds = mech.half_magnet_kind
    first = {k: kinds.index(k) for k in dict.fromkeys(kinds)}
    st = magnets.pole_start
    out.update(
        {
            "force_points": "one per pole",
            "poles": int(magnets.n_poles),
            "poles_per_half_magnet": {
                k: int(magnets.poles_per_half_magnet[j]) for k, j in first.items()
            },
            "pole_pitch_m": {k: magnets.params.kind(k).pole_pitch_m for k in first},
            "pole_offset_from_fap_m": {
                k: [round(float(v), 6) for v in magnets.pole_offset_m[st[j] : st[j + 1]]]
                for k, j in first.items()
            },
        }
    )
    return out


def _magnet_kinds(mech: VehicleMechanics) -> dict[int, str]:
    """Kind of every magnet body, {body index: 'standard' | 'bow'}."""
    return {int(b): mech.half_magnet_kind[h] for h, b in enumerate(mech.half_magnet_magnet)}


def model_section(mech: VehicleMechanics, per_half_magnet: bool = True) -> dict:
    """Counts, masses, lengths and the FAP / GMU positions [m] of the model."""
    n_hm = mech.n_hm
    mag_kinds = _magnet_kinds(mech)
    kinds = np.array(mech.body_kind)
    return {
        "vehicle": mech.topology.name,
        "vehicle_file": mech.topology.source,
        "mechanical_dof": mech.n_dof,
        "half_magnets": n_hm,
        "half_magnets_by_kind": {
            k: int(sum(1 for x in mech.half_magnet_kind if x == k)) for k in ("standard", "bow")
        },
        "magnets_by_kind": {
            k: int(sum(1 for x in mag_kinds.values() if x == k)) for k in ("standard", "bow")
        },
        "sections": mech.n_sections,
        "bodies": {**mech.body_counts(), "total": mech.n_bodies},
        "body_order": "per section front to rear: car body, chassis c0..c3 front to rear, magnets "
        "front to rear; DOF per body [z (down), theta (nose-up)]",
        "total_mass_kg": round(mech.total_mass_kg, 3),
        "empty_mass_kg": mech.empty_mass_kg,
        "payload_factor": mech.payload_factor,
        "payload_mass_kg": round(mech.payload_mass_kg, 3),
        "mass_by_kind_kg": {
            k: round(float(mech.body_mass_kg[kinds == k].sum()), 3)
            for k in ("carbody", "chassis", "magnet")
        },
        "length_m": mech.length_m,
        "fap_x_m": _positions(mech.fap_x_m, per_half_magnet),
        "gmu_x_m": _positions(mech.gmu_x_m, per_half_magnet),
    }


def _positions(x: np.ndarray, per_half_magnet: bool) -> dict:
    """Range of the positions ``x`` [m] (and every value, if ``per_half_magnet``)."""
    every = {"per_half_magnet": [round(float(v), 4) for v in x]} if per_half_magnet else {}
    return _rng(x, 4) | every


def equilibrium_section(mech: VehicleMechanics, magnets, per_half_magnet: bool = True) -> dict:
    """The levitated equilibrium at the nominal gap: forces [N], currents [A], voltages [V]."""
    s0 = np.full(mech.n_hm, mech.s_des_m)
    eq = magnets.equilibrium(s0, mech.F0)
    F_model = magnets.force(eq["state"], s0)
    W = mech.total_weight_n
    res = mech.body_force_residuals()
    out = {
        "gap_m": mech.s_des_m,
        "weight_n": round(W, 3),
        "force_sum_n": round(float(F_model.sum()), 3),
        "force_balance_rel_error": float(abs(F_model.sum() - W) / W),
        "force_n": _rng(mech.F0, 1),
        "force_n_by_kind": _by_kind(mech.F0, mech.half_magnet_kind, 1),
        "current_a": _rng(eq["current_a"], 4),
        "current_a_by_kind": _by_kind(eq["current_a"], mech.half_magnet_kind, 4),
        "voltage_v": _rng(eq["voltage_v"], 4),
        "flux_density_gap_t": _rng(eq["flux_density_t"], 4),
        "body_balance_max_rel_residual": float(np.abs(res).max() / W),
        "force_distribution_rule": (
            "statically determinate design rule, top of the load path down: car-body weight -> "
            "air springs, "
            "chassis weight + air-spring loads -> primary attachment points, magnet weight + "
            "primary loads -> "
            "FAPs; each body's loads are shared by its supports as a rigid body on its support "
            "springs "
            "(stiffness-weighted least-squares, = lever rule for two supports; FAPs equal weights)"
        ),
    }
    if per_half_magnet:
        out["per_half_magnet"] = {
            "name": list(mech.half_magnet_names),
            "force_n": [round(float(v), 2) for v in mech.F0],
            "current_a": [round(float(v), 4) for v in eq["current_a"]],
            "voltage_v": [round(float(v), 4) for v in eq["voltage_v"]],
        }
    return out


def suspension_section(mech: VehicleMechanics) -> dict:
    """Undamped eigenfrequencies [Hz] with every FAP held by a spring, labelled by body kind."""
    modes = mech.classify_modes()
    freq = np.array([m["freq_hz"] for m in modes])
    held = [m for m in modes if m["body"] == "magnet"]
    return {
        "what": (
            "undamped eigenfrequencies of M q'' + (K + k_hold C_fap^T C_fap) q = 0: the "
            "mechanics with "
            "every FAP held at its nominal gap by a vertical spring of k_hold (a stand-in for "
            "the gap "
            "controller); each mode is labelled by the body kind holding most of its kinetic "
            "energy"
        ),
        "hold_stiffness_n_per_m": mech.hold_stiffness_n_per_m,
        "all_hz": [round(float(f), 4) for f in freq],
        "lowest": [
            {"freq_hz": round(m["freq_hz"], 4), "body": m["body"], "motion": m["motion"]}
            for m in modes[:12]
        ],
        "carbody_hz": [round(m["freq_hz"], 4) for m in modes if m["body"] == "carbody"],
        "chassis_hz": _rng([m["freq_hz"] for m in modes if m["body"] == "chassis"], 3),
        "magnet_on_hold_springs_hz": _rng([m["freq_hz"] for m in held], 2) if held else None,
        "magnet_on_primary_chassis_clamped_hz": magnet_on_primary_hz(mech),
    }


def open_loop_section(mech: VehicleMechanics, magnets) -> dict:
    """Unstable poles [1/s] of the linearised mechanics + magnets (voltage held), counted."""
    ol = open_loop_analysis(mech, magnets)
    dec = ol["inertia"]
    pv, pc = ol["voltage_fed_poles"], ol["current_fed_poles"]
    prim = mech.spring_k[np.array([r == "primary" for r in mech.spring_role])]
    return {
        "count": int(len(pv)),
        "expected": dec["n_negative"],
        "rank_C_fap": dec["rank_C_fap"],
        "voltage_fed_1_per_s": [round(float(p.real), 4) for p in pv],
        "voltage_fed_max_imag_1_per_s": float(np.max(np.abs(pv.imag))) if len(pv) else 0.0,
        "current_fed_count": int(len(pc)),
        "current_fed_1_per_s": _rng(pc.real, 3) if len(pc) else None,
        "inertia_count": {
            "negative_eigenvalues_K_minus_CT_ks_C": dec["n_negative"],
            "magnet_blocks_chassis_clamped": dec["magnet_blocks"],
            "structure_schur_complement": dec["structure_schur"],
        },
        "magnetic_negative_stiffness_n_per_m": _rng(ol["negative_stiffness_n_per_m"], 0),
        "primary_stiffness_per_point_n_per_m": _rng(prim, 0),
        "explanation": _inertia_explanation(mech, dec),
    }


def _inertia_explanation(mech: VehicleMechanics, dec: dict) -> str:
    """Why the open loop has the unstable poles it has (the inertia theorem), as a sentence."""
    return (
        f"Linearised mechanics + magnets (voltage held at u0, rigid rail, state [q, q', flux], "
        f"{2 * mech.n_dof + mech.n_hm} states). By the inertia theorem (energy function "
        f"dissipative through D, R) the number of right-half-plane poles equals the number of "
        f"negative eigenvalues of the constant-current stiffness K - C_fap^T diag(k_s) C_fap, "
        f"k_s = -dF/ds|_i. That term has rank rank(C_fap) = {dec['rank_C_fap']} = 2 per magnet "
        f"body (a bow magnet's 3 FAPs span only heave and pitch), so at most {dec['rank_C_fap']}. "
        f"Inertia additivity over [magnets | structure]: {dec['magnet_blocks']} from the magnet "
        f"bodies on their primary springs with chassis clamped (negative where k_s exceeds the "
        f"elastomer stiffness) + {dec['structure_schur']} from the chassis/car bodies = "
        f"{dec['n_negative']}; all poles real: each magnet diverges in heave and pitch like an "
        f"unsupported EMS magnet."
    )


def format_text(info: dict) -> str:
    """Short human-readable summary of :func:`vehicle_info`."""
    e, s, p = (
        info["equilibrium"],
        info["suspension_frequencies_hz"],
        info["open_loop_unstable_poles"],
    )
    b = info["bodies"]
    lines = [
        f"vehicle           {info['vehicle']}  ({info['vehicle_file']})",
        f"sections          {info['sections']}; bodies {b['total']} = {b['carbody']} car bodies + "
        f"{b['chassis']} chassis + {b['magnet']} magnets; {info['mechanical_dof']} DOF",
        f"half magnets      {info['half_magnets']} ({info['half_magnets_by_kind']['standard']} "
        "standard, "
        f"{info['half_magnets_by_kind']['bow']} bow)",
        f"magnet model      {info['magnet_model']['name']}: forces "
        f"{info['magnet_model']['force_points']}"
        + (f" ({info['magnet_model']['poles']} poles)" if "poles" in info["magnet_model"] else ""),
        f"mass              {info['total_mass_kg'] / 1e3:.2f} t (empty "
        f"{info['empty_mass_kg'] / 1e3:.2f} t, payload "
        f"factor {info['payload_factor']}); length {info['length_m']:.3f} m",
        f"equilibrium       gap {e['gap_m'] * 1e3:.1f} mm; F0 "
        f"{e['force_n']['min'] / 1e3:.1f}..{e['force_n']['max'] / 1e3:.1f} kN "
        f"(sum/weight - 1 = {e['force_balance_rel_error']:.1e}); current "
        f"{e['current_a']['min']:.2f}.."
        f"{e['current_a']['max']:.2f} A; voltage "
        f"{e['voltage_v']['min']:.2f}..{e['voltage_v']['max']:.2f} V",
        f"car body modes    {', '.join(f'{f:.3f}' for f in s['carbody_hz'])} Hz (FAPs held by "
        f"{s['hold_stiffness_n_per_m']:.1e} N/m)",
        f"chassis modes     {s['chassis_hz']['min']:.2f}..{s['chassis_hz']['max']:.2f} Hz",
        f"open-loop poles   {p['count']} unstable (voltage-fed), expected {p['expected']}; "
        f"{min(p['voltage_fed_1_per_s']) if p['voltage_fed_1_per_s'] else 0:.3f}.."
        f"{max(p['voltage_fed_1_per_s']) if p['voltage_fed_1_per_s'] else 0:.3f} 1/s",
    ]
    return "\n".join(lines)
