#!/usr/bin/env python3
"""A good run prints no traceback: N short runs on the run's Dask pool, their stderr scanned.

    python benchmarks/good_run_stderr.py --runs 50
    python benchmarks/good_run_stderr.py --runs 8 --repo /path/to/other/checkout

Each run is ``run_diagram.py --task ball --quick --strategies pid_low_gain --trials 3`` on a
pool of two workers (``data.workers=2``), into its own fresh folder, all sharing one cache in
a scratch folder (the first run records the data). A run counts as clean when it exits 0 and
its stderr holds no ``Traceback``, no ``ERROR`` log line and no ``Exception``. Prints one
line a run and a JSON summary (clean runs, and the first offending lines of each unclean
one). Exit 1 if any run is unclean.
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

MARKERS = ("Traceback", " ERROR ", "- ERROR -", "Exception")


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--runs", type=int, default=50)
    p.add_argument("--repo", default=str(Path(__file__).resolve().parent.parent),
                   help="the checkout whose experiments/run_diagram.py runs (default: this one)")
    p.add_argument("--keep", help="a folder to keep each unclean run's whole stderr and logs in")
    args = p.parse_args()
    if args.runs < 1:
        print("error: --runs must be >= 1", file=sys.stderr)
        return 2
    repo = Path(args.repo).resolve()
    tool = repo / "experiments" / "run_diagram.py"
    unclean, walls = [], []
    with tempfile.TemporaryDirectory(prefix="good_run_stderr-") as tmp:
        env = dict(os.environ, PYTHONPATH=str(repo), DRAKE_TACTILE_CACHE=str(Path(tmp) / "cache"),
                   DRAKE_TACTILE_LOG_DIR=str(Path(tmp) / "logs"), MPLBACKEND="Agg")
        for k in range(args.runs):
            out = Path(tmp) / f"run{k}"
            t0 = time.perf_counter()
            r = subprocess.run([sys.executable, str(tool), "--task", "ball", "--quick", "--strategies", "pid_low_gain",
                                "--trials", "3", "--set", "data.workers=2", "--out", str(out)],
                               capture_output=True, text=True, timeout=900)
            walls.append(time.perf_counter() - t0)
            bad = [line for line in r.stderr.splitlines() if any(m in line for m in MARKERS)]
            ok = r.returncode == 0 and not bad
            if not ok:
                unclean.append({"run": k, "exit": r.returncode, "lines": bad[:4]})
                if args.keep:
                    keep = Path(args.keep)
                    keep.mkdir(parents=True, exist_ok=True)
                    (keep / f"run{k}.stderr").write_text(r.stderr)
                    for log in (Path(tmp) / "logs").glob("*.log"):
                        (keep / f"run{k}_{log.name}").write_text(log.read_text())
            print(f"run {k + 1}/{args.runs}: exit {r.returncode}, {walls[-1]:.1f} s, "
                  f"{'clean' if ok else 'UNCLEAN: ' + ' | '.join(bad[:2])}", flush=True)
    print(json.dumps({"repo": str(repo), "runs": args.runs, "clean": args.runs - len(unclean),
                      "mean_wall_s": round(sum(walls) / len(walls), 1), "unclean": unclean}))
    return 1 if unclean else 0


if __name__ == "__main__":
    sys.exit(main())
