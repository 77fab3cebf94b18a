#!/usr/bin/env python3
"""The default batch size from ``step_cost.py --batch`` runs: per K, the per-trial-step cost
summed over every strategy of each run (each strategy weighed equally, as a run has the
same number of trials of each), over the same run's single-copy bare plant.

    python benchmarks/batch_choice.py results/bench/batch_cost_ball.txt results/bench/batch_cost_dumbbell.txt

Reads the JSON line each step_cost.py run ends with. Prints, per K, each run's mean ratio
(the mean over strategies of a trial-step's cost over the bare plant) and their mean; last,
the K with the least mean and every K within 3 % of it.
"""

import json
import sys
from pathlib import Path


def main() -> None:
    if len(sys.argv) < 2:
        raise SystemExit(__doc__)
    runs = []
    for name in sys.argv[1:]:
        lines = [ln for ln in Path(name).read_text().splitlines() if ln.startswith("{")]
        if not lines:
            raise SystemExit(f"{name}: no JSON line (a step_cost.py --batch run's output)")
        runs.append((name, json.loads(lines[-1])))
    sizes = runs[0][1]["batch_sizes"]
    means = {}
    print("| K | " + " | ".join(f"{r['task']} (bare plant {r['bare_plant_us_per_step']:.1f} µs)" for _, r in runs)
          + " | mean |")
    print("| --- |" + " --- |" * (len(runs) + 1))
    for K in sizes:
        cells = []
        for _, r in runs:
            ratios = r["per_trial_step_over_plant"]
            strategies = [k[:-len(f" x{K}")] for k in ratios if k.endswith(f" x{K}")
                          and not k.startswith(("plant_alone", "station_alone"))]
            cells.append(sum(ratios[f"{s} x{K}"] for s in strategies) / len(strategies))
        means[K] = sum(cells) / len(cells)
        print(f"| {K} | " + " | ".join(f"{c:.2f}" for c in cells) + f" | {means[K]:.2f} |")
    best = min(means, key=means.get)
    near = [K for K in sizes if means[K] <= 1.03 * means[best]]
    print(f"least mean per-trial-step ratio: K = {best} ({means[best]:.2f}); within 3 %: K = {near}")


if __name__ == "__main__":
    main()
