"""Coarse against fine magnet model on the paper's reference scenario (section III, ref. [13]).

The paper relies on its ref. [13]: with the same mechanics and MPC the coarse model (one force
per half magnet) gives results "in excellent accordance" with the fine one (a force at every
pole).  This study runs the packaged reference scenario (``paper_v<speed>.yaml``: nominal
guideway, E/E0 = 1, 3 s) with both models, direct mode, and compares

* max |Δs|/s_des at the rear, middle and front reference half magnets and at every half magnet;
* the equivalent nodal loads (eq. 5) on one beam as the train passes it;
* car-body comfort (ISO 2631 a_w per section);
* what the fine model sees at a pillar: at the kink between two deflected beams the rail under
  one half magnet is not straight, so its poles see different gaps that a rigid magnet cannot
  even out by pitching; the coarse model reads the rail at the FAP only.

Usage: ``python -m maglev_app.studies.magnet_models [--speeds 300 600] [--out DIR]``; writes
``DIR/magnet_models.json``, ``DIR/magnet_models.md`` and three figures (docs/magnet.md).
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from maglev_app.studies.sweep import scenario_file_for
from maglev_cosim.bringup import build_models
from maglev_cosim.scenario import Scenario
from maglev_cosim.scheduler import StepRecord, make_summary, run_single

MODELS = ("coarse", "fine")
#: the beam whose nodal loads are compared (well past the start, fully crossed in 3 s at 300 km/h)
WATCHED_BEAM = 4


@dataclass
class ModelRun:
    """What one run of the comparison keeps (per step k)."""

    summary: dict
    x_fap_m: np.ndarray  # (k, n_hm)
    x_force_m: np.ndarray  # (k, n_f)
    gap_force_m: np.ndarray  # (k, n_f)
    force_point_n: np.ndarray  # (k, n_f)
    beam_loads_n: np.ndarray  # (k, n_nodes): Fz on the watched beam's nodes
    wall_s: float
    poles: int  # force application points per half magnet (1: the coarse model's FAP)
    beam: int
    span_m: float  # beam length [m]
    s_des_m: float  # nominal gap [m]


def run_model(
    speed_kmh: float, model: str, duration_s: float | None = None, beam: int = WATCHED_BEAM
) -> ModelRun:
    """The reference scenario at ``speed_kmh`` with magnet model ``model`` (direct mode); keeps
    the nodal loads of beam ``beam``.
    """
    cfg = scenario_file_for(speed_kmh)
    if cfg is None:
        raise ValueError(f"--speeds: no packaged reference scenario at {speed_kmh:g} km/h")
    sc = Scenario.from_sources(cfg, magnet_model=model, duration_s=duration_s)
    models = build_models(sc)
    L = models.beam.params.span_m
    keep: dict[str, list] = {k: [] for k in ("x_fap", "x_f", "gap", "F", "loads")}

    def on_step(rec: StepRecord) -> None:
        vo = rec.vehicle
        x_local = vo.x_force_m - beam * L
        on = (x_local >= 0.0) & (x_local <= L)
        loads = models.beam.nodal_loads(x_local[on], vo.force_point_n[on])[:, 0]
        keep["x_fap"].append(vo.x_fap_m)
        keep["x_f"].append(vo.x_force_m)
        keep["gap"].append(vo.gap_force_m)
        keep["F"].append(vo.force_point_n)
        keep["loads"].append(loads)

    t0 = time.perf_counter()
    res = run_single(sc, on_step=on_step, models=models)
    wall = time.perf_counter() - t0
    return ModelRun(
        make_summary(res),
        np.array(keep["x_fap"]),
        np.array(keep["x_f"]),
        np.array(keep["gap"]),
        np.array(keep["F"]),
        np.array(keep["loads"]),
        wall,
        int(getattr(models.magnets, "n_poles", models.mech.n_hm)) // models.mech.n_hm,
        beam,
        L,
        float(models.mech.s_des_m),
    )


def _pct(fine: float, coarse: float) -> float:
    return 100.0 * (fine - coarse) / coarse if coarse else float("nan")


def pillar_view(run: ModelRun, hm: int, span_m: float, s_des: float, poles: int) -> dict:
    """The fine run's half magnet ``hm`` against its FAP's distance from the nearest pillar.

    Returns, per step, ``d_m`` (FAP − nearest pillar [m]) and the part of its pole gaps that no
    pitching of the rigid magnet can remove: the residual of the pole gaps from their best
    straight line, max |residual| / s_des (``bend``); the pole-force spread (max − min) / mean
    (``force_spread``); and the pole forces' moment about the FAP [N m] (``moment_n_m``), which
    the coarse model, one force at the FAP, does not have.
    """
    x = run.x_fap_m[:, hm]
    d = x - np.round(x / span_m) * span_m
    # only over the elastic beams (the approach before x = 0 is rigid and plane)
    d = np.where(x > 0.5 * span_m, d, np.nan)
    sl = slice(hm * poles, (hm + 1) * poles)
    g, F, xp = run.gap_force_m[:, sl], run.force_point_n[:, sl], run.x_force_m[:, sl]
    off = xp - x[:, None]
    A = np.stack([np.ones(poles), off[0]], axis=1)
    coef, *_ = np.linalg.lstsq(A, g.T, rcond=None)
    resid = g - (A @ coef).T
    return {
        "d_m": d,
        "bend": np.abs(resid).max(axis=1) / s_des,
        "force_spread": (F.max(axis=1) - F.min(axis=1)) / F.mean(axis=1),
        "moment_n_m": (F * off).sum(axis=1),
    }


def middle_pillar_view(run: ModelRun) -> tuple[str, dict]:
    """:func:`pillar_view` of the run's middle reference half magnet (its name, the view)."""
    name = run.summary["reference_half_magnets"]["middle"]
    j = list(run.summary["max_rel_gap_error_by_half_magnet"]).index(name)
    return name, pillar_view(run, j, run.span_m, run.s_des_m, run.poles)


def compare(runs: dict[float, dict[str, ModelRun]]) -> dict:
    """The comparison's numbers per speed (the JSON of the study)."""
    out: dict = {}
    for v, pair in runs.items():
        c, f = pair["coarse"].summary, pair["fine"].summary
        row: dict = {"stable": {m: pair[m].summary["stable"] for m in MODELS}}
        for ref in ("rear", "middle", "front"):
            a, b = c["max_rel_gap_error"][ref], f["max_rel_gap_error"][ref]
            row[f"max_rel_gap_error_{ref}"] = {"coarse": a, "fine": b, "diff_pct": _pct(b, a)}
        a, b = c["max_rel_gap_error_all"], f["max_rel_gap_error_all"]
        row["max_rel_gap_error_all"] = {"coarse": a, "fine": b, "diff_pct": _pct(b, a)}
        per_c = np.array(list(c["max_rel_gap_error_by_half_magnet"].values()))
        per_f = np.array(list(f["max_rel_gap_error_by_half_magnet"].values()))
        d = 100 * (per_f - per_c) / per_c
        names = list(c["max_rel_gap_error_by_half_magnet"])
        row["per_half_magnet_diff_pct"] = {
            "min": float(d.min()),
            "median": float(np.median(d)),
            "max": float(d.max()),
            "max_at": names[int(np.argmax(d))],
            "worst_half_magnet": {m: pair[m].summary["worst_half_magnet"]["name"] for m in MODELS},
        }
        row["max_midspan_deflection_m"] = {
            "coarse": c["max_midspan_deflection_m"],
            "fine": f["max_midspan_deflection_m"],
            "diff_pct": _pct(f["max_midspan_deflection_m"], c["max_midspan_deflection_m"]),
        }
        row["carbody_wk_rms_acc_m_s2"] = {
            "coarse": c["carbody_wk_rms_acc_m_s2"],
            "fine": f["carbody_wk_rms_acc_m_s2"],
        }
        Lc, Lf = pair["coarse"].beam_loads_n, pair["fine"].beam_loads_n
        mid = Lc.shape[1] // 2
        row["beam_loads"] = {
            "beam": pair["coarse"].beam,
            "max_mid_node_fz_n": {
                "coarse": float(Lc[:, mid].max()),
                "fine": float(Lf[:, mid].max()),
            },
            "max_any_node_fz_n": {"coarse": float(Lc.max()), "fine": float(Lf.max())},
            "rms_difference_over_peak": float(
                np.sqrt(np.mean((Lf - Lc) ** 2)) / max(Lc.max(), 1e-9)
            ),
            "total_load_rel_diff": float(abs(Lf.sum() - Lc.sum()) / max(abs(Lc.sum()), 1e-9)),
        }
        row["wall_s"] = {m: pair[m].wall_s for m in MODELS}
        row["wall_ratio_fine_over_coarse"] = pair["fine"].wall_s / pair["coarse"].wall_s
        middle, pv = middle_pillar_view(pair["fine"])
        with np.errstate(invalid="ignore"):
            near = np.abs(pv["d_m"]) < 0.3
            far = np.abs(np.abs(pv["d_m"]) - pair["fine"].span_m / 2) < 2.0
        row["pillar"] = {"half_magnet": middle}
        for key, vals in (
            ("bend", pv["bend"]),
            ("force_spread", pv["force_spread"]),
            ("moment", np.abs(pv["moment_n_m"])),
        ):
            unit = "_n_m" if key == "moment" else ""
            for where, sel in (("at_pillar", near), ("mid_span", far)):
                row["pillar"][f"{key}_{where}_max{unit}"] = (
                    float(vals[sel].max()) if sel.any() else None
                )
        out[f"{v:g}"] = row
    return out


def report_md(table: dict) -> str:
    """The comparison as a markdown table (docs/magnet.md quotes it)."""
    lines = [
        "| quantity | speed | coarse | fine | fine − coarse |",
        "|---|---|---|---|---|",
    ]
    for v, row in table.items():
        for key in ("rear", "middle", "front"):
            r = row[f"max_rel_gap_error_{key}"]
            lines.append(
                f"| max\\|Δs\\|/s {key} | {v} km/h | {r['coarse']:.4f} | {r['fine']:.4f} | "
                f"{r['diff_pct']:+.1f} % |"
            )
        r = row["max_rel_gap_error_all"]
        lines.append(
            f"| max\\|Δs\\|/s all 48 | {v} km/h | {r['coarse']:.4f} | {r['fine']:.4f} | "
            f"{r['diff_pct']:+.1f} % |"
        )
        p = row["per_half_magnet_diff_pct"]
        lines.append(
            f"| per half magnet | {v} km/h | | | {p['min']:+.1f} … {p['max']:+.1f} % "
            f"(median {p['median']:+.1f} %) |"
        )
        cw, fw = row["carbody_wk_rms_acc_m_s2"]["coarse"], row["carbody_wk_rms_acc_m_s2"]["fine"]
        lines.append(
            f"| car body a_w [m/s²] | {v} km/h | {_fmt(cw)} | {_fmt(fw)} | {_fmt_pct(fw, cw)} |"
        )
        d = row["max_midspan_deflection_m"]
        lines.append(
            f"| max mid-span deflection [mm] | {v} km/h | {1e3 * d['coarse']:.3f} | "
            f"{1e3 * d['fine']:.3f} | {d['diff_pct']:+.2f} % |"
        )
        b = row["beam_loads"]
        m = b["max_mid_node_fz_n"]
        lines.append(
            f"| beam {b['beam']} mid-node Fz max [kN] | {v} km/h | {m['coarse'] / 1e3:.1f} | "
            f"{m['fine'] / 1e3:.1f} | {_pct(m['fine'], m['coarse']):+.1f} % "
            f"(RMS difference {100 * b['rms_difference_over_peak']:.1f} % of the peak) |"
        )
        pl = row["pillar"]
        lines.append(
            f"| pole gaps off a line, {pl['half_magnet']} [s_des] | {v} km/h | — | "
            f"{_opt(pl['bend_at_pillar_max'])} at a pillar, {_opt(pl['bend_mid_span_max'])} "
            "mid-span | |"
        )
        lines.append(
            f"| pole-force spread / mean | {v} km/h | — | "
            f"{_opt(pl['force_spread_at_pillar_max'])} at a pillar, "
            f"{_opt(pl['force_spread_mid_span_max'])} mid-span | |"
        )
        lines.append(
            f"| wall time [s] | {v} km/h | {row['wall_s']['coarse']:.1f} | "
            f"{row['wall_s']['fine']:.1f} | × {row['wall_ratio_fine_over_coarse']:.1f} |"
        )
    return "\n".join(lines) + "\n"


def _opt(v: float | None) -> str:
    return "–" if v is None else f"{v:.4f}"


def _values(v) -> list[float]:
    """A per-section value (dict, list or number) as a list."""
    if isinstance(v, dict):
        return list(v.values())
    return list(v) if isinstance(v, (list, tuple)) else [v]


def _fmt(v) -> str:
    return ", ".join(f"{x:.4f}" for x in _values(v))


def _fmt_pct(f, c) -> str:
    return ", ".join(f"{_pct(a, b):+.1f} %" for a, b in zip(_values(f), _values(c)))


def figures(runs: dict[float, dict[str, ModelRun]], out: Path) -> list[Path]:
    """Per-half-magnet gap errors, nodal loads on the watched beam, the pillar view."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    paths = []
    fig, axes = plt.subplots(len(runs), 1, figsize=(10, 3.2 * len(runs)), squeeze=False)
    for ax, (v, pair) in zip(axes[:, 0], runs.items()):
        for m, off in (("coarse", -0.2), ("fine", 0.2)):
            g = list(pair[m].summary["max_rel_gap_error_by_half_magnet"].values())
            ax.bar(np.arange(len(g)) + off, g, width=0.4, label=m)
        ax.set_title(f"{v:g} km/h: max |Δs|/s_des per half magnet (front → rear)")
        ax.set_xlabel("half magnet")
        ax.legend()
    fig.tight_layout()
    paths.append(out / "magnet_models_gap_errors.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)

    v = max(runs)
    pair = runs[v]
    h = pair["coarse"].summary["step_s"]
    fig, ax = plt.subplots(figsize=(10, 3.5))
    mid = pair["coarse"].beam_loads_n.shape[1] // 2
    for m in MODELS:
        L = pair[m].beam_loads_n
        ax.plot(np.arange(len(L)) * h, L[:, mid] / 1e3, label=f"{m}: mid node", lw=0.9)
        ax.plot(np.arange(len(L)) * h, L[:, 2] / 1e3, label=f"{m}: node 2", lw=0.9)
    ax.set_title(f"{v:g} km/h: equivalent nodal force Fz on beam {pair['coarse'].beam} (eq. 5)")
    busy = np.flatnonzero(pair["coarse"].beam_loads_n.max(axis=1) > 0)
    if busy.size:
        ax.set_xlim((busy[0] - 20) * h, (busy[-1] + 20) * h)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("Fz [kN]")
    ax.legend(ncol=2, fontsize=8)
    fig.tight_layout()
    paths.append(out / "magnet_models_nodal_loads.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)

    middle, pv = middle_pillar_view(pair["fine"])
    order = np.argsort(pv["d_m"])
    fig, axes = plt.subplots(2, 1, figsize=(10, 5.5), sharex=True)
    axes[0].plot(pv["d_m"][order], 1e6 * pv["bend"][order] * pair["fine"].s_des_m, ".", ms=2)
    axes[0].set_ylabel("pole gaps off a line [µm]")
    axes[0].set_title(
        f"{v:g} km/h, half magnet {middle}, fine model: the pole gaps' bend "
        "(no pitch of the rigid magnet removes it)",
        fontsize=10,
    )
    axes[1].plot(pv["d_m"][order], pv["moment_n_m"][order] / 1e3, ".", ms=2)
    axes[1].set_ylabel("pole-force moment\nabout the FAP [kN m]")
    axes[1].set_xlabel("FAP − nearest pillar [m]")
    fig.tight_layout()
    paths.append(out / "magnet_models_pillar.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)
    return paths


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--speeds", type=float, nargs="+", default=[300.0, 600.0])
    ap.add_argument("--duration-s", type=float, default=None, help="default: the scenario's")
    ap.add_argument("--out", default="out/magnet_models")
    ap.add_argument("--beam", type=int, default=WATCHED_BEAM, help="beam of the nodal loads")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    runs: dict[float, dict[str, ModelRun]] = {}
    for v in args.speeds:
        runs[v] = {}
        for m in MODELS:
            r = run_model(v, m, args.duration_s, args.beam)
            runs[v][m] = r
            print(f"{v:g} km/h {m}: {r.wall_s:.1f} s, stable {r.summary['stable']}", flush=True)
    table = compare(runs)
    (out / "magnet_models.json").write_text(json.dumps(table, indent=2))
    md = report_md(table)
    (out / "magnet_models.md").write_text(md)
    for p in figures(runs, out):
        print(p)
    print(md)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
