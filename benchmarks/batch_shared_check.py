#!/usr/bin/env python3
"""A batched rig with its strategy's shared systems against the same batch built lane by lane.

    python benchmarks/batch_shared_check.py --task ball --steps 600 --strategies dynamics,tactile,fused
    python benchmarks/batch_shared_check.py --task dumbbell --set sensing.model=realistic

For each strategy with an ``add_batch`` (drake_tactile/strategies.py's ``@batched``: one
system serving all K lanes, e.g. the Kalman filter), runs one batch of the three test
trajectories (trials 0, 1, 2) twice: as registered, and with ``add_batch`` switched off (each
lane its own systems, ``add`` lane by lane). Prints per strategy whether every trace of every
lane is bit for bit the same; exit 1 if one is not. Uses the task's trained maps (cached).
"""

import argparse
import dataclasses
import sys

import numpy as np

from drake_tactile import strategies
from drake_tactile.cli import apply_overrides
from drake_tactile.config import ExperimentConfig
from drake_tactile.models import prepare_models
from drake_tactile.resolve import resolve
from drake_tactile.trials import run_test_batch


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--task", default="ball")
    p.add_argument("--steps", type=int, default=600)
    p.add_argument("--strategies", default="", help="comma-separated (default: every strategy with an add_batch)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    args = p.parse_args()
    cfg = ExperimentConfig(task=args.task, test_steps=args.steps)
    apply_overrides(cfg, args.set)
    cfg = resolve(cfg)
    names = [s for s in args.strategies.split(",") if s] or [
        s for s in strategies.strategies_for(cfg.task) if strategies.REGISTRY[s].add_batch is not None]
    models = prepare_models(cfg, progress=False)[0]
    jobs = [(tr, k) for k, tr in enumerate(cfg.test_trajectories)]
    bad = 0
    for name in names:
        spec = strategies.REGISTRY[name]
        shared = run_test_batch(cfg, models, name, jobs)
        strategies.REGISTRY[name] = dataclasses.replace(spec, add_batch=None)
        try:
            lanes = run_test_batch(cfg, models, name, jobs)
        finally:
            strategies.REGISTRY[name] = spec
        same = all(np.array_equal(a[key], b[key]) for (_, a), (_, b) in zip(shared, lanes) for key in a)
        bad += not same
        print(f"{name}: {'bit for bit the same' if same else 'DIFFERENT'} ({len(jobs)} lanes, {args.steps} steps)")
    sys.exit(1 if bad else 0)


if __name__ == "__main__":
    main()
