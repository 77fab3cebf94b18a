#!/usr/bin/env python3
"""Per-step cost of each strategy's test diagram against the plant alone (one run, ratios).

    python benchmarks/step_cost.py [--task ball] [--steps 2000] [--repeats 5]
    python benchmarks/step_cost.py --strategies dynamics,tactile --set control.estimator=linearized
    python benchmarks/step_cost.py --period-steps 5,10,20     # the estimators at several N too
    DRAKE_TACTILE_ALLOCATOR=tcmalloc python benchmarks/step_cost.py --plant-only

Every diagram advances in 1 ms chunks with the mass schedule applied between chunks, as a
test trial does (drake_tactile.simulation.run_trial). Baselines: the bare plant (arm torque
input fixed, no sensing) and the station alone (plant + the configured sensing model, arm
torque fixed). Each figure is the minimum over ``--repeats`` rounds, every round running all
the diagrams in turn, so a change of the machine's load hits them alike (ratios in one run).
The process runs on the allocator drake_tactile.allocator picks, as the experiment does
(printed; ``DRAKE_TACTILE_ALLOCATOR=system`` times glibc's malloc). The last line is one
JSON object.
"""

from drake_tactile.allocator import active_allocator, preload_fast_allocator

if __name__ == "__main__":
    preload_fast_allocator()  # re-executes on a faster malloc if one is installed, before the heavy imports

import argparse
import copy
import json
import time

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from drake_tactile.cli import apply_overrides
from drake_tactile.config import ExperimentConfig
from drake_tactile.models import prepare_models
from drake_tactile.resolve import resolve
from drake_tactile.trials import mass_schedule
from drake_tactile.pid import hold_torque
from drake_tactile.scene import build_scene, set_object_mass, settled_state
from drake_tactile.simulation import run_trial
from drake_tactile.station import make_station
from drake_tactile.rig import build_rig, reset_rig
from drake_tactile.strategies import check_strategy
from drake_tactile.trajectories import joint_trajectory


def _time_interleaved(subjects: dict, n: int, repeats: int) -> dict:
    """us/step of each subject (reset(), advance(n)): the minimum over ``repeats`` rounds, each
    round running every subject once in turn (a change of the machine's load hits all alike)."""
    best = {name: np.inf for name in subjects}
    for _ in range(repeats):
        for name, (reset, advance) in subjects.items():
            reset()
            t0 = time.perf_counter()
            advance(n)
            best[name] = min(best[name], (time.perf_counter() - t0) / n * 1e6)
    return {name: float(v) for name, v in best.items()}


def bare_plant(cfg, q0, masses):
    """The bare plant (no sensing), the arm held still at ``q0`` by its gravity torque:
    (simulator, reset(), set_mass(k)) with reset() settling the object at ``masses[0]`` and
    set_mass(k) applying ``masses[k]`` between steps (the baseline of the step-cost benchmarks)."""
    builder = DiagramBuilder()
    scene = build_scene(builder, cfg.scene)
    sim = Simulator(builder.Build())

    def reset():
        ctx = sim.get_mutable_context()
        ctx.SetTime(0.0)
        pc = scene.plant.GetMyMutableContextFromRoot(ctx)
        m = set_object_mass(scene, pc, masses[0])
        scene.plant.SetPositionsAndVelocities(pc, settled_state(cfg.scene, q0, m))
        scene.plant.get_actuation_input_port(scene.arm).FixValue(pc, hold_torque(scene, pc))
        sim.Initialize()

    def set_mass(k):
        set_object_mass(scene, scene.plant.GetMyMutableContextFromRoot(sim.get_mutable_context()), masses[k])

    return sim, reset, set_mass


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--task", default="ball")
    p.add_argument("--steps", type=int, default=2000)
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="config override, e.g. control.estimator=linearized (repeatable)")
    p.add_argument("--strategies", help="comma-separated subset (default: all of the task's)")
    p.add_argument("--period-steps", metavar="N1,N2,...",
                   help="also time every estimating strategy at each of these control.estimator_period_steps "
                        "(rows 'strategy@N'), in the same interleaved rounds")
    p.add_argument("--plant-only", action="store_true",
                   help="only the bare plant and the station (no maps needed), e.g. to compare allocators "
                        "or to profile the plant: perf record python benchmarks/step_cost.py --plant-only")
    args = p.parse_args()
    cfg = ExperimentConfig(task=args.task)
    apply_overrides(cfg, args.set)
    if args.strategies:
        cfg.strategies = [x.strip() for x in args.strategies.split(",") if x.strip()]
    cfg = resolve(cfg)
    if args.plant_only:
        cfg.strategies = []
    models = prepare_models(cfg, progress=False)[0] if cfg.strategies else None
    jt = joint_trajectory(cfg.task, cfg.test_trajectories[-1], cfg.trajectory)
    n = min(args.steps, jt.n_steps)
    masses = mass_schedule(cfg, jt.n_steps)

    plant_sim, reset_plant, plant_mass = bare_plant(cfg, jt.q0(), masses)

    def advance_plant(steps):
        for k in range(steps):
            plant_mass(k)
            plant_sim.AdvanceTo((k + 1) * cfg.scene.time_step)

    subjects = {"plant_alone": (reset_plant, advance_plant)}

    # The station alone (plant + sensing), its actuation fixed.
    builder = DiagramBuilder()
    station = make_station(builder, cfg.scene, cfg.sensing)
    station_sim = Simulator(builder.Build())

    def reset_station():
        ctx = station_sim.get_mutable_context()
        ctx.SetTime(0.0)
        tau_hold = station.reset(ctx, jt.q0(), masses[0], seed=0)
        station.GetInputPort("arm.actuation").FixValue(station.system.GetMyMutableContextFromRoot(ctx), tau_hold)
        station_sim.Initialize()

    subjects["station_alone"] = (reset_station, lambda steps: run_trial(
        station_sim, station, steps, lambda k, t: masses[k]))
    variants = [(strategy, strategy, cfg) for strategy in cfg.strategies]
    for N in ([int(x) for x in args.period_steps.split(",")] if args.period_steps else []):
        cfg_n = copy.deepcopy(cfg)
        cfg_n.control.estimator_period_steps = N
        # the linearized Kalman filter (control.estimator=linearized) runs every step whatever N
        variants += [(f"{s}@{N}", s, cfg_n) for s in cfg.strategies if check_strategy(s).estimates_mass
                     and not (s in ("dynamics", "tactile") and cfg.control.estimator == "linearized")]
    for name, strategy, cfg_v in variants:
        rig = build_rig(strategy, cfg_v, jt, models)
        subjects[name] = (lambda rig=rig, cfg_v=cfg_v: reset_rig(rig, cfg_v, masses[0], seed=0),
                          lambda steps, rig=rig: run_trial(rig.simulator, rig.station, steps,
                                                           lambda k, t: masses[k]))
    results = _time_interleaved(subjects, n, args.repeats)
    base = results["plant_alone"]
    allocator = active_allocator()
    print(f"allocator: {allocator} (DRAKE_TACTILE_ALLOCATOR=system for glibc's)")
    print(f"bare plant: {base:.1f} us a step (every figure below is from the same run)")
    print(f"{'diagram':>22} {'us/step':>9} {'added us/step':>14} {'added / plant':>14}")
    for k, v in results.items():
        print(f"{k:>22} {v:9.1f} {v - base:14.1f} {(v - base) / base:14.2f}")
    print(json.dumps({"task": cfg.task, "steps": n, "allocator": allocator, "bare_plant_us_per_step": base,
                      "us_per_step": results, "added_us_per_step": {k: v - base for k, v in results.items()},
                      "added_over_plant": {k: (v - base) / base for k, v in results.items()}}))


if __name__ == "__main__":
    main()
