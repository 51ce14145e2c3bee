"""The paper's Fig. 7, 8 and 9 and the profile along the train, drawn from recorded runs
(``run.mcap``), never from a re-simulation.

Nothing here simulates: a figure of an old bag keeps working as long as the bag holds the
topics of ``maglev_interfaces.topics`` (Fig. 7: mid-span deflections, beam ring, magnet forces;
Fig. 8: GMU gaps, magnet positions and GMU x; Fig. 9 and the profile: the run summaries
computed from the bags by ``results.summary_from_mcap``, or a direct run's ``summary.json``;
the profile's GMU x from the vehicle of the recorded scenario).

Where the paper's axes need geometry, it is taken from the data: the span ``L`` from the
beam ring (slot start x / beam index), the length of the force train ``L_F`` from the FAP
x-positions, the nominal gap from the summary's vehicle (``s_des``).
"""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from maglev_app.results import summary_from_mcap
from maglev_app.studies.sweep import PAPER_SPEEDS_KMH
from maglev_cosim import bringup
from maglev_cosim.metrics import reference_half_magnets
from maglev_cosim.scenario import Scenario
from maglev_guideway.moving_load import MovingLoadResult
from maglev_interfaces import topics as T
from maglev_runtime.recording.reader import read_run

#: reference half magnets in the order of the paper's panels
POSITIONS = ("rear", "middle", "front")

log = logging.getLogger(__name__)


# ------------------------------------------------------------------ discovery
def find_runs(path: str | Path | list) -> list[Path]:
    """Run directories under ``path``: itself if it is a run, else its sub-directories that are
    runs.

    A run directory holds ``run.mcap`` and/or ``summary.json``.  Sorted by name.  A list of
    paths gives the runs of each, in the list's order, each run once.
    """
    if isinstance(path, (list, tuple)):
        return list(dict.fromkeys(d for p in path for d in find_runs(p)))
    p = Path(path)
    if p.is_file() and p.suffix == ".mcap":
        return [p.parent]
    if (p / "run.mcap").exists() or (p / "summary.json").exists():
        return [p]
    if not p.is_dir():
        raise ValueError(f"--from {p}: no such run or sweep directory")
    runs = sorted(
        d
        for d in p.iterdir()
        if d.is_dir() and ((d / "run.mcap").exists() or (d / "summary.json").exists())
    )
    if not runs:
        raise ValueError(f"--from {p}: holds no run directories (run.mcap / summary.json)")
    return runs


def recorded_scenario(run) -> dict:
    sc = dict(run.scenario)
    sc.pop("source", None)
    return sc


def span_from_ring(ring) -> float:
    """Beam span [m] from /guideway/beam_ring (velocity = beam start x = index * L)."""
    ids = np.asarray(ring.position, dtype=float)
    x0 = np.asarray(ring.velocity, dtype=float)
    ok = np.abs(ids) > 0.5
    if not ok.any():
        raise ValueError("beam ring holds only beam 0: the span cannot be read from the data")
    return float(np.median(x0[ok] / ids[ok]))


@dataclass
class DeflectionTrace:
    """Fig. 7 data of one run: mid-span deflection of beam ``beam`` over the foremost force's x."""

    speed_kmh: float
    E_factor: float
    beam: int
    span_m: float
    force_train_m: float  # x of the foremost minus x of the rearmost magnet force
    x_front_rel_m: np.ndarray  # (K,) foremost force x minus the beam's entry x
    w_mid_m: np.ndarray  # (K,) mid-span deflection (NaN once the beam left the ring)
    complete: bool  # recording reaches the rearmost force leaving the beam


def common_steps(mcap, *states) -> int:
    """Steps recorded on every one of the joint-state series ``states``, which must be the same
    steps (their first ``k`` stamps equal); ValueError if none, or if a series was recorded at
    other steps (a bag made with ``--record-every``: the figures pair the series step by step).
    """
    k = min(len(st.times) for st in states)
    if k == 0:
        raise ValueError(f"{mcap}: no recorded steps")
    t0 = np.asarray(states[0].times[:k])
    if any(not np.array_equal(np.asarray(st.times[:k]), t0) for st in states[1:]):
        raise ValueError(
            f"{mcap}: the series this figure pairs step by step were recorded at different "
            "steps (recorded with --record-every?); record the run without it"
        )
    return k


def deflection_trace(mcap: str | Path, beam: int = 1) -> DeflectionTrace:
    """Mid-span deflection of global beam ``beam`` over the position of the foremost magnet force.

    Before the beam enters the ring it has never been loaded and rests undeflected (0); after
    it leaves the ring (recycled, eq. 6-7) it is not known (NaN).
    """
    run = read_run(mcap, topics={T.T_MIDSPAN, T.T_RING, T.T_FORCE})
    sc = recorded_scenario(run)
    mid = run.joint_state(T.T_MIDSPAN)
    ring = run.joint_state(T.T_RING)
    force = run.joint_state(T.T_FORCE)
    k = common_steps(mcap, mid, ring, force)
    span = span_from_ring(ring)
    ids = np.rint(ring.position[:k]).astype(np.int64)
    in_ring = ids == beam
    w = np.where(in_ring, mid.position[:k], 0.0).sum(axis=1)
    seen = np.cumsum(in_ring.any(axis=1)) > 0
    w[seen & ~in_ring.any(axis=1)] = np.nan  # recycled: no longer part of the model
    x_fap = force.position[:k]
    x_front = x_fap[:, 0]  # half magnets are ordered front to rear
    lf = float(np.median(x_fap[:, 0] - x_fap[:, -1]))
    rel = x_front - beam * span
    return DeflectionTrace(
        float(sc.get("speed_kmh", np.nan)),
        float(sc.get("E_factor", np.nan)),
        beam,
        span,
        lf,
        rel,
        w,
        bool(rel[-1] >= span + lf),
    )


@dataclass
class GapTrace:
    """Fig. 8 data of one run at one reference half magnet."""

    speed_kmh: float
    E_factor: float
    position: str
    half_magnet: str
    span_m: float
    x_m: np.ndarray  # (K,) GMU x
    rel_gap_error: np.ndarray  # (K,) (s - s_des)/s_des
    z_rel: np.ndarray  # (K,) z/z_nom


def recorded_references(sc: dict):
    """(refs, s_des) as the run's summary defines them (``metrics.reference_half_magnets``)."""
    mech, _ = bringup.build_vehicle(Scenario.from_dict(sc, source="<recorded scenario>"))
    return reference_half_magnets(mech.gmu_x_m, mech.length_m), float(mech.s_des_m)


def gap_traces(mcap: str | Path) -> dict[str, GapTrace]:
    """Relative gap error and normalised magnet position at the rear, middle and front GMUs."""
    run = read_run(mcap, topics={T.T_GAP_GMU, T.T_MOTION_GMU, T.T_RAIL_GMU, T.T_RING})
    sc = recorded_scenario(run)
    gap = run.joint_state(T.T_GAP_GMU)
    mot = run.joint_state(T.T_MOTION_GMU)
    rail = run.joint_state(T.T_RAIL_GMU)
    k = common_steps(mcap, gap, mot, rail)
    span = span_from_ring(run.joint_state(T.T_RING))
    refs, s_des = recorded_references(sc)
    out = {}
    for pos in POSITIONS:
        i = refs[pos]
        out[pos] = GapTrace(
            float(sc.get("speed_kmh", np.nan)),
            float(sc.get("E_factor", np.nan)),
            pos,
            str(gap.names[i]),
            span,
            rail.velocity[:k, i],
            (gap.position[:k, i] - s_des) / s_des,
            mot.position[:k, i] / s_des,
        )
    return out


# -------------------------------------------------------------------- summaries
def run_summary(run_dir: str | Path, from_mcap: bool = True) -> dict:
    """The run's summary: recomputed from ``run.mcap`` when present (and ``from_mcap``), else
    ``summary.json``.

    The key ``source`` says which.
    """
    d = Path(run_dir)
    if from_mcap and (d / "run.mcap").exists():
        s = summary_from_mcap(d / "run.mcap")
        s["source"] = "mcap"
        return s
    if (d / "summary.json").exists():
        s = json.loads((d / "summary.json").read_text())
        s["source"] = "summary.json"
        return s
    raise ValueError(f"{d}: neither run.mcap nor summary.json")


# ---------------------------------------------------------------------- profile
@dataclass
class ProfileLayout:
    """The half magnets along the train, for the profile's abscissa and marks (from the vehicle
    of the run's scenario).
    """

    names: list[str]  # (n_hm,) front to rear
    gmu_x_m: np.ndarray  # (n_hm,) GMU x relative to the train's front [m] (≤ 0)
    magnet: list[str]  # (n_hm,) the magnet of each half magnet
    kind: list[str]  # (n_hm,) "bow" | "standard"
    section_front_x_m: np.ndarray  # (n_sections,) x of each section's front [m]
    length_m: float
    references: dict[str, str]  # the paper's rear/middle/front half magnets


@dataclass
class ProfileCurve:
    """One run's max|Δs|/s_des and Δz at every half magnet (the layout's order)."""

    speed_kmh: float
    E_factor: float
    stable: bool
    source: str  # the file the values come from (run.mcap or summary.json)
    gmu_x_m: np.ndarray  # (n_hm,) GMU x relative to the front [m]
    rel_gap_error: np.ndarray  # (n_hm,) max_k |s - s_des| / s_des
    dz_m: np.ndarray  # (n_hm,) z_max - z_min [m]
    worst: str  # name of the half magnet with the largest gap error


@dataclass
class ProfileData:
    """What ``maglev plot profile`` draws: the layout and one curve per run, sorted by speed."""

    layout: ProfileLayout
    curves: list[ProfileCurve]


def _profile_layout(sc: dict) -> ProfileLayout:
    mech, _ = bringup.build_vehicle(Scenario.from_dict(sc, source="<recorded scenario>"))
    refs = reference_half_magnets(mech.gmu_x_m, mech.length_m)
    return ProfileLayout(
        list(mech.half_magnet_names),
        np.asarray(mech.gmu_x_m, dtype=float),
        [mech.body_names[int(i)] for i in mech.half_magnet_magnet],
        list(mech.half_magnet_kind),
        np.asarray(mech.topology.section_front_x_m, dtype=float),
        float(mech.length_m),
        {k: mech.half_magnet_names[i] for k, i in refs.items()},
    )


def _profile_sources(paths, from_mcap: bool) -> list[Path]:
    """The files to read: MCAP files and summary.json files given directly, and of every run
    directory (``find_runs``) its ``run.mcap`` (unless ``from_mcap`` is False or it has none)
    else its ``summary.json``.
    """
    out: list[Path] = []
    for p in map(Path, [paths] if isinstance(paths, (str, Path)) else paths):
        if p.is_file() and p.suffix in (".mcap", ".json"):
            out.append(p)
            continue
        for d in find_runs(p):
            mc, js = d / "run.mcap", d / "summary.json"
            out.append(mc if mc.exists() and (from_mcap or not js.exists()) else js)
    return out


def _source_scenario(f: Path) -> dict:
    """The scenario a source was run with (speed, E/E0 and the vehicle's parameters)."""
    if f.suffix == ".mcap":
        return recorded_scenario(read_run(f, topics=set()))
    try:
        sc = dict(json.loads(f.read_text())["scenario"])
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ValueError(f"{f}: not a run summary with its scenario ({exc})") from None
    sc.pop("source", None)
    return sc


def _profile_curve(f: Path, sc: dict, layout: ProfileLayout) -> ProfileCurve:
    """The curve of one source; a summary.json must hold the per-half-magnet fields."""
    s = summary_from_mcap(f) if f.suffix == ".mcap" else json.loads(f.read_text())
    g = s.get("max_rel_gap_error_by_half_magnet")
    dz = s.get("magnet_motion_amplitude_by_half_magnet_m")
    if g is None or dz is None:
        raise ValueError(
            f"{f}: has no per-half-magnet metrics (a summary written before they existed); "
            "recompute it from the run's MCAP (results.summary_from_mcap)"
        )
    try:
        gv = np.array([g[n] for n in layout.names], dtype=float)
        dv = np.array([dz[n] for n in layout.names], dtype=float)
    except KeyError as exc:
        raise ValueError(f"{f}: no value for half magnet {exc} of the run's vehicle") from None
    return ProfileCurve(
        float(sc.get("speed_kmh", np.nan)),
        float(sc.get("E_factor", np.nan)),
        bool(s.get("stable")),
        str(f),
        layout.gmu_x_m,
        gv,
        dv,
        str(s.get("worst_half_magnet", {}).get("name", layout.names[int(np.argmax(gv))])),
    )


def _select_profile(metas, speeds, E_factor) -> list[tuple[Path, dict]]:
    """Sources at ``E_factor`` (any if none is) and ``speeds`` (default: the paper's speeds
    that are present, else every speed); one per (speed, E/E0), the first.
    """

    def near(a, vals):
        return any(abs(float(a) - v) < 1e-9 for v in vals)

    sel = [m for m in metas if E_factor is None or near(m[1].get("E_factor", -1), [E_factor])]
    if not sel:
        sel = list(metas)
    if speeds:
        sel = [m for m in sel if near(m[1].get("speed_kmh", -1), speeds)]
    elif any(near(m[1].get("speed_kmh", -1), PAPER_SPEEDS_KMH) for m in sel):
        sel = [m for m in sel if near(m[1].get("speed_kmh", -1), PAPER_SPEEDS_KMH)]
    out, seen = [], {}
    for f, sc in sel:
        key = (float(sc.get("speed_kmh", np.nan)), float(sc.get("E_factor", np.nan)))
        if key in seen:
            log.warning(f"profile: {f} repeats {key[0]:g} km/h, E/E0 {key[1]:g} of {seen[key]}")
            continue
        seen[key] = f
        out.append((f, sc))
    return out


def profile_data(paths, speeds=None, E_factor: float | None = 1.0, from_mcap=True) -> ProfileData:
    """max|Δs|/s_des and Δz of every half magnet along the train, one curve per speed.

    ``paths``: a path or a list of them, each a run or sweep directory, an MCAP file or a
    summary.json (direct-mode runs: their summary.json). A run directory's metrics are
    recomputed from its ``run.mcap`` when it has one (unless ``from_mcap`` is False), else taken
    from its ``summary.json``. Runs at ``E_factor`` (any if none is), at ``speeds`` (default:
    the paper's 18 … 600 km/h where present, else every speed present).
    """
    metas = [(f, _source_scenario(f)) for f in _profile_sources(paths, from_mcap)]
    sel = _select_profile(metas, speeds, E_factor)
    if not sel:
        raise ValueError(f"profile: no run under {paths} matches")
    layouts = [_profile_layout(sc) for _, sc in sel]
    curves = [_profile_curve(f, sc, lay) for (f, sc), lay in zip(sel, layouts)]
    order = np.argsort([c.speed_kmh for c in curves], kind="stable")
    return ProfileData(layouts[0], [curves[i] for i in order])


# ---------------------------------------------------------------------- drawing
def _plt():
    """Pyplot on the Agg backend.  Imported here, not at the top: matplotlib costs ~0.3 s of
    start-up, and the tables of this module (sweeps, reports) do not draw.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, out: str | Path, dpi: int = 90) -> Path:
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=dpi)
    _plt().close(fig)
    return out


def plot_fig7(traces: list[DeflectionTrace], out: str | Path) -> Path:
    """Fig. 7: w_mid over x_MF,front for each speed; dashed: foremost leaves, rearmost enters,
    leaves.
    """
    plt = _plt()
    if not traces:
        raise ValueError("fig7: no runs to plot")
    fig, ax = plt.subplots(figsize=(8, 4.2))
    traces = sorted(traces, key=lambda t: t.speed_kmh)
    cmap = plt.get_cmap("viridis")
    for j, tr in enumerate(traces):
        ax.plot(
            tr.x_front_rel_m,
            tr.w_mid_m * 1e3,
            color=cmap(j / max(1, len(traces) - 1)),
            lw=1.2,
            label=f"{tr.speed_kmh:g} km/h" + ("" if tr.complete else " (cut)"),
        )
    t0 = traces[0]
    for x in (t0.span_m, t0.force_train_m, t0.span_m + t0.force_train_m):
        ax.axvline(x, color="k", ls="--", lw=0.8)
    ax.set_xlim(-0.1 * t0.span_m, t0.span_m + t0.force_train_m + 0.6 * t0.span_m)
    ax.set_xlabel(
        r"position of the foremost magnet force $x_{MF,front}$ relative to the beam entry [m]"
    )
    ax.set_ylabel(r"mid-span deflection $w_{mid}$ [mm] (positive down)")
    ax.set_title(f"Fig. 7: mid-span deflection of beam {t0.beam} (E/E0 = {t0.E_factor:g})")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, ncol=2)
    fig.tight_layout()
    return _save(fig, out)


def plot_fig8(
    runs: list[dict[str, GapTrace]], out: str | Path, x_window_m: tuple[float, float] | None = None
) -> Path:
    """Fig. 8: Δs/s_des (top) and z/z_nom (bottom) at rear, middle, front over the GMU's x;
    dashed: beam ends.

    ``x_window_m`` defaults to beams 1 and 2, [L, 3 L] (the paper scenarios' rear crosses beams
    0-2).
    """
    plt = _plt()
    if not runs:
        raise ValueError("fig8: no runs to plot")
    runs = sorted(runs, key=lambda r: r["rear"].speed_kmh)
    span = runs[0]["rear"].span_m
    if x_window_m:
        lo, hi = x_window_m
    else:
        lo, hi = span, 3 * span
        reach = min(float(np.max(r["rear"].x_m)) for r in runs)
        if reach < hi:  # a short run: show what every run recorded on the elastic guideway
            lo, hi = 0.0, float(min(np.max(r["front"].x_m) for r in runs))
            log.warning(
                f"fig8: the rear GMU of some run never reached x = {3 * span:.1f} m; "
                f"showing x in [{lo:.1f}, {hi:.1f}] m"
            )
    fig, axes = plt.subplots(2, 3, figsize=(12, 5.6), sharex=True, sharey="row")
    cmap = plt.get_cmap("plasma")
    for j, r in enumerate(runs):
        col = cmap(0.85 * j / max(1, len(runs) - 1))
        for c, pos in enumerate(POSITIONS):
            tr = r[pos]
            m = (tr.x_m >= lo) & (tr.x_m <= hi)
            axes[0, c].plot(
                tr.x_m[m], tr.rel_gap_error[m], color=col, lw=1.0, label=f"{tr.speed_kmh:g} km/h"
            )
            axes[1, c].plot(tr.x_m[m], tr.z_rel[m], color=col, lw=1.0)
    for c, pos in enumerate(POSITIONS):
        axes[0, c].set_title(
            f"{pos} end ({runs[0][pos].half_magnet})"
            if pos != "middle"
            else f"middle ({runs[0][pos].half_magnet})"
        )
        for row in range(2):
            for b in np.arange(np.ceil(lo / span), np.floor(hi / span) + 1):
                axes[row, c].axvline(b * span, color="k", ls="--", lw=0.7)
            axes[row, c].grid(alpha=0.3)
        axes[1, c].set_xlabel("x of the GMU [m]")
    axes[0, 0].set_ylabel(r"$\Delta s / s_{des}$ [-]")
    axes[1, 0].set_ylabel(r"$z / z_{nom}$ [-] (z positive down)")
    axes[0, 2].legend(fontsize=8)
    fig.suptitle(
        f"Fig. 8: air gap error and magnet position (E/E0 = {runs[0]['rear'].E_factor:g})"
    )
    fig.tight_layout()
    return _save(fig, out)


def fig9_table(summaries: list[dict]) -> list[dict]:
    """Rows (speed, E, status, metrics at rear/middle/front) for Fig. 9, sorted by E then speed."""
    rows = []
    for s in summaries:
        row = {
            "speed_kmh": float(s["speed_kmh"]),
            "E_factor": float(s["E_factor"]),
            "stable": bool(s.get("stable")),
            "status": s.get("status"),
            "unstable_cause": s.get("unstable_cause"),
        }
        for pos in POSITIONS:
            row[f"gap_{pos}"] = float(s.get("max_rel_gap_error", {}).get(pos, np.nan))
            row[f"dz_{pos}"] = float(s.get("magnet_motion_amplitude_m", {}).get(pos, np.nan))
        rows.append(row)
    return sorted(rows, key=lambda r: (r["E_factor"], r["speed_kmh"]))


def plot_fig9(summaries: list[dict], out: str | Path) -> Path:
    """Fig. 9: max|Δs|/s_des (top) and Δz = z_max - z_min (bottom) over speed, one curve per E/E0.

    Unstable runs are not drawn as points (as in the paper) but listed in the legend.
    """
    plt = _plt()
    rows = fig9_table(summaries)
    if not rows:
        raise ValueError("fig9: no runs to plot")
    fig, axes = plt.subplots(2, 3, figsize=(12, 5.6), sharex=True, sharey="row")
    Es = sorted({r["E_factor"] for r in rows})
    cmap = plt.get_cmap("coolwarm")
    for j, E in enumerate(Es):
        sel = [r for r in rows if r["E_factor"] == E]
        ok = [r for r in sel if r["stable"]]
        bad = [r for r in sel if not r["stable"]]
        bad_v = ", ".join(f"{r['speed_kmh']:g}" for r in bad)
        label = f"E/E0 = {E:g}" + (f" (unstable: {bad_v} km/h)" if bad else "")
        col = cmap(j / max(1, len(Es) - 1))
        v = [r["speed_kmh"] for r in ok]
        for c, pos in enumerate(POSITIONS):
            axes[0, c].plot(v, [r[f"gap_{pos}"] for r in ok], "o-", color=col, ms=4, label=label)
            axes[1, c].plot(v, [r[f"dz_{pos}"] * 1e3 for r in ok], "o-", color=col, ms=4)
    for c, pos in enumerate(POSITIONS):
        axes[0, c].set_title(f"{pos} end" if pos != "middle" else "middle")
        axes[1, c].set_xlabel("speed [km/h]")
        for row in range(2):
            axes[row, c].grid(alpha=0.3)
    axes[0, 0].set_ylabel(r"max$|\Delta s|/s_{des}$ [-]")
    axes[1, 0].set_ylabel(r"$\Delta z = z_{max}-z_{min}$ [mm]")
    axes[0, 0].legend(fontsize=7)
    fig.suptitle("Fig. 9: maximum gap error and magnet motion amplitude over speed")
    fig.tight_layout()
    return _save(fig, out)


def _mark_train(axes, lay: ProfileLayout) -> None:
    """Magnets as shaded bands over their GMUs (bow: orange, standard: grey), section
    boundaries as dashed lines, the paper's reference half magnets as dotted lines.
    """
    for mag in dict.fromkeys(lay.magnet):
        idx = [i for i, m in enumerate(lay.magnet) if m == mag]
        lo, hi = float(lay.gmu_x_m[idx].min()) - 0.4, float(lay.gmu_x_m[idx].max()) + 0.4
        bow = lay.kind[idx[0]] == "bow"
        for ax in axes:
            ax.axvspan(lo, hi, color="C1" if bow else "0.5", alpha=0.18 if bow else 0.08, lw=0)
        if bow:
            axes[0].text(
                0.5 * (lo + hi),
                1.0,
                "bow",
                transform=axes[0].get_xaxis_transform(),
                ha="center",
                va="bottom",
                fontsize=7,
                color="C1",
            )
    fronts = list(lay.section_front_x_m) + [-lay.length_m]
    for s, (x0, x1) in enumerate(zip(fronts, fronts[1:])):
        axes[1].text(
            0.5 * (x0 + x1),
            0.02,
            f"section {s}",
            ha="center",
            va="bottom",
            transform=axes[1].get_xaxis_transform(),
            fontsize=8,
            color="0.3",
        )
        for ax in axes:
            if s:
                ax.axvline(x0, color="k", ls="--", lw=0.8)
    for pos, name in lay.references.items():
        x = float(lay.gmu_x_m[lay.names.index(name)])
        for ax in axes:
            ax.axvline(x, color="0.35", ls=":", lw=0.8)
        axes[0].text(
            x,
            0.97,
            f"{pos} ref.",
            transform=axes[0].get_xaxis_transform(),
            rotation=90,
            ha="right",
            va="top",
            fontsize=7,
            color="0.35",
        )


def plot_profile(data: ProfileData, out: str | Path) -> Path:
    """max|Δs|/s_des (top) and Δz (bottom) of every half magnet over its GMU's x relative to
    the train's front, one curve per speed; a star marks each run's worst half magnet, a dotted
    curve an unstable run.
    """
    plt = _plt()
    if not data.curves:
        raise ValueError("profile: no runs to plot")
    fig, axes = plt.subplots(2, 1, figsize=(13, 6.4), sharex=True)
    cmap = plt.get_cmap("plasma")
    Es = {c.E_factor for c in data.curves}
    for j, c in enumerate(data.curves):
        col = cmap(0.85 * j / max(1, len(data.curves) - 1))
        label = f"{c.speed_kmh:g} km/h" + (f", E/E0 = {c.E_factor:g}" if len(Es) > 1 else "")
        label += "" if c.stable else " (unstable)"
        ls = "-" if c.stable else ":"
        axes[0].plot(c.gmu_x_m, c.rel_gap_error, ls, marker=".", color=col, lw=1.0, label=label)
        axes[1].plot(c.gmu_x_m, c.dz_m * 1e3, ls, marker=".", color=col, lw=1.0)
        i = int(np.argmax(c.rel_gap_error))
        axes[0].plot(c.gmu_x_m[i], c.rel_gap_error[i], "*", color=col, mec="k", ms=11)
    _mark_train(axes, data.layout)
    axes[0].set_ylabel(r"max$|\Delta s|/s_{des}$ [-]")
    axes[1].set_ylabel(r"$\Delta z = z_{max}-z_{min}$ [mm]")
    axes[1].set_xlabel("x of the half magnet's GMU relative to the train's front [m] (travel →)")
    axes[1].set_xlim(-data.layout.length_m - 0.5, 0.5)
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.set_ylim(bottom=0.0)
    axes[0].legend(
        fontsize=8,
        loc="upper left",
        bbox_to_anchor=(1.005, 1.0),
        title="★ worst half magnet",
        title_fontsize=8,
    )
    E = ", ".join(f"{e:g}" for e in sorted(Es))
    fig.suptitle(
        f"Gap error and magnet motion of every half magnet along the train (E/E0 = {E}); "
        "shaded: magnets (orange: bow), dashed: sections"
    )
    fig.tight_layout()
    return _save(fig, out)


# --------------------------------------------------------------- entry points
def _select(runs: list[Path], speeds, E_factor) -> list[tuple[Path, dict]]:
    """Runs with an MCAP, filtered by speed list and E factor (from the recorded scenario)."""
    out = []
    for d in runs:
        if not (d / "run.mcap").exists():
            continue
        sc = recorded_scenario(read_run(d / "run.mcap", topics=set()))
        if speeds and not any(abs(sc.get("speed_kmh", -1) - v) < 1e-9 for v in speeds):
            continue
        if E_factor is not None and abs(sc.get("E_factor", -1) - E_factor) > 1e-9:
            continue
        out.append((d, sc))
    return out


def fig7_from(path, out, speeds=None, E_factor: float | None = 1.0, beam: int = 1) -> Path:
    """Fig. 7 from a run or sweep directory (runs at ``E_factor``, all speeds unless
    ``speeds``).
    """
    sel = _select(find_runs(path), speeds, E_factor)
    if not sel and E_factor is not None:
        sel = _select(find_runs(path), speeds, None)
    if not sel:
        raise ValueError(f"fig7: no recorded run (run.mcap) under {path} matches")
    return plot_fig7([deflection_trace(d / "run.mcap", beam=beam) for d, _ in sel], out)


def fig8_from(path, out, speeds=None, E_factor: float | None = 1.0, x_window_m=None) -> Path:
    """Fig. 8 from a run or sweep directory (the given speeds at ``E_factor``)."""
    sel = _select(find_runs(path), speeds, E_factor)
    if not sel and E_factor is not None:
        sel = _select(find_runs(path), speeds, None)
    if not sel:
        raise ValueError(f"fig8: no recorded run (run.mcap) under {path} matches")
    return plot_fig8([gap_traces(d / "run.mcap") for d, _ in sel], out, x_window_m=x_window_m)


def fig9_from(path, out, speeds=None, from_mcap: bool = True) -> Path:
    """Fig. 9 from a sweep directory: every run's summary recomputed from its MCAP."""
    sums = [run_summary(d, from_mcap=from_mcap) for d in find_runs(path)]
    if speeds:
        sums = [s for s in sums if any(abs(s["speed_kmh"] - v) < 1e-9 for v in speeds)]
    return plot_fig9(sums, out)


def profile_from(
    paths, out, speeds=None, E_factor: float | None = 1.0, from_mcap: bool = True
) -> Path:
    """The profile along the train from runs, sweeps, MCAP files or summaries
    (:func:`profile_data`).
    """
    return plot_profile(profile_data(paths, speeds, E_factor, from_mcap), out)


def plot_moving_load(result: MovingLoadResult, out: str | Path) -> Path:
    """Fig. 7-style plot of a moving-load study: w_mid over load_front_x, dashed lines at the
    crossing events.
    """
    plt = _plt()
    fig, ax = plt.subplots(figsize=(8, 4.5), dpi=110)
    ax.plot(result.load_front_x_m, 1e3 * result.w_mid_m, lw=1.2, color="C0")
    events = [
        (result.first_leaves_x_m, "first force leaves", "C1"),
        (result.last_enters_x_m, "last force enters", "C2"),
        (result.last_leaves_x_m, "last force leaves", "C3"),
    ]
    for x, label, color in events:
        ax.axvline(x, ls="--", lw=1.0, color=color, label=f"{label} ({x:.1f} m)")
    ax.invert_yaxis()  # positive downward, as the paper's Fig. 7
    ax.set_xlabel("position of the first force from beam 0's entry support [m]")
    ax.set_ylabel("mid-span deflection of beam 0 [mm] (down)")
    ax.set_title(
        f"{result.count} x {result.force_n / 1e3:.1f} kN at {result.speed_mps * 3.6:.0f} km/h, "
        f"f1 = {result.f1_hz:.2f} Hz, zeta = {result.params.damping_ratio:g}"
    )
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    fig.tight_layout()
    return _save(fig, out, dpi=110)
