"""``maglev sweep``: the paper's speed x stiffness study (section VI, Fig. 7-9).

Runs the matrix (each run its own process, ``--jobs`` at a time, resumable), then writes
``DIR/sweep.csv``, ``DIR/sweep.json``, ``DIR/resonance.json`` (span-passing resonance check) and,
from the recorded MCAP files, ``DIR/fig7.png``,
``DIR/fig8.png``, ``DIR/fig9.png``.  Exit code 0 when every run finished (completed or
unstable: an unstable run is a result), 1 when a run failed, 2 on bad input.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import yaml

from maglev_app.studies import figures as F
from maglev_app.studies import resonance as R
from maglev_app.studies import stability as STAB
from maglev_app.studies import sweep as S


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "sweep",
        help="run a speed x stiffness matrix and draw Fig. 7-9",
        description="Speed x Young's-modulus sweep of the paper's section VI. Without --speeds/"
        "--configs the paper's matrix (18..600 km/h x E/E0 0.75..1.5) from the "
        "package's scenario files config/scenarios/paper_v*.yaml.",
    )
    p.add_argument("--speeds", type=float, nargs="+", metavar="KMH", help="speeds [km/h]")
    p.add_argument(
        "--E-factors", dest="E_factors", type=float, nargs="+", metavar="F", help="E/E0 values"
    )
    p.add_argument(
        "--configs",
        nargs="+",
        metavar="YAML",
        help="scenario files (each may list sweep: E_factors) instead of --speeds",
    )
    p.add_argument(
        "--duration-s",
        type=float,
        help="simulated time per run [s] (default: per speed, from the "
        "scenario file: the rear crosses 3 beams, at least 3 s)",
    )
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="FIELD=VALUE",
        help="override a scenario field in every run (YAML value), e.g. --set "
        "extra_beams_behind=1",
    )
    p.add_argument("--jobs", type=int, default=None, help="runs at a time (default: all cores)")
    p.add_argument(
        "--mode",
        choices=["single", "direct", "processes"],
        default="single",
        help="single (default): nodes on the in-process bus, recorded to MCAP (the figures need "
        "it); "
        "direct: no bus, no MCAP (table only; with --record the bags too); processes: one OS "
        "process per node",
    )
    p.add_argument(
        "--record",
        action="store_true",
        help="with --mode direct: record every run's MCAP as well (the same per-step messages "
        "as --mode single, byte for byte, without the bus), so the figures are drawn",
    )
    p.add_argument(
        "--fig8-speeds",
        type=float,
        nargs="+",
        default=[100.0, 300.0, 600.0],
        metavar="KMH",
        help="speeds drawn in Fig. 8 (default 100 300 600; those present)",
    )
    p.add_argument("--fig-beam", type=int, default=1, help="global beam of Fig. 7 (default 1)")
    p.add_argument("--no-figures", action="store_true", help="only the table")
    p.add_argument(
        "--stability-map",
        metavar="LABEL",
        default=None,
        help="also draw the sweep's stability map (stable or not per speed x E/E0, with when and "
        "where a run left the safe window): DIR/stability_map.png and .md, titled LABEL",
    )
    p.add_argument("--out", required=True, help="sweep directory (one sub-directory per run)")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    p.set_defaults(func=main)


def set_overrides(items: list[str]) -> dict:
    """The scenario fields of ``--set FIELD=VALUE`` options (values read as YAML)."""
    out = {}
    for it in items:
        if "=" not in it:
            raise ValueError(f"--set {it!r}: expected FIELD=VALUE")
        k, v = it.split("=", 1)
        out[k.strip()] = yaml.safe_load(v)
    return out


def make_figures(out: Path, fig8_speeds=None, beam: int = 1, say=print) -> dict[str, str]:
    """fig7/8/9.png in ``out`` from the runs' MCAP files; a figure that cannot be drawn is
    reported, not fatal.
    """
    made = {}
    jobs = {
        "fig7": lambda: F.fig7_from(out, out / "fig7.png", beam=beam),
        "fig8": lambda: F.fig8_from(out, out / "fig8.png", speeds=fig8_speeds),
        "fig9": lambda: F.fig9_from(out, out / "fig9.png"),
    }
    for name, fn in jobs.items():
        try:
            made[name] = str(fn())
        except ValueError as exc:
            say(f"sweep: {name} not drawn: {exc}")
    return made


def _stability_map(out: Path, rows: list[dict], label: str) -> str:
    """DIR/stability_map.png and .md of the sweep's rows (failed runs left out)."""
    maps = {label: STAB.cells_of([r for r in rows if r["status"] != "failed"])}
    png = STAB.plot_maps(maps, out / "stability_map.png")
    (out / "stability_map.md").write_text(STAB.markdown(maps))
    return str(png)


def main(args: argparse.Namespace) -> int:
    if args.jobs is not None and args.jobs < 1:
        raise ValueError(f"--jobs {args.jobs} is out of range [1, inf)")
    if args.record and args.mode != "direct":
        raise ValueError(f"--record: with --mode direct only (--mode {args.mode} records anyway)")
    specs = S.plan(
        speeds=args.speeds,
        E_factors=args.E_factors,
        duration_s=args.duration_s,
        configs=args.configs,
        overrides=set_overrides(args.set),
    )
    out = Path(args.out)
    say = (lambda m: None) if args.quiet else (lambda m: print(m, flush=True))
    say(f"sweep: {len(specs)} runs into {out} (mode {args.mode}, jobs {args.jobs or 'all cores'})")
    t0 = time.time()
    res = S.run_sweep(specs, out, jobs=args.jobs, mode=args.mode, progress=say, record=args.record)
    meta = {
        "started_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime(t0)),
        "wall_time_s": res.wall_time_s,
        "mode": args.mode,
        "record": bool(args.record or args.mode != "direct"),
        "jobs": args.jobs,
        "ran": res.ran,
        "skipped": res.skipped,
        "argv": sys.argv[1:],
    }
    csv_p, json_p = S.write_table(out, res.rows, meta)

    checks = [
        c.as_dict()
        for m in ("dz_rear_mm", "gap_rel_err_rear", "max_midspan_mm")
        for c in R.check_rows(res.rows, m)
    ]
    (out / "resonance.json").write_text(json.dumps(checks, indent=2))
    figs = {}
    if not args.no_figures and (args.mode != "direct" or args.record):
        figs = make_figures(out, fig8_speeds=args.fig8_speeds, beam=args.fig_beam, say=say)
        meta["figures"] = figs
        S.write_table(out, res.rows, meta)
    if args.stability_map is not None:
        figs["stability_map"] = _stability_map(out, res.rows, args.stability_map)
    n_failed = sum(1 for r in res.rows if r["status"] == "failed")
    n_unst = sum(1 for r in res.rows if r["status"] == "unstable")
    say(
        f"sweep: done in {res.wall_time_s:.0f} s: {len(res.rows) - n_failed - n_unst} "
        f"completed, {n_unst} unstable, "
        f"{n_failed} failed; wrote {csv_p}, {json_p}"
        + (", " + ", ".join(figs.values()) if figs else "")
    )
    return 1 if n_failed else 0
