#!/usr/bin/env python3
"""The figures of the documentation pages (docs/*.md), drawn into docs/ from saved results
(nothing is simulated).

    python experiments/readme_figures.py [--out docs]

Draws, from whichever of these exist (a missing source is reported and skipped):

* ``tracking_error_<run>.png`` (docs/results.md): hand error over time per strategy
  (drake_tactile.figures.plot_tracking_error) of results/ball, results/dumbbell,
  results/ball_realistic and results/dumbbell_realistic;
* ``study_noise_<task>.png`` (docs/studies.md): the sensing-noise study
  (results/study/noise_{joint,tactile}_<task>): mass nMSE and hand RMSE (dumbbell: over the
  last 2000 steps) against the joint and the tactile noise scale;
* ``study_push_<task>.png`` (docs/studies.md): the push study (results/study/push_<task>_seeds):
  hand RMSE during and after the push and the mass estimate's bias during it, per push;
* ``dagger_dumbbell.png`` (docs/studies.md): the direct map's last-2000 hand RMSE per DAgger
  round (results/dagger_dumbbell/dagger.json);
* ``loop_gain_dumbbell_<strategy>_0.55.png`` (docs/direct_map.md): the closed-loop analysis of
  the paper's and the structured direct map on the dumbbell's middle line (results/loop_gain/,
  experiments/loop_gain.py).

The README's replay picture and the results page's screenshot come from
experiments/screenshots.py; the inertial estimates (docs/results.md) are a run's
``inertial_pi_vs_truth.png`` (drake_tactile.figures.plot_inertial_estimates).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from drake_tactile.cli import checking, run  # noqa: E402
from drake_tactile.results_folder import check_output_folder  # noqa: E402
from drake_tactile.dagger_study import plot_study as plot_dagger  # noqa: E402
from drake_tactile.figures import plot_tracking_error  # noqa: E402
from drake_tactile.plots import plot_loop_gain  # noqa: E402
from drake_tactile.sweep_tables import plot_study  # noqa: E402


def main(argv=None) -> int:
    return run(_main, argv, tool="readme_figures")


def _main(argv) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", default=str(REPO / "docs"), help="output folder (default: the repo's docs/)")
    p.add_argument("--results", default=str(REPO / "results"), help="the results folder (default: the repo's)")
    args = p.parse_args(argv)
    with checking():
        out, res = check_output_folder(args.out, "--out"), Path(args.results)
    out.mkdir(parents=True, exist_ok=True)
    written, missing = [], []

    for name in ("ball", "dumbbell", "ball_realistic", "dumbbell_realistic"):
        d = res / name
        if not (d / "metrics.json").is_file():
            missing.append(str(d))
            continue
        metrics = json.loads((d / "metrics.json").read_text())
        path = plot_tracking_error(d, metrics, fname="tracking_error.png")
        if path is not None:
            target = out / f"tracking_error_{name}.png"
            target.write_bytes(path.read_bytes())
            written.append(target)

    study = res / "study"
    for task in ("ball", "dumbbell"):
        joint, tactile = study / f"noise_joint_{task}", study / f"noise_tactile_{task}"
        # the dumbbell's figures over its last 2000 steps (the swing), as its tables
        tail, what = ("_last2000", " (last 2000 steps)") if task == "dumbbell" else ("", "")
        if (joint / "results.csv").is_file() and (tactile / "results.csv").is_file():
            written.append(plot_study(
                [[(d, f"mass_nmse{tail}", 1.0, f"mass nMSE{what}") for d in (joint, tactile)],
                 [(d, f"ee_tracking_rmse{tail}_m", 1e3, f"hand RMSE [mm]{what}") for d in (joint, tactile)]],
                out / f"study_noise_{task}.png",
                title=f"{task}: realistic sensing, noise scaled (left: joint sensing, right: tactile)"))
        else:
            missing.append(f"{joint} + {tactile}")
        push = study / f"push_{task}_seeds"
        if (push / "results.csv").is_file():
            written.append(plot_study(
                [[(push, "ee_tracking_rmse_push_m", 1e3, "hand RMSE during the push [mm]"),
                  (push, "ee_tracking_rmse_after_push_m", 1e3, "hand RMSE 1 s after the push [mm]"),
                  (push, "mass_bias_push", 1.0, "mass estimate - truth during the push")]],
                out / f"study_push_{task}.png", title=f"{task}: a 0.5 s external push (ideal sensing)"))
        else:
            missing.append(str(push))

    for name, title in (("dumbbell_direct_0.55", "dumbbell, line 0.55: the paper's direct map"),
                        ("dumbbell_direct_structured_0.55", "dumbbell, line 0.55: the structured direct map")):
        npz = res / "loop_gain" / name / "loop_gain.npz"
        if npz.is_file():
            written.append(plot_loop_gain(dict(np.load(npz)), out / f"loop_gain_{name}.png", title=title))
        else:
            missing.append(str(npz))

    dagger = res / "dagger_dumbbell" / "dagger.json"
    if dagger.is_file():
        written.append(plot_dagger(dagger, out / "dagger_dumbbell.png"))
    else:
        missing.append(str(dagger))

    for path in written:
        print(path)
    for m in missing:
        print(f"skipped (no results): {m}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
