#!/usr/bin/env python
"""Record (or find cached) PID training data: one .npz per (mass context, trajectory).

    python experiments/collect_data.py --task ball --masses 0.005,0.03
    python experiments/collect_data.py --task ball --masses 0.005:0.06:0.005
    python experiments/collect_data.py --task dumbbell --masses 0.005,0.06 --trajectories low,high
    python experiments/collect_data.py --task ball --masses 0.03 --set sensing.model=realistic

Prints the files (stdout); progress on stderr. See drake_tactile/data.py.
"""

import argparse
import math
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from drake_tactile.allocator import preload_fast_allocator  # noqa: E402

if __name__ == "__main__":
    preload_fast_allocator()  # re-executes on a faster malloc if one is installed, before the heavy imports

from drake_tactile.config import MAX_OBJECT_MASS
from drake_tactile.results_folder import check_output_folder
from drake_tactile.cli import add_config_arguments, checking, experiment_config, run  # noqa: E402
from drake_tactile.cache import DATA_DIR  # noqa: E402
from drake_tactile.data import collect  # noqa: E402
from drake_tactile.pool import Pool  # noqa: E402
from drake_tactile.resolve import collection_configs, resolve  # noqa: E402
from drake_tactile.trajectories import joint_trajectory, parse_trajectory  # noqa: E402


def parse_masses(text: str) -> list[float]:
    """'a,b,c' or 'start:stop:step' (inclusive)."""
    try:
        if ":" in text:
            start, stop, step = (float(x) for x in text.split(":"))
            if not (step > 0 and stop >= start and (stop - start) / step < 1e4):
                raise ValueError("start:stop:step needs step > 0, stop >= start and at most 10^4 values")
            n = int(round((stop - start) / step)) + 1
            return [round(start + i * step, 9) for i in range(n)]
        return [float(x) for x in text.split(",") if x.strip()]
    except ValueError as err:
        raise ValueError(f"--masses {text!r}: {err} (expected m1,m2,... or start:stop:step)") from None


def main(argv=None) -> int:
    return run(_main, argv, tool="collect_data")


def _main(argv) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--masses", required=True, help="comma list or start:stop:step")
    p.add_argument("--trajectories", default=None,
                   help="comma list (ball: size scales or small/medium/big; dumbbell: heights or low/middle/high); "
                        "default: the two training trajectories")
    p.add_argument("--out", default=str(DATA_DIR), help="data/cache directory (default %(default)s)")
    p.add_argument("--workers", type=int, help="worker processes (default data.workers)")
    add_config_arguments(p, task_required=True)
    args = p.parse_args(argv)
    with checking():
        config = experiment_config(args)
        if args.workers is not None:
            config.data.workers = args.workers
        config = resolve(config)
        masses = parse_masses(args.masses)
        if not masses or not all(math.isfinite(m) and 0 <= m <= MAX_OBJECT_MASS for m in masses):
            raise ValueError(f"--masses: expected masses in [0, {MAX_OBJECT_MASS:g}] (the heaviest object the grip "
                             f"holds at rest), got {args.masses!r}")
        check_output_folder(args.out, "--out")
        configs = collection_configs(config)
        trajectories = [parse_trajectory(config.task, t, config.trajectory) for t in args.trajectories.split(",")] \
            if args.trajectories else config.training_trajectories
        for tr in trajectories:
            joint_trajectory(config.task, tr, config.trajectory)  # reachable: checked before any work
    t0 = time.perf_counter()
    with Pool(config.data.workers) as pool:
        paths = collect(args.task, masses, trajectories, configs, cache_dir=args.out, pool=pool)
    for path in paths:
        print(path)
    print(f"{len(paths)} files in {time.perf_counter() - t0:.2f} s", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
