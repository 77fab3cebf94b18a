"""artifacts.py and results_folder.py: strict JSON, atomic files, and results folders that are complete or absent."""

import hashlib
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from drake_tactile import results_folder
from drake_tactile.artifacts import atomic_write_bytes, atomic_write_text, strict_json_dumps
from drake_tactile.results_folder import MANIFEST, ResultsFolder, verify_manifest

REPO = Path(__file__).resolve().parent.parent


def _siblings(target: Path):
    return sorted(p.name for p in target.parent.iterdir() if p.name.startswith(f".{target.name}."))


def test_strict_json_converts_numpy_and_nulls_non_finite():
    obj = {"a": np.float64(1.5), "b": np.int32(-3), "c": np.bool_(True), "d": float("nan"),
           "e": [np.inf, -np.inf, 2.0], "f": np.array([[1, 2], [3, 4]]), "g": np.array([0.5, np.nan]),
           "h": (1, "x"), np.int64(7): None, "p": Path("x/y")}
    text = strict_json_dumps(obj, indent=1)
    assert "NaN" not in text and "Infinity" not in text
    assert json.loads(text) == {"a": 1.5, "b": -3, "c": True, "d": None, "e": [None, None, 2.0],
                                "f": [[1, 2], [3, 4]], "g": [0.5, None], "h": [1, "x"], "7": None, "p": "x/y"}
    assert strict_json_dumps(float("inf")) == "null"
    with pytest.raises(TypeError, match="object"):
        strict_json_dumps({"x": object()})
    # the standard library would have written invalid JSON here
    assert "NaN" in json.dumps({"d": math.nan})


def test_atomic_write_replaces_or_keeps(tmp_path):
    p = tmp_path / "sub" / "f.txt"
    atomic_write_text(p, "one")
    atomic_write_text(p, "two")
    assert p.read_text() == "two"
    with pytest.raises(TypeError):
        atomic_write_bytes(p, "not bytes")  # fails inside the write: old content stays
    assert p.read_text() == "two"
    assert sorted(q.name for q in p.parent.iterdir()) == ["f.txt"]


def _write_run(out, tag):
    out.write_text("config.yaml", f"run: {tag}\n")
    np.savez(out.file("traces/t.npz"), x=np.arange(3))
    out.write_json("metrics.json", {"run": tag, "nmse": float("nan")})


def test_results_folder_new_and_replaced(tmp_path):
    target = tmp_path / "results" / "ball"
    with ResultsFolder(target, config_hash="abc") as out:
        _write_run(out, 1)
        assert out.path != target and not target.exists()  # nothing visible until the end
    assert out.path == target
    man = json.loads((target / MANIFEST).read_text())
    assert man["config_hash"] == "abc" and set(man["files"]) == {"config.yaml", "metrics.json", "traces/t.npz"}
    for rel, rec in man["files"].items():
        data = (target / rel).read_bytes()
        assert rec == {"bytes": len(data), "sha256": hashlib.sha256(data).hexdigest()}
    assert json.loads((target / "metrics.json").read_text())["nmse"] is None
    assert verify_manifest(target) == []
    (target / "stale.txt").write_text("from an older run")
    with ResultsFolder(target, config_hash="def") as out:
        _write_run(out, 2)
    assert (target / "config.yaml").read_text() == "run: 2\n" and not (target / "stale.txt").exists()
    assert json.loads((target / MANIFEST).read_text())["config_hash"] == "def"
    assert _siblings(target) == []
    (target / "metrics.json").write_text("{}")
    assert verify_manifest(target) == ["metrics.json: size/sha256 differ from the manifest"]


def test_exception_leaves_the_old_folder(tmp_path):
    target = tmp_path / "ball"
    with ResultsFolder(target) as out:
        _write_run(out, 1)
    before = {p.name: p.read_bytes() for p in target.iterdir() if p.is_file()}
    with pytest.raises(RuntimeError, match="trial failed"):
        with ResultsFolder(target) as out:
            out.write_text("config.yaml", "run: 2\n")  # written first, as a run does
            raise RuntimeError("trial failed")
    assert {p.name: p.read_bytes() for p in target.iterdir() if p.is_file()} == before
    assert _siblings(target) == [] and verify_manifest(target) == []


def test_two_rename_fallback(tmp_path, monkeypatch):
    monkeypatch.setattr(results_folder, "_exchange", lambda a, b: False)
    target = tmp_path / "ball"
    for tag in (1, 2):
        with ResultsFolder(target) as out:
            _write_run(out, tag)
    assert (target / "config.yaml").read_text() == "run: 2\n" and _siblings(target) == []


_KILLED = """
import os, signal, sys
from drake_tactile.results_folder import ResultsFolder
with ResultsFolder(sys.argv[1]) as out:
    out.write_text("config.yaml", "run: killed\\n")
    os.kill(os.getpid(), signal.SIGKILL)
"""


def test_killed_run_leaves_old_folder_and_its_leftover_is_removed(tmp_path):
    target = tmp_path / "ball"
    with ResultsFolder(target) as out:
        _write_run(out, 1)
    env = dict(os.environ, PYTHONPATH=str(REPO))
    proc = subprocess.run([sys.executable, "-c", _KILLED, str(target)], env=env, timeout=60)
    assert proc.returncode == -9
    assert (target / "config.yaml").read_text() == "run: 1\n" and verify_manifest(target) == []
    (left,) = _siblings(target)
    assert left.startswith(".ball.tmp-") and (tmp_path / left / "config.yaml").is_file()
    with ResultsFolder(target) as out:  # the next run removes the dead process's folder
        _write_run(out, 3)
    assert _siblings(target) == [] and (target / "config.yaml").read_text() == "run: 3\n"


def test_kill_between_the_two_renames_is_repaired(tmp_path):
    """A two-rename swap killed after moving the old folder aside: the next ResultsFolder
    puts the old, complete folder back before it starts."""
    target = tmp_path / "ball"
    with ResultsFolder(target) as out:
        _write_run(out, 1)
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True,
                          text=True).stdout.strip()
    os.replace(target, tmp_path / f".ball.old-{dead}-abc")
    with pytest.raises(ValueError, match="stop"):
        with ResultsFolder(target):
            assert (target / "config.yaml").read_text() == "run: 1\n"
            raise ValueError("stop")
    assert verify_manifest(target) == [] and _siblings(target) == []


def test_bad_paths(tmp_path):
    (tmp_path / "file").write_text("x")
    with pytest.raises(ValueError, match="not a folder"):
        with ResultsFolder(tmp_path / "file"):
            pass
    with ResultsFolder(tmp_path / "r") as out:
        with pytest.raises(ValueError, match="relative"):
            out.file("../escape.txt")
    with pytest.raises(RuntimeError, match="not open"):
        out.file("late.txt")


def test_save_figure_writes_atomically_and_closes(tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from drake_tactile.artifacts import save_figure

    fig, ax = plt.subplots(figsize=(2, 1))
    ax.plot([0, 1], [0, 1])
    out = save_figure(fig, tmp_path / "sub" / "f.png", dpi=50)
    assert out == tmp_path / "sub" / "f.png"
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert plt.imread(out).shape[:2] == (50, 100)       # 2 x 1 in at 50 dpi
    assert not plt.fignum_exists(fig.number)
    assert sorted(p.name for p in out.parent.iterdir()) == ["f.png"]  # no temporary left
    before = out.read_bytes()
    fig, ax = plt.subplots()
    ax.plot([0, 1], [0, float("nan")])
    with pytest.raises(ValueError):
        save_figure(fig, out.with_suffix(".nosuchformat"))
    assert out.read_bytes() == before and sorted(p.name for p in out.parent.iterdir()) == ["f.png"]
    assert not plt.fignum_exists(fig.number)
