#!/usr/bin/env python3
r"""How the guideway's built geometry changes the paper's Fig. 9 numbers: a Markdown table from
two direct-mode sweeps of the same matrix, one on plane beams and one with an irregularity::

    maglev sweep --mode direct --speeds 200 300 400 500 600 --E-factors 0.75 1 1.25 1.5 \\
        --set irregularity=none --jobs 2 --out out/irr/none
    maglev sweep ... --set irregularity=tve --out out/irr/tve
    python scripts/irregularity_table.py out/irr/none out/irr/tve [--out table.md]

Per cell: max |Δs|/s at the rear / middle / front reference half magnets and over every half
magnet, and the largest car-body a_w (ISO 2631), plane → irregular.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def _cells(sweep_dir: Path) -> dict[tuple[float, float], dict]:
    rows = json.loads((sweep_dir / "sweep.json").read_text())["rows"]
    out = {}
    for r in rows:
        summ = json.loads((Path(r["run_dir"]) / "summary.json").read_text())
        out[(float(r["speed_kmh"]), float(r["E_factor"]))] = summ
    return out


def _pair(a: float, b: float, fmt: str = "{:.3f}") -> str:
    return f"{fmt.format(a)} → {fmt.format(b)}"


def table(plane: dict, irregular: dict) -> str:
    """The Markdown table of the cells both sweeps hold."""
    lines = [
        "| km/h | E/E0 | rear | middle | front | all 48 | a_w max [m/s²] | stable |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for key in sorted(set(plane) & set(irregular)):
        a, b = plane[key], irregular[key]
        ra, rb = a["max_rel_gap_error"], b["max_rel_gap_error"]
        cols = [_pair(ra[p], rb[p]) for p in ("rear", "middle", "front")]
        cols.append(_pair(a["max_rel_gap_error_all"], b["max_rel_gap_error_all"]))
        cols.append(_pair(max(a["carbody_wk_rms_acc_m_s2"]), max(b["carbody_wk_rms_acc_m_s2"])))
        stable = f"{'yes' if a['stable'] else 'no'} → {'yes' if b['stable'] else 'no'}"
        lines.append(f"| {key[0]:g} | {key[1]:g} | " + " | ".join(cols) + f" | {stable} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("plane", type=Path, help="sweep directory on plane beams")
    ap.add_argument("irregular", type=Path, help="sweep directory with the irregularity")
    ap.add_argument("--out", type=Path, help="also write the table here")
    args = ap.parse_args(argv)
    md = table(_cells(args.plane), _cells(args.irregular))
    print(md, end="")
    if args.out:
        args.out.write_text(md)
    return 0


if __name__ == "__main__":
    sys.exit(main())
