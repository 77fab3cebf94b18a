"""Runs a whole experiment: data -> learned maps -> test trials of every strategy -> results.

``run_experiment(config, out_dir)`` is the library API behind ``experiments/run_diagram.py``:
the config resolved (drake_tactile/resolve.py), the maps prepared (models.py), the test
trials (trials.py) run on the run's process pool (pool.py), one (strategy, trajectory)
group at a time, and everything written into a results folder that is complete
or absent (results_folder.ResultsFolder): metrics.json, config.yaml, every trial's traces, the
figures drawn from them, diagrams, claims and an index page.
"""

import sys
import time
from pathlib import Path

from drake_tactile.artifacts import versions
from drake_tactile.results_folder import ResultsFolder
from drake_tactile.claims_report import write_claims
from drake_tactile.config import ExperimentConfig, config_hash, dump_config
from drake_tactile.errors import one_line
from drake_tactile.models import prepare_models
from drake_tactile.page import write_index
from drake_tactile.pool import Pool
from drake_tactile.progress import Progress
from drake_tactile.resolve import defaults_applied, resolve, trial_trajectories
from drake_tactile.strategies import REGISTRY
from drake_tactile.tasks import task_spec
from drake_tactile.trials import run_unit, summarize

__all__ = ["run_experiment", "combos", "run_combo"]


def _log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def run_combo(jobs, config: ExperimentConfig, models, out_dir: str) -> list[dict]:
    """The trials ``jobs`` of one unit of work (:func:`combos`), in whichever process runs it:
    in batches stepped together in one batched rig (``config.batch`` > 1), else one rig per
    trajectory built for its trials; dropped after."""
    results = run_unit(config, models, jobs, {}, Path(out_dir))
    for rec in results:
        if rec["status"] != "ok":
            print(f"  {rec['strategy']} traj {rec['trajectory']:g} trial {rec['trial']}: FAILED: {rec['reason']}",
                  file=sys.stderr, flush=True)
    return results


def _postfix(results: list[dict]) -> str:
    r = results[-1]
    if r["status"] != "ok":
        return f"{r['strategy']} {r['trajectory']:g}: failed"
    return f"{r['strategy']} {r['trajectory']:g}: {r['ee_tracking_rmse_m'] * 1e3:.3f} mm"


def combos(jobs, batch: int = 1) -> list[list]:
    """``jobs`` (strategy, trajectory, trial) in the pool's units of work, in decreasing order
    of their strategy's ``cost_hint`` times their trial count (longest first: on a pool that
    hands out one unit at a time, the last to finish is a short one). With ``batch`` 1, one
    unit per (strategy, trajectory), its trials in order (one rig serves them). With ``batch``
    K > 1, one unit per strategy, its trials ordered trial-major ((trial 0 of every
    trajectory), (trial 1 ...), ...), which :func:`~drake_tactile.trials.run_unit` cuts into
    near-equal batches of at most K: the batches then repeat one tuple of trajectories, so
    one batched rig serves them all."""
    groups: dict = {}
    for job in jobs:
        groups.setdefault(job[:2] if batch <= 1 else job[:1], []).append(job)
    units = list(groups.values()) if batch <= 1 else [sorted(g, key=lambda j: (j[2], j[1])) for g in groups.values()]
    return sorted(units, key=lambda g: -REGISTRY[g[0][0]].cost_hint * len(g))


def batches(unit, batch: int) -> list[list]:
    """``unit`` (a list) cut into ceil(n / batch) consecutive batches of near-equal size, each
    at most ``batch``."""
    n_batches = -(-len(unit) // max(int(batch), 1))
    bounds = [round(i * len(unit) / n_batches) for i in range(n_batches + 1)]
    return [unit[a:b] for a, b in zip(bounds, bounds[1:])]


def run_experiment(config: ExperimentConfig, out_dir: Path, *, export_diagrams: Path | None = None,
                   replay=(), scheduler: str | None = None) -> dict:
    """The whole experiment; writes results to ``out_dir`` and returns the metrics.

    The run is written into a temporary sibling folder and moved into place at the end
    (:class:`~drake_tactile.results_folder.ResultsFolder`, ``manifest.json`` last): an interrupted
    or failed run leaves ``out_dir`` as it was, so its config.yaml always describes the
    metrics.json beside it. ``replay``: strategies whose first trial on each test
    trajectory gets a 3-D replay in ``replays/`` (drake_tactile/replay.py).

    One process pool (drake_tactile/pool.py) serves the data collection, the training and
    the trials: a LocalCluster of ``config.data.workers`` processes, or the Dask cluster at
    ``scheduler``."""
    t_start = time.perf_counter()
    given, config = config, resolve(config)
    with ResultsFolder(out_dir, config_hash=config_hash(config)) as results_folder:
        out = results_folder.path
        (out / "traces").mkdir(parents=True, exist_ok=True)
        notes = defaults_applied(given, config)
        results_folder.write_text("config.yaml", "".join(f"# {n}\n" for n in notes) + dump_config(config))
        _log(f"{config.task}: running with")
        for n in notes:
            _log(f"  {n}")
        with Pool(config.data.workers, scheduler) as pool:
            if pool.parallel:
                _log(f"pool: {pool.describe()}")
            _log(f"[1/4] data + models for {config.task}: strategies {', '.join(config.strategies)}")
            t0 = time.perf_counter()
            models, regression = prepare_models(config, pool=pool)
            t_models = time.perf_counter() - t0
            _log(f"[2/4] diagrams -> {Path(out_dir) / 'diagrams'}")
            from drake_tactile.diagrams import export_strategy_diagrams

            export_strategy_diagrams(config, models, out / "diagrams")
            if export_diagrams is not None:
                export_strategy_diagrams(config, models, Path(export_diagrams))
            jobs = [(s, tr, k) for s in config.strategies for tr in trial_trajectories(config)
                    for k in range(config.trials)]
            units = combos(jobs, config.batch)
            workers = min(pool.size, len(units))
            n_batches = sum(len(batches(u, config.batch)) for u in units)
            _log(f"[3/4] {len(jobs)} test trials on {workers} worker(s)"
                 + (f", in {n_batches} batches of up to {config.batch} trials" if config.batch > 1 else ""))
            t0 = time.perf_counter()
            bar, results = Progress(len(jobs), "trials", "trial"), []
            # One strategy's batches (or, unbatched, one (strategy, trajectory)) at a time to
            # whichever worker is free: each builds only the rigs of the units it runs.
            for part in pool.map_unordered(run_combo, units, config, models, str(out.resolve())):
                results += part
                bar.update(len(part), _postfix(part))
            bar.close(f"trials: {len(jobs)} in {bar.elapsed:.1f} s on {workers} worker(s)")
            t_test = time.perf_counter() - t0
        order = {(s, tr, k): i for i, (s, tr, k) in enumerate(jobs)}
        results.sort(key=lambda r: order[(r["strategy"], r["trajectory"], r["trial"])])
        metrics = {
            "task": config.task,
            "task_info": task_spec(config.task).info(),
            "split": config.split,
            "trajectories": trial_trajectories(config),
            "config_hash": config_hash(config),
            "versions": versions(),
            "regression": regression,
            "trials": results,
            "summary": summarize(results),
            "timing_s": {"data_and_models": t_models, "test": t_test, "total": None},
        }
        _log("[4/4] figures")
        results_folder.write_json("metrics.json", metrics)
        from drake_tactile.figures import plot_results

        # The trials' metrics and traces are written: a reporting step that fails is named,
        # its traceback logged, and the run is kept (metrics["reporting_failed"]).
        failed = metrics["reporting_failed"] = []
        _report("figures", lambda: plot_results(out), failed)
        metrics["timing_s"]["total"] = time.perf_counter() - t_start
        results_folder.write_json("metrics.json", metrics)
        if replay:
            from drake_tactile.replay import write_replays

            def replays():
                written = write_replays(out, list(replay))
                _log(f"{len(written)} replay(s) in {Path(out_dir) / 'replays'}")
            _report("replays", replays, failed)
        _report("claims", lambda: write_claims(out), failed)  # claims.json, claims.md: the paper's claims
        _report("results page", lambda: write_index(out), failed)  # index.html: tables, figures, diagrams, replays
        if failed:
            results_folder.write_json("metrics.json", metrics)
    return metrics


def _report(step: str, fn, failed: list) -> None:
    """Runs a reporting step; an exception is one line naming the step (and the log file of
    its traceback), and the step's name is appended to ``failed``. Ctrl-C still stops."""
    try:
        fn()
    except Exception as err:  # noqa: BLE001 - a reporting step must not discard finished trials
        from drake_tactile.cli import write_traceback_log

        log = write_traceback_log("run_diagram")
        _log(f"{step}: failed ({type(err).__name__}: {one_line(err)}); the trials' metrics and traces are kept"
             + (f"; traceback in {log}" if log else ""))
        failed.append(step)
