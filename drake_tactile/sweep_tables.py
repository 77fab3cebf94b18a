"""A sweep's results table (``results.csv``, one row per cell x strategy x trajectory) and
its figures, drawn from the saved table: every metric against every grid key
(:func:`plot_sweep`) and a page's study figure (:func:`plot_study`)."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np

from drake_tactile.artifacts import atomic_write, save_figure
from drake_tactile.metrics import mean_sd
from drake_tactile.sweep_cells import Cell, load_cell

ID_COLUMNS = ("strategy", "trajectory", "trial")
"""Fields of a trial record that identify it (not metrics)."""
NOT_PLOTTED = ("trials", "steps", "wall_s", "us_per_step")
"""Numeric table columns that are bookkeeping, not results: no plot is drawn of them."""


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


SD_SUFFIX = "_sd"
"""Column suffix of a metric's sample standard deviation over a cell's trials."""


def table_rows(out_dir, cells: list[Cell]) -> tuple[list[str], list[dict]]:
    """(columns, rows) of the results table from the saved records of ``cells`` (missing
    ones are left out): one row per cell x strategy x trajectory with the cell id, seed,
    grid values, ``trials`` (how many) and the mean over trials of every numeric metric
    (blank where no trial has a value, e.g. ``mass_nmse`` of a non-estimating strategy), and
    beside each its sample standard deviation over the trials (``<metric>_sd``)."""
    out_dir = Path(out_dir)
    grid_keys = list(dict.fromkeys(k for c in cells for k in c.overrides))
    metric_keys: list[str] = []
    rows = []
    for c in cells:
        rec = load_cell(out_dir, c.cell_id)
        if rec is None:
            continue
        groups: dict[tuple, list] = {}
        for r in rec["trials"]:
            groups.setdefault((r["strategy"], r["trajectory"]), []).append(r)
            for k, v in r.items():
                if k not in ID_COLUMNS and k not in metric_keys and (_is_number(v) or v is None):
                    metric_keys.append(k)
        for (s, tr), rs in groups.items():
            row = {"cell_id": c.cell_id, "seed": c.seed, **{k: _csv_value(rec["grid"][k]) for k in c.overrides},
                   "strategy": s, "trajectory": tr, "trials": len(rs)}
            for k in metric_keys:
                row[k], row[k + SD_SUFFIX] = mean_sd(r[k] for r in rs if _is_number(r.get(k)))
            rows.append(row)
    columns = ["cell_id", "seed", *grid_keys, "strategy", "trajectory", "trials", *metric_keys,
               *(k + SD_SUFFIX for k in metric_keys)]
    return columns, rows


def _csv_value(v):
    return json.dumps(v) if isinstance(v, (list, dict)) else v


def csv_text(v) -> str:
    """The text the CSV holds for value ``v`` (as ``csv.DictWriter`` writes it)."""
    v = _csv_value(v)
    return "" if v is None else str(v)


def parse_field(text: str):
    """A CSV cell as :func:`read_results_table` returns it: a float where it parses,
    None for a blank, else the text."""
    if text == "":
        return None
    try:
        return float(text)
    except ValueError:
        return text


def write_results_table(out_dir, cells: list[Cell]) -> Path:
    """Writes ``results.csv`` (and ``results.parquet`` if pyarrow is installed) of the saved
    records of ``cells``; returns the CSV's path. Written atomically."""
    out_dir = Path(out_dir)
    columns, rows = table_rows(out_dir, cells)

    def write(f):
        import io

        text = io.StringIO()
        w = csv.DictWriter(text, fieldnames=columns, restval="")
        w.writeheader()
        for row in rows:
            w.writerow({k: ("" if v is None else v) for k, v in row.items()})
        f.write(text.getvalue().encode())

    path = out_dir / "results.csv"
    atomic_write(path, write)
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        pass
    else:
        table = pa.Table.from_pylist([{k: row.get(k) for k in columns} for row in rows])
        atomic_write(out_dir / "results.parquet", lambda f: pq.write_table(table, f))
    return path


def read_results_table(path) -> list[dict]:
    """The rows of a ``results.csv``, numbers as floats where they parse, blanks as None."""
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    for row in rows:
        for k, v in row.items():
            row[k] = v if k in ("cell_id", "strategy") else parse_field(v)
    return rows


# ----------------------------------------------------------------------------- plots


def seed_mean_sd(rows: list[dict], metric: str) -> tuple[float, float | None]:
    """Mean of ``metric`` over ``rows`` (one per seed) and the sample s.d. over them; with
    one row, the s.d. over that cell's trials (its ``_sd`` column; None for one trial)."""
    vals = [r[metric] for r in rows]
    if len(vals) > 1:
        return mean_sd(vals)
    sd = rows[0].get(metric + SD_SUFFIX)
    return float(vals[0]), None if sd is None else float(sd)


def plot_sweep(out_dir) -> list[Path]:
    """``plots/<metric>_vs_<key>.png`` for every metric column of ``results.csv`` (except
    :data:`NOT_PLOTTED`) and every grid key of ``sweep.json``, drawn from the saved table:
    one panel per test trajectory, one line per strategy (and per combination of the other
    grid keys' values), each point the mean over seeds with error bars of +- one sample
    standard deviation over seeds (with a single seed: over the cell's trials). Numeric grid values are placed
    on a numeric axis, others in grid order; y is logarithmic when all of a figure's values
    are positive and span more than two decades."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir = Path(out_dir)
    grid_values = json.loads((out_dir / "sweep.json").read_text())["grid_values"]
    rows = read_results_table(out_dir / "results.csv")
    with open(out_dir / "results.csv", newline="") as f:
        header = next(csv.reader(f))
    fixed = {"cell_id", "seed", "strategy", "trajectory", *grid_values, *NOT_PLOTTED}
    metrics = [k for k in header if k not in fixed and not k.endswith(SD_SUFFIX) and any(r[k] is not None for r in rows)]
    plot_dir = out_dir / "plots"
    plot_dir.mkdir(exist_ok=True)
    written = []
    strategies = list(dict.fromkeys(r["strategy"] for r in rows))
    trajectories = sorted({r["trajectory"] for r in rows})
    colors = {s: plt.get_cmap("tab10")(i % 10) for i, s in enumerate(strategies)}
    n_seeds = len({r["seed"] for r in rows})
    for key, values in grid_values.items():
        others = [k for k in grid_values if k != key]
        xs_table = [parse_field(csv_text(v)) for v in values]
        numeric = all(isinstance(x, float) for x in xs_table)
        for metric in metrics:
            fig, axes = plt.subplots(1, len(trajectories), figsize=(4.6 * len(trajectories), 3.8), squeeze=False)
            ys_all = []
            for ax, tr in zip(axes[0], trajectories):
                for s in strategies:
                    sel = [r for r in rows if r["strategy"] == s and r["trajectory"] == tr and r[metric] is not None]
                    combos = list(dict.fromkeys(tuple(r[k] for k in others) for r in sel))
                    for j, combo in enumerate(combos):
                        pts = []
                        for i, x in enumerate(xs_table):
                            match = [r for r in sel if r[key] == x and tuple(r[k] for k in others) == combo]
                            if match:
                                m, sd = seed_mean_sd(match, metric)
                                pts.append((x if numeric else i, m, sd or 0.0))
                                ys_all += [r[metric] for r in match]
                        if not pts:
                            continue
                        px, pm, psd = map(np.array, zip(*pts))
                        label = s + ("" if not others else " (" + ", ".join(
                            f"{k.split('.')[-1]}={short_label(v)}" for k, v in zip(others, combo)) + ")")
                        ax.errorbar(px, pm, yerr=psd, color=colors[s], marker="o", ms=3, lw=1, capsize=2,
                                    ls=["-", "--", ":", "-."][j % 4], alpha=1.0 if j < 4 else 0.6, label=label)
                ax.set_title(f"trajectory {tr:g}", fontsize=9)
                ax.set_xlabel(key)
                if not numeric:
                    ax.set_xticks(range(len(xs_table)), [short_label(x) for x in xs_table], fontsize=7)
                ax.grid(alpha=0.3)
            spread = f"{n_seeds} seeds" if n_seeds > 1 else "the trials"
            axes[0][0].set_ylabel(f"{metric}\n(mean ± s.d. over {spread})", fontsize=8)
            pos = [y for y in ys_all if y > 0]
            if ys_all and len(pos) == len(ys_all) and max(pos) > 100 * min(pos):
                for ax in axes[0]:
                    ax.set_yscale("log")
            if ys_all:
                axes[0][-1].legend(fontsize=6, frameon=False)
            fig.suptitle(f"{metric} vs {key}", fontsize=10)
            written.append(save_figure(fig, plot_dir / f"{metric}_vs_{key}.png", dpi=110))
    return written


def plot_study(panels, path, *, title: str = "") -> Path:
    """One figure of sweep results for a page: ``panels`` is a list of rows, each a list of
    (sweep folder, metric, scale, y label) with one grid key per sweep; each panel has one
    line per strategy (registry colours and styles): ``scale`` x the mean over seeds of the
    metric (on the sweep's one test trajectory) against the grid value, error bars +- one
    s.d. (over seeds; with one seed over the cell's trials). Drawn from the saved
    results.csv; non-numeric grid values (push vectors) in grid order."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from drake_tactile.strategies import REGISTRY

    n_rows, n_cols = len(panels), max(len(r) for r in panels)
    fig, axes = plt.subplots(n_rows, n_cols, figsize=(4.6 * n_cols, 3.4 * n_rows), squeeze=False)
    for i, row in enumerate(panels):
        for j, (folder, metric, scale, ylabel) in enumerate(row):
            ax = axes[i][j]
            folder = Path(folder)
            grid_values = json.loads((folder / "sweep.json").read_text())["grid_values"]
            if len(grid_values) != 1:
                raise ValueError(f"{folder}: plot_study needs a sweep of one grid key, it has {list(grid_values)}")
            (key, values), = grid_values.items()
            rows = read_results_table(folder / "results.csv")
            trajectories = sorted({r["trajectory"] for r in rows})
            if len(trajectories) != 1:
                raise ValueError(f"{folder}: plot_study needs one test trajectory, it has {trajectories}")
            xs = [parse_field(csv_text(v)) for v in values]
            numeric = all(isinstance(x, float) for x in xs)
            means = []
            for name, spec in REGISTRY.items():
                pts = []
                for k, x in enumerate(xs):
                    match = [r for r in rows if r["strategy"] == name and r[key] == x and r.get(metric) is not None]
                    if match:
                        m, sd = seed_mean_sd(match, metric)
                        pts.append((x if numeric else k, scale * m, scale * (sd or 0.0)))
                if pts:
                    px, pm, psd = map(np.array, zip(*pts))
                    means += list(pm)
                    ax.errorbar(px, pm, yerr=psd, color=spec.color, ls=spec.linestyle, marker="o", ms=3, lw=1,
                                capsize=2, label=spec.label)
            if not numeric:
                ax.set_xticks(range(len(xs)), [short_label(x) for x in xs], fontsize=6, rotation=20)
            ax.set_xlabel(key, fontsize=8)
            ax.set_ylabel(ylabel, fontsize=8)
            if means and min(means) > 0 and max(means) > 10 * min(means):
                ax.set_yscale("log")   # error bars reaching below zero are clipped there
            if numeric and min(xs) > 0 and max(xs) >= 8 * min(xs):
                ax.set_xscale("log")
                ax.set_xticks(xs, [short_label(x) for x in xs])
                ax.minorticks_off()
            ax.grid(alpha=0.3, which="both")
            ax.set_title(f"{folder.name}: trajectory {trajectories[0]:g}", fontsize=8)
    for row in axes:
        if row[0].get_legend_handles_labels()[0]:
            row[0].legend(fontsize=6, frameon=False)
    if title:
        fig.suptitle(title, fontsize=10)
    return save_figure(fig, path, dpi=110)


def short_label(v) -> str:
    return f"{v:g}" if isinstance(v, float) else str(v)
