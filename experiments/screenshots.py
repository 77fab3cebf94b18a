#!/usr/bin/env python3
"""Screenshots of a ball replay, a dumbbell replay (mid-swing), any registered task's replay
and a results page, taken in headless Chromium with the same functions
as tests/test_browser.py (and the same not-blank check).

    python experiments/screenshots.py --out docs --results results/ball
    python experiments/screenshots.py --out docs --strategy tactile --results results/ball
    python experiments/screenshots.py --out docs --tasks TASK --trace TASK=results/TASK/traces/T.npz

Each replay is of one full test trial (the task's last test trajectory, trial 0) of
``--strategy``, run here (its learned maps come from the cache, or are trained), unless
``--ball-trace`` / ``--dumbbell-trace`` / ``--trace TASK=PATH`` give a saved trace of a results
folder. The ball is shown at the moment of its largest hand error, the dumbbell when its bar
is swung furthest from where it started hanging, an object whose mass distribution moves
half way along its travel. Prints each replay's size and the time to write
it; the last line is JSON.
"""

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from drake_tactile.cli import checking, run
from drake_tactile.results_folder import check_output_folder
from drake_tactile.browser import find_chromium, pixels_unlike, read_png, replay_screenshot, screenshot
from drake_tactile.config import ExperimentConfig
from drake_tactile.replay import load_trace, run_config_path, write_replay


def _trial(task: str, strategy: str):
    from drake_tactile.models import prepare_models
    from drake_tactile.resolve import resolve
    from drake_tactile.trials import run_test_trial

    config = resolve(ExperimentConfig(task=task, strategies=[strategy]))
    models, _ = prepare_models(config)
    trajectory = config.test_trajectories[-1]
    _, trace = run_test_trial(config, models, strategy, trajectory, 0)
    return trace, config, f"{task} · {strategy} · trajectory {trajectory:g} · trial 0"


def _moment(task: str, trace: dict) -> float:
    """The time shown: an object whose mass distribution moves (a trace with ``shift``) half
    way along its travel; a swinging one (``hinge``) at its widest swing away from its
    starting (hanging) angle during the motion; otherwise the largest hand error."""
    t = trace["t"]
    if "shift" in trace:
        shift = np.asarray(trace["shift"], dtype=float)
        return float(t[:len(shift)][np.argmin(np.abs(shift - 0.5 * shift.max()))])
    if "hinge" not in trace:
        return float(t[np.argmax(np.linalg.norm(trace["p"] - trace["p_d"], axis=1))])
    moving = t <= 5.0
    return float(t[moving][np.argmax(np.abs(trace["hinge"][moving] - trace["hinge"][0]))])


def _shrink(png: Path, max_kb: int) -> None:
    """Re-encodes ``png`` with a 256-colour palette if it is larger than ``max_kb``."""
    if png.stat().st_size <= max_kb * 1024:
        return
    from PIL import Image

    with Image.open(png) as img:
        img.convert("RGB").quantize(256, method=Image.Quantize.MEDIANCUT).save(png, optimize=True)


def main(argv=None) -> int:
    return run(_main, argv, tool="screenshots")


def _main(argv) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", default="docs", help="folder for the PNGs (default docs/)")
    p.add_argument("--strategy", default="pid_low_gain", help="strategy of the replayed trials (default pid_low_gain)")
    p.add_argument("--ball-trace", help="a saved ball trace (traces/*.npz of a results folder) instead of a new trial")
    p.add_argument("--dumbbell-trace", help="a saved dumbbell trace instead of a new trial")
    p.add_argument("--trace", action="append", default=[], metavar="TASK=PATH",
                   help="a saved trace of any registered task instead of a new trial (repeatable)")
    p.add_argument("--tasks", default="ball,dumbbell",
                   help="the tasks whose replays to capture, comma-separated (default ball,dumbbell)")
    p.add_argument("--results", help="a results folder whose index.html to capture as results_page.png")
    p.add_argument("--max-kb", type=int, default=300, help="re-encode larger PNGs with a palette (default 300)")
    args = p.parse_args(argv)
    from drake_tactile.tasks import task_names

    traces = dict.fromkeys(task_names())
    traces.update(ball=args.ball_trace, dumbbell=args.dumbbell_trace)
    for given in args.trace:
        task, sep, path = given.partition("=")
        if not sep or task not in traces or not path:
            print(f"error: --trace {given!r}: expected TASK=PATH with TASK one of {', '.join(traces)}", file=sys.stderr)
            return 2
        traces[task] = path
    tasks = [t.strip() for t in args.tasks.split(",") if t.strip()]
    unknown = [t for t in tasks if t not in traces]
    if unknown:
        print(f"error: --tasks: unknown task(s) {', '.join(unknown)}; choose from {', '.join(traces)}", file=sys.stderr)
        return 2
    if find_chromium() is None:
        print("error: no Chromium found (apt-get install chromium, or set $CHROMIUM)", file=sys.stderr)
        return 2
    with checking():
        out = check_output_folder(args.out, "--out")
    out.mkdir(parents=True, exist_ok=True)
    report = {}
    with tempfile.TemporaryDirectory() as tmp:
        for task in tasks:
            given = traces[task]
            if given:
                trace, config, title = load_trace(given), run_config_path(given), Path(given).stem
            else:
                trace, config, title = _trial(task, args.strategy)
            t0 = time.perf_counter()
            html = write_replay(trace, config, Path(tmp) / f"{task}.html", title=title)
            seconds = time.perf_counter() - t0
            moment = _moment(task, trace)
            png = out / f"replay_{task}.png"
            shot = replay_screenshot(html, png, t=moment)
            _shrink(png, args.max_kb)
            report[task] = {"steps": int(len(trace["t"])), "replay_bytes": html.stat().st_size,
                            "write_seconds": round(seconds, 2), "shown_at_s": moment, "arm_pixels": shot["arm"],
                            "object_pixels": shot["object"], "png_bytes": png.stat().st_size}
            print(f"{task}: {len(trace['t'])} steps -> replay {html.stat().st_size / 1e6:.2f} MB in {seconds:.2f} s; "
                  f"{png} at t = {moment:.2f} s ({shot['arm']} arm px, {shot['object']} object px)")
            if not shot["visible"]:
                print(f"error: the {task} replay's 3-D view looks blank: {shot}", file=sys.stderr)
                return 1
    if args.results:
        index = Path(args.results) / "index.html"
        if not index.is_file():
            print(f"error: no {index}", file=sys.stderr)
            return 2
        png = screenshot(index, out / "results_page.png", size=(1250, 1500))
        _shrink(png, args.max_kb)
        share = float(pixels_unlike(read_png(png), (255, 255, 255), tol=30).mean())
        report["results_page"] = {"png_bytes": png.stat().st_size, "non_white_share": round(share, 4)}
        print(f"results page: {png} ({share:.1%} non-white pixels)")
    print(json.dumps(report))
    return 0


if __name__ == "__main__":
    sys.exit(main())
