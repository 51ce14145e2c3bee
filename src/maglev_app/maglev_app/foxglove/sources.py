"""Which vehicle the scene draws: the run's scenario, from wherever the user has it.

``--scenario`` may name a scenario YAML (``maglev run`` writes ``DIR/scenario.yaml``), a run
directory (its ``scenario.yaml``, else its ``run.mcap``), or a recorded MCAP (the recorder's
``maglev_run`` metadata record holds the scenario); without it the packages' defaults are used,
which is what ``maglev run`` uses unless told otherwise.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from maglev_app.foxglove.scene import VehicleGeometry
from maglev_cosim.bringup import build_vehicle, guideway_node_params
from maglev_cosim.scenario import Scenario
from maglev_guideway.irregularity import RailGeometry
from maglev_guideway.params import GuidewayParams
from maglev_runtime.recording.reader import run_metadata

MCAP_MAGIC = b"\x89MCAP"


@dataclass(frozen=True)
class SceneModel:
    """The vehicle geometry the scene is drawn with, and where it came from."""

    geometry: VehicleGeometry
    source: str
    #: the rail's built shape (the scenario's irregularity): the beams and gaps drawn with it
    rail_geometry: RailGeometry | None = None


def _mcap_scenario(path: Path) -> dict:
    """The scenario stored in a recorded MCAP's ``maglev_run`` metadata ({} if none)."""
    run = run_metadata(path).get("maglev_run", {})
    return json.loads(run["scenario"]) if "scenario" in run else {}


def load_scenario(path: str | Path | None) -> tuple[Scenario, str]:
    """(scenario, description of its source) from a YAML file, a run directory or an MCAP."""
    if path is None:
        return Scenario(), "package defaults (no --scenario)"
    p = Path(path)
    if p.is_dir():
        if (p / "scenario.yaml").is_file():
            p = p / "scenario.yaml"
        elif (p / "run.mcap").is_file():
            p = p / "run.mcap"
        else:
            raise ValueError(
                f"--scenario {path}: directory has neither scenario.yaml nor run.mcap"
            )
    if not p.is_file():
        raise ValueError(f"--scenario {path}: no such file")
    with open(p, "rb") as f:
        head = f.read(len(MCAP_MAGIC))
    if head == MCAP_MAGIC:
        data = _mcap_scenario(p)
        if not data:
            raise ValueError(f"--scenario {p}: the MCAP has no maglev_run scenario metadata")
        return Scenario.from_dict(data, source=str(p)), f"{p} (recorded scenario)"
    return Scenario.from_sources(p), str(p)


def scene_model(path: str | Path | None) -> SceneModel:
    """The vehicle geometry of the scenario at ``path`` (see :func:`load_scenario`)."""
    sc, source = load_scenario(path)
    mech, _magnets = build_vehicle(sc)
    rail = None
    if sc.irregularity is not None:  # the guideway's files are read only when needed
        span = GuidewayParams.from_params(guideway_node_params(sc)).span_m
        rail = RailGeometry.of(sc.irregularity, span)
    return SceneModel(VehicleGeometry.from_mechanics(mech), source, rail)
