#!/usr/bin/env python3
"""A study's table in markdown, from a sweep folder's saved results.csv (nothing is run).

    python experiments/study_table.py results/study/noise_joint_ball \
        --metric mass_nmse --metric ee_tracking_rmse_m:1e3:mm

One row per grid value (the sweep must have one grid key and one test trajectory), one
column per strategy (registry order); each cell per metric the mean over seeds +- one
sample s.d. (with one seed: over the cell's trials; a spread at rounding level, 1e-12 of the
mean, as 0), `--metric NAME[:SCALE[:UNIT]]` repeatable (several metrics are joined with
" / " in each cell). A grid value without any of the figures (e.g. the zero push, which has
no push window) has no row.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from drake_tactile.cli import run  # noqa: E402
from drake_tactile.strategies import REGISTRY  # noqa: E402
from drake_tactile.sweep_tables import csv_text, parse_field, read_results_table, seed_mean_sd, short_label  # noqa: E402


def parse_metric(text: str) -> tuple[str, float, str]:
    parts = text.split(":")
    if not 1 <= len(parts) <= 3 or not parts[0]:
        raise ValueError(f"--metric must be NAME[:SCALE[:UNIT]], got {text!r}")
    try:
        scale = float(parts[1]) if len(parts) > 1 and parts[1] else 1.0
    except ValueError:
        raise ValueError(f"--metric {text!r}: scale {parts[1]!r} is not a number") from None
    return parts[0], scale, parts[2] if len(parts) > 2 else ""


def _fmt(m: float, sd: float | None) -> str:
    if sd is None:
        return f"{m:.3g}"
    # a spread at rounding level (identical runs) is shown as 0
    return f"{m:.3g} ± {0.0 if sd <= 1e-12 * max(abs(m), 1e-300) else sd:.2g}"


def study_table(folder, metrics: list[tuple[str, float, str]], only=()) -> str:
    """The markdown table of one sweep folder (module docstring)."""
    folder = Path(folder)
    if not (folder / "results.csv").is_file():
        raise FileNotFoundError(f"no results.csv in {folder}")
    grid_values = json.loads((folder / "sweep.json").read_text())["grid_values"]
    if len(grid_values) != 1:
        raise ValueError(f"{folder}: one grid key needed, it has {list(grid_values)}")
    (key, values), = grid_values.items()
    rows = read_results_table(folder / "results.csv")
    for name, _, _ in metrics:
        if rows and name not in rows[0]:
            raise ValueError(f"{folder}: no column {name!r} in results.csv")
    trajectories = sorted({r["trajectory"] for r in rows})
    if len(trajectories) != 1:
        raise ValueError(f"{folder}: one test trajectory needed, it has {trajectories}")
    strategies = [s for s in REGISTRY if any(r["strategy"] == s for r in rows) and (not only or s in only)]
    seeds = len({r["seed"] for r in rows})
    trials = sorted({int(r["trials"]) for r in rows if r.get("trials") is not None})
    what = " / ".join(f"{n}" + (f" [{u}]" if u else "") for n, _, u in metrics)
    n_trials = trials[-1] if trials else 0
    spread = (f"mean ± s.d. over {seeds} seeds" if seeds > 1 else
              f"mean ± s.d. over {n_trials} trials" if n_trials > 1 else "one trial")
    head = f"| {key} ({what}; {spread}) | " + " | ".join(REGISTRY[s].label for s in strategies) + " |"
    out = [head, "| --- | " + " | ".join("---" for _ in strategies) + " |"]
    for v in values:
        x = parse_field(csv_text(v))
        cells = []
        for s in strategies:
            parts = []
            for name, scale, _ in metrics:
                match = [r for r in rows if r["strategy"] == s and r[key] == x and r.get(name) is not None]
                if match:
                    m, sd = seed_mean_sd(match, name)
                    parts.append(_fmt(scale * m, None if sd is None else scale * sd))
                else:
                    parts.append("-")
            cells.append(" / ".join(parts))
        if any(part != "-" for c in cells for part in c.split(" / ")):  # a row with no figure is left out
            out.append(f"| {short_label(x)} | " + " | ".join(cells) + " |")
    return "\n".join(out) + "\n"


def main(argv=None) -> int:
    return run(_main, argv, tool="study_table")


def _main(argv) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("folder", help="a sweep folder (experiments/sweep.py --out)")
    p.add_argument("--metric", action="append", required=True, help="NAME[:SCALE[:UNIT]] (repeatable)")
    p.add_argument("--strategies", default="", help="comma-separated columns (default: every strategy in the table)")
    args = p.parse_args(argv)
    try:
        only = [x for x in args.strategies.split(",") if x]
        print(study_table(args.folder, [parse_metric(m) for m in args.metric], only), end="")
    except (FileNotFoundError, ValueError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
