"""The one-page report of a design search (``maglev design``): ``design.json``, ``report.md``
and ``design.png`` (each criterion over the searched axis, its limit drawn, the answer marked).
"""

from __future__ import annotations

import json
from pathlib import Path

from maglev_app.studies.design import Design
from maglev_app.studies.figures import _plt, _save

#: (value key, axis label, scale, limit of a Design's criteria, criterion)
_PANELS = (
    ("max_rel_gap_error", "max |Δs|/s, worst half magnet", 1.0, "max_rel_gap_error"),
    ("gap_min_m", "smallest gap [mm]", 1e3, "gap_min"),
    ("carbody_aw_m_s2", "car body a_w (ISO 2631) [m/s²]", 1.0, "carbody_aw"),
)


def _limit(d: Design, crit: str, pts) -> float:
    c = d.criteria
    if crit == "max_rel_gap_error":
        return c.max_rel_gap_error
    if crit == "carbody_aw":
        return c.max_aw_m_s2
    return pts[0].values["gap_min_limit_m"] * 1e3


def plot(d: Design, out: Path) -> Path:
    """``design.png``: one panel per criterion over the searched axis, limit dashed, points that
    meet every criterion filled, unstable ones crossed, the answer a vertical line.
    """
    plt = _plt()
    xs = sorted(d.search.points)
    pts = [d.search.points[x] for x in xs]
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8))
    for ax, (key, label, scale, crit) in zip(axes, _PANELS):
        ys = [p.values[key] * scale for p in pts]
        ax.plot(xs, ys, "-", color="0.6", lw=1)
        for x, y, p in zip(xs, ys, pts):
            style = "x" if not p.values["stable"] else ("o" if p.meets else "s")
            ax.plot(x, y, style, color="tab:green" if p.meets else "tab:red", mfc="none")
        ax.axhline(_limit(d, crit, pts), ls="--", color="k", lw=1, label="limit")
        if d.answer is not None:
            ax.axvline(d.answer, color="tab:blue", lw=1, label=f"answer {d.answer:g}")
        ax.set_xlabel("E/E0" if d.axis == "E_factor" else "speed [km/h]")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.suptitle(d.sentence(), fontsize=9)
    fig.tight_layout()
    return _save(fig, out)


def markdown(d: Design, figure: str | None) -> str:
    """``report.md``: the question, the answer with its binding criterion, the check beyond it,
    the monotonicity check and every evaluated point.
    """
    c = d.criteria
    ax = "E/E0" if d.axis == "E_factor" else "speed [km/h]"
    lines = [
        f"# maglev design {d.question}",
        "",
        f"**{d.sentence()}**",
        "",
        f"Criteria (every half magnet, every seed): stable; max |Δs|/s ≤ {c.max_rel_gap_error:g}; "
        f"smallest gap ≥ safe minimum + {c.gap_margin_m * 1e3:g} mm; car-body a_w ≤ "
        f"{c.max_aw_m_s2:g} m/s². Fixed: {d.fixed}. Range {d.search.lo:g}–{d.search.hi:g}, "
        f"tolerance {d.search.tol:g}. Seeds: {d.runs.get('seeds')}. Runs: "
        f"{d.runs.get('ran')} run, {d.runs.get('cached')} from the cache.",
        "",
    ]
    if d.check is not None:
        p = d.check
        verdict = "meets every criterion" if p.meets else f"fails {', '.join(p.failing)}"
        lines += [f"Check 10 % beyond the answer ({ax} {getattr(p, d.axis):g}): {verdict}.", ""]
    lines += (
        ["Monotone over the evaluated points: yes.", ""]
        if not d.monotonicity
        else [
            "**Not monotone** over the evaluated points:",
            *[f"- {n}" for n in d.monotonicity],
            "",
        ]
    )
    if figure:
        lines += [f"![criteria over {ax}]({figure})", ""]
    lines += [
        f"| {ax} | meets | stable | max \\|Δs\\|/s | min gap [mm] | a_w [m/s²] | failing |",
        "|---|---|---|---|---|---|---|",
    ]
    for x in sorted(d.search.points):
        p = d.search.points[x]
        v = p.values
        lines.append(
            f"| {x:g} | {'yes' if p.meets else 'no'} | {'yes' if v['stable'] else 'no'} | "
            f"{v['max_rel_gap_error']:.3f} | {v['gap_min_m'] * 1e3:.2f} | "
            f"{v['carbody_aw_m_s2']:.3f} | {', '.join(p.failing) or '—'} |"
        )
    return "\n".join(lines) + "\n"


def write(d: Design, out: Path, figures: bool = True) -> dict[str, str]:
    """``design.json``, ``report.md`` and (``figures``) ``design.png`` in ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    files = {"json": str(out / "design.json"), "report": str(out / "report.md")}
    png = None
    if figures and d.search.points:
        png = plot(d, out / "design.png")
        files["figure"] = str(png)
    (out / "design.json").write_text(json.dumps(d.as_dict(), indent=2))
    (out / "report.md").write_text(markdown(d, png.name if png else None))
    return files
