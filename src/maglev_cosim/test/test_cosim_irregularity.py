"""The scenario's ``irregularity``: its forms, its record, its refusals; and the co-simulation on
an irregular rail against the tightly coupled reference (the built geometry enters both the same
way, at the FAPs and GMUs) and against the plane rail.
"""

from __future__ import annotations

import pytest
from cosim_test_util import SMOOTH, against_reference, smooth_rail_scenario

from maglev_cosim.scenario import Scenario
from maglev_guideway.irregularity import Irregularity, load_profile


def test_irregularity_field_forms_and_record():
    assert Scenario().irregularity is None
    assert Scenario.from_dict({"irregularity": "none"}).irregularity is None
    assert Scenario.from_dict({"irregularity": None}).irregularity is None
    packaged = Scenario.from_dict({"irregularity": "tve"})
    assert packaged.irregularity == load_profile("tve")
    inline = Scenario.from_dict({"irregularity": SMOOTH})
    assert inline.irregularity == Irregularity(**SMOOTH)
    # the record holds the fields themselves (not the file name): a run rebuilds it anywhere
    rec = packaged.record()
    assert rec["irregularity"]["pillar_settlement_std_m"] == 0.0005
    assert Scenario.from_record(rec, source="bag") == packaged.replace(source="bag")
    assert packaged.with_irregularity_seed(9).irregularity.seed == 9
    assert packaged.with_irregularity_seed(None) is packaged


@pytest.mark.parametrize(
    "value, match",
    [
        ({"psd_A_m_rad": 1.0}, r"s.yaml: field 'irregularity': field 'psd_A_m_rad' = 1.0 is out"),
        ({"wobble": 1}, r"unknown irregularity field\(s\) \['wobble'\]"),
        ("no_such_profile", r"neither a file nor a packaged profile"),
        (7, r"must be a mapping of irregularity fields"),
    ],
)
def test_invalid_irregularity_is_refused_naming_the_field(value, match):
    with pytest.raises(ValueError, match=match):
        Scenario.from_dict({"irregularity": value}, source="s.yaml")


def test_irregularity_seed_needs_an_irregularity_and_a_valid_seed():
    with pytest.raises(ValueError, match="--irregularity-seed: the scenario has no irregularity"):
        Scenario().with_irregularity_seed(3)
    with pytest.raises(ValueError, match=r"'seed' = -1 is out of range"):
        Scenario.from_dict({"irregularity": "tve"}).with_irregularity_seed(-1)


def test_cosim_on_an_irregular_rail_matches_the_reference_and_differs_from_the_plane_rail():
    """600 km/h on a rigid track with a smooth built geometry: the gap errors come from the
    geometry alone; co-simulation and reference agree within 2 % of the largest error.
    """
    _a, err, pointwise, plane_err = against_reference(smooth_rail_scenario())
    print(
        f"\nirregular rigid rail, 600 km/h: max gap error {err * 1e6:.1f} um (plane rail "
        f"{plane_err * 1e6:.2f} um); co-simulation vs reference {pointwise * 1e6:.3f} um "
        f"({pointwise / err:.2%})"
    )
    assert err > 2e-4 and plane_err < 1e-6
    assert pointwise / err < 0.02
