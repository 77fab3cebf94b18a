"""Parameter sweeps of the experiment on Dask distributed (``experiments/sweep.py``).

A sweep is a grid of dotted :class:`~drake_tactile.config.ExperimentConfig` overrides
(the ``--set`` convention: ``key=value``, the value parsed as YAML) crossed with seeds. A
**cell** is one combination of grid values and one seed (``config.seed``); its config is
the base config with the cell's overrides, resolved (:func:`experiment.resolve`), with
``data.workers = 1`` (inside a Dask worker a trial runs in that worker's process; Dask
supplies the parallelism, one single-threaded worker process per core). A cell runs every
(strategy, test trajectory, trial) of its config.

Its **cell id** is :func:`config.config_hash` of that resolved config; the result is written
atomically to ``<out>/cells/<cell_id>.json`` by the client as soon as the cell finishes, so
a sweep started again on the same folder skips every cell whose file exists. Cells are keyed
by config only, not by code version: after a change of the simulation or the learning code,
sweep into a new folder.

The work goes to Dask as a task graph, all submitted at once, whose dependencies order it:

1. ``collect``: one task per training data file the models need (by its copy-0 file name;
   a task records the file and its excited copies, :func:`data.collect`, cached on disk);
2. ``train``: one task per distinct training configuration (everything except the test-only
   fields: strategies beyond the maps they need, seed, trials, test steps and trajectories,
   the mass schedule, the test controller and its noise); it runs
   :func:`experiment.prepare_models`, which trains the maps into the content-keyed
   ``.cache/models`` (so no two workers train the same map at once);
3. ``models``: one task per distinct model configuration (the training configuration plus
   ``control``, whose noise levels enter the Kalman filter's model); it loads the cached
   maps and returns the :class:`strategies.Models`, which Dask keeps in worker memory and
   copies to the workers that run its cells;
4. the cells, either one task per cell (``unit="cell"``) or one per (cell, strategy,
   trajectory, trial) (``unit="trial"``).

The first three stages are skipped for cells already finished. The results table
(``results.csv``; ``results.parquet`` too if pyarrow is installed) has one row per cell x
strategy x trajectory: the cell id, the seed, the grid values, and the mean over the cell's
trials of every numeric metric of the trial records (:func:`experiment.run_test_trial`).
:func:`drake_tactile.sweep_tables.plot_sweep` draws each metric against each grid key from
that table. The grid and its cells: drake_tactile/sweep_cells.py.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import socket
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from drake_tactile.artifacts import atomic_write, git_commit
from drake_tactile.config import ExperimentConfig, dump_config
from drake_tactile.sweep_cells import Cell, cell_path, load_cell, read_cell
from drake_tactile.sweep_tables import plot_sweep, write_results_table

REPO_ROOT = Path(__file__).resolve().parent.parent
UNITS = ("cell", "trial")
"""Granularity of the Dask tasks that run trials (see the module docstring)."""


# ----------------------------------------------------------------------------- shared work


def _needed_maps(config: ExperimentConfig) -> list[str]:
    from drake_tactile.strategies import REGISTRY

    return sorted({m for s in config.strategies for m in REGISTRY[s].needs})


def _hash(*parts: str) -> str:
    return hashlib.sha256("\n---\n".join(parts).encode()).hexdigest()[:16]


def _test_only_reset(config: ExperimentConfig, *, keep_control: bool) -> ExperimentConfig:
    """A copy with the fields that only the test trials read set to their defaults (the seed
    is not one of them: it seeds the training data's noise too)."""
    d = ExperimentConfig()
    # DAgger rounds of the direct map record under the test controller and the schedule.
    dagger = config.learning.direct_dagger_rounds > 0 and "direct" in _needed_maps(config)
    return dataclasses.replace(config, strategies=[], trials=d.trials, test_steps=d.test_steps,
                               test_trajectories=[], schedule=config.schedule if dagger else d.schedule,
                               disturbance=d.disturbance,
                               control=config.control if keep_control or dagger else d.control)


def train_key(config: ExperimentConfig) -> str:
    """Key of the training configuration of a resolved cell config: equal keys train the
    same maps (the on-disk model cache is keyed more finely, by data files and LWPR
    parameters; this key only decides which cells share one training task)."""
    return _hash("train", ",".join(_needed_maps(config)), dump_config(_test_only_reset(config, keep_control=False)))


def model_key(config: ExperimentConfig) -> str:
    """Key of the :class:`strategies.Models` a resolved cell config uses: the training
    configuration plus the test controller's config (the Kalman filter's noise variances
    are part of the models)."""
    return _hash("models", ",".join(_needed_maps(config)), dump_config(_test_only_reset(config, keep_control=True)))


def data_requests(config: ExperimentConfig) -> list[tuple]:
    """The training data ``experiment.prepare_models`` reads for ``config``, as
    ``(task, mass, trajectory, copies, collection_configs)`` per mass and trajectory."""
    from drake_tactile.resolve import collection_configs

    wanted = set(_needed_maps(config))
    cc = collection_configs(config)
    lc = config.learning
    sets = []
    if wanted & {"torque", "sensor"}:
        labelled = [lc.m1, lc.m2]
        for kind in ("torque", "sensor"):
            if kind in wanted:
                sets.append((labelled, lc.excited_copies(kind)))
    if "direct" in wanted:
        sets.append((list(lc.direct_masses), lc.excited_copies("direct"), collection_configs(config, "direct")))
    return [(config.task, float(m), float(tr), copies, kind_cc)
            for masses, copies, *given in sets for kind_cc in [given[0] if given else cc] for m in masses
            for tr in config.training_trajectories]


# Worker-side task functions (top level, so Dask pickles them by reference).


def _collect_task(requests) -> list[str]:
    """Records (or finds cached) the data files of ``requests`` (all with one copy-0 file)."""
    from drake_tactile.data import collect

    paths = []
    for task, mass, trajectory, copies, cc in requests:
        paths += [str(p) for p in collect(task, [mass], [trajectory], cc, copies=copies, progress=False)]
    return paths


def _train_task(config: ExperimentConfig, data_paths) -> dict:
    """Trains (or finds cached) the maps of ``config``; returns the regression record."""
    from drake_tactile.models import prepare_models

    t0 = time.perf_counter()
    _, regression = prepare_models(config, progress=False)
    return {"regression": regression, "seconds": time.perf_counter() - t0, "data_files": len(data_paths)}


def _models_task(config: ExperimentConfig, trained):
    """The :class:`strategies.Models` of ``config`` (maps loaded from the cache ``trained``
    filled) and the regression record."""
    from drake_tactile.models import prepare_models

    return prepare_models(config, progress=False)


def _trials_task(config: ExperimentConfig, models_and_regression, jobs, keep_traces: bool) -> dict:
    """Runs the trials ``jobs`` = [(strategy, trajectory, trial), ...] of one cell in this
    process, in the experiment's units of work (each strategy's trials in batches of
    ``config.batch``, :func:`experiment.combos`) and error boundary
    (:func:`trials.run_unit`: a failed trial is a record with ``status: failed`` and a reason);
    the records in ``jobs``' order."""
    from drake_tactile.experiment import combos
    from drake_tactile.trials import run_unit

    models, regression = models_and_regression
    t0 = time.perf_counter()
    traces, rigs = {}, {}
    by_job = {}
    for unit in combos(jobs, config.batch):
        for job, rec in zip(unit, run_unit(config, models, unit, rigs, traces_out=traces if keep_traces else None)):
            by_job[tuple(job)] = rec
    records = [by_job[tuple(job)] for job in jobs]
    return {"trials": records, "traces": traces, "regression": regression, "compute_s": time.perf_counter() - t0,
            "worker": f"{socket.gethostname()}:{os.getpid()}"}


# ----------------------------------------------------------------------------- files


def write_cell(out_dir: Path, cell: Cell, result: dict, provenance: dict) -> Path:
    """Writes the cell's traces (if any) and then its record, each atomically; the record
    (``cells/<cell_id>.json``) is written last, so its presence means the cell is done."""
    from drake_tactile.trials import summarize

    out_dir = Path(out_dir)
    for name, arrays in result.get("traces", {}).items():
        atomic_write(out_dir / "traces" / cell.cell_id / name, lambda f, a=arrays: np.savez(f, **a))
    record = {
        "cell_id": cell.cell_id,
        "seed": cell.seed,
        "overrides": dict(cell.overrides),
        "grid": cell.grid_values(),
        "model_key": model_key(cell.config),
        "config": dump_config(cell.config),
        "regression": result["regression"],
        "trials": result["trials"],
        "summary": summarize(result["trials"]),
        "compute_s": result["compute_s"],
        "workers": sorted(set(result["workers"])),
        "finished": time.strftime("%Y-%m-%dT%H:%M:%S"),
        **provenance,
    }
    path = cell_path(out_dir, cell.cell_id)
    atomic_write(path, lambda f: f.write(json.dumps(record, indent=1).encode()))
    return path


# ----------------------------------------------------------------------------- running


@dataclass
class SweepReport:
    cells: int
    skipped: int
    """Cells whose result file existed (not run)."""
    ran: int
    """Cells run and written by this invocation."""
    failed: list = field(default_factory=list)
    """(cell_id, overrides, seed, error text) of cells that raised."""
    wall_s: float = 0.0
    table: Path | None = None
    plots: list = field(default_factory=list)

    def as_dict(self) -> dict:
        return {"cells": self.cells, "skipped": self.skipped, "ran": self.ran, "failed": len(self.failed),
                "wall_s": round(self.wall_s, 2), "table": str(self.table) if self.table else None,
                "plots": len(self.plots)}


def _log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def run_sweep(cells: list[Cell], out_dir, client, *, unit: str = "cell", keep_traces: bool = False,
              progress: bool = True, grid: dict | None = None) -> SweepReport:
    """Runs the unfinished ``cells`` on the Dask ``client`` and writes their records, then
    the results table and plots of all ``cells``. ``grid`` (key -> value texts) is saved in
    ``<out>/sweep.json`` for the plots (default: the cells' override keys). ``client`` may
    be None when every cell is finished (:func:`unfinished`)."""
    from dask.distributed import as_completed
    from tqdm import tqdm

    from drake_tactile.data import trial_name
    from drake_tactile.artifacts import versions

    if unit not in UNITS:
        raise ValueError(f"unit must be one of {UNITS}, got {unit!r}")
    t_start = time.perf_counter()
    out_dir = Path(out_dir)
    (out_dir / "cells").mkdir(parents=True, exist_ok=True)
    if grid is None:
        grid = {}
        for c in cells:
            for k, v in c.overrides.items():
                grid.setdefault(k, [])
                if v not in grid[k]:
                    grid[k].append(v)
    grid_values = {}  # key -> the config's value for each grid value text, in grid order
    for k, texts in grid.items():
        firsts = {}
        for c in cells:
            firsts.setdefault(c.overrides.get(k), c)
        grid_values[k] = [firsts[t].grid_values()[k] for t in texts if t in firsts]
    atomic_write(out_dir / "sweep.json", lambda f: f.write(json.dumps(
        {"grid": grid, "grid_values": grid_values, "seeds": sorted({c.seed for c in cells}),
         "cells": [c.cell_id for c in cells]}, indent=1).encode()))
    todo = unfinished(cells, out_dir)
    for c in todo:
        problem = read_cell(out_dir, c.cell_id)[1]
        if problem is not None:
            _log(f"sweep: cell {c.cell_id} ({cell_path(out_dir, c.cell_id)}) is damaged: {problem}; running it again")
    if todo and client is None:
        raise ValueError(f"{len(todo)} unfinished cells and no Dask client")
    report = SweepReport(cells=len(cells), skipped=len(cells) - len(todo), ran=0)
    if progress:
        _log(f"sweep: {len(cells)} cells, {report.skipped} finished (skipped), {len(todo)} to run, unit {unit!r}")
    provenance = {"versions": versions(), "git_commit": git_commit()}

    # Stages 1-3: data, training, models, one task per distinct configuration.
    collect_futs, train_futs, model_futs = {}, {}, {}
    for c in todo:
        mk = model_key(c.config)
        if mk in model_futs:
            continue
        tk = train_key(c.config)
        if tk not in train_futs:
            deps = []
            by_file: dict[str, list] = {}
            for req in data_requests(c.config):
                task, mass, trajectory, copies, cc = req
                by_file.setdefault(trial_name(task, mass, trajectory, cc, 0), []).append(req)
            for name, reqs in by_file.items():
                if name not in collect_futs:
                    collect_futs[name] = client.submit(_collect_task, reqs, key=f"collect-{name}")
                deps.append(collect_futs[name])
            train_futs[tk] = client.submit(_train_task, c.config, deps, key=f"train-{tk}")
        model_futs[mk] = client.submit(_models_task, c.config, train_futs[tk], key=f"models-{mk}")

    # Stage 4: the trials.
    unit_futs = {}  # future -> cell id
    pending = {}  # cell id -> number of unfinished unit tasks
    for c in todo:
        jobs = cell_jobs(c.config)
        mf = model_futs[model_key(c.config)]
        if unit == "cell":
            groups = [jobs]
        else:
            groups = [[j] for j in jobs]
        for g in groups:
            tag = "" if unit == "cell" else "-" + "-".join(f"{x:g}" if isinstance(x, float) else str(x) for x in g[0])
            f = client.submit(_trials_task, c.config, mf, g, keep_traces, key=f"cell-{c.cell_id}{tag}")
            unit_futs[f] = c.cell_id
        pending[c.cell_id] = len(groups)

    by_id = {c.cell_id: c for c in todo}
    parts: dict[str, list] = {cid: [] for cid in by_id}
    errors: dict[str, str] = {}
    if unit_futs:
        bar = tqdm(total=len(unit_futs), desc=f"{unit}s", unit=unit, disable=not progress, file=sys.stderr,
                   smoothing=0.1)
        try:
            for fut in as_completed(list(unit_futs)):
                cid = unit_futs.pop(fut)
                bar.update(1)
                if fut.status != "finished":
                    exc = fut.exception()
                    errors.setdefault(cid, f"{type(exc).__name__}: {exc}")
                    if progress:
                        bar.write(f"  cell {cid} {by_id[cid].overrides} seed {by_id[cid].seed} failed: {errors[cid]}")
                else:
                    parts[cid].append(fut.result())
                fut.release()
                pending[cid] -= 1
                if pending[cid] == 0 and cid not in errors:
                    write_cell(out_dir, by_id[cid], _merge(by_id[cid], parts.pop(cid)), provenance)
                    report.ran += 1
        finally:
            bar.close()
    report.failed = [(cid, by_id[cid].overrides, by_id[cid].seed, err) for cid, err in errors.items()]
    report.table = write_results_table(out_dir, cells)
    report.plots = plot_sweep(out_dir)
    report.wall_s = time.perf_counter() - t_start
    return report


def unfinished(cells: list[Cell], out_dir) -> list[Cell]:
    """The cells of ``cells`` with no complete record in ``out_dir``."""
    return [c for c in cells if load_cell(out_dir, c.cell_id) is None]


def cell_jobs(config: ExperimentConfig) -> list[tuple[str, float, int]]:
    """(strategy, trajectory, trial) of every trial of a cell, on the trajectories of its
    ``split`` (the test or the validation ones), as run_experiment runs them."""
    from drake_tactile.resolve import trial_trajectories

    return [(s, tr, k) for s in config.strategies for tr in trial_trajectories(config) for k in range(config.trials)]


def _merge(cell: Cell, parts: list[dict]) -> dict:
    """Joins the unit results of a cell into one, its trials in (strategy, trajectory,
    trial) order of the config."""
    order = {(s, float(tr), k): i for i, (s, tr, k) in enumerate(cell_jobs(cell.config))}
    trials = sorted((r for p in parts for r in p["trials"]), key=lambda r: order[(r["strategy"], r["trajectory"], r["trial"])])
    traces = {k: v for p in parts for k, v in p["traces"].items()}
    return {"trials": trials, "traces": traces, "regression": parts[0]["regression"],
            "compute_s": sum(p["compute_s"] for p in parts), "workers": [p["worker"] for p in parts]}
