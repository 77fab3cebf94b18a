#!/usr/bin/env python3
"""What the gripper's pads can read of the held object's wrench: the rank of their wrench map.

    python experiments/pad_wrench.py [--radius 0.03] [--bar 0.06]

Prints, for the scene's five pads on the held sphere, the rank and singular values of their
wrench map W (drake_tactile.pad_wrench: forces and moments about the grasp centre the pads'
normal forces make), and for three changes: a sixth pad on the sphere; a sixth pad pressing
on a bar along the grasp frame's +x, ``--bar`` metres from the centre; pads that also read
their two tangential force components. The last line is one JSON object.
"""

import argparse
import json
import math
import sys

import numpy as np
from pydrake.systems.framework import DiagramBuilder

from drake_tactile.cli import checking, run
from drake_tactile.config import SceneConfig
from drake_tactile.pad_wrench import pad_contact_points, wrench_map, wrench_rank
from drake_tactile.scene import build_scene


def main(argv=None) -> int:
    return run(_main, argv, tool="pad_wrench")


def _main(argv) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--radius", type=float, default=0.03, help="the held sphere's radius [m] (default 0.03)")
    p.add_argument("--bar", type=float, default=0.06, help="where a pad on a bar presses [m] (default 0.06)")
    args = p.parse_args(argv)
    with checking():
        if not (math.isfinite(args.radius) and args.radius > 0 and math.isfinite(args.bar) and args.bar > 0):
            raise ValueError("--radius and --bar must be finite and > 0")
    pads = build_scene(DiagramBuilder(), SceneConfig(task="ball")).pad_axes_G
    points = pad_contact_points(pads, args.radius)
    cases = {
        "five pads on the sphere (the scene)": wrench_map(pads, points),
        "a sixth pad on the sphere (along G's y)": wrench_map(np.vstack([pads, [0, 1, 0]]),
                                                              pad_contact_points(np.vstack([pads, [0, 1, 0]]),
                                                                                 args.radius)),
        f"a sixth pad on a bar, {args.bar:g} m along G's +x (pushing along G's y)": wrench_map(
            np.vstack([pads, [0, 1, 0]]), np.vstack([points, [args.bar, -0.004, 0.0]])),
        "five pads reading their tangential forces too": wrench_map(pads, points, tangential=True),
    }
    out = {}
    print(f"{'pads':>66} {'rank':>4}  singular values")
    for name, W in cases.items():
        rank, s = wrench_rank(W)
        moment = float(np.abs(W[3:]).max())
        out[name] = {"rank": rank, "singular_values": s.tolist(), "largest_moment_entry_m": moment}
        print(f"{name:>66} {rank:>4}  {', '.join(f'{v:.3g}' for v in s)}  (moment rows up to {moment:.3g} m)")
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
