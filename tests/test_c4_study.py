"""experiments/c4_study.py: C4 per (hinge damping, hinge offset) from saved sweeps."""

import csv
import json
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO / "experiments"))

import c4_study  # noqa: E402

COLUMNS = ["cell_id", "seed", "scene.hinge_damping", "disturbance.hinge_offset_deg", "strategy", "trajectory",
           "mass_nmse_first2000", "mass_nmse_last2000", "ee_tracking_rmse_last2000_m"]


def _sweep(folder: Path, damping, offset, late):
    folder.mkdir(parents=True)
    with open(folder / "results.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(COLUMNS)
        for s in ("dynamics", "tactile", "fused"):
            for tr in (0.45, 0.55, 0.65):
                w.writerow(["c", 0, damping, offset, s, tr, 1e-3, late, 1e-4])
    return folder


def test_c4_is_scored_per_damping_and_offset(tmp_path):
    nl = tmp_path / "nl"
    nl.mkdir()
    (nl / "nonlinearity.json").write_text(json.dumps({"rows": [
        {"damping": 0.0, "whole": {"relative_all": 1e-4}, "hold": {"relative_all": 2e-4}, "hold_hinge_deg": None}]}))
    calm = _sweep(tmp_path / "a", 0.0, 0, late=2e-3)      # accurate late: C4 does not hold
    kicked = _sweep(tmp_path / "b", 0.0, 30, late=5e-2)   # 50x the first 2000 and above 0.01: it holds
    rows = c4_study.study([calm, kicked], nl)
    assert [(r["damping"], r["offset_deg"], r["c4"]) for r in rows] == [(0.0, 0.0, "fail"), (0.0, 30.0, "pass")]
    assert rows[0]["nonlinearity_whole"] == 1e-4
    table = c4_study.table(rows)
    assert "| 0 | 30 | 1.0e-04 / 2.0e-04 |" in table and table.count("**pass**") == 1
