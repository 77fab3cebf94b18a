#!/usr/bin/env python3
"""Wall time of the whole experiment from a fresh clone, cold and cached.

    python benchmarks/whole_run.py [--tasks ball,dumbbell] [--keep] [-- extra run_diagram args]

Clones this repository's HEAD commit (uncommitted changes are not included: a warning says
so) into a temporary folder and, per task, times ``experiments/run_diagram.py --task T``
twice in it:

* cold: the clone's ``.cache`` (data, models) empty and ``NUMBA_CACHE_DIR`` a fresh empty
  folder, so data collection, training and numba compilation are all included;
* cached: the same again, data, models and compiled kernels now on disk.

Each task's cold run starts from an empty ``.cache`` and a new numba folder. The clone runs
on the current interpreter (its venv) with ``PYTHONPATH`` pointing at the clone, so the
clone's code is what runs. The load average before each run is printed with it (the
machine may be shared).

Absolute times do not travel between machines, so each task's times are also given as
ratios to the run's floor, measured in the same session: the bare plant's us a step
(``benchmarks/step_cost.py --plant-only``, run first in the clone) times the steps of all
the run's test trials (from the cached run's metrics.json) over the trial workers
(``data.workers``). Prints a table and, last, one JSON object.
"""

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent


def _git(*args, cwd=REPO) -> str:
    return subprocess.run(["git", *args], cwd=cwd, check=True, capture_output=True, text=True).stdout.strip()


def _run(clone: Path, task: str, out: Path, numba_dir: Path, extra: list) -> dict:
    env = dict(os.environ, PYTHONPATH=str(clone), NUMBA_CACHE_DIR=str(numba_dir))
    cmd = [sys.executable, str(clone / "experiments" / "run_diagram.py"), "--task", task, "--out", str(out), *extra]
    load = os.getloadavg()
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, cwd=clone, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if proc.returncode not in (0, 1):  # 1: some trials failed (recorded in metrics.json)
        sys.stderr.write(proc.stdout[-4000:] + proc.stderr[-4000:])
        raise SystemExit(f"run_diagram.py --task {task} exited with {proc.returncode}")
    return {"seconds": wall, "exit_code": proc.returncode, "load_before": [round(x, 2) for x in load],
            "load_after": [round(x, 2) for x in os.getloadavg()]}


def _bare_plant_us(clone: Path, task: str) -> float:
    env = dict(os.environ, PYTHONPATH=str(clone))
    proc = subprocess.run([sys.executable, str(clone / "benchmarks" / "step_cost.py"), "--plant-only", "--task", task],
                          cwd=clone, env=env, capture_output=True, text=True, check=True)
    return float(json.loads(proc.stdout.strip().splitlines()[-1])["us_per_step"]["plant_alone"])


def _floor_s(metrics_json: Path, plant_us: float, workers: int) -> tuple[float, int, int]:
    """(the run's floor [s], trials, steps): every test trial's steps at the bare plant's
    cost, spread over the workers."""
    trials = json.loads(metrics_json.read_text())["trials"]
    steps = sum(int(t.get("steps") or 0) for t in trials)
    return steps * plant_us * 1e-6 / max(1, min(workers, len(trials))), len(trials), steps


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--tasks", default="ball,dumbbell")
    p.add_argument("--keep", action="store_true", help="keep the temporary folder (its path is printed)")
    p.add_argument("--workers", type=int, default=2,
                   help="the runs' trial workers (passed as --set data.workers=N; default 2, the config's)")
    p.add_argument("extra", nargs="*", help="extra run_diagram.py arguments (after --)")
    args = p.parse_args()
    tasks = [t.strip() for t in args.tasks.split(",") if t.strip()]
    given = [a.split("=", 1)[1] for a in args.extra if a.startswith("data.workers=")]
    if given:  # the workers set among the run's own arguments are the ones the floor divides by
        args.workers = int(given[-1])
    elif args.workers != 2:
        args.extra = [*args.extra, "--set", f"data.workers={args.workers}"]
    head = _git("rev-parse", "HEAD")
    if _git("status", "--porcelain", "--untracked-files=no"):
        print("warning: the work tree has uncommitted changes; timing the committed HEAD only", file=sys.stderr)
    tmp = Path(tempfile.mkdtemp(prefix="whole_run_"))
    results = {}
    try:
        clone = tmp / "clone"
        subprocess.run(["git", "clone", "--quiet", "--no-checkout", str(REPO), str(clone)], check=True)
        subprocess.run(["git", "checkout", "--quiet", "--detach", head], cwd=clone, check=True)
        for task in tasks:
            plant_us = _bare_plant_us(clone, task)
            print(f"{task:>9} bare plant: {plant_us:.1f} us a step", flush=True)
            shutil.rmtree(clone / ".cache", ignore_errors=True)
            numba_dir = Path(tempfile.mkdtemp(prefix=f"numba_{task}_", dir=tmp))
            results[task] = {}
            for kind in ("cold", "cached"):
                r = _run(clone, task, tmp / f"results_{task}_{kind}", numba_dir, args.extra)
                results[task][kind] = r
                print(f"{task:>9} {kind:>6}: {r['seconds']:7.1f} s  (exit {r['exit_code']}, load before "
                      f"{r['load_before'][0]:.2f}, after {r['load_after'][0]:.2f})", flush=True)
            floor, n_trials, steps = _floor_s(tmp / f"results_{task}_cached" / "metrics.json", plant_us, args.workers)
            results[task].update(bare_plant_us_per_step=plant_us, trials=n_trials, steps=steps, workers=args.workers,
                                 floor_s=floor, cold_over_floor=results[task]["cold"]["seconds"] / floor,
                                 cached_over_floor=results[task]["cached"]["seconds"] / floor,
                                 cold_over_cached=results[task]["cold"]["seconds"] / results[task]["cached"]["seconds"])
    finally:
        if args.keep:
            print(f"kept {tmp}")
        else:
            shutil.rmtree(tmp, ignore_errors=True)
    print(f"\n{'task':>9} {'cold s':>8} {'cached s':>9} {'plant us':>9} {'floor s':>8} {'cold/floor':>11} "
          f"{'cached/floor':>13} {'cold/cached':>12}   (commit {head[:10]}, {os.cpu_count()} CPUs)")
    for task, r in results.items():
        print(f"{task:>9} {r['cold']['seconds']:8.1f} {r['cached']['seconds']:9.1f} {r['bare_plant_us_per_step']:9.1f} "
              f"{r['floor_s']:8.1f} {r['cold_over_floor']:11.2f} {r['cached_over_floor']:13.2f} "
              f"{r['cold_over_cached']:12.2f}")
    print("floor: the test trials' steps x the bare plant's us a step / workers (all measured in this run)")
    print(json.dumps({"commit": head, "extra_args": args.extra, "cpus": os.cpu_count(), "runs": results}))


if __name__ == "__main__":
    main()
