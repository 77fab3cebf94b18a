#!/usr/bin/env python3
"""Two results folders side by side, every figure recomputed from their saved traces.

    python experiments/compare_runs.py results/ball OTHER/ball [--labels new,old] [--json]

Per (strategy, trajectory): hand RMSE and last-2000 hand RMSE [mm] and the mass nMSE
(drake_tactile.metrics, from the first filter update on, also for runs whose metrics.json
predates that definition), as the mean over trials with the trial-to-trial range. A
difference is flagged '*' where the two ranges do not overlap. The last line is JSON with
--json.
"""

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from drake_tactile.cli import InputError, run
from drake_tactile.metrics import TAIL, mass_metrics, mass_var_floor, tracking_metrics

def labelled_masses(run: Path, task: str) -> tuple[float, float]:
    """(m1, m2) of the run's resolved config.yaml (the task's defaults where it left -1)."""
    import yaml

    from drake_tactile.tasks import task_spec

    learning = (yaml.safe_load((run / "config.yaml").read_text()) or {}).get("learning", {})
    m1, m2 = float(learning.get("m1", 0.005)), float(learning.get("m2", -1))
    return m1, (m2 if m2 > 0 else task_spec(task).m2)


def figures(run: Path) -> dict:
    metrics = json.loads((run / "metrics.json").read_text())
    m1, m2 = labelled_masses(run, metrics["task"])
    out: dict = {}
    for r in metrics["trials"]:
        if r.get("status", "ok") != "ok":
            continue
        trace = run / "traces" / f"{r['strategy']}_traj{r['trajectory']:g}_trial{r['trial']}.npz"
        if not trace.is_file():
            continue
        d = np.load(trace)
        f = tracking_metrics(d["p"], d["p_d"], TAIL)
        row = {"rmse_mm": f["ee_tracking_rmse_m"] * 1e3, "last_mm": f["ee_tracking_rmse_last2000_m"] * 1e3}
        if "m_hat" in d.files:
            mm = mass_metrics(d["t"], d["m_true"], d["m_hat"], 1, mass_var_floor(m1, m2), m2 - m1, TAIL)
            row.update(nmse=mm["mass_nmse"], nmse_first=mm["mass_nmse_first2000"], nmse_last=mm["mass_nmse_last2000"])
        out.setdefault((r["strategy"], float(r["trajectory"])), []).append(row)
    return out


def _cell(rows, key, scale="{:.3g}"):
    vals = [r[key] for r in rows if r.get(key) is not None]
    if not vals:
        return None, "-"
    lo, hi, mean = min(vals), max(vals), float(np.mean(vals))
    return (lo, hi, mean), f"{scale.format(mean)} [{scale.format(lo)}, {scale.format(hi)}]"


def _names(fig: dict) -> str:
    tasks = sorted({f"{s} {tr:g}" for s, tr in fig})
    return ", ".join(tasks[:4]) + (" ..." if len(tasks) > 4 else "") if tasks else "none"


def main(argv=None) -> int:
    return run(_main, argv, tool="compare_runs")


def _main(argv) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("a")
    p.add_argument("b")
    p.add_argument("--labels", default="A,B")
    p.add_argument("--json", action="store_true")
    args = p.parse_args(argv)
    labels = args.labels.split(",")
    if len(labels) != 2 or not all(s.strip() for s in labels):
        raise InputError(f"--labels {args.labels!r}: expected two names, e.g. new,old")
    la, lb = (s.strip() for s in labels)
    fa, fb = figures(Path(args.a)), figures(Path(args.b))
    keys = [k for k in fa if k in fb]
    if not keys:
        raise InputError(f"{args.a} and {args.b} have no (strategy, trajectory) with finished trials in common "
                         f"({_names(fa)} against {_names(fb)}); compare two runs of one task")
    report = []
    print(f"{'strategy':>13} {'traj':>5} {'figure':>10}  {la:>28}  {lb:>28}")
    for k in keys:
        for fig in ("rmse_mm", "last_mm", "nmse", "nmse_first", "nmse_last"):
            (ra, ta), (rb, tb) = _cell(fa[k], fig), _cell(fb[k], fig)
            if ra is None and rb is None:
                continue
            flag = "*" if ra and rb and (ra[1] < rb[0] or rb[1] < ra[0]) else " "
            print(f"{k[0]:>13} {k[1]:>5g} {fig:>10}  {ta:>28}  {tb:>28} {flag}")
            report.append({"strategy": k[0], "trajectory": k[1], "figure": fig, la: ra, lb: rb, "disjoint": flag == "*"})
    if args.json:
        print(json.dumps(report))
    return 0


if __name__ == "__main__":
    sys.exit(main())
