#!/usr/bin/env python3
"""C4 against the dumbbell hinge's damping: the torque's distance from g + m h beside the
single-mass pathways' late failure, from a saved sweep and a saved nonlinearity run.

    python experiments/sweep.py --task dumbbell --config experiments/studies/c4_damping.yaml \\
        --grid scene.hinge_damping=0,1e-4,1e-3,3e-3,1e-2,3e-2 --out results/study/c4_damping
    python experiments/nonlinearity.py --damping 0,1e-4,1e-3,3e-3,1e-2,3e-2 --out results/study/c4_nonlinearity
    python experiments/sweep.py --task dumbbell --config experiments/studies/c4_damping.yaml \\
        --grid scene.hinge_damping=0,1e-4,1e-3,1e-2 --grid disturbance.hinge_offset_deg=30 \\
        --out results/study/c4_offset
    python experiments/c4_study.py results/study/c4_damping results/study/c4_offset \\
        --nonlinearity results/study/c4_nonlinearity --out docs/c4_damping.png --table docs/c4_damping.md

Each sweep cell (its maps trained on its own damping's data; a hinge offset at the trials'
start, ``disturbance.hinge_offset_deg``, is a swing the path does not start, the training data
start hanging) is scored by the paper's C4
(drake_tactile.claims: on every line, the last-2000-step mass nMSE above 0.01 and at least 2x
the first-2000's, for both pathways), and per pathway and line its late and early nMSE;
beside each damping the relative residual of the torque's best linear-in-mass fit along the
middle line (whole trial and hold). Writes a markdown table and a figure.
"""

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from drake_tactile.artifacts import atomic_write_text, save_figure
from drake_tactile.claims import evaluate_claims
from drake_tactile.cli import InputError, checking, run
from drake_tactile.results_folder import check_output_file
from drake_tactile.sweep_tables import read_results_table

KEY = "scene.hinge_damping"
OFFSET = "disturbance.hinge_offset_deg"
PATHWAYS = ("dynamics", "tactile", "fused")


def main(argv=None) -> int:
    return run(_main, argv, tool="c4_study")


def study(sweeps: list[Path], nonlinearity: Path) -> list[dict]:
    """One row per (damping, hinge offset): its C4 verdict and reason, the pathways' nMSE per
    line, and the torque's nonlinearity (whole, hold) at that damping."""
    rows = []
    for sweep in sweeps:
        part = read_results_table(sweep / "results.csv")
        if not part or KEY not in part[0]:
            raise InputError(f"{sweep}: not a sweep over {KEY}")
        rows += [dict(r, **{OFFSET: float(r.get(OFFSET) or 0.0)}) for r in part]
    nl = json.loads((nonlinearity / "nonlinearity.json").read_text())
    by_damping = {}
    for r in nl["rows"]:
        d = 1e-4 if r["damping"] == "sdf" else float(r["damping"])  # the SDF's own: 1e-4
        by_damping[d] = r
    out = []
    for d, off in sorted({(float(r[KEY]), r[OFFSET]) for r in rows}):
        cell = [r for r in rows if float(r[KEY]) == d and r[OFFSET] == off]
        trials = [{"strategy": r["strategy"], "trajectory": float(r["trajectory"]), "trial": 0,
                   "mass_nmse_first2000": r.get("mass_nmse_first2000"), "mass_nmse_last2000": r.get("mass_nmse_last2000"),
                   "ee_tracking_rmse_last2000_m": r.get("ee_tracking_rmse_last2000_m")} for r in cell]
        report = evaluate_claims({"task": "dumbbell", "trials": trials})
        c4 = next(e for e in report["claims"] if e["id"] == "C4")
        pathways = {}
        for s in PATHWAYS:
            for r in cell:
                if r["strategy"] == s and r.get("mass_nmse_last2000") is not None:
                    pathways.setdefault(s, {})[f"{float(r['trajectory']):g}"] = {
                        "first2000": r["mass_nmse_first2000"], "last2000": r["mass_nmse_last2000"],
                        "hand_last2000_mm": None if r.get("ee_tracking_rmse_last2000_m") is None
                        else r["ee_tracking_rmse_last2000_m"] * 1e3}
        n = by_damping.get(d)
        out.append({"damping": d, "offset_deg": off, "c4": c4["verdict"], "reason": c4["reason"], "pathways": pathways,
                    "nonlinearity_whole": None if n is None else n["whole"]["relative_all"],
                    "nonlinearity_hold": None if n is None else n["hold"]["relative_all"],
                    "hold_hinge_deg": None if n is None else n["hold_hinge_deg"]})
    return out


def table(rows: list[dict]) -> str:
    lines = ["| hinge damping [N m s/rad] | hinge at the start [deg from hanging] | torque's residual from g + m h, "
             "whole / hold | "
             + " | ".join(f"{s}: last-2000 nMSE (x first-2000) per line" for s in PATHWAYS) + " | C4 |",
             "| --- | --- | --- | " + " | ".join("---" for _ in PATHWAYS) + " | --- |"]
    for r in rows:
        nl = "–" if r["nonlinearity_whole"] is None else f"{r['nonlinearity_whole']:.1e} / {r['nonlinearity_hold']:.1e}"
        cells = []
        for s in PATHWAYS:
            per = r["pathways"].get(s, {})
            cells.append(", ".join(f"{v['last2000']:.1e} ({v['last2000'] / v['first2000']:.1f}x)"
                                   for _, v in sorted(per.items(), key=lambda kv: float(kv[0]))) or "–")
        lines.append(f"| {r['damping']:g} | {r['offset_deg']:g} | {nl} | " + " | ".join(cells) + f" | **{r['c4']}** |")
    return "\n".join(lines) + "\n"


def plot(rows: list[dict], path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    base = [r for r in rows if r["offset_deg"] == 0]
    x = [max(r["damping"], 3e-5) for r in base]  # damping 0 drawn at the left edge of the log axis
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6))
    ax = axes[0]
    ax.loglog(x, [r["nonlinearity_whole"] for r in base], "ko-", label="whole trial")
    ax.loglog(x, [r["nonlinearity_hold"] for r in base], "ks--", label="hold (last 1000 steps)")
    ax.set_xlabel("hinge damping [N m s/rad] (0 at the left edge)")
    ax.set_ylabel("residual / mass effect")
    ax.set_title("the torque along the middle line vs g + m h", fontsize=9)
    ax.legend(fontsize=7)
    ax = axes[1]
    for off in sorted({r["offset_deg"] for r in rows}):
        part = [r for r in rows if r["offset_deg"] == off]
        xs = [max(r["damping"], 3e-5) for r in part]
        for s, marker in zip(PATHWAYS, "o^s"):
            late = [np.mean([v["last2000"] for v in r["pathways"].get(s, {}).values()]) if r["pathways"].get(s)
                    else np.nan for r in part]
            ax.loglog(xs, late, marker + ("-" if off == 0 else "--"), label=f"{s}, start {off:g} deg")
        for r, xi in zip(part, xs):
            ax.annotate(r["c4"], (xi, 0.01), textcoords="offset points", xytext=(0, -12 if off == 0 else 8),
                        fontsize=6, ha="center")
    ax.axhline(0.01, color="grey", lw=0.8)
    ax.set_xlabel("hinge damping [N m s/rad] (0 at the left edge)")
    ax.set_ylabel("last-2000-step mass nMSE (mean over the lines)")
    ax.set_title("single-mass inference late, and C4 (annotated)", fontsize=9)
    ax.legend(fontsize=6)
    return save_figure(fig, path)


def _main(argv) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("sweeps", type=Path, nargs="+", help="sweep folders over scene.hinge_damping (and the offset)")
    p.add_argument("--nonlinearity", type=Path, required=True, help="an experiments/nonlinearity.py output folder")
    p.add_argument("--out", type=Path, default=Path("docs/c4_damping.png"))
    p.add_argument("--table", type=Path, help="write the markdown table here too")
    args = p.parse_args(argv)
    with checking():
        check_output_file(args.out, "--out")
        if args.table:
            check_output_file(args.table, "--table")
        rows = study(args.sweeps, args.nonlinearity)
    text = table(rows)
    print(text, end="")
    plot(rows, args.out)
    if args.table:
        atomic_write_text(args.table, text)
    print(json.dumps(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
