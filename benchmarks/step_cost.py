#!/usr/bin/env python3
"""Per-step cost of each strategy's test diagram against the plant alone (one run, ratios).

    python benchmarks/step_cost.py [--task ball] [--steps 2000] [--repeats 5]
    python benchmarks/step_cost.py --strategies dynamics,tactile --set control.estimator=linearized
    python benchmarks/step_cost.py --period-steps 5,10,20     # the estimators at several N too
    python benchmarks/step_cost.py --batch 1,2,4,8            # each strategy's batched rig at K = 1, 2, 4, 8
    DRAKE_TACTILE_ALLOCATOR=tcmalloc python benchmarks/step_cost.py --plant-only

Every diagram advances in 1 ms chunks with the mass schedule applied between chunks, as a
test trial does (drake_tactile.simulation.run_trial). Baselines: the bare plant (arm torque
input fixed, no sensing) and the station alone (plant + the configured sensing model, arm
torque fixed). Each figure is the minimum over ``--repeats`` rounds, every round running all
the diagrams in turn, so a change of the machine's load hits them alike (ratios in one run).
With ``--batch``, every strategy (and the bare plant, K copies in one plant) is also timed as
a batched rig of K trials (drake_tactile/rig.py's ``build_batch_rig``: the last test
trajectory, seeds 0 .. K-1, stepped by ``drake_tactile.simulation.run_batch``); its figure is
the us per *trial-step* (a whole step's time over K) and its ratio to the same run's
single-copy bare plant.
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
from drake_tactile.scene import (build_scene, build_scenes, copy_state_indices, inertia_parameter_groups, set_object_mass,
                                 set_objects_context, settled_state)
from drake_tactile.simulation import run_batch, run_trial
from drake_tactile.station import make_station, make_stations
from drake_tactile.rig import build_batch_rig, build_rig, reset_batch, reset_rig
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
    p.add_argument("--batch", metavar="K1,K2,...",
                   help="also time each strategy's batched rig of K trials (rows 'strategy xK', us per trial-step)")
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
    batch_sizes = [int(x) for x in args.batch.split(",")] if args.batch else []
    per_step_of = {}
    for K in batch_sizes:
        subjects[f"plant_alone x{K}"] = _batched_plant(cfg, jt, masses, K)
        subjects[f"station_alone x{K}"] = _batched_station(cfg, jt, masses, K)
        per_step_of[f"plant_alone x{K}"] = per_step_of[f"station_alone x{K}"] = K
        for strategy in cfg.strategies:
            subjects[f"{strategy} x{K}"] = _batched_rig(strategy, cfg, jt, models, masses, K)
            per_step_of[f"{strategy} x{K}"] = K
    results = _time_interleaved(subjects, n, args.repeats)
    results = {k: v / per_step_of.get(k, 1) for k, v in results.items()}
    base = results["plant_alone"]
    allocator = active_allocator()
    print(f"allocator: {allocator} (DRAKE_TACTILE_ALLOCATOR=system for glibc's)")
    print(f"bare plant: {base:.1f} us a step (every figure below is from the same run)")
    print(f"{'diagram':>22} {'us/step':>9} {'added us/step':>14} {'added / plant':>14}")
    for k, v in results.items():
        if k not in per_step_of:
            print(f"{k:>22} {v:9.1f} {v - base:14.1f} {(v - base) / base:14.2f}")
    if batch_sizes:
        print(f"batched rigs: us per trial-step (a step of the whole batch over K) / the single-copy bare plant")
        names = ["plant_alone", "station_alone"] + list(cfg.strategies)
        print(f"{'diagram':>22} " + " ".join(f"{'K=' + str(K):>15}" for K in batch_sizes))
        for name in names:
            cells = [results[f"{name} x{K}"] for K in batch_sizes]
            print(f"{name:>22} " + " ".join(f"{v:7.1f} ({v / base:4.2f}x)" for v in cells))
    print(json.dumps({"task": cfg.task, "steps": n, "allocator": allocator, "bare_plant_us_per_step": base,
                      "us_per_step": results, "added_us_per_step": {k: v - base for k, v in results.items()},
                      "added_over_plant": {k: (v - base) / base for k, v in results.items()},
                      "batch_sizes": batch_sizes,
                      "per_trial_step_over_plant": {k: results[k] / base for k in per_step_of}}))


def _batched_rig(strategy, cfg, jt, models, masses, K):
    """(reset, advance) of a batched rig of K trials of ``strategy`` on ``jt`` (seeds 0 .. K-1)."""
    batch = build_batch_rig(strategy, [cfg] * K, [jt] * K, models)
    stations = [lane.station for lane in batch.lanes]

    def reset():
        reset_batch(batch, [cfg] * K, [masses[0]] * K, list(range(K)))

    return reset, lambda steps: run_batch(batch.simulator, stations, [steps] * K, [lambda k, t: masses[k]] * K)


def _batched_station(cfg, jt, masses, K):
    """(reset, advance) of the station with K copies (their sensing included), each arm's
    actuation fixed at its holding torque."""
    builder = DiagramBuilder()
    stations = make_stations(builder, cfg.scene, cfg.sensing, K)
    sim = Simulator(builder.Build())

    def reset():
        ctx = sim.get_mutable_context()
        ctx.SetTime(0.0)
        stations[0].system.SetDefaultContext(stations[0].system.GetMyMutableContextFromRoot(ctx))
        for k, station in enumerate(stations):
            tau_hold = station.reset(ctx, jt.q0(), masses[0], seed=k, defaults=False)
            station.GetInputPort("arm.actuation").FixValue(station.system.GetMyMutableContextFromRoot(ctx), tau_hold)
        sim.Initialize()

    return reset, lambda steps: run_batch(sim, stations, [steps] * K, [lambda k, t: masses[k]] * K)


def _batched_plant(cfg, jt, masses, K):
    """(reset, advance) of the bare plant with K copies (no sensing), each arm held still by
    its gravity torque and the K masses set every step with one parameter change
    (``scene.set_objects_context``, as a batched trial sets them)."""
    builder = DiagramBuilder()
    scenes = build_scenes(builder, cfg.scene, K)
    plant = scenes[0].plant
    sim = Simulator(builder.Build())
    x1 = None

    def reset():
        nonlocal x1
        ctx = sim.get_mutable_context()
        ctx.SetTime(0.0)
        pc = plant.GetMyMutableContextFromRoot(ctx)
        x = plant.GetPositionsAndVelocities(pc)
        for scene in scenes:
            m = set_object_mass(scene, pc, masses[0])
            x[copy_state_indices(scene, scenes[0])] = settled_state(cfg.scene, jt.q0(), m)
        plant.SetPositionsAndVelocities(pc, x)
        for scene in scenes:
            plant.get_actuation_input_port(scene.arm).FixValue(pc, hold_torque(scene, pc))
        sim.Initialize()

    groups = [inertia_parameter_groups(plant, s.object_bodies) for s in scenes]

    def advance(steps):
        pc = plant.GetMyMutableContextFromRoot(sim.get_mutable_context())
        for k in range(steps):
            set_objects_context(scenes, pc, [masses[k]] * K, [0.0] * K, groups)
            sim.AdvanceTo((k + 1) * cfg.scene.time_step)

    return reset, advance


if __name__ == "__main__":
    main()
