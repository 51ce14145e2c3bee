"""Long run over the infinite guideway: constant memory and a periodic steady state span after
span.

The direct scheduler runs without keeping series (``keep_series=False``); a per-step callback
folds each step into per-span statistics (span j = the beam the foremost GMU is on) and the
process's resident memory is sampled once per span.  A periodic steady state shows as the
per-span statistics repeating: the relative change from one span to the next goes to zero.

``python -m maglev_app.studies.longrun --distance-m 10000 --speed-kmh 600 --out DIR`` writes
``DIR/longrun.json`` (per-span rows) and ``DIR/longrun.png``.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from maglev_cosim import bringup
from maglev_cosim.metrics import reference_half_magnets
from maglev_cosim.scenario import Scenario
from maglev_cosim.scheduler import run_single

from .figures import _plt, _save


def rss_mb(pid: int | str = "self") -> float:
    """Resident set size of process ``pid`` (default: this one) [MB] (Linux /proc; NaN elsewhere
    or when the process is gone).
    """
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return float(line.split()[1]) / 1024.0
    except OSError:
        pass
    return float("nan")


@dataclass
class SpanRow:
    span: int  # beam under the foremost GMU
    t_end_s: float
    rel_gap_err: dict  # max |Δs|/s_des over the span at rear/middle/front
    dz_m: dict  # z_max - z_min over the span
    midspan_max_m: float  # largest |mid-span deflection| of any ring beam over the span
    carbody_rms_acc_m_s2: list
    rss_mb: float


@dataclass
class _Acc:
    span: int = -1
    gmax: np.ndarray = field(default_factory=lambda: np.zeros(3))
    zmin: np.ndarray = field(default_factory=lambda: np.full(3, np.inf))
    zmax: np.ndarray = field(default_factory=lambda: np.full(3, -np.inf))
    wmax: float = 0.0
    acc2: np.ndarray | None = None
    n: int = 0


class _SpanFolder:
    """Folds the steps of a run into one :class:`SpanRow` per span (see module docstring).

    Parameters
    ----------
    idx : ndarray of int, shape (3,)
        Half magnets of the rear, middle and front reference positions.
    span_m : float
        Beam length [m]; span j = the beam the foremost reference GMU is on.
    s_des_m : float
        Nominal air gap [m].
    progress : callable or None
        Called with a line every ``every_spans`` spans.
    """

    def __init__(
        self, idx: np.ndarray, span_m: float, s_des_m: float, progress, every_spans: int
    ) -> None:
        self.idx, self.span_m, self.s_des_m = idx, span_m, s_des_m
        self.progress, self.every_spans = progress, every_spans
        self.rows: list[SpanRow] = []
        self.a = _Acc()
        self.t0 = time.perf_counter()

    def close(self, t_s: float) -> None:
        """End the current span at ``t_s`` [s]: append its row (nothing if it saw no step)."""
        a = self.a
        if a.n == 0:
            return
        rms = np.sqrt(a.acc2 / a.n) if a.acc2 is not None else np.zeros(0)
        self.rows.append(
            SpanRow(
                a.span,
                t_s,
                dict(zip(("rear", "middle", "front"), map(float, a.gmax))),
                dict(zip(("rear", "middle", "front"), map(float, a.zmax - a.zmin))),
                float(a.wmax),
                [float(v) for v in rms],
                rss_mb(),
            )
        )
        if self.progress and len(self.rows) % self.every_spans == 0:
            self._report(t_s)

    def _report(self, t_s: float) -> None:
        r = self.rows[-1]
        self.progress(
            f"span {r.span}: t = {t_s:.2f} s, rear max|ds|/s {r.rel_gap_err['rear']:.4f}, "
            f"dz rear {r.dz_m['rear'] * 1e3:.3f} mm, RSS {r.rss_mb:.1f} MB, "
            f"wall {time.perf_counter() - self.t0:.0f} s"
        )

    def _start(self, span: int) -> None:
        a = self.a
        a.span, a.n, a.wmax = span, 0, 0.0
        a.gmax[:] = 0.0
        a.zmin[:] = np.inf
        a.zmax[:] = -np.inf
        a.acc2 = None

    def on_step(self, rec) -> None:
        """Fold one step record of the scheduler into the current span."""
        vo = rec.vehicle
        j = int(math.floor(vo.x_gmu_m[self.idx[2]] / self.span_m))
        if j != self.a.span:
            self.close(vo.t_s)
            self._start(j)
        self._fold(vo, rec.midspan)

    def _fold(self, vo, midspan) -> None:
        """Running maxima/minima of the relative gap error [-], GMU heave [m], mid-span
        deflection [m], and the sum of squared car-body accelerations [m²/s⁴].
        """
        a, idx = self.a, self.idx
        g = np.abs(vo.gap_gmu_m[idx] - self.s_des_m) / self.s_des_m
        np.maximum(a.gmax, g, out=a.gmax)
        z = vo.z_gmu_m[idx]
        np.minimum(a.zmin, z, out=a.zmin)
        np.maximum(a.zmax, z, out=a.zmax)
        # GuidewaySubsystem.midspan(): (beam ids, deflections)
        mid = np.asarray(midspan[1] if isinstance(midspan, tuple) else midspan, dtype=float)
        if mid.size:
            a.wmax = max(a.wmax, float(np.max(np.abs(mid))))
        acc = np.asarray(vo.carbody_acc_m_s2, dtype=float)
        a.acc2 = acc**2 if a.acc2 is None else a.acc2 + acc**2
        a.n += 1


def run_long(
    distance_m: float = 10_000.0,
    speed_kmh: float = 600.0,
    E_factor: float = 1.0,
    progress=print,
    every_spans: int = 20,
) -> tuple[list[SpanRow], dict]:
    """Run ``distance_m`` at ``speed_kmh``; returns (per-span rows, run info)."""
    sc = Scenario(
        speed_kmh=speed_kmh, duration_s=distance_m / (speed_kmh / 3.6), E_factor=E_factor
    )
    sc.validate()
    models = bringup.build_models(sc)
    mech = models.mech
    span_m = float(models.beam.L)
    refs = reference_half_magnets(mech.gmu_x_m, mech.length_m)
    idx = np.array([refs["rear"], refs["middle"], refs["front"]])
    folder = _SpanFolder(idx, span_m, mech.s_des_m, progress, every_spans)
    res = run_single(sc, on_step=folder.on_step, models=models, keep_series=False)
    folder.close(res.steps_done * models.h_s)
    info = {
        "speed_kmh": speed_kmh,
        "distance_m": distance_m,
        "E_factor": E_factor,
        "span_m": span_m,
        "stable": res.stable,
        "unstable_cause": res.unstable_cause,
        "steps": res.steps_done,
        "wall_time_s": res.wall_time_s,
        # by name, as in summary.json
        "reference_half_magnets": {k: mech.half_magnet_names[i] for k, i in refs.items()},
    }
    return folder.rows, info


def steady_state(rows: list[SpanRow], key: str = "rear", tol: float = 0.01) -> dict:
    """First span from which the rear's per-span gap error and Δz change by < ``tol`` (relative)
    span to span.
    """
    g = np.array([r.rel_gap_err[key] for r in rows])
    dz = np.array([r.dz_m[key] for r in rows])
    ok = np.zeros(len(rows), dtype=bool)
    if len(rows) > 2:
        rel = np.maximum(
            np.abs(np.diff(g)) / np.maximum(g[1:], 1e-12),
            np.abs(np.diff(dz)) / np.maximum(dz[1:], 1e-12),
        )
        ok[1:] = rel < tol
    # steady from the first span after which every later change stays below tol (last row may be
    # partial)
    body = ok[:-1] if len(ok) > 1 else ok
    bad = np.flatnonzero(~body)
    first = int(bad[-1] + 1) if bad.size else 0
    return {
        "tol": tol,
        "steady_from_row": first,
        "steady_from_span": rows[first].span if first < len(rows) else None,
        "rows_steady": int(len(body) - first),
    }


def plot(rows: list[SpanRow], info: dict, out: str | Path) -> Path:
    plt = _plt()

    span = [r.span for r in rows]
    fig, ax = plt.subplots(3, 1, figsize=(8, 6.5), sharex=True)
    for pos in ("rear", "middle", "front"):
        ax[0].plot(span, [r.rel_gap_err[pos] for r in rows], label=pos)
        ax[1].plot(span, [r.dz_m[pos] * 1e3 for r in rows], label=pos)
    ax[2].plot(span, [r.rss_mb for r in rows], "k")
    ax[0].set_ylabel(r"max$|\Delta s|/s_{des}$ per span")
    ax[1].set_ylabel(r"$\Delta z$ per span [mm]")
    ax[2].set_ylabel("RSS [MB]")
    ax[2].set_xlabel("span under the foremost GMU")
    ax[0].legend(fontsize=8)
    for a_ in ax:
        a_.grid(alpha=0.3)
    fig.suptitle(
        f"Long run: {info['distance_m'] / 1e3:g} km at {info['speed_kmh']:g} km/h (E/E0 = "
        f"{info['E_factor']:g})"
    )
    fig.tight_layout()
    return _save(fig, out, dpi=80)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m maglev_app.studies.longrun", description=__doc__.splitlines()[0]
    )
    p.add_argument("--distance-m", type=float, default=10_000.0)
    p.add_argument("--speed-kmh", type=float, default=600.0)
    p.add_argument("--E-factor", dest="E_factor", type=float, default=1.0)
    p.add_argument("--out", required=True)
    a = p.parse_args(argv)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    rows, info = run_long(
        a.distance_m, a.speed_kmh, a.E_factor, progress=lambda m: print(m, flush=True)
    )
    info["steady_state"] = steady_state(rows)
    rss = np.array([r.rss_mb for r in rows])
    info["rss_mb"] = {
        "first_span": float(rss[0]),
        "after_10_spans": float(rss[min(10, len(rss) - 1)]),
        "last": float(rss[-1]),
        "max": float(np.nanmax(rss)),
    }
    (out / "longrun.json").write_text(
        json.dumps({"info": info, "rows": [asdict(r) for r in rows]}, indent=1)
    )
    plot(rows, info, out / "longrun.png")
    print(json.dumps(info, indent=2))
    return 0 if info["stable"] else 1


if __name__ == "__main__":
    raise SystemExit(main())
