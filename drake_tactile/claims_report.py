"""The claims as files and with other runs: ``claims.json`` / ``claims.md`` of a results
folder (:func:`write_claims`), and the pushed trials of a sweep joined to a run for C6
(:func:`with_pushes`). The claims themselves and their verdicts: drake_tactile/claims.py."""

from __future__ import annotations

import json
from pathlib import Path

import yaml

from drake_tactile.artifacts import strict_json_dumps
from drake_tactile.claims import evaluate_claims


def pushed_trials(cells: list[dict]) -> list[dict]:
    """The trial records with a non-zero push from sweep cell records
    (``OUT/cells/*.json`` of experiments/sweep.py), each with the cell's ``seed``."""
    out = []
    for cell in cells:
        for r in cell.get("trials", []):
            d = r.get("disturbance") or {}
            if any(float(f) != 0.0 for f in d.get("force_N", [])):
                out.append({**r, "seed": cell.get("seed")})
    return out


def cell_config(cell: dict) -> dict:
    """A sweep cell record's resolved config (saved as YAML text) as a dict."""
    cfg = cell.get("config") or {}
    return yaml.safe_load(cfg) if isinstance(cfg, str) else cfg


def with_pushes(metrics: dict, cells: list[dict]) -> dict:
    """``metrics`` with the pushed trials of sweep ``cells`` added (for C6); every cell must be
    of the run's task."""
    task = metrics["task"]
    for cell in cells:
        cfg = cell_config(cell)
        if cfg.get("task") != task:
            raise ValueError(f"push cell {cell.get('cell_id')} is of task {cfg.get('task')!r}, the run of {task!r}")
    return {**metrics, "trials": list(metrics["trials"]) + pushed_trials(cells)}


def _rounded(x):
    """x with every float at 3 significant digits (for claims.md)."""
    if isinstance(x, float):
        return float(f"{x:.3g}")
    if isinstance(x, dict):
        return {k: _rounded(v) for k, v in x.items()}
    if isinstance(x, list):
        return [_rounded(v) for v in x]
    return x


def claims_markdown(report: dict) -> str:
    """claims.md: a verdict table, then each claim's figures and thresholds."""
    lines = [f"# Claims: {report['task']} ({report['split']} trajectories)", "",
             "| claim | verdict | why |", "| --- | --- | --- |"]
    for e in report["claims"]:
        lines.append(f"| {e['id']} | {e['verdict']} | {e['reason']} |")
    for e in report["claims"]:
        lines += ["", f"## {e['id']}: {e['verdict']}", "", f"> {e['claim']} ({e['source']})", ""]
        if e["measured"]:
            lines += ["Measured:", "", "```", json.dumps(_rounded(e["measured"]), indent=1), "```", ""]
        for name, t in e["thresholds"].items():
            lines.append(f"* `{name}` = {t['value']:g} {t['unit']}".rstrip() + f": {t['rationale']}")
    return "\n".join(lines) + "\n"


def write_claims(results_dir) -> dict:
    """Reads ``results_dir/metrics.json``; writes ``claims.json`` and ``claims.md`` there;
    returns the report."""
    results_dir = Path(results_dir)
    path = results_dir / "metrics.json"
    if not path.is_file():
        raise FileNotFoundError(f"no metrics.json in {results_dir}")
    report = evaluate_claims(json.loads(path.read_text()))
    (results_dir / "claims.json").write_text(strict_json_dumps(report, indent=1))
    (results_dir / "claims.md").write_text(claims_markdown(report))
    return report
