#!/usr/bin/env python3
"""Run a whole experiment: data (cached) -> LWPR maps (cached) -> every strategy's test
trials -> metrics.json, figures and diagram exports.

    python experiments/run_diagram.py --task ball
    python experiments/run_diagram.py --task dumbbell --strategies dynamics,direct --trials 1
    python experiments/run_diagram.py --task ball --quick          # a short smoke run
    python experiments/run_diagram.py --task ball --set sensing.model=realistic
    python experiments/run_diagram.py --task ball --set sensing.tactile_noise_std=2e-6
    python experiments/run_diagram.py --task dumbbell --replay tactile,pid_low_gain   # + 3-D replays
    python experiments/run_diagram.py --task ball --split validation   # tune here, not on test
    python experiments/run_diagram.py --task ball --scheduler tcp://HOST:8786   # on a Dask cluster

Options map onto drake_tactile.config.ExperimentConfig; --config takes a YAML file of it
(an unknown key is an error naming it); --set key=value overrides one field (dotted path,
value parsed as YAML); --check only resolves the config. The data collection, training and
trials run on one process pool: a LocalCluster of data.workers processes (--set
data.workers=N; 1 runs everything in this process), or with --scheduler an existing Dask
cluster whose workers import drake_tactile and share this machine's files. Exit code: 0 all trials ok, 1 some
trials failed (recorded in metrics.json with a reason), 2 bad input or environment (one
line), 130 interrupted, 70 a bug (one line and the path of a log with the traceback).
"""

from drake_tactile.allocator import preload_fast_allocator

if __name__ == "__main__":
    preload_fast_allocator()  # re-executes on a faster malloc if one is installed, before the heavy imports

import argparse
import sys
import time
from pathlib import Path

from drake_tactile.results_folder import check_results_target
from drake_tactile.cli import EXIT_BUG, add_config_arguments, checking, experiment_config, run
from drake_tactile.config import dump_config
from drake_tactile.experiment import run_experiment
from drake_tactile.pool import check_scheduler
from drake_tactile.resolve import defaults_applied, resolve
from drake_tactile.trials import summary_table

REPO = Path(__file__).resolve().parent.parent


def main(argv=None) -> int:
    return run(_main, argv, tool="run_diagram")


def _main(argv) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_config_arguments(p, quick=True, run_flags=True)
    p.add_argument("--out", help="output folder (default results/<task>/, results/<task>_validation/ for "
                                 "--split validation); replaced only if it is empty or an earlier run's")
    p.add_argument("--export-diagrams", action="store_true", help="also refresh the repo's diagrams/ folder")
    p.add_argument("--replay", metavar="STRATEGY[,STRATEGY]",
                   help="after the run, write 3-D replays (HTML) of these strategies' first trial on each test "
                        "trajectory to <out>/replays/")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="run on the Dask cluster of this scheduler (tcp://HOST:PORT) instead of a LocalCluster of "
                        "data.workers processes")
    p.add_argument("--check", action="store_true",
                   help="only resolve and check the config: print it (YAML) and the defaults it runs with, exit 0 "
                        "(or 2 naming what is wrong); nothing is simulated or written")
    args = p.parse_args(argv)

    with checking():
        given = experiment_config(args)
        config = resolve(given)
        default_out = config.task if config.split == "test" else f"{config.task}_{config.split}"
        out = Path(args.out) if args.out else REPO / "results" / default_out
        if not args.check:
            check_results_target(out)
            if args.scheduler:
                check_scheduler(args.scheduler)
        replay = [s.strip() for s in args.replay.split(",") if s.strip()] if args.replay else []
        unknown = [s for s in replay if s not in config.strategies]
        if unknown:
            raise ValueError(f"--replay {', '.join(unknown)}: not among the strategies run "
                             f"({', '.join(config.strategies)})")
    if args.check:
        print(dump_config(config), end="")
        print("\n".join(f"# {note}" for note in defaults_applied(given, config)))
        return 0
    t0 = time.perf_counter()
    metrics = run_experiment(given, out, export_diagrams=REPO / "diagrams" if args.export_diagrams else None,
                             replay=replay, scheduler=args.scheduler)
    print(summary_table(metrics))
    print(f"results in {out} ({time.perf_counter() - t0:.1f} s)")
    if metrics.get("reporting_failed"):
        print(f"internal error (a bug): {', '.join(metrics['reporting_failed'])} failed; the trials' metrics and "
              f"traces are in {out}", file=sys.stderr)
        return EXIT_BUG
    failed = [r for r in metrics["trials"] if r.get("status") == "failed"]
    if failed:
        print(f"{len(failed)} of {len(metrics['trials'])} trials failed (see metrics.json 'reason')", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
