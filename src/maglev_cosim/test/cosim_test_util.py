"""Shared pieces of the co-simulation tests (a uniquely named module: test directories are on
the path of several packages' tests at once).

The smooth irregular rail of the reference checks, and the comparison of a co-simulation run
with the tightly coupled reference and with the plane rail.
"""

from __future__ import annotations

import numpy as np

from maglev_cosim.reference import run_reference
from maglev_cosim.scenario import Scenario
from maglev_cosim.scheduler import RunResult, run_single
from maglev_guideway.irregularity import Irregularity

#: the nominal gap [m]
S_DES = 0.010
#: a smooth built geometry: unevenness and thermal bow, no pillar kinks
SMOOTH = {"seed": 4, "psd_A_m_rad": 4.032e-8, "thermal_gradient_k": 10.0}


def smooth_rail_scenario(**fields) -> Scenario:
    """600 km/h for 80 ms on the rigid track with the :data:`SMOOTH` geometry, the front past
    its fade-in; ``fields``: further scenario fields.
    """
    return Scenario(
        speed_kmh=600, duration_s=0.08, guideway="rigid", x_front_start_m=130.0, **fields
    ).replace(irregularity=Irregularity(**SMOOTH))


def against_reference(sc: Scenario) -> tuple[RunResult, float, float, float]:
    """(the co-simulation run, the reference's largest gap error [m], the largest pointwise
    difference co-simulation vs reference [m], the largest gap error on the plane rail [m]).
    """
    a = run_single(sc)
    b = run_reference(sc, rtol=1e-8, atol=1e-11)
    plane = run_single(sc.replace(irregularity=None))
    err = float(np.abs(b.series["gap_gmu_m"] - S_DES).max())
    pointwise = float(np.abs(a.series["gap_gmu_m"] - b.series["gap_gmu_m"]).max())
    plane_err = float(np.abs(plane.series["gap_gmu_m"] - S_DES).max())
    return a, err, pointwise, plane_err
