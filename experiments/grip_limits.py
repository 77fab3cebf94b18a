#!/usr/bin/env python3
"""The largest external push the grip holds, per direction.

    python experiments/grip_limits.py --task ball [--mass 0.03] [--config FILE] [--set ...]

The arm is locked at the first test trajectory's start pose, the object settled at
``--mass``; a constant world-frame force on the held body's centre (the station's
``object.external_force``) is applied for 0.3 s. A push is held when the object stays
within ``control.object_loss_m`` of the grasp centre (drake_tactile.inspection.grip_limit:
bisection to 0.01 N). Prints a table; the last line is one JSON object.
"""

from drake_tactile.allocator import preload_fast_allocator

if __name__ == "__main__":
    preload_fast_allocator()  # re-executes on a faster malloc if one is installed, before the heavy imports

import argparse
import json
import sys

from drake_tactile.cli import add_config_arguments, experiment_config, run
from drake_tactile.resolve import resolve
from drake_tactile.inspection import grip_limit
from drake_tactile.trajectories import joint_trajectory

DIRECTIONS = {"+x": (1, 0, 0), "-x": (-1, 0, 0), "+y": (0, 1, 0), "-y": (0, -1, 0), "+z": (0, 0, 1),
              "-z": (0, 0, -1)}


def main(argv=None) -> int:
    return run(_main, argv, tool="grip_limits")


def _main(argv) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--mass", type=float, default=0.03)
    add_config_arguments(p)
    args = p.parse_args(argv)
    cfg = resolve(experiment_config(args))
    q0 = joint_trajectory(cfg.task, cfg.test_trajectories[0], cfg.trajectory).q0()
    weight = args.mass * 9.81
    out = {}
    print(f"{'direction':>9} {'largest push held [N]':>22} {'x weight':>9}")
    for name, d in DIRECTIONS.items():
        f = grip_limit(cfg.scene, q0, d, args.mass, bound_m=cfg.control.object_loss_m)
        out[name] = f
        print(f"{name:>9} {f:>22.2f} {f / weight:>9.1f}", flush=True)
    print(json.dumps({"task": cfg.task, "mass": args.mass, "pose": q0.tolist(), "bound_m": cfg.control.object_loss_m,
                      "largest_push_held_N": out}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
