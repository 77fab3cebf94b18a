"""The repository tracks no machine-local state: no cache, no results, no symbolic links (a
tracked link where a user's ignored .cache folder is would make git replace the folder)."""
import shutil
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent


def _tracked():
    if shutil.which("git") is None or not (REPO / ".git").exists():
        pytest.skip("not a git checkout")
    out = subprocess.run(["git", "ls-files", "-s"], cwd=REPO, capture_output=True, text=True, check=True).stdout
    return [line.split(maxsplit=3) for line in out.splitlines()]


def test_no_local_state_and_no_links_are_tracked():
    entries = _tracked()
    assert entries, "git ls-files listed nothing"
    paths = [e[3] for e in entries]
    assert [p for p in paths if p.split("/")[0] in (".cache", "results", ".venv")] == []
    assert [e[3] for e in entries if e[0] == "120000"] == []  # mode 120000: a symbolic link


def test_gitignore_ignores_cache_and_results_as_folder_or_link():
    # ".cache/" (with the slash) matches a folder only; a link of that name would be tracked.
    lines = (REPO / ".gitignore").read_text().split()
    assert ".cache" in lines and "results" in lines


def test_the_committed_diagrams_are_those_of_the_registered_strategies():
    # one .dot and its .svg per (task, strategy that applies to it), nothing else
    # (tests/test_end_to_end.py compares their content with a run's export)
    from drake_tactile.strategies import strategies_for
    from drake_tactile.tasks import TASKS

    want = {f"{t}_{s}{ext}" for t in TASKS for s in strategies_for(t) for ext in (".dot", ".svg")}
    have = {p.name for p in (REPO / "diagrams").iterdir()}
    assert have == want, (sorted(want - have), sorted(have - want))
