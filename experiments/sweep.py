#!/usr/bin/env python3
"""Sweep the experiment over a grid of config values x seeds on Dask distributed.

    python experiments/sweep.py --task ball --grid sensing.tactile_noise_std=0,1e-6,2e-6 \\
        --grid sensing.torque_noise_std=0,1e-4 --seeds 3 --strategies dynamics,tactile --out results/sweeps/noise

A cell is one combination of the --grid values (dotted ExperimentConfig keys as for --set,
values parsed as YAML; a value may be a YAML list: --grid test_trajectories=[0.9],[1.0]) and
one seed (config.seed = base seed + 0 ... N-1). Each cell runs its strategies x test
trajectories x --trials trials and is saved as OUT/cells/<cell_id>.json (cell_id: the hash
of its resolved config) the moment it finishes; run the same command again to resume: the
finished cells are skipped. OUT/results.csv has one row per cell x strategy x trajectory
(grid values, seed, mean of each metric over the cell's trials) and OUT/plots/ each metric
against each grid key per strategy (mean +- s.d. over seeds), drawn from results.csv.

Data and LWPR maps come from the shared on-disk cache (.cache/); those missing are recorded
and trained first, once per distinct configuration, as Dask tasks the cells wait on.

Cluster: by default a LocalCluster on this machine (--workers processes, default one per
core, one thread each). To use an existing cluster, start it with the same Python
environment and PYTHONPATH on every machine (the workers import drake_tactile):

    dask scheduler --port 8786                      # prints the scheduler's address
    dask worker tcp://HOST:8786 --nworkers 2 --nthreads 1   # on each machine
    # (prefix LD_PRELOAD=$(python -m drake_tactile.allocator) for the faster malloc)

and pass --scheduler tcp://HOST:8786. The client (this script) writes OUT; workers write
only the data/model cache of their machine.
"""

from drake_tactile.allocator import preload_fast_allocator

if __name__ == "__main__":
    preload_fast_allocator()  # re-executes on a faster malloc if one is installed, before the heavy imports

import argparse
import json
import os
import sys
import time

from drake_tactile.cli import InputError, add_config_arguments, checking, experiment_config, run
from drake_tactile.config import ExperimentConfig
from drake_tactile.pool import Pool, check_scheduler
from drake_tactile.resolve import max_workers
from drake_tactile.results_folder import check_output_folder
from drake_tactile.sweep import UNITS, run_sweep, unfinished
from drake_tactile.sweep_cells import make_cells, parse_grid


def main(argv=None) -> int:
    return run(_main, argv, tool="sweep")


def _main(argv) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_config_arguments(p, task_required=True, run_flags=True)
    p.add_argument("--grid", action="append", default=[], metavar="KEY=V1,V2,...",
                   help="a grid axis (repeat for more axes)")
    p.add_argument("--seeds", type=int, default=1, help="seeds per grid combination (default 1), from --seed on")
    p.add_argument("--out", required=True, help="output folder (resumes what it holds)")
    p.add_argument("--scheduler", metavar="ADDRESS", help="address of an existing Dask scheduler")
    p.add_argument("--workers", type=int, default=None,
                   help="LocalCluster worker processes (default: the number of cores)")
    p.add_argument("--unit", choices=UNITS, default="cell",
                   help="Dask task granularity: one task per cell (default) or per trial")
    p.add_argument("--traces", action="store_true", help="also save every trial's traces (OUT/traces/<cell_id>/)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar or messages")
    args = p.parse_args(argv)

    with checking():
        # Without --config a sweep runs one trial a cell and seed (the seeds are the replicates).
        config = experiment_config(args, base=ExperimentConfig(trials=1))
        if args.scheduler and args.workers is not None:
            raise InputError("--workers applies to the LocalCluster only, not to --scheduler")
        if args.workers is not None and not 1 <= args.workers <= max_workers():
            raise InputError(f"--workers must be in [1, {max_workers()}] (4 a core on this machine of "
                             f"{os.cpu_count()} cores), got {args.workers}")
        check_output_folder(args.out, "--out")
        if args.seeds < 1:
            raise InputError(f"--seeds must be >= 1, got {args.seeds}")
        grid = parse_grid(args.grid)
        cells = make_cells(config, grid, args.seeds)
        if args.scheduler and unfinished(cells, args.out):
            check_scheduler(args.scheduler)

    n_done_before = len(cells) - len(unfinished(cells, args.out))
    t0 = time.perf_counter()
    todo = bool(unfinished(cells, args.out))  # all done: no pool, only the table and plots are rewritten
    n = args.workers if args.workers is not None else os.cpu_count() or 1
    try:
        with Pool(n, args.scheduler, always_dask=todo) if todo else Pool(1) as pool:
            client = pool.client
            if client is not None and not args.no_progress:
                print(f"dask: {client.scheduler.address}, {len(client.scheduler_info()['workers'])} worker(s)",
                      file=sys.stderr, flush=True)
            report = run_sweep(cells, args.out, client, unit=args.unit, keep_traces=args.traces,
                               progress=not args.no_progress, grid=grid)
    except KeyboardInterrupt:
        done = len(cells) - len(unfinished(cells, args.out))
        print(f"interrupted: {done - n_done_before} cells finished in this run, {done} of {len(cells)} in all; "
              "run the same command to resume", file=sys.stderr)
        return 130
    for cid, overrides, seed, err in report.failed:
        print(f"failed: cell {cid} {overrides} seed {seed}: {err}", file=sys.stderr)
    summary = report.as_dict()
    summary["total_wall_s"] = round(time.perf_counter() - t0, 2)
    print(f"{report.cells} cells: {report.skipped} skipped (finished before), {report.ran} run, "
          f"{len(report.failed)} failed; table {report.table}, {len(report.plots)} plots "
          f"({summary['total_wall_s']:.1f} s)")
    print(json.dumps(summary))
    return 1 if report.failed else 0


if __name__ == "__main__":
    sys.exit(main())
