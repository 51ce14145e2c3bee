"""The coarse-vs-fine study end to end on a short run: its JSON, report and figures, and that the
models agree where the paper says they do and differ where the fine one resolves more.
"""

from __future__ import annotations

import json

from maglev_app.studies import magnet_models


def test_magnet_model_study_writes_its_comparison(tmp_path):
    out = tmp_path / "mm"
    rc = magnet_models.main(
        ["--speeds", "300", "--duration-s", "0.8", "--beam", "0", "--out", str(out)]
    )
    assert rc == 0
    table = json.loads((out / "magnet_models.json").read_text())["300"]
    assert table["stable"] == {"coarse": True, "fine": True}
    for ref in ("rear", "middle", "front"):
        assert abs(table[f"max_rel_gap_error_{ref}"]["diff_pct"]) < 15.0
    loads = table["beam_loads"]
    assert loads["total_load_rel_diff"] < 1e-3  # the same total on the beam ...
    assert loads["max_mid_node_fz_n"]["fine"] < loads["max_mid_node_fz_n"]["coarse"]  # ... spread
    pl = table["pillar"]
    assert pl["bend_at_pillar_max"] > 5 * pl["bend_mid_span_max"]
    assert "| max\\|Δs\\|/s middle | 300 km/h |" in (out / "magnet_models.md").read_text()
    for name in ("gap_errors", "nodal_loads", "pillar"):
        assert (out / f"magnet_models_{name}.png").stat().st_size > 10_000
