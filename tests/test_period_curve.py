"""experiments/period_curve.py on a hand-made sweep and step-cost output: the ratios to N = 1
and the cost table are the numbers worked out here."""

import csv
import json
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
KEY = "control.estimator_period_steps"


def _sweep(folder: Path) -> None:
    folder.mkdir()
    fields = ["cell_id", "seed", KEY, "strategy", "trajectory", "trials", "mass_nmse", "mass_nmse_sd",
              "ee_tracking_rmse_m", "ee_tracking_rmse_m_sd"]
    rows = [("dynamics", 1, 1e-3, 1e-5, 1e-4, 2e-6), ("dynamics", 5, 1.5e-3, 1e-5, 1.25e-4, 2e-6),
            ("tactile", 1, 4e-4, 0.0, 2e-4, 0.0), ("tactile", 5, 3e-4, 0.0, 2e-4, 0.0)]
    with open(folder / "results.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(fields)
        for i, (s, n, m, msd, e, esd) in enumerate(rows):
            w.writerow([f"c{i}", 0, n, s, 0.925, 3, m, msd, e, esd])


def test_period_curve_ratios_and_cost(tmp_path):
    _sweep(tmp_path / "ball_period")
    cost = {"task": "ball", "bare_plant_us_per_step": 100.0, "added_over_plant": {
        "plant_alone": 0.0, "fixed_mass": 1.0, "dynamics": 2.5, "dynamics@5": 1.5, "tactile": 3.0, "tactile@5": 2.0}}
    (tmp_path / "cost.txt").write_text("header line\n" + json.dumps(cost) + "\n")
    out = subprocess.run([sys.executable, str(REPO / "experiments" / "period_curve.py"), str(tmp_path / "ball_period"),
                          "--cost", str(tmp_path / "cost.txt"), "--out", str(tmp_path / "c.png"),
                          "--table", str(tmp_path / "t.md")], capture_output=True, text=True, cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    table = (tmp_path / "t.md").read_text()
    # N = 1: ratio 1 and its spread 1e-5 / 1e-3 = 0.010, 2e-6 / 1e-4 = 0.020 (hand RMSE in mm: 0.1)
    assert "| dynamics | 1 | 0.001 (1.000, s.d. 0.010) | 0.1 (1.000, s.d. 0.020) |" in table
    # N = 5: 1.5e-3 / 1e-3 = 1.5, 1.25e-4 / 1e-4 = 1.25
    assert "| dynamics | 5 | 0.0015 (1.500) | 0.125 (1.250) |" in table
    assert "| tactile | 5 | 0.0003 (0.750) | 0.2 (1.000) |" in table
    # the cost rows: the ratios of the strategies timed at more than one N, by N
    assert "| dynamics | 2.50 | 1.50 |" in table and "| tactile | 3.00 | 2.00 |" in table
    assert "fixed_mass" not in table.split("Added cost")[1]
    assert (tmp_path / "c.png").stat().st_size > 1000
