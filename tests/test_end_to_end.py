"""A --quick run of the whole experiment writes a valid metrics.json (both tasks)."""

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from drake_tactile.strategies import strategies_for

REPO = Path(__file__).resolve().parent.parent
REQUIRED = {"strategy", "trajectory", "trial", "mass_nmse", "ee_tracking_rmse_m", "ee_tracking_max_m",
            "torque_rmse_vs_oracle", "ee_tracking_rmse_last2000_m", "mass_nmse_first2000", "mass_nmse_last2000",
            "mass_nmse_incl_prior", "mass_settle_s", "mass_nmse_var_floor"}


@pytest.mark.parametrize("task", ["ball", "dumbbell", "sliding_weight"])
def test_quick_run_writes_metrics(task, tmp_path):
    out = tmp_path / task
    # the ball's run on the default pool of two workers, two trials a strategy stepped together
    # in one batched rig (drake_tactile/rig.py); the others in one process, a trial at a time
    workers = ["--trials", "2"] if task == "ball" else ["--set", "data.workers=1"]
    proc = subprocess.run([sys.executable, str(REPO / "experiments" / "run_diagram.py"), "--task", task, "--quick",
                           *workers, "--out", str(out)], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    metrics = json.loads((out / "metrics.json").read_text())
    strategies = {"pid_low_gain", "dynamics", "tactile", "fused", "direct", "direct_structured", "oracle", "inertial",
                  "tactile_physics"} | (
        {"fixed_mass"} if task == "ball" else set())
    assert set(strategies_for(task)) == strategies
    assert {r["strategy"] for r in metrics["trials"]} == strategies
    assert {r["batch"] for r in metrics["trials"]} == ({2} if task == "ball" else {1})
    for r in metrics["trials"]:
        assert REQUIRED <= set(r)
        assert math.isfinite(r["ee_tracking_rmse_m"]) and r["ee_tracking_rmse_m"] >= 0
        assert (r["mass_nmse"] is None) == (r["strategy"] not in ("dynamics", "tactile", "fused", "inertial", "tactile_physics"))
    # the oracle is exact inverse dynamics: it must track far better than low-gain PID
    rmse = {r["strategy"]: r["ee_tracking_rmse_m"] for r in metrics["trials"]}
    assert rmse["oracle"] < 0.1 * rmse["pid_low_gain"]
    assert set(metrics["regression"]) >= {"direct"} and all(
        len(v["nmse"]) == (5 if k.startswith("sensor") else 3) for k, v in metrics["regression"].items())
    assert metrics["timing_s"]["total"] > 0
    # The logged estimate starts with the filter's prior (the task's: 0.0175 for the paper's
    # tasks, the labelled 0.06 the moving-weight object starts as) and the first update
    # follows; mass_nmse counts the estimates from that update on, normalised by
    # max(var(m), (m2 - m1)^2 / 12).
    m2 = {"ball": 0.03, "dumbbell": 0.06, "sliding_weight": 0.06}[task]
    for r in metrics["trials"]:
        if r["mass_nmse"] is None:
            continue
        d = np.load(out / "traces" / f"{r['strategy']}_traj{r['trajectory']:g}_trial{r['trial']}.npz")
        m_hat, m = d["m_hat"], d["m_true"][:len(d["m_hat"])]
        m0 = 0.06 if task == "sliding_weight" else 0.0175
        assert m_hat[0] == m0 and m_hat[1] != m0
        den = max(np.var(m), (m2 - 0.005) ** 2 / 12)
        assert r["mass_nmse"] == pytest.approx(np.mean((m_hat[1:] - m[1:]) ** 2) / den, rel=1e-9)
        assert r["mass_nmse_incl_prior"] == pytest.approx(np.mean((m_hat - m) ** 2) / den, rel=1e-9)
    # The repository's diagrams/ holds this run's diagram of every strategy, as exported
    # (system ids renumbered), and its rendering.
    for strategy in strategies:
        name = f"{task}_{strategy}"
        committed = REPO / "diagrams" / f"{name}.dot"
        assert committed.is_file() and (REPO / "diagrams" / f"{name}.svg").is_file(), f"no committed diagram {name}"
        assert (out / "diagrams" / f"{name}.dot").read_text() == committed.read_text(), \
            f"diagrams/{name}.dot differs from the exported one (run_diagram.py --task {task} --export-diagrams)"
    for name, _ in metrics["task_info"]["figures"].values():  # the task's figures, as its TaskSpec names them
        assert (out / name).is_file(), name
    assert "strategy" in proc.stdout  # the summary table ends the run


def test_quick_run_with_the_linearized_estimator(tmp_path):
    # The C++ linearised filter wired into both estimating strategies: the run completes and
    # tracks about as well as the exact filter on the same short trial (a filter left at
    # its prior, 0.0175 against the true ~0.03, would track several times worse).
    runs = {}
    for estimator in ("exact", "linearized"):
        out = tmp_path / estimator
        proc = subprocess.run([sys.executable, str(REPO / "experiments" / "run_diagram.py"), "--task", "ball", "--quick",
                               "--strategies", "dynamics,tactile", "--set", f"control.estimator={estimator}",
                               "--set", "data.workers=1",
                               "--out", str(out)], capture_output=True, text=True, timeout=600)
        assert proc.returncode == 0, proc.stderr[-3000:]
        runs[estimator] = {r["strategy"]: r for r in json.loads((out / "metrics.json").read_text())["trials"]}
    for s in ("dynamics", "tactile"):
        exact, lin = runs["exact"][s], runs["linearized"][s]
        assert math.isfinite(lin["mass_nmse"])
        assert lin["ee_tracking_rmse_m"] < 2.0 * exact["ee_tracking_rmse_m"]
        assert lin["mass_nmse"] < 10.0 * exact["mass_nmse"] + 1e-3


def test_trials_are_grouped_by_strategy_and_trajectory_longest_first():
    from drake_tactile.experiment import combos
    from drake_tactile.strategies import REGISTRY

    jobs = [(s, tr, k) for s in ("pid_low_gain", "inertial", "dynamics") for tr in (0.9, 1.0) for k in range(2)]
    jobs.append(("oracle", 1.0, 0))
    groups = combos(jobs)
    # every job exactly once, each group one (strategy, trajectory) with its trials in order
    assert sorted(j for g in groups for j in g) == sorted(jobs)
    assert all(len({j[:2] for j in g}) == 1 and [j[2] for j in g] == sorted(j[2] for j in g) for g in groups)
    assert len(groups) == 7
    work = [REGISTRY[g[0][0]].cost_hint * len(g) for g in groups]
    assert work == sorted(work, reverse=True)
    assert groups[0][0][0] == "inertial" and groups[-1] == [("oracle", 1.0, 0)]
