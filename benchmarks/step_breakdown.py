#!/usr/bin/env python3
"""Where a control step's time goes: variants of the same diagrams, interleaved, and the
Python pieces of the loop timed alone.

    python benchmarks/step_breakdown.py [--task ball] [--steps 1000] [--repeats 5]
        [--strategies dynamics,tactile,direct,oracle] [--no-profile]

Diagram variants (min over ``--repeats`` rounds; each round runs every variant once, in
turn, so a change of the machine's load hits all of them alike):

* ``one_advance``: one ``AdvanceTo`` over all steps, the mass left alone;
* ``per_step``: one ``AdvanceTo`` per 1 ms step, the mass left alone;
* ``per_step_mass``: as a test trial (``run_trial``): the scheduled mass set before every step;
* ``per_step_plant_mass``: the same with only the plant's mass set, not the station's
  ``object.mass`` source (what that source's parameter change costs);

for the bare plant, the station (plant + sensing), the station with the trial's three
loggers, the station with the same signals through one Multiplexer and one logger, and each
strategy's test rig. Then the Python callbacks per step and their
self-time (cProfile, which inflates the absolute times; read the counts and the ranking),
and the pieces timed alone: each LWPR ``predict_one``, the Kalman update's model evaluation
the Python way and fused, the DirectMap prediction, the oracle's torque, and
``Station.set_object_mass``. The last line is one JSON object.
"""

from drake_tactile.allocator import preload_fast_allocator

if __name__ == "__main__":
    preload_fast_allocator()  # re-executes on a faster malloc if one is installed, before the heavy imports

import argparse
import cProfile
import json
import pstats
import time

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput, Multiplexer

from drake_tactile.cli import apply_overrides
from drake_tactile.config import ExperimentConfig
from drake_tactile.models import prepare_models
from drake_tactile.resolve import resolve
from drake_tactile.trials import mass_schedule
from drake_tactile.simulation import run_trial
from drake_tactile.station import make_station
from drake_tactile.rig import build_rig, reset_rig
from drake_tactile.scene import set_object_mass
from drake_tactile.systems.kalman import kalman_mass_update, lwpr_kalman_update
from drake_tactile.trajectories import joint_trajectory
from step_cost import bare_plant  # benchmarks/ is the script directory


def _per_call_us(fn, n=3000, repeats=5):
    fn()
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        best = min(best, (time.perf_counter() - t0) / n * 1e6)
    return float(best)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--task", default="ball")
    p.add_argument("--steps", type=int, default=1000)
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--strategies", default="dynamics,tactile,direct,oracle")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    p.add_argument("--no-profile", action="store_true")
    args = p.parse_args()
    cfg = ExperimentConfig(task=args.task)
    apply_overrides(cfg, args.set)
    cfg.strategies = [x.strip() for x in args.strategies.split(",") if x.strip()]
    cfg = resolve(cfg)
    models, _ = prepare_models(cfg, progress=False)
    jt = joint_trajectory(cfg.task, cfg.test_trajectories[-1], cfg.trajectory)
    n = min(args.steps, jt.n_steps)
    masses = mass_schedule(cfg, jt.n_steps)
    dt = cfg.scene.time_step

    # name -> (simulator, reset(), set_mass(k) or None)
    subjects = {}
    stations = {}  # id(simulator) -> its Station (for the plant-mass-only variant)

    plant_sim, reset_plant, plant_mass = bare_plant(cfg, jt.q0(), masses)
    subjects["plant"] = (plant_sim, reset_plant, plant_mass)

    for name, logs in (("station", None), ("station+logs", "three"), ("station+1 log", "one")):
        builder = DiagramBuilder()
        station = make_station(builder, cfg.scene, cfg.sensing)
        logged = [station.GetOutputPort(port) for port in ("plant.state", "tactile.s", "arm.torque_measured")]
        if logs == "three":
            for port in logged:
                LogVectorOutput(port, builder, dt)
        elif logs == "one":  # the same signals through one Multiplexer and one logger
            mux = builder.AddSystem(Multiplexer([port.size() for port in logged]))
            for i, port in enumerate(logged):
                builder.Connect(port, mux.get_input_port(i))
            LogVectorOutput(mux.get_output_port(0), builder, dt)
        sim = Simulator(builder.Build())

        def reset_station(sim=sim, station=station):
            ctx = sim.get_mutable_context()
            ctx.SetTime(0.0)
            tau = station.reset(ctx, jt.q0(), masses[0], seed=0)
            station.GetInputPort("arm.actuation").FixValue(station.system.GetMyMutableContextFromRoot(ctx), tau)
            sim.Initialize()

        subjects[name] = (sim, reset_station,
                          lambda k, sim=sim, station=station: station.set_object_mass(sim.get_mutable_context(), masses[k]))
        stations[id(sim)] = station

    rigs = {}
    for s in cfg.strategies:
        rig = rigs[s] = build_rig(s, cfg, jt, models)
        stations[id(rig.simulator)] = rig.station
        subjects[s] = (rig.simulator, lambda rig=rig: reset_rig(rig, cfg, masses[0], seed=0),
                       lambda k, rig=rig: rig.station.set_object_mass(rig.simulator.get_mutable_context(), masses[k]))

    def one_advance(sim, set_mass):
        sim.AdvanceTo(n * dt)

    def per_step(sim, set_mass):
        for k in range(n):
            sim.AdvanceTo((k + 1) * dt)

    def per_step_mass(sim, set_mass):
        for k in range(n):
            set_mass(k)
            sim.AdvanceTo((k + 1) * dt)

    def per_step_plant_mass(sim, set_mass):
        # the plant's mass only, the station's ``object.mass`` source left alone (what that
        # source's parameter change costs; not a valid trial: the source goes stale)
        root = sim.get_mutable_context()
        station = stations.get(id(sim))
        plant_context = station.plant_context(root) if station is not None else None
        for k in range(n):
            if station is not None:
                set_object_mass(station.scene, plant_context, masses[k])
            else:
                set_mass(k)
            sim.AdvanceTo((k + 1) * dt)

    variants = {"one_advance": one_advance, "per_step": per_step, "per_step_mass": per_step_mass,
                "per_step_plant_mass": per_step_plant_mass}
    best = {(s, v): np.inf for s in subjects for v in variants}
    for _ in range(args.repeats):
        for s, (sim, reset, set_mass) in subjects.items():
            for v, fn in variants.items():
                reset()
                t0 = time.perf_counter()
                fn(sim, set_mass)
                best[s, v] = min(best[s, v], (time.perf_counter() - t0) / n * 1e6)
    base = best["plant", "per_step_mass"]
    print(f"us/step (min of {args.repeats}); 'added' = per_step_mass minus the bare plant's per_step_mass; "
          "'+plant mass': the plant's mass set, not the station's object.mass source")
    print(f"{'diagram':>16} {'one_advance':>12} {'per_step':>9} {'+mass':>9} {'+plant mass':>12} {'added':>8}")
    table = {}
    for s in subjects:
        row = {v: best[s, v] for v in variants}
        row["added"] = row["per_step_mass"] - base
        table[s] = row
        print(f"{s:>16} {row['one_advance']:12.1f} {row['per_step']:9.1f} {row['per_step_mass']:9.1f} "
              f"{row['per_step_plant_mass']:12.1f} {row['added']:8.1f}")

    profile = {}
    if not args.no_profile:
        for s, rig in rigs.items():
            reset_rig(rig, cfg, masses[0], seed=0)
            pr = cProfile.Profile()
            pr.enable()
            run_trial(rig.simulator, rig.station, n, lambda k, t: masses[k])
            pr.disable()
            rows = sorted(((tt, nc, f"{f.split('/')[-1]}:{line}({fn})")
                           for (f, line, fn), (cc, nc, tt, ct, callers) in pstats.Stats(pr).stats.items()),
                          reverse=True)
            profile[s] = [{"function": name, "calls_per_step": nc / n, "self_us_per_step": tt / n * 1e6}
                          for tt, nc, name in rows[:12]]
            print(f"--- {s}: top Python-visible functions (cProfile; calls/step, self us/step inflated)")
            for tt, nc, name in rows[:12]:
                print(f"   {nc / n:6.2f}  {tt / n * 1e6:8.1f}  {name}")

    pieces = {}
    rng = np.random.default_rng(0)
    x9 = jt.path.p[:1].ravel()  # placeholder shape check below
    x9 = rigs[next(iter(rigs))].x_desired[n // 2] if rigs else np.zeros(9)
    for kind in ("torque", "sensor"):
        model = getattr(models, kind)
        if model is None:
            continue
        pieces[f"{kind}.reg1.predict_one"] = _per_call_us(lambda: model.reg1.predict_one(x9))
        pieces[f"{kind}.reg2.predict_one"] = _per_call_us(lambda: model.reg2.predict_one(x9))
        y = model.predict(x9, 0.02)

        def python_update(model=model, y=y):
            g, h, c1, c2 = model.components(x9)
            return kalman_mass_update(0.02, 1e-4, y, g, h, model.variance_from_conf(c1, c2, 0.02), 1e-9)

        pieces[f"{kind}.kalman_update_python"] = _per_call_us(python_update)
        if model.lwpr_pair() is not None:
            work = model.work_buffers()
            pieces[f"{kind}.kalman_update_fused"] = _per_call_us(lambda model=model, y=y, work=work: lwpr_kalman_update(
                *model.lwpr_pair()[:2], x9, y, 0.02, 1e-4, 1e-9, *model.lwpr_pair()[2:], model.noise_var, *work))
    if models.direct is not None:
        z = np.concatenate([x9, rng.normal(0, 1e-3, 5)])
        pieces["direct.predict_one"] = _per_call_us(lambda: models.direct.predict_one(z))
    for s, rig in rigs.items():
        ctx = rig.simulator.get_mutable_context()
        reset_rig(rig, cfg, masses[0], seed=0)
        pieces[f"{s}.station.set_object_mass"] = _per_call_us(lambda rig=rig, ctx=ctx: rig.station.set_object_mass(ctx, 0.02))
        if s == "oracle":
            oracle = rig.diagram.GetSubsystemByName("oracle")
            state = rig.station.GetOutputPort("plant.state").Eval(rig.station.system.GetMyContextFromRoot(ctx))
            flip = [0.02, 0.021]
            pieces["oracle.torque (mass changed)"] = _per_call_us(
                lambda: oracle.torque(x9, state, flip.reverse() or flip[0]))
        if s == "direct":
            dmap = rig.diagram.GetSubsystemByName("direct_map")
            dctx = dmap.GetMyContextFromRoot(ctx)

            def direct_fresh(dmap=dmap, dctx=dctx):
                dmap._last_z = None
                return dmap._prediction(dctx)

            pieces["direct_map._prediction (fresh input)"] = _per_call_us(direct_fresh)
    print("--- pieces timed alone (us per call, min of 5 x 3000)")
    for k, v in pieces.items():
        print(f"   {v:8.2f}  {k}")
    print(json.dumps({"task": cfg.task, "steps": n, "us_per_step": table, "profile": profile, "pieces_us": pieces}))


if __name__ == "__main__":
    main()
