"""``maglev design``: answer the design question directly (maglev_app.studies.design).

``maglev design stiffness --speed-kmh V``: the smallest E/E0 that meets the criteria at V;
``maglev design speed --E-factor F``: the highest speed that meets them on E/E0 = F.  Both write
``DIR/design.json``, ``DIR/report.md`` and ``DIR/design.png``; the runs are cached in
``DIR/runs/``.  Exit code 0 with an answer, 1 when no value of the range meets the criteria,
2 on bad input, 130 when interrupted (the finished runs stay cached).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

from maglev_app.cli.sweep import set_overrides
from maglev_app.studies import design as D
from maglev_app.studies import design_report as R
from maglev_cosim.scenario import irregularity_of


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "design",
        help="the design question: the girder stiffness a speed needs, the speed it allows",
        description="Search the smallest E/E0 (stiffness) or the highest speed (speed) that meets "
        "the levitation criteria: stable, max |Δs|/s of every half magnet, smallest gap, car-body "
        "comfort (ISO 2631), over several irregularity seeds when irregularity is on.",
    )
    dsub = p.add_subparsers(dest="design_command", metavar="QUESTION")
    dsub.required = True
    #: (question, help, fixed option, its dest and help, range option, its default, unit)
    questions = (
        (
            "stiffness",
            "smallest E/E0 meeting the criteria at a speed",
            "--speed-kmh",
            "speed_kmh",
            "train speed [km/h]",
            "--E-range",
            (0.5, 2.0),
            0.02,
            "",
        ),
        (
            "speed",
            "highest speed meeting the criteria on a guideway",
            "--E-factor",
            "E_factor",
            "Young's modulus factor E/E0",
            "--speed-range",
            (100.0, 700.0),
            10.0,
            " [km/h]",
        ),
    )
    for name, help_, fixed, dest, fixed_help, rng, default, tol, unit in questions:
        q = dsub.add_parser(name, help=help_)
        q.add_argument(fixed, dest=dest, type=float, required=True, help=fixed_help)
        q.add_argument(
            rng,
            dest="range",
            nargs=2,
            type=float,
            default=list(default),
            metavar=("LO", "HI"),
            help=f"range searched{unit} (default {default[0]:g} {default[1]:g})",
        )
        q.add_argument(
            "--tol", type=float, default=tol, help=f"resolution{unit} (default {tol:g})"
        )
        _add_common(q)
        q.set_defaults(func=main, question=name, range_option=rng)


def _add_common(p: argparse.ArgumentParser) -> None:
    c = D.Criteria()
    p.add_argument(
        "--max-rel-gap-error",
        type=float,
        default=c.max_rel_gap_error,
        help=f"limit of max |Δs|/s of every half magnet (default {c.max_rel_gap_error})",
    )
    p.add_argument(
        "--gap-margin-m",
        type=float,
        default=c.gap_margin_m,
        help=f"smallest gap >= the safe minimum + this [m] (default {c.gap_margin_m})",
    )
    p.add_argument(
        "--max-aw",
        type=float,
        default=c.max_aw_m_s2,
        help=f"limit of the car bodies' ISO 2631 a_w [m/s²] (default {c.max_aw_m_s2})",
    )
    p.add_argument(
        "--irregularity",
        metavar="FILE|NAME|none",
        help="the rail's built geometry (a profile file or packaged profile, e.g. tve)",
    )
    p.add_argument(
        "--irregularity-seed",
        type=int,
        metavar="N",
        help="first seed (default: the profile's); the seeds are N, N+1, ...",
    )
    p.add_argument(
        "--seeds",
        type=int,
        default=None,
        help="irregularity seeds per point (default 3 with irregularity, else 1)",
    )
    p.add_argument("--config", help="base scenario file (default: the paper's for the speed)")
    p.add_argument("--duration-s", type=float, help="simulated time per run (default: per speed)")
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="FIELD=VALUE",
        help="override a scenario field in every run (YAML value)",
    )
    p.add_argument("--jobs", type=int, default=None, help="runs at a time (default: all cores)")
    p.add_argument("--no-figures", action="store_true", help="no design.png")
    p.add_argument("--out", required=True, help="output directory (runs cached in DIR/runs)")
    p.add_argument("--quiet", action="store_true", help="no progress lines")


def _checked_range(name: str, rng: list[float], lo: float, hi: float, tol: float) -> None:
    a, b = rng
    if not (lo <= a < b <= hi):
        raise ValueError(f"{name} {a:g} {b:g} is out of range: need {lo:g} <= LO < HI <= {hi:g}")
    if not (0 < tol < b - a):
        raise ValueError(f"--tol {tol:g} is out of range (0, HI - LO = {b - a:g})")


def _seeds(args: argparse.Namespace, overrides: dict) -> list[int | None]:
    irr = overrides.get("irregularity")
    if irr is None:
        if args.irregularity_seed is not None or (args.seeds or 1) > 1:
            raise ValueError("--seeds/--irregularity-seed need an irregularity (--irregularity)")
        return [None]
    n = 3 if args.seeds is None else args.seeds
    if not 1 <= n <= 100:
        raise ValueError(f"--seeds {n} is out of range [1, 100]")
    first = irr.seed if args.irregularity_seed is None else args.irregularity_seed
    return [first + i for i in range(n)]


def _cells(args: argparse.Namespace, out: Path, say) -> D.Cells:
    over = set_overrides(args.set)
    if args.irregularity is not None:
        over["irregularity"] = args.irregularity
    if "irregularity" in over:
        over["irregularity"] = irregularity_of("--irregularity", over["irregularity"])
    jobs = args.jobs if args.jobs is not None else (os.cpu_count() or 1)
    if jobs < 1:
        raise ValueError(f"--jobs {jobs} is out of range [1, inf)")
    return D.Cells(out, _seeds(args, over), over, args.duration_s, args.config, jobs, say)


def main(args: argparse.Namespace) -> int:
    stiff = args.question == "stiffness"
    if stiff:
        _checked_range(args.range_option, args.range, 0.05, 10.0, args.tol)
        if not 0 < args.speed_kmh <= 1000:
            raise ValueError(f"--speed-kmh {args.speed_kmh:g} is out of range (0, 1000]")
    else:
        _checked_range(args.range_option, args.range, 1.0, 1000.0, args.tol)
        if not 0 < args.E_factor <= 10:
            raise ValueError(f"--E-factor {args.E_factor:g} is out of range (0, 10]")
    crit = D.Criteria(args.max_rel_gap_error, args.gap_margin_m, args.max_aw)
    crit.validate()
    out = Path(args.out)
    say = (lambda m: None) if args.quiet else (lambda m: print(m, file=sys.stderr, flush=True))
    cells = _cells(args, out, say)
    cells.scenario(
        *((args.speed_kmh, 1.0) if stiff else (args.range[0], args.E_factor)), cells.seeds[0]
    )  # the base scenario is valid before anything runs
    t0 = time.perf_counter()
    fixed = args.speed_kmh if stiff else args.E_factor
    rng = tuple(args.range)
    design = D.run_design(args.question, fixed, rng, args.tol, crit, cells)
    design.runs["wall_time_s"] = round(time.perf_counter() - t0, 2)
    design.runs["jobs"] = cells.jobs
    files = R.write(design, out, figures=not args.no_figures)
    print(design.sentence())
    if design.check is not None:
        c = design.check
        verdict = "meets every criterion" if c.meets else f"fails {', '.join(c.failing)}"
        print(f"check 10 % beyond ({getattr(c, design.axis):g}): {verdict}")
    for note in design.monotonicity:
        print(f"not monotone: {note}")
    say(
        f"design: {cells.ran} runs, {cells.cached} cached, {design.runs['wall_time_s']:.0f} s; "
        f"wrote {', '.join(files.values())}"
    )
    return 0 if design.answer is not None else 1
