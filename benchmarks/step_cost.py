#!/usr/bin/env python3
"""Per-step cost of each strategy's test diagram against the plant alone (one run, ratios).

    python benchmarks/step_cost.py [--task ball] [--steps 2000] [--repeats 3]
    python benchmarks/step_cost.py --strategies dynamics,tactile --set control.estimator=linearized

Every diagram advances in 1 ms chunks with the mass schedule applied between chunks, as a
test trial does (drake_tactile.simulation.run_trial). Baselines: the plant alone (arm
torque input fixed) and the plant + Drake PidController (the training rig's loop). The
last line is one JSON object.
"""

import argparse
import json
import time

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from drake_tactile.config import ExperimentConfig, apply_cli_overrides
from drake_tactile.experiment import mass_schedule, prepare_models, resolve
from drake_tactile.scene import build_scene
from drake_tactile.simulation import reset_to_rest, run_trial
from drake_tactile.strategies import build_test_rig, initialize_rig
from drake_tactile.trajectories import joint_trajectory


def _time(simulator, scene, n, masses, repeats, reset):
    best = []
    for _ in range(repeats):
        reset()
        t0 = time.perf_counter()
        run_trial(simulator, scene, n, lambda k, t: masses[k])
        best.append((time.perf_counter() - t0) / n * 1e6)
    return float(np.median(best))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--task", default="ball")
    p.add_argument("--steps", type=int, default=2000)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="config override, e.g. control.estimator=linearized (repeatable)")
    p.add_argument("--strategies", help="comma-separated subset (default: all of the task's)")
    args = p.parse_args()
    cfg = ExperimentConfig(task=args.task)
    apply_cli_overrides(cfg, args.set)
    if args.strategies:
        cfg.strategies = [x.strip() for x in args.strategies.split(",") if x.strip()]
    cfg = resolve(cfg)
    models, _ = prepare_models(cfg, progress=False)
    jt = joint_trajectory(cfg.task, cfg.test_trajectories[-1], cfg.trajectory)
    n = min(args.steps, jt.n_steps)
    masses = mass_schedule(cfg, jt.n_steps)

    # The plant alone, the arm held by a constant (gravity) torque.
    builder = DiagramBuilder()
    scene = build_scene(builder, cfg.scene)
    diagram = builder.Build()
    sim = Simulator(diagram)

    def reset_plant():
        _, pc, tau_hold = reset_to_rest(sim, scene, jt.q0(), masses[0])
        scene.plant.get_actuation_input_port(scene.arm).FixValue(pc, tau_hold)
        sim.Initialize()

    results = {"plant_alone": _time(sim, scene, n, masses, args.repeats, reset_plant)}
    for strategy in cfg.strategies:
        rig = build_test_rig(strategy, cfg.scene, jt, models, cfg.control, cfg.pid, true_masses=masses)
        results[strategy] = _time(rig.simulator, rig.scene, n, masses, args.repeats,
                                  lambda: initialize_rig(rig, masses[0], cfg.control))
    base = results["plant_alone"]
    print(f"{'diagram':>14} {'us/step':>9} {'added us/step':>14} {'x plant':>8}")
    for k, v in results.items():
        print(f"{k:>14} {v:9.1f} {v - base:14.1f} {v / base:8.2f}")
    print(json.dumps({"task": cfg.task, "steps": n, "us_per_step": results,
                      "added_us_per_step": {k: v - base for k, v in results.items()}}))


if __name__ == "__main__":
    main()
