#!/usr/bin/env python3
"""Write a 3-D replay (a self-contained Meshcat HTML animation) of a saved trial.

    python experiments/replay.py --trace results/ball/traces/tactile_traj1_trial0.npz
    python experiments/replay.py --trace results/dumbbell/traces/dynamics_traj0.45_trial0.npz --out swing.html

The scene is rebuilt from the run's config.yaml (next to traces/, or --config) and the
plant's recorded positions are replayed frame by frame; nothing is re-simulated. Open the
HTML file in a browser (no server needed); append #t=2.5 to its URL to open it paused at
t = 2.5 s.
"""

from drake_tactile.allocator import preload_fast_allocator

if __name__ == "__main__":
    preload_fast_allocator()  # re-executes on a faster malloc if one is installed, before the heavy imports

import argparse
import sys
import time
from pathlib import Path

from drake_tactile.cli import checking, run
from drake_tactile.replay import (check_replay_options, check_trace, check_trace_scene, is_replay, load_trace,
                                  run_config_path, scene_config_of, write_replay)
from drake_tactile.results_folder import check_output_file


def main(argv=None) -> int:
    return run(_main, argv, tool="replay")


def _main(argv) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--trace", required=True, help="a trial's traces/*.npz")
    p.add_argument("--config", help="the run's config.yaml (default: next to the trace's traces/ folder)")
    p.add_argument("--out", help="output HTML (default: <run folder>/replays/<trace name>.html)")
    p.add_argument("--fps", type=float, default=50.0, help="frames per second of simulated time (default 50)")
    p.add_argument("--force-scale", type=float, default=0.4,
                   help="pad-load arrow length per newton [m/N] (default 0.4; 0 draws none)")
    args = p.parse_args(argv)
    trace = Path(args.trace)
    with checking():
        check_replay_options(args.fps, args.force_scale)
        out = Path(args.out) if args.out else trace.resolve().parent.parent / "replays" / f"{trace.stem}.html"
        check_output_file(out, "--out", owned=is_replay)
        arrays = load_trace(trace)
        check_trace(arrays)
        config = Path(args.config) if args.config else run_config_path(trace)
        check_trace_scene(arrays, scene_config_of(config))
    t0 = time.perf_counter()
    path = write_replay(arrays, config, out, fps=args.fps, force_scale=args.force_scale, title=trace.stem)
    print(f"{path} ({path.stat().st_size / 1e6:.2f} MB, {time.perf_counter() - t0:.2f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
