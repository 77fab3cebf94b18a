#!/usr/bin/env python3
"""Records (or compares against) every strategy's trial outputs for one trajectory and seed.

    python benchmarks/record_trials.py --out /tmp/ref.npz            # record
    python benchmarks/record_trials.py --compare /tmp/ref.npz         # compare
    python benchmarks/record_trials.py --task dumbbell --set sensing.model=realistic --out ...

Used to check that a speed change leaves behaviour unchanged: the traces of
drake_tactile.experiment.run_test_trial (applied torque, hand path, sensor values, mass
estimate, oracle torque) and its metrics, per strategy, max abs difference.
"""

from drake_tactile.allocator import preload_fast_allocator

if __name__ == "__main__":
    preload_fast_allocator()  # re-executes on a faster malloc if one is installed, before the heavy imports

import argparse

import numpy as np

from drake_tactile.cli import apply_overrides
from drake_tactile.config import ExperimentConfig
from drake_tactile.models import prepare_models
from drake_tactile.resolve import resolve
from drake_tactile.trials import run_test_trial

METRICS = ("ee_tracking_rmse_m", "ee_tracking_max_m", "torque_rmse_vs_oracle", "mass_nmse")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--task", default="ball")
    p.add_argument("--trial", type=int, default=1)
    p.add_argument("--steps", type=int, default=0, help="0: the whole trajectory")
    p.add_argument("--out")
    p.add_argument("--compare")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="config override, e.g. sensing.model=realistic (repeatable)")
    args = p.parse_args()
    cfg = ExperimentConfig(task=args.task, test_steps=args.steps)
    apply_overrides(cfg, args.set)
    cfg = resolve(cfg)
    models, _ = prepare_models(cfg, progress=False)
    traj = cfg.test_trajectories[0]
    rows = {}
    for s in cfg.strategies:
        rec, traces = run_test_trial(cfg, models, s, traj, args.trial)
        for k, v in traces.items():
            rows[f"{s}/{k}"] = np.asarray(v)
        for k in METRICS:
            rows[f"{s}/metric_{k}"] = np.asarray(np.nan if rec[k] is None else rec[k])
        print(f"{s:>12}: wall {rec['wall_s']:.2f} s, ee rmse {rec['ee_tracking_rmse_m']:.6e}, "
              f"tau rmse vs oracle {rec['torque_rmse_vs_oracle']:.6e}", flush=True)
    if args.out:
        np.savez(args.out, **rows)
    if args.compare:
        ref = np.load(args.compare)
        worst = 0.0
        for k in sorted(ref.files):
            a, b = ref[k], rows[k]
            if a.size == 0 or (np.isnan(a).all() and np.isnan(b).all()):
                continue
            d = float(np.nanmax(np.abs(a - b)))
            scale = float(np.nanmax(np.abs(a)))
            worst = max(worst, d / scale if scale > 0 else d)
            print(f"{k:>40}: max|diff| {d:.3e} (max|ref| {scale:.3e})")
        print(f"worst relative difference: {worst:.3e}")


if __name__ == "__main__":
    main()
