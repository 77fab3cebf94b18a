#!/usr/bin/env python3
"""DAgger-style aggregation for the direct map, round by round (drake_tactile/dagger.py).

    python experiments/dagger.py --task dumbbell --rounds 3 --out results/dagger_dumbbell
    python experiments/dagger.py --task dumbbell --rounds 3 --set data.workers=1

For each round 0 .. R (0: the paper's map on PID data), the direct map is trained (or
loaded: recordings and maps are cached in .cache/) and run in closed loop on the
validation trajectories and on the test trajectories (--trials, default the config's),
beside the reference strategy (dynamics) on the same trajectories. Writes to --out
(default results/dagger_<task>/): dagger.json (per round: samples, receptive fields,
held-out nMSE, last-2000-step hand RMSE per trajectory, mean and s.d. over trials; the
reference; the number of rounds recommended, chosen on the validation trajectories only),
dagger.csv and dagger_curve.png (drawn from the saved JSON). dagger.json is written after
every round, and a rerun reuses the rounds (and the reference) whose config it already
holds. Progress goes to stderr. Exit code 0, 1 if some trials failed, 2 on bad input.
"""

from drake_tactile.allocator import preload_fast_allocator

if __name__ == "__main__":
    preload_fast_allocator()  # re-executes on a faster malloc if one is installed, before the heavy imports

import argparse
import sys
import time
from pathlib import Path

from drake_tactile.results_folder import check_output_folder
from drake_tactile.cli import add_config_arguments, checking, experiment_config, run
from drake_tactile.dagger_study import run_study
from drake_tactile.resolve import resolve

REPO = Path(__file__).resolve().parent.parent


def main(argv=None) -> int:
    return run(_main, argv, tool="dagger")


def _main(argv) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--rounds", type=int, default=3, help="DAgger rounds after the paper's map (default 3)")
    p.add_argument("--trials", type=int, help="trials per trajectory (default: the config's)")
    p.add_argument("--out", help="output folder (default results/dagger_<task>/)")
    add_config_arguments(p, task_default="dumbbell")
    args = p.parse_args(argv)
    with checking():
        config = experiment_config(args)
        out = Path(args.out) if args.out else REPO / "results" / f"dagger_{config.task}"
        if args.rounds < 0:
            raise ValueError(f"--rounds must be >= 0, got {args.rounds}")
        config.strategies = ["direct"]
        config = resolve(config)
        check_output_folder(out, "--out")
    t0 = time.perf_counter()
    doc = run_study(config, args.rounds, out)
    ref = doc["reference"]
    header = ["round", "samples", "RFs"] + [f"{s[:3]} {tr}" for s in ("validation", "test") for tr in doc["rounds"][0][s]]
    print(" | ".join(header))

    def cell(s):
        return "failed" if s["mean"] is None else f"{s['mean'] * 1e3:.3f} +- {(s['sd'] or 0) * 1e3:.3f}"

    for e in doc["rounds"]:
        print(" | ".join([str(e["round"]), str(e["samples"]), str(max(e["receptive_fields"]))]
                         + [cell(e[s][tr]) for s in ("validation", "test") for tr in e[s]]))
    print(" | ".join([doc["reference_strategy"], "", ""] + [cell(ref[s][tr]) for s in ("validation", "test")
                                                             for tr in ref[s]]))
    rec = doc["recommended_rounds"]
    print(f"recommended rounds (chosen on the validation trajectories {rec['trajectories']}): {rec['rounds']}")
    print(f"results in {out} ({time.perf_counter() - t0:.1f} s)")
    failed = sum(s["failed"] for e in doc["rounds"] + [ref] for part in ("validation", "test") for s in e[part].values())
    if failed:
        print(f"{failed} trial(s) failed (see dagger.json 'trials')", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
