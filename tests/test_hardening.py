"""What a user types cannot take the machine down, lose a finished run or write outside its
target: bounds checked before any work, config files read with care, output targets
checked, temporary files that cannot be redirected, damaged cache entries recomputed, and
reporting that degrades instead of failing (benchmarks/cli_probes.py tries the same cases
through the tools)."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from drake_tactile.artifacts import atomic_write_text
from drake_tactile.config import ExperimentConfig, load_config
from drake_tactile.errors import InputError
from drake_tactile.resolve import max_workers, resolve
from drake_tactile.results_folder import check_output_file, check_output_folder, check_results_target

REPO = Path(__file__).resolve().parent.parent


# ----------------------------------------------------------------------------- config files

def test_a_key_given_twice_in_a_config_file_is_named(tmp_path):
    path = tmp_path / "dup.yaml"
    path.write_text("task: ball\nseed: 1\nseed: 2\n")
    with pytest.raises(ValueError, match=r"duplicate key 'seed' on line 3 \(first on line 2\)"):
        load_config(path, ExperimentConfig)
    nested = tmp_path / "nested.yaml"
    nested.write_text("sensing:\n  model: ideal\n  model: realistic\n")
    with pytest.raises(ValueError, match="duplicate key 'model' on line 3"):
        load_config(nested, ExperimentConfig)


def test_a_config_that_is_not_a_regular_file_is_said_to_be_one(tmp_path):
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    for target, kind in ((tmp_path, "a folder"), (fifo, "a FIFO"), (Path("/dev/null"), "a device"),
                         (Path("/dev/zero"), "a device")):
        t0 = time.perf_counter()
        with pytest.raises(ValueError, match=f"is {kind}, not a config file"):
            load_config(target, ExperimentConfig)
        assert time.perf_counter() - t0 < 1.0  # a FIFO or /dev/zero is not read
    with pytest.raises(FileNotFoundError, match="config file not found"):
        load_config(tmp_path / "absent.yaml", ExperimentConfig)


# ----------------------------------------------------------------------------- bounds

@pytest.mark.parametrize("change, message", [
    (lambda c: setattr(c, "trials", 100000), r"trials: must be in \[1, 1000\]"),
    (lambda c: c.data.__setattr__("workers", max_workers() + 1), "data.workers: .* at most"),
    (lambda c: c.schedule.__setattr__("start", 1e9), r"schedule.start: must be in \[0, 10\]"),
    (lambda c: c.learning.__setattr__("direct_masses", [0.01, 1e9]), r"learning.direct_masses\[1\]"),
    (lambda c: (setattr(c, "test_steps", 400), c.disturbance.__setattr__("force_N", [0.3, 0, 0]),
                c.disturbance.__setattr__("duration_s", 0.1), c.disturbance.__setattr__("start_s", 100.0)),
     r"disturbance.start_s: the push starts at 100 s, after the trials on .* end \(0.4 s\)"),
    (lambda c: c.disturbance.__setattr__("force_N", [0.3, 0, 0]), "disturbance.duration_s: 0 with force_N"),
])
def test_values_a_machine_cannot_serve_are_refused_naming_the_key(change, message):
    c = ExperimentConfig(task="ball")
    change(c)
    with pytest.raises(InputError, match=message):
        resolve(c)


def test_the_push_within_the_trial_is_accepted():
    c = ExperimentConfig(task="ball", test_steps=400)
    c.disturbance.force_N, c.disturbance.start_s, c.disturbance.duration_s = [0.3, 0, 0], 0.2, 0.1
    assert resolve(c).disturbance.start_s == 0.2


def test_replay_options_have_bounds():
    from drake_tactile.replay import MAX_FPS, check_replay_options

    check_replay_options(50.0, 0.4)
    check_replay_options(MAX_FPS, 0.0)
    for fps, scale in ((1e9, 0.4), (float("inf"), 0.4), (float("nan"), 0.4), (0.0, 0.4), (50.0, -1.0),
                       (50.0, float("inf"))):
        with pytest.raises(ValueError, match="--fps|--force-scale"):
            check_replay_options(fps, scale)


# ----------------------------------------------------------------------------- output targets

def test_an_output_file_below_a_file_names_the_file(tmp_path):
    f = tmp_path / "F"
    f.write_text("x")
    with pytest.raises(InputError, match=f"{f} is a file, not a folder"):
        check_output_file(f / "sub" / "x.html")
    with pytest.raises(InputError, match=f"{f} is a file, not a folder"):
        check_results_target(f / "sub")
    with pytest.raises(InputError, match="is a file, not a folder"):
        check_output_folder(f / "sub")
    with pytest.raises(InputError, match="exists and is not a folder"):
        check_output_folder(f)


def test_an_output_file_is_not_a_folder_nor_a_file_of_someone_elses(tmp_path):
    with pytest.raises(InputError, match="is a folder"):
        check_output_file(tmp_path)
    notes = tmp_path / "notes.txt"
    notes.write_text("mine")
    with pytest.raises(InputError, match="refusing to overwrite"):
        check_output_file(notes, owned=lambda p: False)
    assert check_output_file(notes, owned=lambda p: True) == notes
    assert notes.read_text() == "mine"


def test_a_replay_is_recognised_before_it_is_overwritten(tmp_path):
    from drake_tactile.replay import REPLAY_MARKER, is_replay

    ours, theirs = tmp_path / "a.html", tmp_path / "b.html"
    ours.write_text(f"<html><head>{REPLAY_MARKER}</head></html>")
    theirs.write_text("<html><head></head></html>")
    assert is_replay(ours) and not is_replay(theirs) and not is_replay(tmp_path / "absent.html")


def test_a_results_target_that_is_a_link_is_written_where_it_points(tmp_path):
    target = tmp_path / "elsewhere"
    target.mkdir()
    link = tmp_path / "LINK"
    link.symlink_to(target)
    assert check_results_target(link) == target.resolve()
    dangling = tmp_path / "DANGLING"
    dangling.symlink_to(tmp_path / "nothing")
    with pytest.raises(InputError, match="symbolic link"):
        check_results_target(dangling)


def test_an_atomic_write_replaces_a_planted_link_and_never_writes_through_it(tmp_path):
    victim = tmp_path / "victim.txt"
    victim.write_text("precious")
    (tmp_path / "out.html.tmp").symlink_to(victim)  # the fixed name writers once used
    target = tmp_path / "out.html"
    target.symlink_to(victim)  # a link planted at the target itself
    atomic_write_text(target, "new")
    assert victim.read_text() == "precious"
    assert target.read_text() == "new" and not target.is_symlink()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.html", "out.html.tmp", "victim.txt"]


def test_lwpr_save_gives_the_modes_of_the_umask(tmp_path):
    script = ("import os, sys, numpy as np\nos.umask(0o022)\nfrom drake_tactile.lwpr import LWPR\n"
              "m = LWPR(n_epochs=1).fit(np.random.default_rng(0).random((50, 2)), np.zeros(50))\n"
              "m.save(sys.argv[1])\nprint(oct(os.stat(sys.argv[1]).st_mode & 0o777))\n")
    env = dict(os.environ, PYTHONPATH=str(REPO))
    out = subprocess.run([sys.executable, "-c", script, str(tmp_path / "m.npz")], env=env, capture_output=True,
                         text=True, timeout=300)
    assert out.stdout.strip() == "0o644", out.stderr[-500:]


# ----------------------------------------------------------------------------- damaged caches

class _Constant:
    def __init__(self, value):
        self.value = value

    def predict(self, X):
        return np.full((len(X), 1), self.value)


@pytest.mark.parametrize("content", ["[]", '{"nmse": [NaN]}', '{"nmse": "x"}', "not json", '{"nmse": []}'])
def test_a_damaged_evaluation_file_is_named_and_recomputed(tmp_path, capsys, content):
    from drake_tactile.learning import TrainedMap, evaluate_map

    X, Y = np.zeros((4, 1)), np.array([[0.0], [1.0], [2.0], [3.0]])
    tm = TrainedMap(_Constant(1.5), [0.0], [1], 0.0, True, path=tmp_path / "m.lwpr.npz")
    first = evaluate_map(tm, [tmp_path / "data.npz"], lambda: (X, Y), progress=False)
    # var(Y) = 1.25, MSE of 1.5 = (2.25 + 0.25 + 0.25 + 2.25) / 4 = 1.25: nMSE 1
    assert first == pytest.approx([1.0])
    (cached,) = tmp_path.glob("m.eval_*.json")
    cached.write_text(content)
    capsys.readouterr()
    again = evaluate_map(tm, [tmp_path / "data.npz"], lambda: (X, Y), progress=False)
    err = capsys.readouterr().err
    assert again == first and f"{cached}" in err and "evaluating again" in err
    assert json.loads(cached.read_text())["nmse"] == first


def test_a_recording_beyond_any_signal_of_the_robot_is_damaged(tmp_path):
    from drake_tactile.datafile import InvalidDataFile, check_trial_arrays

    n = 5
    arrays = {"q": np.zeros((n, 3)), "v": np.zeros((n, 3)), "vdot": np.zeros((n, 3)), "tau": np.ones((n, 3)),
              "s": np.zeros((n, 5)), "mass": np.full(n, 0.03), "t": np.arange(n) * 1e-3}
    assert check_trial_arrays(arrays) == n
    arrays["tau"][3, 1] = 1e200
    with pytest.raises(InvalidDataFile, match=r"array 'tau': \|value\| 1e\+200 at sample 3"):
        check_trial_arrays(arrays)


@pytest.mark.filterwarnings("ignore:overflow:RuntimeWarning", "ignore:invalid value:RuntimeWarning")
def test_a_fresh_fit_that_overflows_is_a_data_error_and_nothing_is_saved(tmp_path):
    from drake_tactile.config import LwprParams
    from drake_tactile.errors import DataError
    from drake_tactile.learning import train_map

    rng = np.random.default_rng(0)
    X = rng.random((200, 2))
    Y = X[:, :1] * 1e200  # finite, but its squared errors and variance overflow to inf
    with pytest.raises(DataError, match="held-out nMSE is not finite"):
        train_map("toy", X, Y, LwprParams(n_epochs=1), "k", model_dir=tmp_path, progress=False)
    assert not list(tmp_path.glob("*.npz"))


# ----------------------------------------------------------------------------- reporting

def test_the_page_shows_missing_and_non_finite_numbers_as_na():
    from drake_tactile.page import regression_rows

    metrics = {"regression": {"torque_m0.005": {"nmse": [None, float("nan"), 1.5e-3], "receptive_fields": [3, 3, 3],
                                                "train_seconds": None, "nmse_own_trajectories": None},
                              "direct": {"nmse": None, "receptive_fields": None}}}
    html = regression_rows(metrics)
    assert "&ndash;, n/a, 1.50e-03" in html and html.count("n/a") == 2


def test_a_reporting_step_that_fails_keeps_the_finished_run(tmp_path, monkeypatch, capsys):
    from drake_tactile import experiment

    def broken(out):
        raise RuntimeError("the page broke")

    monkeypatch.setattr(experiment, "write_index", broken)
    monkeypatch.setenv("DRAKE_TACTILE_LOG_DIR", str(tmp_path / "logs"))
    cfg = ExperimentConfig(task="ball", strategies=["pid_low_gain"], trials=1, test_steps=200,
                           test_trajectories=[1.0])
    cfg.data.workers = 1
    metrics = experiment.run_experiment(cfg, tmp_path / "out")
    assert metrics["reporting_failed"] == ["results page"]
    assert (tmp_path / "out" / "metrics.json").is_file() and list((tmp_path / "out" / "traces").glob("*.npz"))
    saved = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert saved["reporting_failed"] == ["results page"] and len(saved["trials"]) == 1
    err = capsys.readouterr().err
    assert "results page: failed (RuntimeError: the page broke)" in err and "traceback in" in err


# ----------------------------------------------------------------------------- signals

def test_sighup_stops_a_tool_like_ctrl_c():
    script = ("import sys, time\nfrom drake_tactile.cli import run\n"
              "def main(argv):\n    print('ready', flush=True)\n    time.sleep(30)\n"
              "sys.exit(run(main, [], tool='probe'))\n")
    env = dict(os.environ, PYTHONPATH=str(REPO))
    proc = subprocess.Popen([sys.executable, "-c", script], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    assert proc.stdout.readline().strip() == "ready"
    proc.send_signal(signal.SIGHUP)
    _, err = proc.communicate(timeout=20)
    assert proc.returncode == 130 and err.strip() == "probe: interrupted; nothing half-written was kept"


def test_claims_table_refuses_a_run_twice_or_in_the_wrong_column(tmp_path):
    sys.path.insert(0, str(REPO / "experiments"))
    try:
        import claims_table
    finally:
        sys.path.pop(0)
    ideal = tmp_path / "ideal"
    ideal.mkdir()
    (ideal / "config.yaml").write_text("sensing:\n  model: ideal\n")
    with pytest.raises(ValueError, match="results .*: given twice"):
        claims_table.check_columns([("results", [str(ideal), str(ideal)], "ideal")])
    with pytest.raises(ValueError, match="--realistic .*: a run with sensing.model ideal, not realistic"):
        claims_table.check_columns([("--realistic", [str(ideal)], "realistic")])
    claims_table.check_columns([("results", [str(ideal)], "ideal"), ("--replicates", [str(ideal)], None)])
