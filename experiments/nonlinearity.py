#!/usr/bin/env python3
"""How far the torque along a path is from linear in the mass, against the hinge's damping.

    python experiments/nonlinearity.py --task dumbbell --damping 0,1e-4,1e-3,1e-2 --out results/nonlinearity

For each hinge damping (``scene.hinge_damping``; "sdf" for the model's own) and each constant
mass of ``--masses``, one trial of the oracle strategy along ``--trajectory`` (default the
middle test line); the torque that moves the arm along its desired path with the object as
it then moves (``tau_oracle``) is fitted by tau_k(m) = g_k + m h_k at every step
(drake_tactile.nonlinearity). Printed and saved (``OUT/nonlinearity.json``, ``OUT/nonlinearity.png``):
the residual relative to the mass's effect, over the whole trial and over the hold (the
last ``--tail`` steps), per joint, and the hinge angle's range in the hold at the lightest
and heaviest mass. The last line is one JSON object.
"""

from drake_tactile.allocator import preload_fast_allocator

if __name__ == "__main__":
    preload_fast_allocator()  # re-executes on a faster malloc if one is installed, before the heavy imports

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

from drake_tactile.artifacts import atomic_write_text, save_figure, strict_json_dumps
from drake_tactile.cli import add_config_arguments, checking, experiment_config, run
from drake_tactile.config import MAX_OBJECT_MASS
from drake_tactile.nonlinearity import mass_nonlinearity, torques_along_path
from drake_tactile.resolve import resolve
from drake_tactile.results_folder import check_output_folder

REPO = Path(__file__).resolve().parent.parent


def main(argv=None) -> int:
    return run(_main, argv, tool="nonlinearity")


def _numbers(text: str, option: str, allow_sdf: bool = False) -> list:
    out = []
    for part in text.split(","):
        part = part.strip()
        if allow_sdf and part == "sdf":
            out.append(-1.0)
            continue
        try:
            v = float(part)
        except ValueError:
            raise ValueError(f"{option} {text!r}: expected comma-separated numbers") from None
        if not math.isfinite(v) or v < 0:
            raise ValueError(f"{option} {text!r}: expected finite values >= 0")
        out.append(v)
    if not out:
        raise ValueError(f"{option}: no values")
    return out


def _main(argv) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_config_arguments(p, task_default="dumbbell")
    p.add_argument("--damping", default="sdf", help="hinge dampings [N m s/rad], comma-separated ('sdf': the model's)")
    p.add_argument("--masses", default="0.005,0.015,0.025,0.035,0.045,0.06", help="constant masses of the trials")
    p.add_argument("--trajectory", type=float, help="the path (default: the middle test trajectory)")
    p.add_argument("--tail", type=int, default=1000, help="steps scored as the hold (default 1000, the dumbbell's hold)")
    p.add_argument("--out", default=str(REPO / "results" / "nonlinearity"), help="output folder")
    args = p.parse_args(argv)
    with checking():
        base = experiment_config(args)
        dampings = _numbers(args.damping, "--damping", allow_sdf=True)
        masses = _numbers(args.masses, "--masses")
        if len(set(masses)) < 3 or max(masses) > MAX_OBJECT_MASS:
            raise ValueError(f"--masses: at least 3 distinct masses in [0, {MAX_OBJECT_MASS:g}]")
        if args.tail < 1:
            raise ValueError("--tail must be >= 1")
        configs = []
        for d in dampings:
            c = experiment_config(args)
            c.scene.hinge_damping = d
            configs.append(resolve(c))
        trajectory = args.trajectory if args.trajectory is not None else sorted(configs[0].test_trajectories)[1]
        out = check_output_folder(args.out, "--out")
    rows = []
    print(f"{base.task} along {trajectory:g}, masses {masses}")
    print(f"{'damping':>10} {'whole: joints 1, 2, 4':>28} {'all':>8} {'hold: joints 1, 2, 4':>28} {'all':>8} "
          f"{'hold hinge range [deg], light / heavy':>40}")
    traces = []
    for d, c in zip(dampings, configs):
        meas = torques_along_path(c, trajectory, masses)
        whole = mass_nonlinearity(masses, meas["torques"])
        hold = mass_nonlinearity(masses, meas["torques"], window=slice(-args.tail, None))
        hinge = meas["hinge"]
        ranges = None if hinge is None else [
            [float(np.degrees(h[-args.tail:].min())), float(np.degrees(h[-args.tail:].max()))] for h in (hinge[0], hinge[-1])]
        damping = c.scene.hinge_damping if d != -1.0 else "sdf"
        row = {"damping": damping, "whole": {k: whole[k] for k in ("relative", "relative_all")},
               "hold": {k: hold[k] for k in ("relative", "relative_all")}, "hold_hinge_deg": ranges,
               "oracle_hand_rmse_m": meas["hand_rmse_m"]}
        rows.append(row)
        traces.append((damping, meas, whole["relative_by_step"]))
        rng = "-" if ranges is None else f"{ranges[0][0]:.0f}..{ranges[0][1]:.0f} / {ranges[1][0]:.0f}..{ranges[1][1]:.0f}"
        print(f"{str(damping):>10} {', '.join(f'{v:.2e}' for v in whole['relative']):>28} {whole['relative_all']:>8.2e} "
              f"{', '.join(f'{v:.2e}' for v in hold['relative']):>28} {hold['relative_all']:>8.2e} {rng:>40}", flush=True)
    doc = {"task": base.task, "trajectory": trajectory, "masses": masses, "tail_steps": args.tail, "rows": rows}
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out / "nonlinearity.json", strict_json_dumps(doc, indent=1))
    _plot(out / "nonlinearity.png", base.task, trajectory, masses, traces)
    print(strict_json_dumps(doc))
    return 0


def _plot(path, task, trajectory, masses, traces):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.4))
    for damping, meas, by_step in traces:
        t = meas["t"]
        axes[0].semilogy(t, np.maximum(by_step, 1e-8), lw=0.8, label=f"b = {damping}")
        if meas["hinge"] is not None:
            axes[1].plot(t, np.degrees(meas["hinge"][0]), lw=0.8, label=f"b = {damping}, m = {masses[0]:g}")
    axes[0].set_xlabel("time [s]")
    axes[0].set_ylabel("residual / mass effect")
    axes[0].set_title(f"{task} {trajectory:g}: torque's distance from g + m h", fontsize=9)
    axes[0].legend(fontsize=7)
    axes[1].set_xlabel("time [s]")
    axes[1].set_ylabel("hinge angle [deg]")
    axes[1].set_title("the swing at the lightest mass", fontsize=9)
    axes[1].legend(fontsize=7)
    save_figure(fig, path)


if __name__ == "__main__":
    sys.exit(main())
