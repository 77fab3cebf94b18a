#!/usr/bin/env python3
"""How far a batched run's trials are from the same trials run one at a time.

    python benchmarks/batch_equivalence.py results/ball_k1 results/ball_k4 [--label ball] [--summary]

Both folders are results of ``experiments/run_diagram.py`` with the same config but
``batch`` (``--batch 1`` for the first). Trials are matched by (strategy, trajectory, trial).
Per strategy and metric it prints the worst relative difference |b - a| / |a| over the
trials, beside the trials' own spread at batch 1 (the largest sample standard deviation over
the mean of a (strategy, trajectory)'s trials: what a trial's seed moves), and the worst
relative difference of the hand path, applied torque and pad readings (max |b - a| over
max |a| of a trace). Last: every claim whose verdict differs (claims.json), or that none
does. The last line is one JSON object. Exit 0; 2 when the folders do not match.
"""

import argparse
import json
import sys
from pathlib import Path

import numpy as np

METRICS = ("ee_tracking_rmse_m", "ee_tracking_rmse_last2000_m", "ee_tracking_max_m", "torque_rmse_vs_oracle",
           "mass_nmse", "mass_nmse_last2000")
TRACES = ("p", "tau", "s")
HEADS = {"ee_tracking_rmse_m": "hand rmse", "ee_tracking_rmse_last2000_m": "hand rmse last 2000",
         "ee_tracking_max_m": "hand max", "torque_rmse_vs_oracle": "torque rmse vs oracle", "mass_nmse": "mass nMSE",
         "mass_nmse_last2000": "mass nMSE last 2000"}


def _trials(folder: Path) -> dict:
    metrics = json.loads((folder / "metrics.json").read_text())
    return {(r["strategy"], r["trajectory"], r["trial"]): r for r in metrics["trials"]}, metrics


def _rel(a, b) -> float:
    if a is None or b is None:
        return 0.0 if a is None and b is None else float("inf")
    return abs(b - a) / abs(a) if a != 0 else (0.0 if b == 0 else float("inf"))


def compare(a_dir: Path, b_dir: Path) -> dict:
    a, ma = _trials(a_dir)
    b, mb = _trials(b_dir)
    if set(a) != set(b):
        raise SystemExit(f"the runs hold different trials: {sorted(set(a) ^ set(b))[:5]} ...")
    batches = sorted({r.get("batch", 1) for r in mb["trials"]})
    rows = {}
    for key, ra in a.items():
        rb = b[key]
        row = rows.setdefault(key[0], {"metrics": {m: 0.0 for m in METRICS}, "traces": {t: 0.0 for t in TRACES},
                                       "spread": {m: 0.0 for m in METRICS}, "status_changed": 0})
        row["status_changed"] += int(ra["status"] != rb["status"])
        for m in METRICS:
            if m in ra or m in rb:
                row["metrics"][m] = max(row["metrics"][m], _rel(ra.get(m), rb.get(m)))
        name = f"{key[0]}_traj{key[1]:g}_trial{key[2]}.npz"
        ta, tb = np.load(a_dir / "traces" / name), np.load(b_dir / "traces" / name)
        for t in TRACES:
            scale = max(float(np.max(np.abs(ta[t]))), 1e-300)
            row["traces"][t] = max(row["traces"][t], float(np.max(np.abs(tb[t] - ta[t]))) / scale)
    for s_row in ma["summary"]:
        for m in METRICS:
            v = s_row.get(m)
            if v and v["std"] is not None and v["mean"]:
                rows[s_row["strategy"]]["spread"][m] = max(rows[s_row["strategy"]]["spread"][m],
                                                           abs(v["std"] / v["mean"]))
    verdicts = {}
    for folder, out in ((a_dir, "a"), (b_dir, "b")):
        path = folder / "claims.json"
        if path.is_file():
            for e in json.loads(path.read_text())["claims"]:
                verdicts.setdefault(e["id"], {})[out] = e["verdict"]
    changed = {k: v for k, v in verdicts.items() if v.get("a") != v.get("b")}
    return {"a": str(a_dir), "b": str(b_dir), "batch_b": batches, "strategies": rows, "claims": verdicts,
            "claims_changed": changed}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("a", type=Path, help="the run at batch 1")
    p.add_argument("b", type=Path, help="the same run batched")
    p.add_argument("--label", default="", help="a name for the table's rows (e.g. the task)")
    p.add_argument("--summary", action="store_true",
                   help="one row a strategy: its worst relative difference over the metrics, which metric, and "
                        "the largest difference over the trials' spread of the same metric")
    args = p.parse_args()
    for d in (args.a, args.b):
        if not (d / "metrics.json").is_file():
            print(f"error: {d}: no metrics.json", file=sys.stderr)
            raise SystemExit(2)
    out = compare(args.a, args.b)
    if args.summary:
        print(f"| {args.label or 'run'} | strategy | worst relative difference (metric) | largest difference / spread |")
        print("| --- | --- | --- | --- |")
        for s, row in out["strategies"].items():
            worst = max(METRICS, key=lambda m: row["metrics"][m])
            ratios = [row["metrics"][m] / row["spread"][m] for m in METRICS if row["spread"][m] > 1e-12]
            print(f"| {args.label} | {s} | {row['metrics'][worst]:.1e} ({HEADS[worst]}) | "
                  f"{max(ratios):.1e} |" if ratios else f"| {args.label} | {s} | {row['metrics'][worst]:.1e} "
                  f"({HEADS[worst]}) | (no spread: one seed's figure) |")
        print(f"claims: {len(out['claims'])} compared, {len(out['claims_changed'])} verdicts changed "
              f"{sorted(out['claims_changed']) if out['claims_changed'] else ''}")
        return
    print(f"{args.a} (batch 1) against {args.b} (batch {out['batch_b']}): worst relative difference over the "
          f"trials; in brackets the trials' own spread at batch 1 (sd / mean)")
    head = ["strategy"] + [HEADS[m] for m in METRICS] + [f"trace {t}" for t in TRACES]
    print("| " + " | ".join(([args.label] if args.label else []) + head) + " |")
    print("|" + " --- |" * (len(head) + bool(args.label)))
    for s, row in out["strategies"].items():
        cells = [f"{row['metrics'][m]:.1e} ({row['spread'][m]:.0e})" if row['spread'][m] else
                 f"{row['metrics'][m]:.1e}" for m in METRICS]
        cells += [f"{row['traces'][t]:.0e}" for t in TRACES]
        print("| " + " | ".join(([args.label] if args.label else []) + [s] + cells) + " |")
    if out["claims_changed"]:
        for k, v in out["claims_changed"].items():
            print(f"claim {k}: {v.get('a')} -> {v.get('b')}")
    else:
        print(f"claims: {len(out['claims'])} compared, no verdict changed")
    print(json.dumps(out))


if __name__ == "__main__":
    main()
