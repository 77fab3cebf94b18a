#!/usr/bin/env python3
"""The velocity and acceleration estimates of one realistic trial against the truth.

    python experiments/estimates_figure.py results/ball_realistic --strategy dynamics \\
        --trajectory 0.95 --out docs/estimates_realistic.png

Reads a run's saved trace (nothing is run): the trial of a Kalman pathway run with the
matched filter on (``control.observation_filter_hz`` > 0, the realistic default) logs the
measured positions, the station's causal sample and the matched filter's sample. Draws v and a
of one joint four ways: the truth, the station's causal estimate, the offline zero-phase
estimate the strategy's maps train on (``learning.sensor_input_filter_hz`` for ``tactile``,
``learning.torque_input_filter_hz`` otherwise, or --offline-hz) and what the Kalman filter
reads; the legend gives each estimate's RMS error over the trial. With noisy sensors a logged
reading is one noise draw behind the one the filters read (docs/strategies.md), so the causal
and matched curves are the filters' up to that draw. Exit codes: drake_tactile/cli.py.
"""

import argparse
import sys
from pathlib import Path

import numpy as np
import yaml

from drake_tactile.results_folder import check_output_file
from drake_tactile.cli import InputError, checking, run


def main(argv=None) -> int:
    return run(_main, argv, tool="estimates_figure")


def _trace_trajectory(path: Path, strategy: str) -> float:
    return float(path.name[len(strategy) + len("_traj"):].split("_trial")[0])


def _main(argv) -> int:
    from drake_tactile.figures import estimate_series, plot_estimates

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("run", type=Path, help="a run folder (experiments/run_diagram.py --out)")
    ap.add_argument("--strategy", default="dynamics")
    ap.add_argument("--trajectory", type=float, default=None, help="default: the smallest the run has a trace of")
    ap.add_argument("--trial", type=int, default=0)
    ap.add_argument("--joint", type=int, default=2, help="1-based joint number (default 2)")
    ap.add_argument("--window", default="1.0,1.6", help="time window drawn [s], START,END")
    ap.add_argument("--offline-hz", type=float, default=None,
                    help="default: the run's input filter of the strategy's maps")
    ap.add_argument("--out", type=Path, default=Path("docs/estimates_realistic.png"))
    args = ap.parse_args(argv)
    with checking():
        check_output_file(args.out, "--out")
        cfg_path = args.run / "config.yaml"
        if not cfg_path.is_file():
            raise InputError(f"{args.run} is not a run folder (no config.yaml)")
        cfg = yaml.safe_load(cfg_path.read_text())
        if args.trajectory is None:
            found = sorted((args.run / "traces").glob(f"{args.strategy}_traj*_trial{args.trial}.npz"),
                           key=lambda p: _trace_trajectory(p, args.strategy))
            if not found:
                raise InputError(f"{args.run} has no trace of {args.strategy}, trial {args.trial}")
            trace_path = found[0]
        else:
            trace_path = args.run / "traces" / f"{args.strategy}_traj{args.trajectory:g}_trial{args.trial}.npz"
            if not trace_path.is_file():
                raise InputError(f"no trace {trace_path}")
        trajectory = _trace_trajectory(trace_path, args.strategy)
        kind = "sensor" if args.strategy == "tactile" else "torque"
        offline_hz = args.offline_hz if args.offline_hz is not None else float(cfg["learning"][f"{kind}_input_filter_hz"])
        if not offline_hz > 0:
            raise InputError(f"the run's {kind} maps train on the causal samples (input filter {offline_hz:g}); "
                             "give --offline-hz")
        try:
            window = tuple(float(v) for v in args.window.split(","))
        except ValueError:
            window = ()
        if len(window) != 2 or not window[0] < window[1]:
            raise InputError(f"--window must be START,END with START < END, got {args.window!r}")
        dt = float(cfg["scene"]["plant"]["time_step"])
        trace = dict(np.load(trace_path))
        n_joints = trace["v_arm"].shape[1] if "v_arm" in trace else 0
        if not 1 <= args.joint <= n_joints:
            raise InputError(f"--joint must be 1 .. {n_joints}, got {args.joint}")
        try:
            series = estimate_series(trace, dt, offline_hz)
        except ValueError as err:
            raise InputError(f"{trace_path}: {err}") from err
        if not np.any((series["t"] >= window[0]) & (series["t"] <= window[1])):
            raise InputError(f"--window {args.window} holds no step of the trial "
                             f"({series['t'][0]:g} .. {series['t'][-1]:g} s)")
    hz = cfg["control"]["observation_filter_hz"]
    title = (f"{args.run.name}: {args.strategy}, trajectory {trajectory:g}, trial {args.trial}; "
             f"offline {offline_hz:g} Hz zero-phase, matched filter 2 x {hz:g} Hz")
    print(plot_estimates(series, args.out, joint=args.joint - 1, window=window, title=title))
    return 0


if __name__ == "__main__":
    sys.exit(main())
