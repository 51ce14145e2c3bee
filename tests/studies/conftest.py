"""Fixtures of the studies tests: one reduced sweep (2 speeds x 2 stiffnesses, recorded to MCAP)."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

MAGLEV = [sys.executable, "-m", "maglev_sim.cli"]
#: the reduced matrix: short runs, long enough for the front to load beam 1 at 600 km/h
SPEEDS = (300.0, 600.0)
E_FACTORS = (1.0, 1.5)
DURATION_S = 0.4


@pytest.fixture(scope="session")
def reduced_sweep(tmp_path_factory) -> tuple[Path, subprocess.CompletedProcess]:
    out = tmp_path_factory.mktemp("sweep") / "reduced"
    cmd = MAGLEV + ["sweep", "--speeds", *map(str, SPEEDS), "--E-factors", *map(str, E_FACTORS),
                    "--duration-s", str(DURATION_S), "--jobs", "2", "--mode", "single",
                    "--fig8-speeds", *map(str, SPEEDS), "--out", str(out)]
    cp = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    return out, cp
