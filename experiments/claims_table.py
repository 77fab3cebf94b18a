#!/usr/bin/env python3
"""The README's results section, generated from results folders (their metrics.json).

    python experiments/claims_table.py results/ball results/dumbbell
    python experiments/claims_table.py results/ball results/dumbbell --realistic results/ball_realistic results/dumbbell_realistic
    python experiments/claims_table.py results/ball results/dumbbell --write-readme

Prints a markdown block: the claims table (one row per claim, one column per sensing
model: each task's verdict and why, from drake_tactile.claims) and, per results folder,
its figures (means over trials per strategy and trajectory). With --write-readme the block
replaces the text between the README's markers ``<!-- results:begin -->`` and
``<!-- results:end -->`` (both must be there, once each); nothing else changes. With
``--tables-page docs/results.md`` as well, the README keeps the claims and the ideal runs'
figures and the other runs' figures go between that page's ``<!-- run-tables:begin -->``
and ``<!-- run-tables:end -->``.
"""

import argparse
import json
import sys
from pathlib import Path

from drake_tactile.artifacts import atomic_write_text
from drake_tactile.cli import checking, run
from drake_tactile.errors import InputError
from drake_tactile.tasks import task_info
from drake_tactile.claims import CLAIMS, c2_over_replicates, evaluate_claims
from drake_tactile.claims_report import cell_config, with_pushes

REPO = Path(__file__).resolve().parent.parent
BEGIN, END = "<!-- results:begin -->", "<!-- results:end -->"
TABLES_BEGIN, TABLES_END = "<!-- run-tables:begin -->", "<!-- run-tables:end -->"
ORDER = ("oracle", "direct_structured", "direct", "tactile", "dynamics", "fixed_mass", "pid_low_gain")


def load(results_dir) -> dict:
    path = Path(results_dir) / "metrics.json"
    if not path.is_file():
        raise FileNotFoundError(f"no metrics.json in {results_dir}")
    try:
        return json.loads(path.read_text())
    except ValueError as err:
        raise ValueError(f"{path}: not valid JSON ({err})") from None


def load_push_cells(sweep_dirs) -> list[dict]:
    """Every cell record of the push sweeps ``sweep_dirs`` (experiments/sweep.py folders)."""
    cells = []
    for d in sweep_dirs:
        paths = sorted((Path(d) / "cells").glob("*.json"))
        if not paths:
            raise FileNotFoundError(f"no sweep cells in {d}/cells")
        cells += [json.loads(p.read_text()) for p in paths]
    return cells


def attach_pushes(ms: list[dict], cells: list[dict], sensing: str) -> list[dict]:
    """Each run of ``ms`` with the pushed trials of the cells of its task (for C6); a cell of
    another sensing model than the column's is an error."""
    for c in cells:
        model = cell_config(c).get("sensing", {}).get("model")
        if model != sensing:
            raise ValueError(f"push cell {c.get('cell_id')} has sensing.model {model!r}, the column {sensing!r}")
    return [with_pushes(m, [c for c in cells if cell_config(c).get("task") == m["task"]]) for m in ms]


def _cell(values, fmt) -> str:
    return " / ".join("-" if v is None else fmt(v) for v in values)


def _settle(row: dict) -> str:
    """Mean settle time over the trials that settled, and how many did if not all."""
    v = row.get("mass_settle_s")
    if v is None:
        return "never" if row else "-"
    return f"{v['mean']:.3g}" + ("" if v["n"] == row["trials"] else f" ({v['n']}/{row['trials']} settled)")


def figures_table(name: str, metrics: dict) -> list[str]:
    """Per strategy: hand RMSE [mm] (a tail-scored task such as the dumbbell: last 2000 steps)
    and the mass nMSE (prior excluded; tail-scored: first / last 2000 steps) per trajectory,
    means over trials."""
    rows = [r for r in metrics["summary"]]
    trajs = sorted({r["trajectory"] for r in rows})
    info = task_info(metrics)
    dumbbell = info["tail_scored"]
    rmse_key = "ee_tracking_rmse_last2000_m" if dumbbell else "ee_tracking_rmse_m"
    trials = max((r["trials"] for r in rows), default=0)
    head = (f"| {name}: {metrics['task']} {info['trajectory_kind']}s "
            f"{' / '.join(f'{t:g}' for t in trajs)} ({metrics.get('split', 'test')}, {trials} trials) | hand RMSE [mm]"
            f"{' last 2000 steps' if dumbbell else ''} | mass nMSE{' first, last 2000 steps' if dumbbell else ''} | "
            "mass settles [s] (mean over trials that settle) |")
    out = [head, "| --- | --- | --- | --- |"]
    by = {(r["strategy"], r["trajectory"]): r for r in rows}
    strategies = sorted({r["strategy"] for r in rows}, key=lambda s: ORDER.index(s) if s in ORDER else len(ORDER))

    def mean(s, t, k):
        v = by.get((s, t), {}).get(k)
        return None if v is None else v["mean"]

    for s in strategies:
        rmse = _cell([mean(s, t, rmse_key) for t in trajs], lambda v: f"{v * 1e3:.3g}")
        if dumbbell:
            pairs = [(mean(s, t, "mass_nmse_first2000"), mean(s, t, "mass_nmse_last2000")) for t in trajs]
            mass = "" if all(a is None for a, _ in pairs) else " / ".join(
                "-" if a is None else f"{a:.1e}, {b:.1e}" for a, b in pairs)
        else:
            vals = [mean(s, t, "mass_nmse") for t in trajs]
            mass = "" if all(v is None for v in vals) else _cell(vals, lambda v: f"{v:.1e}")
        settle_cell = "" if mass == "" else " / ".join(_settle(by.get((s, t), {})) for t in trajs)
        out.append(f"| {s} | {rmse} | {mass} | {settle_cell} |")
    return out


def _run_config(results_dir) -> dict:
    """The run's config.yaml as plain YAML ({} if it has none)."""
    import yaml

    path = Path(results_dir) / "config.yaml"
    try:
        return yaml.safe_load(path.read_text()) or {}
    except (OSError, ValueError):
        return {}


def _protocol(metrics: dict, results_dir) -> str:
    """The run's protocol from its config.yaml (``project`` if the run predates the field)."""
    return _run_config(results_dir).get("protocol", "project")


def _sensing(results_dir) -> str:
    """The run's sensing model from its config.yaml (``ideal`` if it names none)."""
    return (_run_config(results_dir).get("sensing") or {}).get("model", "ideal")


def check_columns(groups) -> None:
    """``ValueError`` naming the option where a folder is given twice within one option, or a
    run's sensing model is not its column's: ``groups`` is ``[(option, folders, sensing)]``."""
    for option, folders, sensing in groups:
        seen = set()
        for d in folders:
            real = Path(d).resolve()
            if real in seen:
                raise ValueError(f"{option} {d}: given twice")
            seen.add(real)
            if sensing is not None and (Path(d) / "config.yaml").is_file() and _sensing(d) != sensing:
                raise ValueError(f"{option} {d}: a run with sensing.model {_sensing(d)}, not {sensing}")


def results_block(ideal: list[str], realistic: list[str], push: list[str] = (), push_realistic: list[str] = (),
                  paper: list[str] = (), paper_realistic: list[str] = (), replicates: list[str] = (),
                  split_tables: bool = False):
    """The markdown block (without the markers); ``push``/``push_realistic``: push sweep
    folders whose pushed trials join the ideal/realistic runs of their task (C6); ``paper``/
    ``paper_realistic``: runs under the paper's protocol (``protocol: paper``), a column
    each; ``replicates``: ball runs that differ in their seed, for C2 over training replicates.
    With ``split_tables`` returns (block, tables): the block keeps the claims and the ideal
    runs' figures, ``tables`` holds the other runs' figures (for another page)."""
    columns = [("ideal sensing", ideal, attach_pushes([load(d) for d in ideal], load_push_cells(push), "ideal"))]
    if paper:
        columns.append(("ideal sensing, paper's protocol", paper, [load(d) for d in paper]))
    if realistic:
        columns.append(("realistic sensing", realistic, attach_pushes([load(d) for d in realistic],
                                                                      load_push_cells(push_realistic), "realistic")))
    if paper_realistic:
        columns.append(("realistic sensing, paper's protocol", paper_realistic, [load(d) for d in paper_realistic]))
    for label, dirs, ms in columns:
        want = "paper" if "paper" in label else "project"
        for d, m in zip(dirs, ms):
            if _protocol(m, d) != want:
                raise ValueError(f"{d}: protocol {_protocol(m, d)!r}, the column '{label}' needs {want!r}")
    args = [("", ideal), ("--realistic", realistic), ("--push", push), ("--push-realistic", push_realistic),
            ("--paper", paper), ("--paper-realistic", paper_realistic), ("--replicates", replicates)]
    cmd = "python experiments/claims_table.py " + " ".join(
        (f"{flag} " if flag else "") + " ".join(dirs) for flag, dirs in args if dirs)
    lines = [f"Generated by `{cmd}` from the runs' metrics.json (C6: the push sweeps' cells); thresholds and their "
             "rationale in `drake_tactile/claims.py` (THRESHOLDS). C5s and C6s ask C5 and C6 of the structured direct "
             "map (ours); the paper's protocol trains every map on the PID data of the two extremal trajectories "
             "alone (`--set protocol=paper`).", "",
             "| claim | " + " | ".join(c for c, _, _ in columns) + " |",
             "| --- | " + " | ".join("---" for _ in columns) + " |"]
    reports = [[evaluate_claims(m) for m in ms] for _, _, ms in columns]
    for claim in CLAIMS:
        cells = []
        for col in reports:
            parts = []
            for rep in col:
                e = next(e for e in rep["claims"] if e["id"] == claim.id)
                if e["verdict"] != "not applicable":
                    parts.append(f"{rep['task']}: **{e['verdict']}** ({e['reason']})")
            cells.append("<br>".join(parts) if parts else "not applicable")
        lines.append(f"| {claim.id}: {claim.summary} | " + " | ".join(cells) + " |")
    if replicates:
        e = c2_over_replicates([load(d) for d in replicates])
        lines.append(f"| C2r: C2 over {len(replicates)} training replicates (seeds) | ball: **{e['verdict']}** "
                     f"({e['reason']}) |" + " |" * (len(columns) - 1))
    others = []
    for i, (label, dirs, ms) in enumerate(columns):
        for m, d in zip(ms, dirs):
            target = others if split_tables and i > 0 else lines
            target += ["", *figures_table(f"{label} (`{d}`)", m)]
    block = "\n".join(lines) + "\n"
    if not split_tables:
        return block
    tables = f"Generated by `{cmd}` with the rest of the block in the README.\n" + "\n".join(others) + "\n"
    return block, tables


def replaced_block(readme: Path, block: str, begin: str = BEGIN, end: str = END) -> str:
    """The text of ``readme`` with what lies between the markers ``begin`` and ``end``
    replaced by ``block`` (the markers must be there once each, in that order)."""
    text = readme.read_text()
    if text.count(begin) != 1 or text.count(end) != 1 or text.index(begin) > text.index(end):
        raise InputError(f"{readme} must hold {begin} and then {end}, once each")
    head, rest = text.split(begin)
    _, tail = rest.split(end)
    return f"{head}{begin}\n{block}{end}{tail}"


def rewrite_readme(readme: Path, block: str, begin: str = BEGIN, end: str = END) -> None:
    """Replaces the text between the markers ``begin`` and ``end`` of ``readme`` by ``block``
    (atomically)."""
    atomic_write_text(readme, replaced_block(readme, block, begin, end))


def main(argv=None) -> int:
    return run(_main, argv, tool="claims_table")


def _main(argv) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("results", nargs="+", help="results folders with ideal sensing (e.g. results/ball results/dumbbell)")
    p.add_argument("--realistic", nargs="+", default=[], help="results folders with realistic sensing")
    p.add_argument("--push", nargs="+", default=[], help="push sweep folders (ideal sensing) for C6")
    p.add_argument("--push-realistic", nargs="+", default=[], help="push sweep folders (realistic sensing) for C6")
    p.add_argument("--paper", nargs="+", default=[], help="results folders under the paper's protocol (ideal)")
    p.add_argument("--paper-realistic", nargs="+", default=[],
                   help="results folders under the paper's protocol (realistic sensing)")
    p.add_argument("--replicates", nargs="+", default=[],
                   help="ball results folders that differ in their seed (C2 over training replicates)")
    p.add_argument("--write-readme", action="store_true", help="rewrite the README's results block in place")
    p.add_argument("--readme", default=str(REPO / "README.md"), help="the README to rewrite (default: the repo's)")
    p.add_argument("--tables-page", metavar="PAGE",
                   help="with --write-readme: the runs' figures other than the ideal runs' go into PAGE "
                        f"(between {TABLES_BEGIN} and {TABLES_END}) instead of the README")
    args = p.parse_args(argv)
    with checking():
        if args.tables_page and not args.write_readme:
            raise InputError("--tables-page needs --write-readme")
        check_columns([("results", args.results, "ideal"), ("--realistic", args.realistic, "realistic"),
                       ("--paper", args.paper, "ideal"), ("--paper-realistic", args.paper_realistic, "realistic"),
                       ("--replicates", args.replicates, None), ("--push", args.push, None),
                       ("--push-realistic", args.push_realistic, None)])
        out = results_block(args.results, args.realistic, args.push, args.push_realistic, args.paper,
                            args.paper_realistic, args.replicates, split_tables=bool(args.tables_page))
        block, tables = out if args.tables_page else (out, "")
        if args.write_readme:  # both pages checked before either is written
            pages = [(Path(args.readme), replaced_block(Path(args.readme), block))]
            if args.tables_page:
                pages.append((Path(args.tables_page), replaced_block(Path(args.tables_page), tables, TABLES_BEGIN,
                                                                     TABLES_END)))
            for path, text in pages:
                atomic_write_text(path, text)
    print(block + tables, end="")
    return 0


if __name__ == "__main__":
    sys.exit(main())
