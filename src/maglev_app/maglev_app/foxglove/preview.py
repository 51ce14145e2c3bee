"""The scene of :mod:`.scene` drawn with matplotlib: a side view (x-z) of the same entities the
bridge sends to Foxglove — a **preview**, not a Foxglove screenshot.

    .venv/bin/python -m maglev_app.foxglove.preview out/run_600kmh/run.mcap --at-s 1.5 \
        --out docs/figures/scene_preview.png
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from maglev_app.foxglove.scene import (
    DEFAULT_SCALE,
    SCENE_TOPICS,
    Entity,
    build_scene,
    frame_from_cdr,
)
from maglev_app.foxglove.sources import scene_model


def _corners(center, size, pitch_rad: float) -> np.ndarray:
    """The x-z outline (4, 2) of a box pitched nose-up by ``pitch_rad``."""
    hx, hz = 0.5 * size[0], 0.5 * size[2]
    local = np.array([[-hx, -hz], [hx, -hz], [hx, hz], [-hx, hz]])
    c, s = np.cos(pitch_rad), np.sin(pitch_rad)
    rot = np.array([[c, -s], [s, c]])  # nose up: +x end goes to +z
    return local @ rot.T + np.array([center[0], center[2]])


def draw(
    ax,
    entities: list[Entity],
    title: str = "",
    x_range: tuple[float, float] | None = None,
    z_stretch: float = 1.0,
) -> None:
    """Draw the entities' side view on ``ax`` (x along the track, z up).

    ``z_stretch`` stretches the drawing's z axis on top of the scene's own exaggeration of the
    vertical motions (the scene's heights are true; a 78 m train is long and flat).  The
    ``labels`` entity goes into the top-left corner rather than at its 3D position.
    """
    from matplotlib.patches import Polygon

    corner = []
    for e in entities:
        for band in e.bands:
            poly = np.vstack([band.lower[:, [0, 2]], band.upper[::-1][:, [0, 2]]])
            ax.add_patch(Polygon(poly, closed=True, fc=band.color, ec="none", zorder=1))
        for line in e.lines:
            ax.plot(
                line.points[:, 0],
                line.points[:, 2],
                color=line.color,
                lw=max(0.6, 12 * line.thickness_m),
                zorder=2,
            )
        for b in e.boxes:
            ax.add_patch(
                Polygon(
                    _corners(b.center, b.size, b.pitch_rad),
                    closed=True,
                    fc=b.color,
                    ec=(0.2, 0.2, 0.2, 0.6),
                    lw=0.4,
                    zorder=3 if e.id == "vehicle/magnets" else 0,
                )
            )
        if e.id == "labels":
            corner = [lb.text for lb in e.labels]
            continue
        for lb in e.labels:
            ax.text(
                lb.position[0],
                lb.position[2],
                lb.text,
                color=lb.color,
                ha="center",
                va="bottom",
                fontsize=7 if e.id == "labels" else 6,
                zorder=4,
            )
    if corner:
        ax.text(
            0.01,
            0.03,
            "\n".join(corner),
            transform=ax.transAxes,
            va="bottom",
            ha="left",
            fontsize=8,
            bbox={"fc": "white", "ec": "0.7", "alpha": 0.9},
            zorder=5,
        )
    ax.set_aspect(z_stretch)
    ax.autoscale_view()
    if x_range is not None:
        ax.set_xlim(*x_range)
    lo, hi = ax.get_ylim()
    ax.set_ylim(lo, hi + 0.08 * (hi - lo))  # room for the section names
    ax.set_xlabel("x - x_front [m]")
    ax.set_ylabel("z [m, up]" + (f" (axis stretched x{z_stretch:g})" if z_stretch != 1.0 else ""))
    if title:
        ax.set_title(title, fontsize=9)


def frame_messages(path: str | Path, at_s: float) -> dict[str, bytes]:
    """The CDR of :data:`SCENE_TOPICS` at the first step at or after ``at_s`` in an MCAP."""
    from maglev_runtime.recording.reader import read_run

    run = read_run(path, topics=set(SCENE_TOPICS))
    t_ns = int(round(at_s * 1e9))
    out = {}
    for topic in SCENE_TOPICS:
        td = run[topic]
        i = int(np.searchsorted(td.times, t_ns))
        if i >= len(td):
            raise ValueError(f"{path}: {topic} has no message at or after {at_s} s")
        out[topic] = td.raw[i]
    return out


def render(mcap: str | Path, at_s: float, out: str | Path, scale: float = DEFAULT_SCALE) -> Path:
    """Render the scene of a recorded run at sim time ``at_s`` to ``out`` (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    model = scene_model(mcap)
    frame = frame_from_cdr(frame_messages(mcap, at_s), geometry=model.rail_geometry)
    ents = build_scene(model.geometry, frame, scale)
    fig, ax = plt.subplots(figsize=(13, 5.2), dpi=140)
    length = model.geometry.length_m
    draw(
        ax,
        ents,
        "PREVIEW drawn with matplotlib (not a Foxglove screenshot): the /maglev/scene entities "
        f"that maglev foxglove sends, from {Path(mcap).name} at t = {frame.t_ns / 1e9:.3f} s",
        x_range=(-length - 12.0, 20.0),
        z_stretch=3.0,
    )
    fig.tight_layout()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out)
    plt.close(fig)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description="Render the Foxglove scene of a run with matplotlib.")
    ap.add_argument("mcap", help="a recorded run.mcap")
    ap.add_argument("--at-s", type=float, default=1.5, help="sim time [s]")
    ap.add_argument("--scale", type=float, default=DEFAULT_SCALE)
    ap.add_argument("--out", default="docs/figures/scene_preview.png")
    a = ap.parse_args(argv)
    print(f"written {render(a.mcap, a.at_s, a.out, a.scale)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
