"""The scenario's ``magnet_model``: its values and refusal, the fine (pole-resolved) model in
co-simulation against the tightly coupled reference (both put the forces at the poles and read
the rail there), at rest on a plane rail, and its difference from the coarse model.
"""

from __future__ import annotations

import numpy as np
import pytest
from cosim_test_util import against_reference, smooth_rail_scenario

from maglev_cosim.bringup import build_models
from maglev_cosim.scenario import Scenario
from maglev_cosim.scheduler import run_single


def test_magnet_model_field():
    assert Scenario().magnet_model == "coarse"
    sc = Scenario.from_dict({"magnet_model": "fine"})
    assert sc.record()["magnet_model"] == "fine"
    m = build_models(sc)
    assert m.magnets.model == "fine" and m.magnets.n_poles == 288
    assert m.shape.magnet_model == "fine"
    with pytest.raises(
        ValueError, match=r"s.yaml: field 'magnet_model' = 'poles'; allowed: \['coarse', 'fine'\]"
    ):
        Scenario.from_dict({"magnet_model": "poles"}, source="s.yaml")


def test_fine_model_cosim_matches_the_reference_on_an_irregular_rail():
    """600 km/h, rigid irregular track: co-simulation and reference within 2 % of the largest
    gap error; on the plane rail the fine model stays at its equilibrium (< 1 µm).
    """
    sc = smooth_rail_scenario(magnet_model="fine")
    a, err, pointwise, plane_err = against_reference(sc)
    coarse = run_single(sc.replace(magnet_model="coarse"))
    diff = np.abs(a.series["gap_gmu_m"] - coarse.series["gap_gmu_m"]).max()
    print(
        f"\nfine model, irregular rigid rail, 600 km/h: max gap error {err * 1e6:.1f} um; "
        f"co-simulation vs reference {pointwise * 1e6:.3f} um ({pointwise / err:.2%}); fine vs "
        f"coarse {diff * 1e6:.1f} um; plane rail {plane_err * 1e6:.3f} um"
    )
    assert err > 2e-4 and plane_err < 1e-6
    assert pointwise / err < 0.02
    assert 1e-6 < diff < 0.5 * err  # the models differ, by less than the error itself
