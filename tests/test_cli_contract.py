"""The command-line tools' contract (drake_tactile/cli.py, docs/tools.md "Exit codes"): a results
folder is replaced only if it is empty or an earlier run's; exit codes 0 / 1 / 2 / 130 / 70
with one line on stderr; every config value checked at resolve, list items included."""

import dataclasses
import hashlib
import importlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pydrake.multibody.plant import MultibodyPlantConfig

from drake_tactile import artifacts, cli, results_folder
from drake_tactile.results_folder import MANIFEST, ResultsFolder, UnsafeTarget, check_results_target
from drake_tactile.config import ConfigError, ExperimentConfig, apply_override
from drake_tactile.resolve import resolve

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO / "experiments"))

QUICK = ["--task", "ball", "--quick", "--strategies", "pid_low_gain"]


def tool(name):
    return importlib.import_module(name)


def _tree(root: Path) -> dict:
    """Every file under ``root`` (relative path -> sha256) and every folder (-> None)."""
    out = {}
    for p in sorted(root.rglob("*")):
        out[p.relative_to(root).as_posix()] = hashlib.sha256(p.read_bytes()).hexdigest() if p.is_file() else None
    return out


def _user_folder(root: Path) -> Path:
    root.mkdir(parents=True)
    (root / "notes.txt").write_text("my notes\n")
    (root / "sub").mkdir()
    (root / "sub" / "data.csv").write_text("a,b\n1,2\n")
    return root


def _one_error_line(err: str) -> str:
    lines = [line for line in err.strip().splitlines() if line.strip()]
    assert len(lines) == 1, err
    assert lines[0].startswith("error: ") and "Traceback" not in err
    return lines[0]


# ----------------------------------------------------------------------------- refuse to destroy


def test_out_dot_in_a_folder_with_files_is_refused_and_nothing_changes(tmp_path, monkeypatch, capsys):
    project = _user_folder(tmp_path / "my_project")
    before = _tree(tmp_path)
    monkeypatch.chdir(project)
    assert tool("run_diagram").main(QUICK + ["--out", "."]) == 2
    line = _one_error_line(capsys.readouterr().err)
    assert "current directory" in line
    assert _tree(tmp_path) == before  # byte-identical, and no temporary sibling was made


def test_a_folder_that_is_not_a_results_folder_is_refused(tmp_path, capsys):
    target = _user_folder(tmp_path / "mine")
    before = _tree(tmp_path)
    assert tool("run_diagram").main(QUICK + ["--out", str(target)]) == 2
    assert "not empty and holds no manifest.json" in _one_error_line(capsys.readouterr().err)
    assert _tree(tmp_path) == before


def test_the_home_folder_and_its_ancestors_are_refused(tmp_path, monkeypatch, capsys):
    home = _user_folder(tmp_path / "home" / "me")
    monkeypatch.setenv("HOME", str(home))
    before = _tree(tmp_path)
    for out in ("~", str(home), str(home.parent)):
        assert tool("run_diagram").main(QUICK + ["--out", out]) == 2
        assert "home folder" in _one_error_line(capsys.readouterr().err)
    assert _tree(tmp_path) == before


def test_the_repository_its_ancestors_and_any_git_work_tree_are_refused(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert results_folder.REPO_ROOT == REPO
    for target in (REPO, REPO.parent):
        with pytest.raises(UnsafeTarget, match="repository"):
            check_results_target(target)
    # a folder holding a .git is refused even with a manifest of ours inside
    other = tmp_path / "other_repo"
    (other / ".git").mkdir(parents=True)
    (other / MANIFEST).write_text(json.dumps({"format": results_folder.MANIFEST_FORMAT, "files": {}}))
    with pytest.raises(UnsafeTarget, match=r"\.git"):
        ResultsFolder(other)
    with pytest.raises(UnsafeTarget, match="not a folder"):
        check_results_target(_user_folder(tmp_path / "x") / "notes.txt")


def test_new_empty_and_earlier_results_folders_are_replaced(tmp_path):
    assert check_results_target(tmp_path / "new") == tmp_path / "new"
    (tmp_path / "empty").mkdir()
    assert check_results_target(tmp_path / "empty") == tmp_path / "empty"
    with ResultsFolder(tmp_path / "run") as out:
        out.write_text("a.txt", "one")
    with ResultsFolder(tmp_path / "run") as out:  # an earlier run's folder: replaced
        out.write_text("b.txt", "two")
    assert sorted(p.name for p in (tmp_path / "run").iterdir()) == sorted([MANIFEST, "b.txt"])
    # a manifest of another tool is not ours
    foreign = _user_folder(tmp_path / "foreign")
    (foreign / MANIFEST).write_text(json.dumps({"format": "someone-else/1"}))
    with pytest.raises(UnsafeTarget):
        check_results_target(foreign)


def test_files_get_the_users_umask(tmp_path):
    path = artifacts.atomic_write_text(tmp_path / "f.json", "{}")
    assert path.stat().st_mode & 0o777 == 0o666 & ~artifacts._UMASK
    with ResultsFolder(tmp_path / "run") as out:
        out.write_text("a.txt", "x")
    assert (tmp_path / "run").stat().st_mode & 0o777 == 0o777 & ~artifacts._UMASK


# ----------------------------------------------------------------------------- exit codes, tool by tool


def _trace(tmp_path) -> Path:
    run = tmp_path / "run"
    (run / "traces").mkdir(parents=True)
    (run / "config.yaml").write_text("task: ball\n")
    path = run / "traces" / "t.npz"
    np.savez(path, t=np.arange(3) * 1e-3)
    return path


# tool, a good argv (up to the first long step), the name in the tool's module that runs
# right after its checks, and a bad-input argv with what its one line must say
TOOLS = {
    "run_diagram": (["--task", "ball", "--check"], "resolve", ["--task", "ball", "--set", "test_steps=-5"],
                    "test_steps: must be >= 0"),
    "sweep": (["--task", "ball", "--grid", "trials=1", "--out", "{tmp}/sweep"], "make_cells",
              ["--task", "ball", "--config", "{tmp}/typo.yaml", "--out", "{tmp}/sweep"], "config file not found"),
    "replay": (["--trace", "{trace}"], "load_trace", ["--trace", "{tmp}/truncated.npz"], "not a readable trace"),
    "collect_data": (["--task", "ball", "--masses", "0.03"], "resolve",
                     ["--task", "ball", "--masses", "heavy"], "--masses 'heavy'"),
    "inspect_scene": (["--task", "ball"], "resolve", ["--task", "ball", "--set", "scene.pad_stiffness=-1"],
                      "scene.pad_stiffness: must be > 0"),
    "inspect_maps": (["--task", "ball"], "resolve", ["--task", "ball", "--set", "learning.m1=nan"],
                     "learning.m1: must be finite"),
    "dagger": (["--task", "dumbbell"], "resolve", ["--task", "dumbbell", "--rounds", "-1"], "--rounds must be >= 0"),
    "claims_table": (["{tmp}"], "results_block", ["{tmp}/nothing_here"], "no metrics.json"),
}


def _argv(argv, tmp_path, trace):
    return [a.format(tmp=tmp_path, trace=trace) for a in argv]


@pytest.mark.parametrize("name", sorted(TOOLS))
def test_bad_input_is_exit_2_with_one_line(name, tmp_path, capsys):
    (tmp_path / "truncated.npz").write_bytes(np.lib.format.magic(1, 0) + b"\0" * 10)
    _, _, bad, message = TOOLS[name]
    assert tool(name).main(_argv(bad, tmp_path, None)) == 2
    assert message in _one_error_line(capsys.readouterr().err)


@pytest.mark.parametrize("name", sorted(TOOLS))
def test_a_bug_is_exit_70_with_one_line_and_a_log(name, tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("DRAKE_TACTILE_LOG_DIR", str(tmp_path / "logs"))
    good, step, _, _ = TOOLS[name]
    module = tool(name)

    def broken(*args, **kwargs):
        raise RuntimeError("a deliberate bug")

    monkeypatch.setattr(module, step, broken)
    assert module.main(_argv(good, tmp_path, _trace(tmp_path))) == cli.EXIT_BUG
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("internal error (a bug): RuntimeError: a deliberate bug; traceback in ")
    (log,) = (tmp_path / "logs").iterdir()
    assert err[0].endswith(str(log)) and "Traceback" in log.read_text() and "in broken" in log.read_text()


@pytest.mark.parametrize("name", sorted(TOOLS))
def test_an_interrupt_is_exit_130_with_one_line(name, tmp_path, monkeypatch, capsys):
    good, step, _, _ = TOOLS[name]
    module = tool(name)

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(module, step, interrupted)
    assert module.main(_argv(good, tmp_path, _trace(tmp_path))) == 130
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "interrupted" in err[0]


def test_environment_errors_name_the_file(tmp_path, capsys):
    def write(argv):
        artifacts.atomic_write_text(tmp_path / "a_file" / "model.json", "{}")

    (tmp_path / "a_file").write_text("not a folder")
    assert cli.run(write, tool="t") == 2
    line = _one_error_line(capsys.readouterr().err)
    assert line.startswith(f"error: {tmp_path / 'a_file' / 'model.json'}: cannot write")


def _default_sigint():
    """In the child before exec: Ctrl-C's default action, as under a terminal. A test run
    started in the background by a non-interactive shell inherits SIGINT ignored, and Python
    keeps an ignored SIGINT ignored, so the tool would never see the signal."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def test_ctrl_c_during_the_trials_stops_every_process_without_a_traceback(tmp_path):
    """A real SIGINT to the process group while two pool workers run trials (as a terminal's
    Ctrl-C): exit 130, one line, no results folder and no temporary sibling left. 16 trials
    of 5000 steps: the trial stage outlasts the 3 s wait on a fast machine too."""
    out = tmp_path / "out"
    env = dict(os.environ, DRAKE_TACTILE_ALLOCATOR="system")
    proc = subprocess.Popen([sys.executable, str(REPO / "experiments" / "run_diagram.py"), *QUICK[:3],
                             "--strategies", "pid_low_gain,oracle", "--set", "data.workers=2",
                             "--set", "test_steps=5000", "--trials", "8", "--out", str(out)],
                            stderr=subprocess.PIPE, text=True, start_new_session=True, env=env,
                            preexec_fn=_default_sigint)
    deadline = time.time() + 600  # a cold cache on a slow machine
    seen = ""
    while "[3/4]" not in seen and time.time() < deadline:
        seen += proc.stderr.readline()
    assert "[3/4]" in seen, seen
    time.sleep(3.0)  # the workers are simulating
    os.killpg(proc.pid, signal.SIGINT)
    rest = proc.stderr.read()
    assert proc.wait(timeout=60) == 130
    assert "Traceback" not in rest and "KeyboardInterrupt" not in rest
    assert rest.strip().splitlines()[-1] == "run_diagram: interrupted; nothing half-written was kept"
    assert not out.exists() and not [p for p in tmp_path.iterdir() if p.name.startswith(".out.")]
    deadline, alive = time.time() + 15.0, None   # the workers stop within seconds, also on a loaded machine
    while alive != [] and time.time() < deadline:
        time.sleep(0.2)
        listed = subprocess.run(["ps", "-o", "pid,stat,args", "--no-headers", "-g", str(proc.pid)],
                                capture_output=True, text=True).stdout.strip().splitlines()
        alive = [p for p in listed if p.split()[1][0] != "Z"]  # a zombie not yet reaped by init is dead
    assert alive == []


# ----------------------------------------------------------------------------- config values


@pytest.mark.parametrize("assignment, message", [
    ("test_steps=-5", "test_steps: must be >= 0"),
    ("schedule.start=-0.5", r"schedule.start: must be in \[0, 10\] \(or -1 for the default\)"),
    ("control.object_loss_m=nan", "control.object_loss_m: must be finite"),
    ("disturbance.force_N=[1e9,0,0]", r"disturbance.force_N\[0\]: must be in \[-1000, 1000\]"),
    ("disturbance.force_N=[nan,0,0]", r"disturbance.force_N\[0\]: must be finite"),
    ("disturbance.force_N=[1,0]", "disturbance.force_N: expected 3 items"),
    ("test_trajectories=[big]", r"test_trajectories\[0\]: expected a number, got 'big'; trajectories are numbers"),
    ("trials=2.0", "trials: expected an integer"),
    ("scene.plant.contact_model=springs", "scene.plant: Unknown contact_model"),
    ("learning.m2=0.001", "learning.m2: must be above learning.m1"),
    ("sensing.model=perfect", "sensing.model: must be one of ideal, realistic"),
    ("trajectory.motion_steps=1000000000", "trajectory.motion_steps: must be in"),
])
def test_bad_values_are_rejected_at_resolve_naming_the_key(assignment, message):
    c = ExperimentConfig()
    with pytest.raises(ConfigError, match=message):
        apply_override(c, assignment)
        resolve(c)


def test_yaml_strings_become_floats_in_lists_too():
    c = ExperimentConfig()
    apply_override(c, "disturbance.force_N=[1e-1,0,-2E+0]")  # YAML 1.1 reads 1e-1 as a string
    apply_override(c, "disturbance.duration_s=0.1")
    assert c.disturbance.force_N == [0.1, 0.0, -2.0]
    assert resolve(c).disturbance.force_N == [0.1, 0.0, -2.0]


def test_the_defaults_a_run_uses_are_listed(capsys):
    assert tool("run_diagram").main(["--task", "dumbbell", "--check"]) == 0
    out = capsys.readouterr().out
    assert "# schedule.end = 0.06 (default)" in out and "# control.feedback_fraction = 0.04 (default)" in out
    assert "# sensing.torque_noise_std = 0.0001 (default)" in out and "# learning.m2 = 0.06 (default)" in out


# ----------------------------------------------------------------------------- property-based


def _leaf_keys(obj, prefix=""):
    """(dotted key, declared type) of every settable field of the config schema."""
    from drake_tactile.config import field_names, field_type

    out = []
    for name in sorted(field_names(obj)):
        t, value = field_type(obj, name), getattr(obj, name)
        if dataclasses.is_dataclass(value) or isinstance(value, MultibodyPlantConfig):
            out += _leaf_keys(value, f"{prefix}{name}.")
        else:
            out.append((f"{prefix}{name}", t))
    return out


KEYS = _leaf_keys(ExperimentConfig())
STEP_KEYS = {"trajectory.motion_steps", "trajectory.ball_hold_steps", "trajectory.dumbbell_hold_steps"}
"""The inverse kinematics of resolve costs ~0.6 ms a step: for these keys the draws stay small
(their upper bound, 10^6, is rejected in test_bad_values_are_rejected_at_resolve_naming_the_key)."""
BASE = ["--task", "ball", "--check", "--set", "trajectory.motion_steps=150", "--set", "trajectory.dumbbell_hold_steps=20"]
"""Short trajectories keep each example's inverse kinematics to milliseconds."""

_NUMBERS = st.one_of(st.integers(-10**12, 10**12), st.floats(allow_nan=True, allow_infinity=True),
                     st.sampled_from([0, -1, 1, -0.5, 1e-300, 1e300, 0.5, 2, 3]))
_SCALARS = st.one_of(_NUMBERS.map(repr), st.sampled_from(
    ["nan", "inf", "-inf", ".nan", "1e-1", "1e9", "-1e9", "true", "false", "null", "''", "abc", "big", "{}", "[",
     "ideal", "realistic", "linear", "steps", "exact", "point", "sap"]))
_LISTS = st.lists(_SCALARS, max_size=4).map(lambda items: "[" + ",".join(items) + "]")


@st.composite
def overrides(draw):
    key, t = draw(st.sampled_from(KEYS))
    if key in STEP_KEYS:
        text = draw(st.one_of(st.integers(-5, 300).map(str), st.sampled_from(["1e9", "nan", "abc", "[1]", "2.5"])))
    else:
        text = draw(st.one_of(_SCALARS, _LISTS))
    return f"{key}={text}"


@settings(max_examples=int(os.environ.get("DRAKE_TACTILE_HYPOTHESIS_EXAMPLES", "400")), deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(assignment=overrides())
def test_any_set_value_resolves_or_is_one_line_exit_2(assignment, tmp_path_factory, capsys):
    folder = tmp_path_factory.mktemp("cwd")
    os.chdir(folder)
    try:
        code = tool("run_diagram").main(BASE + ["--set", assignment])
    finally:
        os.chdir(REPO)
    captured = capsys.readouterr()
    assert code in (0, 2), (assignment, code, captured.err)
    assert "Traceback" not in captured.err
    if code == 2:
        line = _one_error_line(captured.err)
        key = assignment.split("=", 1)[0]
        # the key, or for a check across fields its group; a path setting that the inverse
        # kinematics cannot follow names the trajectory it fails on
        leaf, group = key.split(".")[-1], key.split(".")[0]
        assert leaf in line or group in line or (group == "trajectory" and "_trajectories " in line), \
            (assignment, line)
    else:
        assert captured.out.startswith("task: ")
    assert list(folder.iterdir()) == []  # --check writes nothing
