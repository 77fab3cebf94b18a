"""The sweep runner: grid parsing, cells, and a tiny sweep on Dask that resumes."""

import csv
import json
import subprocess
import sys
from pathlib import Path

import pytest
from pydrake.common.yaml import yaml_load_typed

from drake_tactile.config import ExperimentConfig, config_hash
from drake_tactile.sweep import model_key, train_key
from drake_tactile.sweep_cells import make_cells, parse_grid, split_values

REPO = Path(__file__).resolve().parent.parent


def test_split_values_keeps_yaml_lists_whole():
    assert split_values("0, 1e-6 ,2e-6") == ["0", "1e-6", "2e-6"]
    assert split_values("[0.9],[0.9, 1.0],'a,b'") == ["[0.9]", "[0.9, 1.0]", "'a,b'"]
    for bad in ("1,,2", "[1,2", "1]", ""):
        with pytest.raises(ValueError):
            split_values(bad)


def test_parse_grid_rejects_bad_axes():
    assert parse_grid(["a.b=1,2", "c=x"]) == {"a.b": ["1", "2"], "c": ["x"]}
    for specs in (["a.b"], ["a=1", "a=2"], ["seed=1,2"], ["data.workers=1,2"], ["=1"]):
        with pytest.raises(ValueError):
            parse_grid(specs)


def test_cells_are_the_grid_times_the_seeds():
    base = ExperimentConfig(strategies=["pid_low_gain"])
    base.seed = 5
    grid = parse_grid(["sensing.tactile_noise_std=0,1e-6,2e-6", "control.fixed_mass=0.02,0.03"])
    cells = make_cells(base, grid, 2)
    assert len(cells) == 3 * 2 * 2
    assert len({c.cell_id for c in cells}) == len(cells)
    assert sorted({c.seed for c in cells}) == [5, 6]
    first = cells[0]
    # The first key varies slowest, seeds fastest.
    assert first.overrides == {"sensing.tactile_noise_std": "0", "control.fixed_mass": "0.02"}
    assert cells[1].overrides == first.overrides and cells[1].seed == 6
    assert cells[-1].config.sensing.tactile_noise_std == 2e-6 and cells[-1].config.control.fixed_mass == 0.03
    for c in cells:
        assert c.config.data.workers == 1
        assert c.config.test_trajectories == [0.9, 0.95, 1.0]  # resolved
        assert c.cell_id == config_hash(c.config)
    # The sensing model and the seed make the training data (3 noise levels x 2 seeds); the
    # test controller's config (fixed_mass) does not change what is trained, but keys the models.
    assert len({train_key(c.config) for c in cells}) == 3 * 2
    assert len({model_key(c.config) for c in cells}) == 3 * 2 * 2
    base.trials = 7
    assert make_cells(base, grid, 1)[0].cell_id != cells[0].cell_id  # the id covers the whole config


def test_cells_reject_unknown_keys_bad_values_and_duplicates():
    base = ExperimentConfig()
    with pytest.raises(ValueError, match="control.no_such"):
        make_cells(base, parse_grid(["control.no_such=1,2"]), 1)
    with pytest.raises(ValueError, match="control.fixed_mass"):
        make_cells(base, parse_grid(["control.fixed_mass=heavy"]), 1)
    with pytest.raises(ValueError, match="same config"):
        make_cells(base, parse_grid(["control.fixed_mass=0.03,3e-2"]), 1)
    with pytest.raises(ValueError):
        make_cells(base, {}, 0)


def _sweep(out, *extra):
    cmd = [sys.executable, str(REPO / "experiments" / "sweep.py"), "--task", "ball",
           "--grid", "control.feedback_fraction=0.01,0.02", "--seeds", "1",
           "--strategies", "pid_low_gain,fixed_mass", "--set", "test_steps=300", "--set", "data.max_steps=200",
           "--set", "learning.torque.n_epochs=1", "--set", "test_trajectories=[1.0]",
           "--out", str(out), "--no-progress", *extra]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(proc.stdout.strip().splitlines()[-1])


def _rows(out):
    with open(out / "results.csv", newline="") as f:
        return list(csv.DictReader(f))


def test_tiny_sweep_writes_cells_and_table_and_resumes(tmp_path):
    out = tmp_path / "sweep"
    first = _sweep(out, "--workers", "2")
    assert (first["cells"], first["skipped"], first["ran"], first["failed"]) == (2, 0, 2, 0)
    files = sorted((out / "cells").glob("*.json"))
    assert len(files) == 2
    records = {}
    for f in files:
        rec = json.loads(f.read_text())
        # The file is named by the hash of the config it records, recomputed here.
        assert f.stem == rec["cell_id"] == config_hash(yaml_load_typed(schema=ExperimentConfig, data=rec["config"]))
        assert rec["seed"] == 0
        assert set(rec["overrides"]) == {"control.feedback_fraction"}
        assert {(t["strategy"], t["trajectory"], t["steps"]) for t in rec["trials"]} == {
            ("pid_low_gain", 1.0, 300), ("fixed_mass", 1.0, 300)}
        records[rec["overrides"]["control.feedback_fraction"]] = rec
    assert set(records) == {"0.01", "0.02"}
    rows = _rows(out)
    assert len(rows) == 2 * 2
    assert {(r["control.feedback_fraction"], r["strategy"]) for r in rows} == {
        (ff, s) for ff in ("0.01", "0.02") for s in ("pid_low_gain", "fixed_mass")}
    for r in rows:  # a row's metric is its cell's trial value (one trial a cell)
        trial = next(t for t in records[r["control.feedback_fraction"]]["trials"] if t["strategy"] == r["strategy"])
        assert float(r["ee_tracking_rmse_m"]) == pytest.approx(trial["ee_tracking_rmse_m"], rel=1e-12)
        assert r["mass_nmse"] == ""  # neither strategy estimates the mass
    # Doubling the low-gain PD's gains tracks better without feed-forward.
    rmse = {r["control.feedback_fraction"]: float(r["ee_tracking_rmse_m"]) for r in rows if r["strategy"] == "pid_low_gain"}
    assert rmse["0.02"] < rmse["0.01"]
    assert (out / "plots" / "ee_tracking_rmse_m_vs_control.feedback_fraction.png").stat().st_size > 1000
    assert not list((out / "plots").glob("mass_nmse_vs_*"))

    again = _sweep(out)
    assert (again["skipped"], again["ran"]) == (2, 0)
    assert len(_rows(out)) == 4

    # Delete one cell: exactly that one reruns, here on an existing cluster (--scheduler)
    # with one task per trial, and gives the same numbers (same config and seed).
    from dask.distributed import LocalCluster

    deleted = files[0]
    before = json.loads(deleted.read_text())
    deleted.unlink()
    with LocalCluster(n_workers=1, threads_per_worker=1, dashboard_address=None) as cluster:
        resumed = _sweep(out, "--scheduler", cluster.scheduler_address, "--unit", "trial")
    assert (resumed["skipped"], resumed["ran"]) == (1, 1)
    after = json.loads(deleted.read_text())
    assert [t["ee_tracking_rmse_m"] for t in after["trials"]] == [t["ee_tracking_rmse_m"] for t in before["trials"]]
    assert len(_rows(out)) == 4


def test_sweep_cli_rejects_bad_grids(tmp_path):
    proc = subprocess.run([sys.executable, str(REPO / "experiments" / "sweep.py"), "--task", "ball",
                           "--grid", "control.nope=1,2", "--out", str(tmp_path / "x")],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and "control.nope" in proc.stderr
    assert not (tmp_path / "x").exists()


def test_mean_sd_over_seeds_or_over_one_cells_trials():
    from drake_tactile.sweep_tables import seed_mean_sd
    # three seeds: mean 2, sample s.d. 1 (deviations -1, 0, 1 over n - 1 = 2)
    assert seed_mean_sd([{"x": 1.0}, {"x": 2.0}, {"x": 3.0}], "x") == pytest.approx((2.0, 1.0))
    # one seed: the cell's own s.d. over its trials
    assert seed_mean_sd([{"x": 5.0, "x_sd": 0.25}], "x") == (5.0, 0.25)
    assert seed_mean_sd([{"x": 5.0, "x_sd": None}], "x") == (5.0, None)


def test_study_table_by_hand(tmp_path):
    import importlib.util
    import json as _json
    path = Path(__file__).resolve().parent.parent / "experiments" / "study_table.py"
    spec = importlib.util.spec_from_file_location("study_table", path)
    st = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(st)
    (tmp_path / "sweep.json").write_text(_json.dumps({"grid_values": {"sensing.joint_noise_scale": [0.5, 2.0]}}))
    (tmp_path / "results.csv").write_text(
        "cell_id,seed,sensing.joint_noise_scale,strategy,trajectory,trials,ee_tracking_rmse_m,ee_tracking_rmse_m_sd,"
        "only_b\n"
        "a,0,0.5,dynamics,1.0,5,0.001,0.0001,\n"
        "b,0,2.0,dynamics,1.0,5,0.004,0.0002,\n"
        "b,0,2.0,oracle,1.0,5,0.00002,0.000001,7\n")
    table = st.study_table(tmp_path, [st.parse_metric("ee_tracking_rmse_m:1e3:mm")])
    lines = table.splitlines()
    assert "mean ± s.d. over 5 trials" in lines[0] and lines[0].endswith("| dynamics | oracle (exact ID) |")
    # one seed: the cell's own trial s.d., scaled like the mean; a missing cell is '-'
    assert lines[2] == "| 0.5 | 1 ± 0.1 | - |"
    assert lines[3] == "| 2 | 4 ± 0.2 | 0.02 ± 0.001 |"
    # no figure for 0.5 in a metric only oracle has at 2: the row is left out
    only_b = st.study_table(tmp_path, [("only_b", 1.0, "")]).splitlines()
    assert len(only_b) == 3 and only_b[2] == "| 2 | - | 7 |"
    assert st._fmt(1.0, 3e-16) == "1 ± 0"
    with pytest.raises(ValueError, match="NAME"):
        st.parse_metric(":2")
    with pytest.raises(ValueError, match="no column 'x'"):
        st.study_table(tmp_path, [("x", 1.0, "")])


def test_cells_run_on_their_splits_trajectories():
    from drake_tactile.sweep import cell_jobs
    base = ExperimentConfig(strategies=["pid_low_gain", "oracle"], trials=2)
    test, = make_cells(base, parse_grid(["control.fixed_mass=0.02"]), 1)
    assert cell_jobs(test.config) == [(s, tr, k) for s in ("pid_low_gain", "oracle") for tr in (0.9, 0.95, 1.0)
                                      for k in (0, 1)]
    base.split = "validation"
    val, = make_cells(base, parse_grid(["control.fixed_mass=0.02"]), 1)
    # the ball's validation eight (0.925), never a test eight
    assert cell_jobs(val.config) == [("pid_low_gain", 0.925, 0), ("pid_low_gain", 0.925, 1),
                                     ("oracle", 0.925, 0), ("oracle", 0.925, 1)]
