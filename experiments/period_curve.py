#!/usr/bin/env python3
"""The multi-rate estimators' curve: accuracy and cost against N (control.estimator_period_steps).

    python experiments/period_curve.py results/validation/ball_period results/validation/dumbbell_period \\
        --cost results/bench/step_cost_ball.txt --cost results/bench/step_cost_dumbbell.txt --out docs/period_curve.png

Reads saved results only (nothing is run): each folder is an ``experiments/sweep.py`` run
with the one grid key ``control.estimator_period_steps`` (its results.csv), each ``--cost``
the output of ``benchmarks/step_cost.py --task T --period-steps ...`` (its last line, one
JSON object), drawn beside the ideal-sensing sweep of its task.
Draws, per task, each estimating strategy's mass nMSE and hand RMSE relative to N = 1
(mean over the cell's trials; the band is the N = 1 trial-to-trial spread, +- one s.d.), and
the added cost a step over the bare plant against N; writes the numbers as a markdown table.
"""

import argparse
import csv
import json
import sys
from collections import defaultdict
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from drake_tactile.artifacts import atomic_write_text, save_figure  # noqa: E402
from drake_tactile.cli import checking, run  # noqa: E402
from drake_tactile.results_folder import check_output_file  # noqa: E402

KEY = "control.estimator_period_steps"
METRICS = (("mass_nmse", "mass nMSE", 1.0), ("ee_tracking_rmse_m", "hand RMSE [mm]", 1e3))


def read_sweep(folder: Path) -> dict:
    """{strategy: {N: row}} from a sweep folder's results.csv (one trajectory, one seed)."""
    rows = defaultdict(dict)
    with open(folder / "results.csv") as f:
        for row in csv.DictReader(f):
            if KEY not in row:
                raise SystemExit(f"{folder}: not a sweep over {KEY}")
            strategy, n = row["strategy"], int(float(row[KEY]))
            if n in rows[strategy]:
                raise SystemExit(f"{folder}: several rows for {strategy} at N = {n} (the curve needs one "
                                 "trajectory and one seed a sweep)")
            rows[strategy][n] = row
    return rows


def read_cost(path: Path) -> tuple:
    """(task, {strategy: {N: added us / bare plant us}}, bare plant us) from step_cost.py's
    JSON line; only the strategies timed at more than one N."""
    last = [line for line in path.read_text().splitlines() if line.startswith("{")][-1]
    data = json.loads(last)
    out = defaultdict(dict)
    for name, ratio in data["added_over_plant"].items():
        strategy, _, n = name.partition("@")
        out[strategy][int(n) if n else 1] = ratio
    return data.get("task"), {s: v for s, v in out.items() if len(v) > 1}, data["bare_plant_us_per_step"]


def _cost_for(name: str, costs: list):
    """The cost measured for a sweep folder's task (ideal sensing: the folder name has no
    'realistic'), or None."""
    for task, by_strategy, plant_us in costs:
        if task and name.startswith(task) and "realistic" not in name:
            return task, by_strategy, plant_us
    return None


def main(argv=None) -> int:
    return run(_main, argv, tool="period_curve")


def _main(argv) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("folders", nargs="+", type=Path)
    p.add_argument("--cost", type=Path, action="append", default=[],
                   help="benchmarks/step_cost.py --period-steps output (repeatable, one a task)")
    p.add_argument("--out", type=Path, default=Path("docs/period_curve.png"))
    p.add_argument("--table", type=Path, help="write the numbers as markdown here (default: print)")
    args = p.parse_args(argv)
    with checking():
        check_output_file(args.out, "--out")
        if args.table:
            check_output_file(args.table, "--table")
    sweeps = {folder.name: read_sweep(folder) for folder in args.folders}
    costs = [read_cost(path) for path in args.cost]
    n_cols = len(METRICS) + (1 if costs else 0)
    fig, axes = plt.subplots(len(sweeps), n_cols, figsize=(4.2 * n_cols, 3.2 * len(sweeps)), squeeze=False)
    lines = []
    for r, (name, by_strategy) in enumerate(sweeps.items()):
        lines += [f"**{name}** (mean over the trials; in brackets the ratio to N = 1, whose trial-to-trial "
                  "s.d. is given relative to its mean)", "",
                  "| strategy | N | mass nMSE | hand RMSE [mm] |", "| --- | --- | --- | --- |"]
        for strategy, by_n in by_strategy.items():
            ns = sorted(by_n)
            base = by_n[1]
            for c, (metric, label, scale) in enumerate(METRICS):
                ax = axes[r][c]
                b, sd = float(base[metric]), float(base[metric + "_sd"] or 0.0)
                line, = ax.plot(ns, [float(by_n[n][metric]) / b for n in ns], "o-", label=strategy)
                ax.fill_between([ns[0], ns[-1]], 1 - sd / b, 1 + sd / b, color=line.get_color(), alpha=0.15)
                ax.set_xscale("log")
                ax.set_xlabel("N (estimator period, steps)")
                ax.set_ylabel(f"{label} / N = 1")
                ax.set_title(f"{name}: {label}")
            for n in ns:
                cells = []
                for metric, _, scale in METRICS:
                    v, b = float(by_n[n][metric]), float(base[metric])
                    sd = float(base[metric + "_sd"] or 0.0)
                    cells.append(f"{v * scale:.4g} ({v / b:.3f}" + (f", s.d. {sd / b:.3f})" if n == 1 else ")"))
                lines.append(f"| {strategy} | {n} | {cells[0]} | {cells[1]} |")
        lines.append("")
        axes[r][0].legend(fontsize=7)
        if costs:
            ax = axes[r][-1]
            found = _cost_for(name, costs)
            if found is None:
                ax.set_axis_off()
                ax.text(0.5, 0.5, "cost not measured\nfor this sensing model", ha="center", va="center")
            else:
                task, by_strategy, plant_us = found
                for strategy, by_n in by_strategy.items():
                    ns = sorted(by_n)
                    ax.plot(ns, [by_n[n] for n in ns], "o-", label=strategy)
                ax.set_xscale("log")
                ax.set_xlabel("N (estimator period, steps)")
                ax.set_ylabel("added us a step / bare plant's")
                ax.set_title(f"{task}: cost (bare plant {plant_us:.0f} us a step)")
                ax.legend(fontsize=7)
    for task, by_strategy, plant_us in costs:
        if not by_strategy:
            raise SystemExit(f"the {task} cost file has no strategy timed at several N (step_cost.py --period-steps)")
        ns = sorted(set().union(*(set(v) for v in by_strategy.values())))
        lines += [f"Added cost a step over the bare plant, {task} (benchmarks/step_cost.py, one run, bare plant "
                  f"{plant_us:.1f} us a step):", "", "| strategy | " + " | ".join(f"N = {n}" for n in ns) + " |",
                  "| --- |" + " --- |" * len(ns)]
        for strategy, by_n in by_strategy.items():
            lines.append(f"| {strategy} | " + " | ".join(f"{by_n[n]:.2f}" if n in by_n else "–" for n in ns) + " |")
        lines.append("")
    save_figure(fig, args.out, dpi=110)
    text = "\n".join(lines) + "\n"
    if args.table:
        atomic_write_text(args.table, text)
    else:
        print(text)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
