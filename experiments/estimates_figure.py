#!/usr/bin/env python3
"""The velocity and acceleration estimates of one realistic trial against the truth.

    python experiments/estimates_figure.py results/ball_realistic --strategy dynamics \\
        --trajectory 0.95 --out docs/estimates_realistic.png

Reads a run's saved trace (nothing is run): the trial of a Kalman pathway run with the
matched filter on (``control.observation_filter_hz`` > 0, the realistic default) logs the
measured positions, the station's causal sample and the matched filter's sample. Draws v and a
of one joint four ways: the truth, the station's causal estimate, the offline zero-phase
estimate the maps train on (``learning.torque_input_filter_hz`` of the run, or --offline-hz)
and what the Kalman filter reads; the legend gives each estimate's RMS error over the trial.
"""

import argparse
import sys
from pathlib import Path

import numpy as np
import yaml

from drake_tactile.figures import estimate_series, plot_estimates


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("run", type=Path, help="a run folder (experiments/run_diagram.py --out)")
    ap.add_argument("--strategy", default="dynamics")
    ap.add_argument("--trajectory", type=float, default=None, help="default: the first the run has a trace of")
    ap.add_argument("--trial", type=int, default=0)
    ap.add_argument("--joint", type=int, default=2, help="1-based joint number (default 2)")
    ap.add_argument("--window", default="1.0,1.6", help="time window drawn [s], START,END")
    ap.add_argument("--offline-hz", type=float, default=None, help="default: the run's learning.torque_input_filter_hz")
    ap.add_argument("--out", type=Path, default=Path("docs/estimates_realistic.png"))
    args = ap.parse_args(argv)
    cfg_path = args.run / "config.yaml"
    if not cfg_path.is_file():
        print(f"error: {args.run} is not a run folder (no config.yaml)", file=sys.stderr)
        return 2
    cfg = yaml.safe_load(cfg_path.read_text())
    if args.trajectory is None:
        found = sorted((args.run / "traces").glob(f"{args.strategy}_traj*_trial{args.trial}.npz"))
        if not found:
            print(f"error: {args.run} has no trace of {args.strategy}, trial {args.trial}", file=sys.stderr)
            return 2
        trace_path = found[0]
        trajectory = float(trace_path.name[len(args.strategy) + 5:].split("_trial")[0])
    else:
        trajectory = args.trajectory
        trace_path = args.run / "traces" / f"{args.strategy}_traj{trajectory:g}_trial{args.trial}.npz"
    if not trace_path.is_file():
        print(f"error: no trace {trace_path}", file=sys.stderr)
        return 2
    offline_hz = args.offline_hz if args.offline_hz is not None else float(cfg["learning"]["torque_input_filter_hz"])
    if offline_hz <= 0:
        print("error: the run trains on the causal samples; give --offline-hz", file=sys.stderr)
        return 2
    try:
        window = tuple(float(v) for v in args.window.split(","))
        assert len(window) == 2 and window[0] < window[1]
    except (ValueError, AssertionError):
        print(f"error: --window must be START,END with START < END, got {args.window!r}", file=sys.stderr)
        return 2
    dt = float(cfg["scene"]["plant"]["time_step"])
    try:
        series = estimate_series(dict(np.load(trace_path)), dt, offline_hz)
    except ValueError as err:
        print(f"error: {trace_path}: {err}", file=sys.stderr)
        return 2
    hz = cfg["control"]["observation_filter_hz"]
    title = (f"{args.run.name}: {args.strategy}, trajectory {trajectory:g}, trial {args.trial}; "
             f"offline {offline_hz:g} Hz zero-phase, matched filter 2 x {hz:g} Hz")
    out = plot_estimates(series, args.out, joint=args.joint - 1, window=window, title=title)
    print(out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
