#!/usr/bin/env python3
"""LWPR's speed at several commits, back to back on one machine: benchmarks/lwpr_bench.py run
on each commit's ``drake_tactile.lwpr`` in interleaved rounds (ratios in one run).

    python benchmarks/lwpr_compare.py 034681b dd30f3c HEAD [--rounds 3] [--presets default,example]

Each commit is checked out into a temporary ``git worktree`` and gets its own empty
``NUMBA_CACHE_DIR`` (one warm-up run first, so compilation is not timed). Every round runs
every (commit, preset) once, the commit order rotated by one each round, one process at a
time, so a change in the machine's load hits all commits alike. The benchmark script is this
checkout's, with the commit's package first on ``PYTHONPATH``; it needs only the ``LWPR``
estimator API the commits share. Prints, per preset, a markdown table of the best (and
median) figure per commit over the rounds, with the models' nMSE and RF counts (they must be
equal across commits for the times to compare), and the load average before each round;
the last line is one JSON object.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
BENCH = REPO / "benchmarks" / "lwpr_bench.py"
FIGURES = [  # (key in lwpr_bench's JSON, label, larger is better)
    ("pred_conf_per_s", "batch predictions/s, with confidence", True),
    ("pred_per_s", "batch predictions/s, without confidence", True),
    ("predict_one_us_median", "predict_one µs (median)", False),
    ("train_samples_per_s", "training samples/s, one call per pass", True),
    ("train_one_per_call_samples_per_s", "training samples/s, one sample a call", True),
]


def _bench(worktree: Path, cache: Path, preset: str) -> dict:
    env = dict(os.environ, PYTHONPATH=str(worktree), NUMBA_CACHE_DIR=str(cache))
    # lwpr_bench.py puts its own checkout first on sys.path: the commit's package is imported
    # before the script runs, so the script's import finds it in sys.modules (the script's
    # code is this checkout's, the library the commit's).
    argv = [str(BENCH)] + (["--preset", preset] if preset != "default" else [])
    code = (f"import sys, runpy; sys.argv = {argv!r}; "
            f"import drake_tactile.lwpr as L; assert L.__file__.startswith({str(worktree)!r}), L.__file__; "
            f"runpy.run_path({str(BENCH)!r}, run_name='__main__')")
    r = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, cwd=worktree)
    if r.returncode != 0:
        raise RuntimeError(f"lwpr_bench failed at {worktree.name} ({preset}):\n{r.stderr[-2000:]}")
    return json.loads(r.stdout.strip().splitlines()[-1])


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("commits", nargs="+", help="commits to compare (any git revision)")
    p.add_argument("--rounds", type=int, default=3)
    p.add_argument("--presets", default="default,example", help="lwpr_bench presets ('default': its arm14 D30)")
    args = p.parse_args(argv)
    if args.rounds < 1:
        p.error("--rounds must be >= 1")
    presets = [s for s in args.presets.split(",") if s]
    with tempfile.TemporaryDirectory(prefix="lwpr_compare-") as tmp:
        tmp = Path(tmp)
        trees, shas = {}, {}
        try:
            for c in args.commits:
                sha = subprocess.run(["git", "-C", str(REPO), "rev-parse", "--short", c], capture_output=True,
                                     text=True, check=True).stdout.strip()
                shas[c] = sha
                trees[c] = tmp / sha
                subprocess.run(["git", "-C", str(REPO), "worktree", "add", "-q", "--detach", str(trees[c]), sha],
                               check=True)
            for c in args.commits:  # warm-up: compile each commit's kernels into its own cache
                for preset in presets:
                    _bench(trees[c], tmp / f"numba_{shas[c]}", preset)
            runs = {(c, pr): [] for c in args.commits for pr in presets}
            loads = []
            for r in range(args.rounds):
                loads.append(os.getloadavg()[0])
                order = args.commits[r % len(args.commits):] + args.commits[:r % len(args.commits)]
                for c in order:
                    for preset in presets:
                        runs[(c, preset)].append(_bench(trees[c], tmp / f"numba_{shas[c]}", preset))
                print(f"round {r + 1}/{args.rounds} done (load before: {loads[-1]:.2f})", file=sys.stderr)
        finally:
            for t in trees.values():
                subprocess.run(["git", "-C", str(REPO), "worktree", "remove", "--force", str(t)],
                               capture_output=True)
    out = {"commits": shas, "rounds": args.rounds, "load_before_rounds": loads, "presets": {}}
    for preset in presets:
        print(f"\npreset {preset} (best / median of {args.rounds} rounds)\n")
        print("| figure | " + " | ".join(shas[c] for c in args.commits) + " |")
        print("| --- |" + " --- |" * len(args.commits))
        table = {}
        for key, label, larger in FIGURES:
            cells = []
            for c in args.commits:
                vals = [d[key] for d in runs[(c, preset)] if d.get(key) is not None]
                if not vals:
                    cells.append("-")
                    continue
                best = max(vals) if larger else min(vals)
                table.setdefault(key, {})[shas[c]] = {"best": best, "median": statistics.median(vals)}
                cells.append(f"{best:.4g} / {statistics.median(vals):.4g}")
            print(f"| {label} | " + " | ".join(cells) + " |")
        models = {shas[c]: (runs[(c, preset)][0].get("nmse"), runs[(c, preset)][0].get("n_rfs_total"))
                  for c in args.commits}
        print("| nMSE, RFs | " + " | ".join(f"{m[0]}, {m[1]}" for m in models.values()) + " |")
        out["presets"][preset] = {"figures": table, "models": models}
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
