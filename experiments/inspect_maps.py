#!/usr/bin/env python3
"""Checks the learned maps against Drake's physics (drake_tactile.map_checks).

    python experiments/inspect_maps.py --task ball [--set learning.torque_excited_copies=0]

Prints, per labelled torque map and test trajectory, the learned d tau_j / d vdot_j over
the true one (median, min, max over 24 points); for the direct map the learned
d tau / d s_i over the pads' static physics, and its nMSE on PID data of the test
trajectories it was not trained on (e.g. the dumbbell's middle line). Models come from the cache (trained if
missing, like run_diagram.py). The last line is one JSON object.
"""

import argparse
import math
import json
import sys

import numpy as np

from drake_tactile.config import MAX_OBJECT_MASS
from drake_tactile.cli import add_config_arguments, checking, experiment_config, run
from drake_tactile.dataset import load_dataset
from drake_tactile.models import prepare_models
from drake_tactile.resolve import collection_configs, resolve
from drake_tactile.learning import nmse
from drake_tactile.map_checks import inertia_identification, sensor_gain_check


def main(argv=None) -> int:
    return run(_main, argv, tool="inspect_maps")


def _main(argv) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_config_arguments(p)
    p.add_argument("--no-direct", action="store_true", help="skip the direct map's checks")
    p.add_argument("--masses", default="0.01,0.03,0.05",
                   help="contexts of the held-out-trajectory PID data (direct map generalisation)")
    args = p.parse_args(argv)
    with checking():
        cfg = experiment_config(args)
        cfg.strategies = ["dynamics"] + ([] if args.no_direct else ["direct"])
        cfg = resolve(cfg)
        try:
            masses = [float(m) for m in args.masses.split(",")]
        except ValueError:
            raise ValueError(f"--masses {args.masses!r}: expected comma-separated numbers") from None
        if not all(math.isfinite(m) and 0 <= m <= MAX_OBJECT_MASS for m in masses):
            raise ValueError(f"--masses {args.masses!r}: expected masses in [0, {MAX_OBJECT_MASS:g}]")
    models, _ = prepare_models(cfg)
    out = {"task": cfg.task, "inertia_ratio": {}, "sensor_gain_ratio": {}}
    m1, m2 = cfg.learning.m1, cfg.learning.m2
    for m, reg in ((m1, models.torque.reg1), (m2, models.torque.reg2)):
        for tr in cfg.test_trajectories:
            r = inertia_identification(cfg, reg, m, tr)
            med, lo, hi = np.median(r, 0), r.min(0), r.max(0)
            out["inertia_ratio"][f"m{m:g}_traj{tr:g}"] = {"median": med.tolist(), "min": lo.tolist(), "max": hi.tolist()}
            print(f"torque map m={m:g}, trajectory {tr:g}: learned/true d tau/d vdot per joint, median "
                  f"{np.round(med, 3).tolist()} (min {np.round(lo, 3).tolist()}, max {np.round(hi, 3).tolist()})",
                  file=sys.stderr)
    if not args.no_direct:
        for tr in cfg.training_trajectories:
            ds = load_dataset(cfg.task, [0.03], [tr], collection_configs(cfg), progress=False)
            r = sensor_gain_check(cfg, models.direct, ds.contexts[0]["s"], tr)
            out["sensor_gain_ratio"][f"traj{tr:g}"] = {"median": np.median(r, 0).tolist(), "min": r.min(0).tolist(),
                                                       "max": r.max(0).tolist()}
            print(f"direct map, trajectory {tr:g}: learned/physical d tau/d s per pad, median "
                  f"{np.round(np.median(r, 0), 2).tolist()}", file=sys.stderr)
        # Generalisation: PID data on the test trajectories the map was not trained on.
        out["direct_nmse_untrained_trajectories"] = {}
        for tr in [t for t in cfg.test_trajectories if t not in cfg.training_trajectories]:
            ds = load_dataset(cfg.task, masses, [tr], collection_configs(cfg, "direct"), progress=False)
            X = np.vstack([ds.xs(i) for i in range(len(masses))])
            Y = np.vstack([c["tau"] for c in ds.contexts])
            err = nmse(Y, models.direct.predict(X)).tolist()
            out["direct_nmse_untrained_trajectories"][f"traj{tr:g}"] = err
            print(f"direct map on trajectory {tr:g} (not trained on; PID data at masses {masses}): nMSE "
                  f"{np.round(err, 4).tolist()}", file=sys.stderr)
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
