"""Graphviz exports of each strategy's test diagram, for review.

Always writes ``<task>_<strategy>.dot`` (Drake's ``GetGraphvizString`` with its system ids,
which count the systems a process has made, renumbered in order of appearance, and its
connections sorted: the same diagram gives the same file in any process); renders ``.svg`` with Graphviz's ``dot``
binary when it is installed (a system package, e.g. ``apt-get install graphviz``), and
otherwise says so once, in one line. The repository's ``diagrams/`` holds every registered
strategy's of every task (``run_diagram.py --export-diagrams``; tests/test_end_to_end.py
compares them with a run's).
"""

import re
import shutil
import subprocess
import sys
from pathlib import Path

from drake_tactile.rig import build_rig
from drake_tactile.trajectories import joint_trajectory

_warned = False


def render_svg(dot_path: Path) -> Path | None:
    """``dot -Tsvg`` next to ``dot_path``; None (and one message) without Graphviz."""
    global _warned
    exe = shutil.which("dot")
    if exe is None:
        if not _warned:
            print("graphviz 'dot' not found: wrote .dot files only (apt-get install graphviz to render .svg)",
                  file=sys.stderr)
            _warned = True
        return None
    svg = dot_path.with_suffix(".svg")
    subprocess.run([exe, "-Tsvg", str(dot_path), "-o", str(svg)], check=True, capture_output=True)
    return svg


_ID = re.compile(r"(digraph _|cluster|\bs)(\d+)")


def canonical_dot(text: str) -> str:
    """Graphviz text with its system ids renumbered 1, 2, ... in order of first appearance
    and each run of edge lines sorted (Drake lists a diagram's connections in an order that
    differs between processes)."""
    ids: dict[str, str] = {}
    text = _ID.sub(lambda m: m.group(1) + ids.setdefault(m.group(2), str(len(ids) + 1)), text)
    out, edges = [], []
    for line in text.split("\n"):
        if " -> " in line:
            edges.append(line)
            continue
        out += sorted(edges) + [line]
        edges = []
    return "\n".join(out + sorted(edges))


def write_diagram(diagram, path: Path, max_depth: int = 1) -> list[Path]:
    """Writes ``path`` (.dot, :func:`canonical_dot`) and, where possible, its .svg; returns
    the files written."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(canonical_dot(diagram.GetGraphvizString(max_depth=max_depth)))
    svg = render_svg(path)
    return [path] + ([svg] if svg else [])


def export_strategy_diagrams(config, models, out_dir: Path) -> list[Path]:
    """One diagram per strategy of the (resolved) ``config``, on its first test trajectory."""
    jt = joint_trajectory(config.task, config.test_trajectories[0], config.trajectory)
    written = []
    for strategy in config.strategies:
        rig = build_rig(strategy, config, jt, models)
        written += write_diagram(rig.diagram, Path(out_dir) / f"{config.task}_{strategy}.dot")
    return written
