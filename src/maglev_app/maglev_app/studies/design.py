"""The design question, answered directly: the smallest girder stiffness E/E0 that meets the
levitation criteria at a speed (``maglev design stiffness``), or the highest speed that meets
them on a given guideway (``maglev design speed``).

A point (speed, E/E0) *meets the criteria* when, in every run of it (one per irregularity seed),

- the run is stable (it completed inside the safe gap window, no contact, no actuator hold);
- max |Δs|/s of every half magnet (``max_rel_gap_error_all``) ≤ ``max_rel_gap_error``;
- the smallest gap ≥ the scenario's safe minimum + ``gap_margin_m``;
- the car bodies' ISO 2631 frequency-weighted acceleration a_w ≤ ``max_aw_m_s2`` (0.315 m/s²:
  "not uncomfortable").

Each criterion's *margin* is its distance to its limit relative to the limit (≥ 0: met).  The
search brackets the answer: it assumes that raising E (lowering the speed) never turns a point
from meeting the criteria to failing them, evaluates the ends of the range, then splits the
bracket (several points per round, so ``jobs`` runs go at once) until it is narrower than the
tolerance; afterwards it checks that assumption on every point it evaluated and says where it
does not hold.  Every run is a direct-mode run (the step plan without a bus: the same numbers as
the distributed run, bit for bit) of the sweep's scenario of that cell (``studies.sweep.plan``),
cached under ``DIR/runs/`` by its scenario: a second search over the same cells runs nothing.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import multiprocessing
import os
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from maglev_app.studies.sweep import finished_summary, plan
from maglev_cosim.scenario import Scenario

CRITERIA = ("stable", "max_rel_gap_error", "gap_min", "carbody_aw")


@dataclass(frozen=True)
class Criteria:
    """The limits a point must meet (module docstring)."""

    max_rel_gap_error: float = 0.3
    gap_margin_m: float = 0.002
    max_aw_m_s2: float = 0.315

    def validate(self) -> None:
        """ValueError naming the option and its allowed range."""
        for name, opt, lo, hi, lo_open in (
            ("max_rel_gap_error", "--max-rel-gap-error", 0.0, 1.0, True),
            ("gap_margin_m", "--gap-margin-m", 0.0, 0.01, False),
            ("max_aw_m_s2", "--max-aw", 0.0, 10.0, True),
        ):
            v = getattr(self, name)
            rng = f"{'(' if lo_open else '['}{lo}, {hi}]"
            bad = not isinstance(v, (int, float)) or isinstance(v, bool) or not math.isfinite(v)
            if bad or v < lo or v > hi or (lo_open and v == lo):
                raise ValueError(f"{opt} = {v!r} is out of range {rng}")


@dataclass
class Point:
    """One (speed, E/E0) cell over its seeds: the worst value of each criterion and its margin."""

    speed_kmh: float
    E_factor: float
    runs: list[dict]
    values: dict[str, float | bool] = field(default_factory=dict)
    margins: dict[str, float] = field(default_factory=dict)

    @property
    def meets(self) -> bool:
        return all(m >= 0 for m in self.margins.values())

    @property
    def failing(self) -> list[str]:
        """The criteria not met: ``stable`` first (an unstable run's other values are those of a
        run cut short), then the worst (smallest margin) first.
        """
        bad = [c for c in CRITERIA if self.margins[c] < 0]
        return sorted(bad, key=lambda c: (c != "stable", self.margins[c]))

    def as_dict(self) -> dict:
        return {
            "speed_kmh": self.speed_kmh,
            "E_factor": self.E_factor,
            "meets": self.meets,
            "failing": self.failing,
            "values": self.values,
            "margins": self.margins,
            "runs": self.runs,
        }


def run_metrics(summary: dict) -> dict:
    """The criteria's values of one run's ``summary.json``."""
    aw = summary.get("carbody_wk_rms_acc_m_s2") or [float("inf")]
    return {
        "status": summary.get("status"),
        "stable": bool(summary.get("stable")) and summary.get("status") == "completed",
        "unstable_cause": summary.get("unstable_cause"),
        "max_rel_gap_error": float(summary.get("max_rel_gap_error_all", float("inf"))),
        "gap_min_m": float(summary.get("gap_min_m", 0.0)),
        "carbody_aw_m_s2": float(max(aw)),
        "worst_half_magnet": (summary.get("worst_half_magnet") or {}).get("name"),
    }


def judge(
    speed: float, E: float, runs: list[dict], crit: Criteria, gap_safe_min_m: float
) -> Point:
    """The point of these runs: worst values over the seeds and their margins (≥ 0: met)."""
    p = Point(speed, E, runs)
    gap_limit = gap_safe_min_m + crit.gap_margin_m
    stable = all(r["stable"] for r in runs)
    rel = max(r["max_rel_gap_error"] for r in runs)
    gmin = min(r["gap_min_m"] for r in runs)
    aw = max(r["carbody_aw_m_s2"] for r in runs)
    p.values = {
        "stable": stable,
        "max_rel_gap_error": rel,
        "gap_min_m": gmin,
        "carbody_aw_m_s2": aw,
        "gap_min_limit_m": gap_limit,
    }
    p.margins = {
        "stable": 1.0 if stable else -1.0,
        "max_rel_gap_error": (crit.max_rel_gap_error - rel) / crit.max_rel_gap_error,
        "gap_min": (gmin - gap_limit) / gap_limit,
        "carbody_aw": (crit.max_aw_m_s2 - aw) / crit.max_aw_m_s2,
    }
    return p


# ----------------------------------------------------------------------------- runs
@dataclass
class Cells:
    """Runs the scenario of a cell (one per seed) in a pool of worker processes, cached."""

    out: Path
    seeds: list[int | None]
    overrides: dict
    duration_s: float | None
    config: str | None
    jobs: int
    progress: Callable[[str], None] = print
    ran: int = 0
    cached: int = 0

    def scenario(self, speed: float, E: float, seed: int | None) -> Scenario:
        spec = plan(
            speeds=None if self.config else [speed],
            E_factors=[E],
            duration_s=self.duration_s,
            configs=[self.config] if self.config else None,
            overrides={**self.overrides, "speed_kmh": speed},
        )[0]
        sc = Scenario.from_dict(spec.scenario, source=spec.base_config or "<design>")
        return sc.with_irregularity_seed(seed).replace(mode="single")

    def run_dir(self, sc: Scenario) -> Path:
        """Where the run of ``sc`` is cached: named by speed, E/E0 and irregularity seed, keyed
        by the hash of its whole record.
        """
        rec = json.dumps(sc.record(), sort_keys=True)
        key = hashlib.sha256(rec.encode()).hexdigest()[:10]
        tag = "" if sc.irregularity is None else f"_seed{sc.irregularity.seed}"
        return self.out / "runs" / f"v{sc.speed_kmh:g}_E{sc.E_factor:.4f}{tag}_{key}"

    def evaluate(self, cells: list[tuple[float, float]], pool) -> dict[tuple, list[dict]]:
        """Every seed's run of every cell (speed, E): cached or run in ``pool``."""
        todo, results = [], {}
        for cell in cells:
            for seed in self.seeds:
                sc = self.scenario(*cell, seed)
                d = self.run_dir(sc)
                summ = finished_summary(d, "direct")
                if summ is not None:
                    self.cached += 1
                    results[(cell, seed)] = _with_dir(run_metrics(summ), d, seed)
                else:
                    todo.append((cell, seed, sc, d))
        futures = {pool.submit(_run_cell, sc.record(), str(d)): (c, s, d) for c, s, sc, d in todo}
        pending = set(futures)
        while pending:
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            for f in done:
                cell, seed, d = futures[f]
                m = _with_dir(run_metrics(f.result()), d, seed)
                results[(cell, seed)] = m
                self.ran += 1
                self.progress(_progress_line(cell, seed, m, len(todo) - len(pending), len(todo)))
        return {cell: [results[(cell, s)] for s in self.seeds] for cell in cells}

    def pool(self) -> ProcessPoolExecutor:
        # spawn: the workers import the cores once each and run many cells
        return ProcessPoolExecutor(self.jobs, mp_context=multiprocessing.get_context("spawn"))


def _with_dir(m: dict, d: Path, seed: int | None) -> dict:
    return {**m, "seed": seed, "run_dir": str(d)}


def _run_cell(record: dict, run_dir: str) -> dict:
    """Worker: one direct-mode run of the recorded scenario; its summary (also written)."""
    from maglev_cosim.scheduler import make_summary, run_single

    sc = Scenario.from_record(record, source=os.path.join(run_dir, "scenario"))
    summ = make_summary(run_single(sc))
    d = Path(run_dir)
    d.mkdir(parents=True, exist_ok=True)
    tmp = d / "summary.json.tmp"
    tmp.write_text(json.dumps(summ, indent=1, default=str))
    tmp.replace(d / "summary.json")  # a run is cached only once it is whole
    return summ


def _progress_line(cell: tuple, seed: int | None, m: dict, done: int, total: int) -> str:
    bar = "#" * round(20 * done / max(total, 1))
    s = "" if seed is None else f" seed {seed}"
    verdict = "stable" if m["stable"] else f"UNSTABLE ({m['status']})"
    return (
        f"[{bar:<20}] {done}/{total}  {cell[0]:g} km/h E/E0 {cell[1]:.4f}{s}: {verdict}, "
        f"max|Δs|/s {m['max_rel_gap_error']:.3f}, min gap {m['gap_min_m'] * 1e3:.2f} mm, "
        f"a_w {m['carbody_aw_m_s2']:.3f} m/s²"
    )


# ----------------------------------------------------------------------------- search
@dataclass
class Search:
    """A bracketing search along one axis (E/E0 or speed) for the end of the range that meets
    the criteria: ``meets_high`` True when higher values meet them (stiffness), False when lower
    values do (speed).
    """

    axis: str  # "E_factor" or "speed_kmh"
    lo: float
    hi: float
    tol: float
    meets_high: bool
    per_round: int = 1
    digits: int = 4
    points: dict[float, Point] = field(default_factory=dict)

    def run(self, evaluate: Callable[[list[float]], list[Point]]) -> float | None:
        """The answer (the value nearest the failing side that meets the criteria, within
        ``tol``), or None when no value of the range meets them.
        """
        self._add(evaluate([self.lo, self.hi]))
        good_end, bad_end = (self.hi, self.lo) if self.meets_high else (self.lo, self.hi)
        if not self.points[good_end].meets:
            return None
        if self.points[bad_end].meets:
            return bad_end
        good, bad = good_end, bad_end
        while abs(good - bad) > self.tol:
            n = self.per_round
            xs = [round(bad + (good - bad) * (i + 1) / (n + 1), self.digits) for i in range(n)]
            xs = [x for x in xs if x not in self.points]
            if not xs:
                break
            self._add(evaluate(xs))
            good, bad = self._bracket(good, bad)
        return good

    def _add(self, pts: list[Point]) -> None:
        for p in pts:
            self.points[getattr(p, self.axis)] = p

    def _bracket(self, good: float, bad: float) -> tuple[float, float]:
        """The narrowest (meets, fails) pair inside the current bracket."""
        inside = sorted(x for x in self.points if min(good, bad) <= x <= max(good, bad))
        if not self.meets_high:
            inside = inside[::-1]  # walk from the failing side to the meeting side
        # the first value (from the failing side) that meets; the last failing one before it
        for i, x in enumerate(inside):
            if self.points[x].meets:
                return x, inside[i - 1] if i else bad
        return good, bad

    def monotonicity(self) -> list[str]:
        """Where the evaluated points contradict the assumption (none: an empty list): a point
        that meets the criteria beyond one that fails them, or a criterion's worst value that
        gets worse towards the meeting side.
        """
        xs = sorted(self.points, reverse=not self.meets_high)  # from failing to meeting side
        notes = []
        for a, b in zip(xs, xs[1:]):
            pa, pb = self.points[a], self.points[b]
            if pa.meets and not pb.meets:
                notes.append(f"{self.axis} {a:g} meets the criteria but {b:g} does not")
            for c in ("max_rel_gap_error", "gap_min", "carbody_aw"):
                if pb.margins[c] < pa.margins[c] - 1e-3 and pa.values["stable"]:
                    notes.append(
                        f"{c}: margin {pa.margins[c]:+.3f} at {self.axis} {a:g} but "
                        f"{pb.margins[c]:+.3f} at {b:g}"
                    )
        return notes


def binding(search: Search, answer: float | None) -> str | None:
    """The criterion that decides the answer: the worst one failed at the nearest failing point
    beyond it (without an answer: at the best end of the range); None when nothing failed.
    """
    if answer is None:
        p = search.points[search.hi if search.meets_high else search.lo]
    else:
        beyond = [x for x in search.points if (x < answer if search.meets_high else x > answer)]
        if not beyond:
            return None
        p = search.points[max(beyond) if search.meets_high else min(beyond)]
    return p.failing[0] if p.failing else None


def as_json(obj) -> object:
    """``obj`` with dataclasses and non-finite floats in a JSON-safe form."""
    if dataclasses.is_dataclass(obj):
        return as_json(dataclasses.asdict(obj))
    if isinstance(obj, dict):
        return {str(k): as_json(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [as_json(v) for v in obj]
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


# ----------------------------------------------------------------------------- the study
@dataclass
class Design:
    """A design search's question, its answer and the evidence (``design.json``)."""

    question: str  # "stiffness" or "speed"
    fixed: dict  # {"speed_kmh": V} or {"E_factor": F}
    criteria: Criteria
    search: Search
    answer: float | None = None
    binding: str | None = None
    check: Point | None = None  # the point 10 % beyond the answer on the failing side
    monotonicity: list[str] = field(default_factory=list)
    runs: dict = field(default_factory=dict)

    @property
    def axis(self) -> str:
        return self.search.axis

    def answer_point(self) -> Point | None:
        return None if self.answer is None else self.search.points[self.answer]

    def sentence(self) -> str:
        """The answer in one line, with its binding criterion and margin."""
        what = "E/E0" if self.question == "stiffness" else "speed [km/h]"
        at = (
            f"at {self.fixed['speed_kmh']:g} km/h"
            if self.question == "stiffness"
            else f"on E/E0 = {self.fixed['E_factor']:g}"
        )
        lo, hi = self.search.lo, self.search.hi
        if self.answer is None:
            return (
                f"no {what} in [{lo:g}, {hi:g}] meets the criteria {at} (best end fails "
                f"{self.binding})"
            )
        p = self.answer_point()
        rel = ">=" if self.question == "stiffness" else "<="
        bound = self.answer == (lo if self.question == "stiffness" else hi)
        margin = p.margins.get(self.binding, min(p.margins.values())) if self.binding else None
        tail = (
            f"binding: {self.binding} (margin {margin:+.1%} at the answer)"
            if self.binding
            else "every value of the range meets them"
        )
        return (
            f"{what} {rel} {self.answer:g} {at}"
            + (" (the end of the searched range)" if bound else f" (±{self.search.tol:g})")
            + f"; {tail}"
        )

    def as_dict(self) -> dict:
        ap = self.answer_point()
        return as_json(
            {
                "question": self.question,
                "fixed": self.fixed,
                "criteria": self.criteria,
                "range": [self.search.lo, self.search.hi],
                "tolerance": self.search.tol,
                "answer": self.answer,
                "answer_sentence": self.sentence(),
                "binding_criterion": self.binding,
                "margins_at_answer": ap.margins if ap else None,
                "check_beyond": self.check.as_dict() if self.check else None,
                "monotone": not self.monotonicity,
                "monotonicity_notes": self.monotonicity,
                "points": [self.search.points[x].as_dict() for x in sorted(self.search.points)],
                "runs": self.runs,
            }
        )


def run_design(
    question: str,
    fixed: float,
    rng: tuple[float, float],
    tol: float,
    criteria: Criteria,
    cells: Cells,
) -> Design:
    """The search of ``question`` ("stiffness": E/E0 at speed ``fixed``; "speed": km/h on E/E0
    ``fixed``) over ``rng`` to ``tol``, then the check point 10 % beyond the answer.
    """
    criteria.validate()
    stiff = question == "stiffness"
    search = Search(
        "E_factor" if stiff else "speed_kmh",
        *rng,
        tol=tol,
        meets_high=stiff,
        per_round=max(1, cells.jobs // len(cells.seeds)),
        digits=4 if stiff else 1,
    )
    gap_safe_min = cells.scenario(*(_cell(question, fixed, rng[0])), cells.seeds[0]).gap_safe_min_m

    with cells.pool() as pool:

        def evaluate(xs: list[float]) -> list[Point]:
            got = cells.evaluate([_cell(question, fixed, x) for x in xs], pool)
            return [judge(*cell, runs, criteria, gap_safe_min) for cell, runs in got.items()]

        answer = search.run(evaluate)
        d = Design(question, {("speed_kmh" if stiff else "E_factor"): fixed}, criteria, search)
        d.answer = answer
        d.binding = binding(search, answer)
        beyond = None
        if answer is not None:
            beyond = round(answer * (0.9 if stiff else 1.1), search.digits)
        if beyond is not None and beyond not in search.points:
            search._add(evaluate([beyond]))
        d.check = search.points.get(beyond) if beyond is not None else None
    d.monotonicity = search.monotonicity()
    d.runs = {"ran": cells.ran, "cached": cells.cached, "seeds": cells.seeds}
    return d


def _cell(question: str, fixed: float, x: float) -> tuple[float, float]:
    """(speed, E) of value ``x`` of the searched axis."""
    return (fixed, x) if question == "stiffness" else (x, fixed)
