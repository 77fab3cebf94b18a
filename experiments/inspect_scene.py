#!/usr/bin/env python3
"""Scene report: is the physics sane? (grip, sensor linearity, force balance, swing, cost)

    python experiments/inspect_scene.py --task ball [--json] [--config FILE] [--set scene.pad_stiffness=2000]

Prints a table; with --json, also one JSON object on the last line. The checks and the
test motion are documented in drake_tactile/inspection.py.
"""

import argparse
import json
import sys

from drake_tactile.cli import add_config_arguments, checking, experiment_config, run
from drake_tactile.resolve import resolve
from drake_tactile.inspection import InspectionConfig, inspect_scene


def main(argv=None) -> int:
    return run(_main, argv, tool="inspect_scene")


def _main(argv) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--json", action="store_true", help="end with one JSON object on the last line")
    add_config_arguments(parser)
    args = parser.parse_args(argv)
    with checking():
        config = resolve(experiment_config(args))
    scene_config = config.scene
    print(f"inspecting the {args.task} scene ...", file=sys.stderr)
    result = inspect_scene(scene_config, InspectionConfig())
    width = max(len(k) for k in result)
    for key, value in result.items():
        shown = f"{value:.6g}" if isinstance(value, float) else str(value)
        print(f"{key:<{width}}  {shown}")
    if args.json:
        print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
