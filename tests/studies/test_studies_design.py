"""``maglev design stiffness`` end to end (short runs at 500 km/h): its answer meets every
criterion, 10 % below it fails the binding one, stability agrees with the criteria's order, a
second search runs nothing (cache).  The seeds of an irregular search: src/maglev_app/test.
"""

from __future__ import annotations

import json
import subprocess

import pytest
from studies_util import MAGLEV

#: short enough for a test, long enough for the whole train to cross loaded beams
ARGS = ["--speed-kmh", "500", "--duration-s", "1.2", "--E-range", "0.8", "1.6", "--jobs", "2"]


def _design(out, *extra):
    tol = [] if "--tol" in extra else ["--tol", "0.05"]
    cmd = MAGLEV + ["design", "stiffness", *ARGS, *tol, *extra, "--out", str(out)]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=400)


@pytest.fixture(scope="module")
def smooth(tmp_path_factory):
    out = tmp_path_factory.mktemp("design") / "smooth"
    return out, _design(out)


def test_the_answer_meets_every_criterion_and_10_percent_below_fails_the_binding_one(smooth):
    out, cp = smooth
    assert cp.returncode == 0, cp.stderr[-3000:]
    d = json.loads((out / "design.json").read_text())
    ans = d["answer"]
    assert ans is not None and 0.8 < ans <= 1.6
    at = next(p for p in d["points"] if p["E_factor"] == ans)
    assert at["meets"] and all(m >= 0 for m in at["margins"].values())
    check = d["check_beyond"]
    assert check["E_factor"] == pytest.approx(0.9 * ans, abs=1e-4)
    assert not check["meets"] and d["binding_criterion"] in check["failing"]
    # the bracket: the nearest point below the answer fails, within the tolerance
    below = max(p["E_factor"] for p in d["points"] if p["E_factor"] < ans)
    assert ans - below <= 0.05
    # stability agrees with the search's order: no stable point below an unstable one
    pts = sorted(d["points"], key=lambda p: p["E_factor"])
    first_stable = next(i for i, p in enumerate(pts) if p["values"]["stable"])
    assert all(p["values"]["stable"] for p in pts[first_stable:])
    assert d["monotone"] is True, d["monotonicity_notes"]
    assert f"E/E0 >= {ans:g} at 500 km/h" in cp.stdout
    assert (out / "report.md").read_text().startswith("# maglev design stiffness")
    assert (out / "design.png").stat().st_size > 10_000
    print(f"\n{d['answer_sentence']}; check at {check['E_factor']}: fails {check['failing']}")


def test_a_second_search_runs_nothing(smooth):
    out, _cp = smooth
    again = _design(out, "--quiet")
    assert again.returncode == 0, again.stderr[-2000:]
    d = json.loads((out / "design.json").read_text())
    assert d["runs"]["ran"] == 0 and d["runs"]["cached"] >= 5
