#!/usr/bin/env python
"""The paper's Fig. 4: the five sensor values during the figure-8 for masses 0.005, 0.01,
0.02, 0.03, projected to 2-D (first two principal components), from saved data.

    python experiments/plot_fig4.py [--trajectory 1.0] [--out results/fig4_sensor_projection.png]
"""

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from drake_tactile.cli import checking, run  # noqa: E402
from drake_tactile.results_folder import check_output_file  # noqa: E402
from drake_tactile.cache import DATA_DIR  # noqa: E402
from drake_tactile.data import collect  # noqa: E402
from drake_tactile.plots import plot_sensor_projection  # noqa: E402


def main(argv=None) -> int:
    return run(_main, argv, tool="plot_fig4")


def _main(argv) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--masses", default="0.005,0.01,0.02,0.03")
    p.add_argument("--trajectory", default="1.0", help="size scale of the eight")
    p.add_argument("--data", default=str(DATA_DIR), help="data/cache directory")
    p.add_argument("--out", default="results/fig4_sensor_projection.png")
    args = p.parse_args(argv)
    with checking():
        check_output_file(args.out, "--out")
        try:
            masses = [float(m) for m in args.masses.split(",")]
        except ValueError:
            raise ValueError(f"--masses {args.masses!r}: expected comma-separated numbers") from None
    paths = collect("ball", masses, [args.trajectory], cache_dir=args.data)
    out = plot_sensor_projection(paths, args.out)
    print(out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
