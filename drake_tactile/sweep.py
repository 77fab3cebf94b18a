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
:func:`plot_sweep` draws each metric against each grid key from that table.
"""

from __future__ import annotations

import copy
import csv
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
from drake_tactile.config import ExperimentConfig, apply_override, config_hash, dump_config
from drake_tactile.metrics import mean_sd

REPO_ROOT = Path(__file__).resolve().parent.parent
UNITS = ("cell", "trial")
"""Granularity of the Dask tasks that run trials (see the module docstring)."""
ID_COLUMNS = ("strategy", "trajectory", "trial")
"""Fields of a trial record that identify it (not metrics)."""
NOT_PLOTTED = ("trials", "steps", "wall_s", "us_per_step")
"""Numeric table columns that are bookkeeping, not results: no plot is drawn of them."""
FORBIDDEN_GRID_KEYS = ("seed", "data.workers")
"""``seed`` is the sweep's own axis (``seeds``); ``data.workers`` is fixed to 1 in a cell."""


# ----------------------------------------------------------------------------- grid and cells


def split_values(text: str) -> list[str]:
    """Splits ``"v1,v2,..."`` at the commas outside brackets, braces and quotes, so that a
    value may itself be a YAML list (``"[0.9],[0.9,1.0]"`` is two values). Each value is
    returned stripped; an empty value is a ``ValueError``."""
    values, depth, quote, start = [], 0, None, 0
    for i, ch in enumerate(text):
        if quote:
            if ch == quote:
                quote = None
        elif ch in "'\"":
            quote = ch
        elif ch in "[{":
            depth += 1
        elif ch in "]}":
            depth -= 1
            if depth < 0:
                raise ValueError(f"unbalanced brackets in {text!r}")
        elif ch == "," and depth == 0:
            values.append(text[start:i])
            start = i + 1
    if depth != 0 or quote:
        raise ValueError(f"unbalanced brackets or quotes in {text!r}")
    values.append(text[start:])
    values = [v.strip() for v in values]
    if any(not v for v in values):
        raise ValueError(f"empty value in {text!r}")
    return values


def parse_grid(specs) -> dict[str, list[str]]:
    """``["key=v1,v2", ...]`` -> ``{key: ["v1", "v2"], ...}`` in the order given (the values
    as YAML text, as ``--set`` takes them). A key given twice, a key without values, or a key
    the sweep sets itself (:data:`FORBIDDEN_GRID_KEYS`) is a ``ValueError``. Whether a key
    exists and a value has its field's type is checked by :func:`make_cells`."""
    grid: dict[str, list[str]] = {}
    for spec in specs:
        if "=" not in spec:
            raise ValueError(f"grid: expected key=v1,v2,..., got {spec!r}")
        key, text = spec.split("=", 1)
        key = key.strip()
        if not key:
            raise ValueError(f"grid: no key in {spec!r}")
        if key in grid:
            raise ValueError(f"grid: key {key!r} given twice")
        if key in FORBIDDEN_GRID_KEYS:
            raise ValueError(f"grid: {key!r} cannot be a grid key (seeds are the sweep's --seeds; "
                             "data.workers is 1 inside a Dask worker)")
        grid[key] = split_values(text)
    return grid


@dataclass
class Cell:
    """One grid combination x one seed, with its resolved config."""

    overrides: dict[str, str]
    """Grid key -> the value's YAML text, in grid order."""
    seed: int
    config: ExperimentConfig
    """Resolved (``experiment.resolve``), ``seed`` set, ``data.workers`` = 1."""
    cell_id: str
    """``config_hash(config)``: the name of the cell's result file."""

    def grid_values(self) -> dict:
        """The grid keys' values as they stand in the config (JSON-ready)."""
        return {k: _jsonable(get_field(self.config, k)) for k in self.overrides}


def get_field(config, key: str):
    """The value of dotted field ``key`` of a (nested) dataclass config."""
    obj = config
    for name in key.split("."):
        obj = getattr(obj, name)
    return obj


def _jsonable(v):
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    if isinstance(v, np.generic):
        return v.item()
    return v


def cell_config(base: ExperimentConfig, overrides: dict[str, str], seed: int) -> ExperimentConfig:
    """``base`` with ``overrides`` applied (:func:`config.apply_override`) and ``seed``, resolved,
    ``data.workers`` = 1. A bad key or value is a ``ValueError`` naming it."""
    from drake_tactile.resolve import resolve

    c = copy.deepcopy(base)
    for key, text in overrides.items():
        apply_override(c, f"{key}={text}")
    c.seed = int(seed)
    c = resolve(c)
    c.data = dataclasses.replace(c.data, workers=1)
    return c


def make_cells(base: ExperimentConfig, grid: dict[str, list[str]], seeds) -> list[Cell]:
    """Every combination of ``grid`` (the first key varies slowest) x every seed in
    ``seeds`` (an int n means seeds ``base.seed + 0 ... n - 1``). Two combinations that
    resolve to the same config (e.g. ``0`` and ``0.0``) are a ``ValueError``."""
    import itertools

    if isinstance(seeds, int):
        if seeds < 1:
            raise ValueError(f"seeds must be >= 1, got {seeds}")
        seeds = [base.seed + i for i in range(seeds)]
    seeds = list(seeds)
    if not seeds:
        raise ValueError("no seeds")
    keys = list(grid)
    cells, seen = [], {}
    for combo in itertools.product(*(grid[k] for k in keys)):
        overrides = dict(zip(keys, combo))
        for seed in seeds:
            c = cell_config(base, overrides, seed)
            cid = config_hash(c)
            if cid in seen:
                raise ValueError(f"grid values {seen[cid]} and {overrides} (seed {seed}) give the same config")
            seen[cid] = overrides
            cells.append(Cell(overrides, int(seed), c, cid))
    return cells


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
        sets.append((list(lc.direct_masses), lc.excited_copies("direct")))
    return [(config.task, float(m), float(tr), copies, cc)
            for masses, copies in sets for m in masses for tr in config.training_trajectories]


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
    process, each in the experiment's error boundary (:func:`experiment.run_guarded_trial`:
    a failed trial is a record with ``status: failed`` and a reason)."""
    from drake_tactile.trials import run_guarded_trial

    models, regression = models_and_regression
    t0 = time.perf_counter()
    records, traces, rigs = [], {}, {}
    for strategy, trajectory, trial in jobs:
        records.append(run_guarded_trial(config, models, strategy, trajectory, trial, rigs,
                                         traces_out=traces if keep_traces else None))
    return {"trials": records, "traces": traces, "regression": regression, "compute_s": time.perf_counter() - t0,
            "worker": f"{socket.gethostname()}:{os.getpid()}"}




# ----------------------------------------------------------------------------- files


def check_scheduler(address: str, timeout_s: float = 5.0) -> None:
    """An :class:`~drake_tactile.cli.InputError` naming ``address`` unless something accepts a
    TCP connection there within ``timeout_s`` (checked before any work; Dask's own client
    waits ~40 s and then fails with a traceback)."""
    from urllib.parse import urlsplit

    from drake_tactile.errors import InputError

    parts = urlsplit(address if "://" in address else f"tcp://{address}")
    if parts.scheme not in ("tcp", "tls"):
        raise InputError(f"--scheduler {address}: expected tcp://HOST:PORT (or tls://), got scheme {parts.scheme!r}")
    try:
        host, port = parts.hostname, parts.port
    except ValueError as err:
        raise InputError(f"--scheduler {address}: {err}") from None
    if not host or port is None:
        raise InputError(f"--scheduler {address}: expected tcp://HOST:PORT")
    try:
        socket.create_connection((host, port), timeout=timeout_s).close()
    except OSError as err:
        raise InputError(f"--scheduler {address}: nothing answers at {host}:{port} "
                         f"({err.strerror or type(err).__name__}); start one with `dask scheduler`") from None


def cell_path(out_dir: Path, cell_id: str) -> Path:
    return Path(out_dir) / "cells" / f"{cell_id}.json"


def read_cell(out_dir: Path, cell_id: str) -> tuple[dict | None, str | None]:
    """(the saved record of a cell, None), (None, None) if there is none, or (None, why) if
    its file is there but is not a complete record of it (damaged)."""
    path = cell_path(out_dir, cell_id)
    if not path.exists():
        return None, None
    try:
        rec = json.loads(path.read_text())
    except (OSError, ValueError) as err:
        return None, f"unreadable ({type(err).__name__}: {' '.join(str(err).split())})"
    if not isinstance(rec, dict) or rec.get("cell_id") != cell_id or "trials" not in rec:
        return None, "not a complete record of this cell (cell_id or trials missing)"
    return rec, None


def load_cell(out_dir: Path, cell_id: str) -> dict | None:
    """The saved record of a cell, or None if it is missing or not a complete record of it."""
    return read_cell(out_dir, cell_id)[0]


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


# ----------------------------------------------------------------------------- table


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


def _csv_text(v) -> str:
    """The text the CSV holds for value ``v`` (as ``csv.DictWriter`` writes it)."""
    v = _csv_value(v)
    return "" if v is None else str(v)


def _parse_field(text: str):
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
            row[k] = v if k in ("cell_id", "strategy") else _parse_field(v)
    return rows


# ----------------------------------------------------------------------------- plots


def _mean_sd(rows: list[dict], metric: str) -> tuple[float, float | None]:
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
        xs_table = [_parse_field(_csv_text(v)) for v in values]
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
                                m, sd = _mean_sd(match, metric)
                                pts.append((x if numeric else i, m, sd or 0.0))
                                ys_all += [r[metric] for r in match]
                        if not pts:
                            continue
                        px, pm, psd = map(np.array, zip(*pts))
                        label = s + ("" if not others else " (" + ", ".join(
                            f"{k.split('.')[-1]}={_short(v)}" for k, v in zip(others, combo)) + ")")
                        ax.errorbar(px, pm, yerr=psd, color=colors[s], marker="o", ms=3, lw=1, capsize=2,
                                    ls=["-", "--", ":", "-."][j % 4], alpha=1.0 if j < 4 else 0.6, label=label)
                ax.set_title(f"trajectory {tr:g}", fontsize=9)
                ax.set_xlabel(key)
                if not numeric:
                    ax.set_xticks(range(len(xs_table)), [_short(x) for x in xs_table], fontsize=7)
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
            fig.tight_layout()
            path = plot_dir / f"{metric}_vs_{key}.png"
            fig.savefig(path, dpi=110)
            plt.close(fig)
            written.append(path)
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
            xs = [_parse_field(_csv_text(v)) for v in values]
            numeric = all(isinstance(x, float) for x in xs)
            means = []
            for name, spec in REGISTRY.items():
                pts = []
                for k, x in enumerate(xs):
                    match = [r for r in rows if r["strategy"] == name and r[key] == x and r.get(metric) is not None]
                    if match:
                        m, sd = _mean_sd(match, metric)
                        pts.append((x if numeric else k, scale * m, scale * (sd or 0.0)))
                if pts:
                    px, pm, psd = map(np.array, zip(*pts))
                    means += list(pm)
                    ax.errorbar(px, pm, yerr=psd, color=spec.color, ls=spec.linestyle, marker="o", ms=3, lw=1,
                                capsize=2, label=spec.label)
            if not numeric:
                ax.set_xticks(range(len(xs)), [_short(x) for x in xs], fontsize=6, rotation=20)
            ax.set_xlabel(key, fontsize=8)
            ax.set_ylabel(ylabel, fontsize=8)
            if means and min(means) > 0 and max(means) > 10 * min(means):
                ax.set_yscale("log")   # error bars reaching below zero are clipped there
            if numeric and min(xs) > 0 and max(xs) >= 8 * min(xs):
                ax.set_xscale("log")
                ax.set_xticks(xs, [_short(x) for x in xs])
                ax.minorticks_off()
            ax.grid(alpha=0.3, which="both")
            ax.set_title(f"{folder.name}: trajectory {trajectories[0]:g}", fontsize=8)
    for row in axes:
        if row[0].get_legend_handles_labels()[0]:
            row[0].legend(fontsize=6, frameon=False)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _short(v) -> str:
    return f"{v:g}" if isinstance(v, float) else str(v)
