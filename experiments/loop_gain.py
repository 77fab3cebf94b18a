#!/usr/bin/env python3
"""The closed loop of a strategy, measured along one test trial (drake_tactile/loop_gain.py).

    python experiments/loop_gain.py --task dumbbell --strategy direct --trajectory 0.55
    python experiments/loop_gain.py --task ball --strategy direct --every 25
    python experiments/loop_gain.py --plot results/loop_gain/dumbbell_direct_0.55   # redraw from the saved arrays
    python experiments/loop_gain.py --table results/loop_gain/dumbbell_direct_0.55 ...  # docs/direct_map.md's table

At every --every-th step of the trial: the whole diagram's one-step modes (spectral radius,
and the largest |lambda| of the modes that alternate sign step to step), the station's
impulse response from arm.actuation to tactile.s, the strategy's d tau / d s (the direct
maps) against the pads' physical kappa J_G^T R E^T, and the Nyquist loop gains of both;
beside the trial's torque jitter |tau_k - (tau_{k-1} + tau_{k+1}) / 2|. Writes
OUT/loop_gain.npz (every array), OUT/loop_gain.json (summary) and OUT/loop_gain.png.
"""

from drake_tactile.allocator import preload_fast_allocator

if __name__ == "__main__":
    preload_fast_allocator()  # re-executes on a faster malloc if one is installed, before the heavy imports

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from drake_tactile.artifacts import atomic_write, atomic_write_text, strict_json_dumps
from drake_tactile.results_folder import check_output_folder
from drake_tactile.cli import add_config_arguments, checking, experiment_config, run
from drake_tactile.models import prepare_models
from drake_tactile.resolve import resolve
from drake_tactile.loop_gain import analyse_trial, summarize_analysis
from drake_tactile.plots import plot_loop_gain
from drake_tactile.strategies import REGISTRY

REPO = Path(__file__).resolve().parent.parent


def main(argv=None) -> int:
    return run(_main, argv, tool="loop_gain")


def _main(argv) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--strategy", default="direct")
    p.add_argument("--trajectory", type=float, help="default: the task's middle test trajectory")
    p.add_argument("--trial", type=int, default=0)
    p.add_argument("--every", type=int, default=50, help="analyse every N-th step (default 50)")
    p.add_argument("--response-steps", type=int, default=40, help="impulse response length (default 40)")
    p.add_argument("--out", help="output folder (default results/loop_gain/<task>_<strategy>_<trajectory>)")
    p.add_argument("--plot", metavar="FOLDER", help="only redraw FOLDER/loop_gain.png from its loop_gain.npz")
    p.add_argument("--table", nargs="+", metavar="FOLDER", help="only print a markdown table of saved analyses")
    add_config_arguments(p, task_default="dumbbell")
    args = p.parse_args(argv)
    if args.table:
        with checking("--table"):
            print(summary_table([json.loads((Path(d) / "loop_gain.json").read_text()) for d in args.table]))
        return 0
    if args.plot:
        with checking("--plot"):
            data = dict(np.load(Path(args.plot) / "loop_gain.npz"))
        print(plot_loop_gain(data, Path(args.plot) / "loop_gain.png"))
        return 0
    with checking():
        config = experiment_config(args)
        config.strategies = [args.strategy]
        config = resolve(config)
        trajectory = args.trajectory if args.trajectory is not None else sorted(config.test_trajectories)[1]
        if args.every < 1 or args.response_steps < 1:
            raise ValueError("--every and --response-steps must be >= 1")
        out = Path(args.out) if args.out else REPO / "results" / "loop_gain" / \
            f"{config.task}_{args.strategy}_{trajectory:g}"
        check_output_folder(out, "--out")
    models, _ = prepare_models(config)
    sensitivity = REGISTRY[args.strategy].sensitivity
    t0 = time.perf_counter()
    data = analyse_trial(config, models, args.strategy, trajectory, args.trial, every=args.every,
                         response_steps=args.response_steps,
                         sensitivity=None if sensitivity is None else sensitivity(models),
                         progress=lambda k: print(f"\r  step {k}", end="", file=sys.stderr, flush=True))
    print(file=sys.stderr)
    summary = summarize_analysis(data)
    summary.update(task=config.task, strategy=args.strategy, trajectory=trajectory, trial=args.trial,
                   every=args.every, wall_s=time.perf_counter() - t0)
    out.mkdir(parents=True, exist_ok=True)
    atomic_write(out / "loop_gain.npz", lambda f: np.savez(f, **data))
    atomic_write_text(out / "loop_gain.json", strict_json_dumps(summary, indent=1))
    plot_loop_gain(data, out / "loop_gain.png", title=f"{config.task} {args.strategy}, trajectory {trajectory:g}")
    print(json.dumps(summary))
    return 0


def summary_table(rows: list[dict]) -> str:
    """The loop table of docs/direct_map.md: one row per analysis, from its loop_gain.json."""
    def fmt(v, spec=".3g"):
        return "-" if v is None else format(v, spec)

    lines = ["| task, line | strategy | torque jitter s.d., last / first 2000 steps, joint 2 [N m] | chatter onset [s] "
             "| spectral radius, max (at [s], [Hz]) / steps with a growing mode | Nyquist loop gain, learned / physical "
             "d tau/d s | \\|d tau/d s\\| learned / physical, median | support (largest RF activation), median / "
             "steps below the cutoff |", "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    for r in rows:
        dt = 1e-3
        onset = None if r.get("chatter_onset_step") is None else r["chatter_onset_step"] * dt
        lines.append(
            f"| {r['task']} {r['trajectory']:g} | {r['strategy']} | {fmt(r['jitter_sd_last'][1])} / "
            f"{fmt(r['jitter_sd_first'][1])} | {fmt(onset)} | {r['spectral_radius_max']:.4f} "
            f"({r['spectral_radius_max_step'] * dt:.2f}, {r.get('spectral_radius_max_hz', 0):.0f}) / "
            f"{100 * r['growing_fraction']:.0f} % | {fmt(r.get('nyquist_learned_max'), '.2g')} / "
            f"{fmt(r.get('nyquist_physical_max'), '.2g')} | {fmt(r.get('sensitivity_ratio_median'), '.2f')} | "
            f"{fmt(r.get('support_median'), '.2g')} / {100 * r.get('unsupported_fraction', 0):.0f} % |")
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())
