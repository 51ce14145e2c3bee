"""The design search (maglev_app.studies.design) on synthetic responses: the bracket converges
to the threshold, the ends and "none in range" are reported, a non-monotone response is named;
margins, criteria and the CLI's refusals.  The real search runs in tests/studies.
"""

from __future__ import annotations

import argparse
import re

import pytest

from maglev_app.cli.design import _cells
from maglev_app.cli.main import main as maglev
from maglev_app.studies.design import Criteria, Search, judge


def _run(rel: float, stable: bool = True, aw: float = 0.1, gap: float = 0.008) -> dict:
    return {
        "stable": stable,
        "max_rel_gap_error": rel,
        "gap_min_m": gap,
        "carbody_aw_m_s2": aw,
        "status": "completed" if stable else "unstable",
    }


def _evaluate(response, speed=500.0, calls=None):
    """Points of a synthetic response rel(E) (monotone falling: 0.3 is met above 1.2345)."""

    def evaluate(xs):
        if calls is not None:
            calls.append(list(xs))
        return [judge(speed, x, [_run(response(x))], Criteria(), 0.003) for x in xs]

    return evaluate


def test_the_bracket_converges_to_the_threshold_within_the_tolerance():
    calls = []
    s = Search("E_factor", 0.5, 2.0, tol=0.01, meets_high=True, per_round=2)
    ans = s.run(_evaluate(lambda e: 0.3 * 1.2345 / e, calls=calls))
    assert 1.2345 <= ans <= 1.2345 + 0.01
    assert s.points[ans].meets and not s.points[max(x for x in s.points if x < ans)].meets
    assert calls[0] == [0.5, 2.0] and all(len(c) == 2 for c in calls)  # two points per round
    assert s.monotonicity() == []


def test_speed_search_meets_low_and_reports_the_ends():
    # higher speed: larger error; met up to 432 km/h
    s = Search("speed_kmh", 100.0, 700.0, tol=5.0, meets_high=False, digits=1)

    def evaluate(xs):  # the speed is the axis here
        return [judge(x, 1.0, [_run(0.3 * x / 432.0)], Criteria(), 0.003) for x in xs]

    ans = s.run(evaluate)
    assert 427.0 <= ans <= 432.0 and s.points[ans].meets
    # every value meets: the end of the range; none meets: None
    assert Search("E_factor", 1.0, 2.0, 0.01, True).run(_evaluate(lambda e: 0.1)) == 1.0
    assert Search("E_factor", 1.0, 2.0, 0.01, True).run(_evaluate(lambda e: 0.9)) is None


def test_a_non_monotone_response_is_named():
    # met above 1.0, except a resonance-like bump at 1.5
    s = Search("E_factor", 0.5, 2.0, tol=0.05, meets_high=True, per_round=2)
    s.run(_evaluate(lambda e: 0.35 if abs(e - 1.5) < 1e-9 else (0.31 if e < 1.0 else 0.2)))
    notes = s.monotonicity()
    assert any("meets the criteria but 1.5 does not" in n for n in notes), notes


def test_margins_and_the_binding_order():
    p = judge(500.0, 1.0, [_run(0.25, aw=0.2), _run(0.33, aw=0.1, gap=0.0049)], Criteria(), 0.003)
    assert p.values["max_rel_gap_error"] == 0.33 and p.values["gap_min_m"] == 0.0049
    assert p.margins["max_rel_gap_error"] == pytest.approx(-0.1)
    assert p.margins["gap_min"] == pytest.approx((0.0049 - 0.005) / 0.005)
    assert p.margins["carbody_aw"] == pytest.approx((0.315 - 0.2) / 0.315)
    assert p.failing == ["max_rel_gap_error", "gap_min"] and not p.meets
    unstable = judge(500.0, 1.0, [_run(0.9, stable=False)], Criteria(), 0.003)
    assert unstable.failing[0] == "stable"


@pytest.mark.parametrize(
    "argv, match",
    [
        (["--max-rel-gap-error", "0"], r"--max-rel-gap-error = 0.0 is out of range \(0.0, 1.0\]"),
        (["--max-aw", "-1"], r"--max-aw = -1.0 is out of range"),
        (["--gap-margin-m", "0.5"], r"--gap-margin-m = 0.5 is out of range \[0.0, 0.01\]"),
        (["--E-range", "2", "1"], r"--E-range 2 1 is out of range: need 0.05 <= LO < HI <= 10"),
        (["--tol", "5"], r"--tol 5 is out of range \(0, HI - LO = 1.5\)"),
        (["--seeds", "3"], r"--seeds/--irregularity-seed need an irregularity"),
        (["--irregularity", "nope"], r"neither a file nor a packaged profile"),
        (["--set", "irregularity={psd_A_m_rad: 2}"], r"'psd_A_m_rad' = 2 is out of range"),
    ],
)
def test_invalid_design_options_are_refused_naming_the_option(argv, match, tmp_path, capsys):
    rc = maglev(["design", "stiffness", "--speed-kmh", "500", "--out", str(tmp_path), *argv])
    err = capsys.readouterr().err
    assert rc == 2
    assert re.search(match, err), err
    assert not (tmp_path / "runs").exists()  # refused before anything ran


def test_an_irregular_search_runs_one_scenario_per_seed_and_the_worst_decides(tmp_path):
    """Each seed is a run of its own (its own scenario, its own cache directory); the point's
    value is the worst seed's.
    """
    args = argparse.Namespace(
        set=[], irregularity="tve", irregularity_seed=5, seeds=3, jobs=2, duration_s=1.0,
        config=None,
    )  # fmt: skip
    cells = _cells(args, tmp_path, lambda m: None)
    assert cells.seeds == [5, 6, 7]
    scs = [cells.scenario(500.0, 1.2, seed) for seed in cells.seeds]
    assert [sc.irregularity.seed for sc in scs] == [5, 6, 7]
    assert all(sc.irregularity.pillar_settlement_std_m == 0.0005 for sc in scs)
    assert len({cells.run_dir(sc) for sc in scs}) == 3
    assert [cells.run_dir(sc).name.split("_")[2] for sc in scs] == ["seed5", "seed6", "seed7"]
    p = judge(500.0, 1.2, [_run(0.2), _run(0.31, aw=0.2), _run(0.25)], Criteria(), 0.003)
    assert p.values["max_rel_gap_error"] == 0.31 and p.failing == ["max_rel_gap_error"]
    # without an irregularity: one run per point, and seeds are refused
    args.irregularity, args.irregularity_seed, args.seeds = None, None, None
    assert _cells(args, tmp_path, lambda m: None).seeds == [None]
