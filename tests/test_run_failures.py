"""Runs that survive bad trials and bad input: failed trials recorded with a reason, strict
JSON, validation before any work, one-line CLI errors, results folders that are complete
or untouched."""

import json
import sys
from pathlib import Path

import pytest

from drake_tactile import experiment
from drake_tactile.config import ExperimentConfig
from drake_tactile.experiment import run_experiment
from drake_tactile.resolve import resolve

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO / "experiments"))
import run_diagram  # noqa: E402


def _quick(**kw) -> ExperimentConfig:
    cfg = ExperimentConfig(task="ball", trials=1, test_steps=300, test_trajectories=[1.0], **kw)
    cfg.data.workers = 1
    return cfg


def _constant_mass(cfg, m):
    cfg.schedule.kind = "steps"
    cfg.schedule.values = [m]
    cfg.schedule.times = []
    return cfg


def test_ball_of_mass_5_fails_every_trial_and_the_run_completes(tmp_path):
    """At 5.0 (166 x the heaviest training ball) the pads cannot hold the ball even at rest."""
    cfg = _constant_mass(_quick(strategies=["pid_low_gain", "oracle"]), 5.0)
    metrics = run_experiment(cfg, tmp_path / "out")
    assert [r["status"] for r in metrics["trials"]] == ["failed", "failed"]
    assert all("not held after settling" in r["reason"] for r in metrics["trials"])
    text = (tmp_path / "out" / "metrics.json").read_text()
    json.loads(text, parse_constant=lambda c: pytest.fail(f"non-strict JSON constant {c}"))
    assert all(row["trials"] == 0 and row["failed"] == 1 for row in metrics["summary"])


def test_ball_of_mass_0p5_is_dropped_by_the_low_gain_pid_but_not_by_the_oracle(tmp_path):
    cfg = _constant_mass(_quick(strategies=["pid_low_gain", "oracle"]), 0.5)
    cfg.test_steps = 5000
    metrics = run_experiment(cfg, tmp_path / "out")
    by = {r["strategy"]: r for r in metrics["trials"]}
    assert by["pid_low_gain"]["status"] == "failed" and "object lost" in by["pid_low_gain"]["reason"]
    assert by["oracle"]["status"] == "ok" and by["oracle"]["ee_tracking_rmse_m"] < 0.01


def test_cli_exit_code_says_whether_trials_failed(tmp_path):
    cfg_file = tmp_path / "m5.yaml"
    cfg_file.write_text("schedule:\n  kind: steps\n  times: []\n  values: [5.0]\n")
    rc = run_diagram.main(["--task", "ball", "--quick", "--strategies", "pid_low_gain", "--config", str(cfg_file),
                           "--out", str(tmp_path / "o")])
    assert rc == 1


@pytest.mark.parametrize("change, message", [
    (lambda c: setattr(c, "strategies", ["tactile", "tactile"]), "duplicate strategies: tactile"),
    (lambda c: setattr(c, "strategies", ["warp"]), "unknown strategy 'warp'"),
    (lambda c: (setattr(c, "task", "dumbbell"), setattr(c, "strategies", ["fixed_mass"])),
     "does not apply to task 'dumbbell'"),
    (lambda c: _constant_mass(c, -0.01), r"schedule.values\[0\]: must be in \[0, 10\]"),
    (lambda c: setattr(c.control.kalman, "Q0", 0.0), "control.kalman.Q0: must be > 0"),
    (lambda c: setattr(c, "test_trajectories", [3.0]), "reach"),
    (lambda c: setattr(c.trajectory, "time_step", 2e-3), "time_step"),
    (lambda c: setattr(c.sensing, "model", "magic"), "sensing.model"),
    (lambda c: setattr(c.disturbance, "force_N", [1.0, 0.0]), "disturbance.force_N: expected 3 items"),
])
def test_resolve_rejects_bad_configs_before_any_work(change, message):
    cfg = ExperimentConfig(task="ball")
    change(cfg)
    with pytest.raises(ValueError, match=message):
        resolve(cfg)


@pytest.mark.parametrize("content, message", [
    (None, "config file not found"),
    ("no_such_key: 1\n", "no_such_key"),
    ("trials: [1, 2\n", "m.yaml"),
])
def test_config_errors_are_one_line(tmp_path, capsys, content, message):
    path = tmp_path / "m.yaml"
    if content is not None:
        path.write_text(content)
    assert run_diagram.main(["--task", "ball", "--config", str(path), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and "\n" not in err and err.startswith("error: --config:")


def test_out_that_is_a_file_is_a_one_line_error(tmp_path, capsys):
    target = tmp_path / "a_file"
    target.write_text("x")
    rc = run_diagram.main(["--task", "ball", "--quick", "--strategies", "pid_low_gain", "--out", str(target)])
    assert rc == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("error:") and "not a folder" in err[-1]


def test_a_failed_run_leaves_the_previous_results_untouched(tmp_path, monkeypatch):
    out = tmp_path / "out"
    cfg = _quick(strategies=["pid_low_gain"])
    run_experiment(cfg, out)
    before = {p.relative_to(out): p.read_bytes() for p in out.rglob("*") if p.is_file()}
    assert Path("manifest.json") in before and Path("config.yaml") in before

    def broken(*a, **k):
        raise RuntimeError("disk on fire")

    monkeypatch.setattr(experiment, "summarize", broken)
    cfg.seed = 7
    with pytest.raises(RuntimeError, match="disk on fire"):
        run_experiment(cfg, out)
    after = {p.relative_to(out): p.read_bytes() for p in out.rglob("*") if p.is_file()}
    assert after == before
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".out.")]  # no temporary folder left
