#!/usr/bin/env python3
"""The floor of Python in the control loop: per-step cost of trivial Python systems added to
the station alone (the same 1 ms chunks and mass schedule as benchmarks/step_cost.py).

    python benchmarks/python_floor.py [--task ball] [--steps 1000] [--repeats 7]

Variants (each against the station alone, arm torque from a source):

  py_output        one Python LeafSystem output, recomputed every step (time-dependent), that
                   feeds the arm torque and does nothing else
  py_output_x2     two of them in series
  py_update        one Python periodic discrete update (1 ms) that does nothing
  py_touch_<KB>    the py_output callback summing a <KB> KiB array (memory traffic in Python:
                   compare the added cost with the sum's own, hot, cost printed beside it)

Runs are interleaved and the minimum over repeats is reported (the machine is shared). The last
line is one JSON object.
"""

from drake_tactile.allocator import preload_fast_allocator

if __name__ == "__main__":
    preload_fast_allocator()  # re-executes on a faster malloc if one is installed, before the heavy imports

import argparse
import json
import time
import timeit

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import ConstantVectorSource

from drake_tactile.config import ExperimentConfig
from drake_tactile.resolve import resolve
from drake_tactile.trials import mass_schedule
from drake_tactile.simulation import run_trial
from drake_tactile.station import make_station
from drake_tactile.trajectories import joint_trajectory


class PyOutput(LeafSystem):
    """y = u (or a constant without input); recomputed whenever time changes."""

    def __init__(self, n, kb=0.0, with_input=False):
        super().__init__()
        self._a = np.ones(max(1, int(kb * 1024 / 8))) if kb else None
        self._u = self.DeclareVectorInputPort("u", n) if with_input else None
        self._y = np.zeros(n)
        pre = {self.time_ticket()} | ({self._u.ticket()} if with_input else set())
        self.DeclareVectorOutputPort("y", n, self._calc, prerequisites_of_calc=pre)

    def _calc(self, context, output):
        if self._a is not None:
            self._a.sum()
        output.SetFromVector(self._u.Eval(context) if self._u is not None else self._y)


class PyUpdate(LeafSystem):
    def __init__(self, dt):
        super().__init__()
        self.DeclareDiscreteState(1)
        self.DeclarePeriodicDiscreteUpdateEvent(dt, 0.0, self._update)

    def _update(self, context, discrete_state):
        pass


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--task", default="ball")
    p.add_argument("--steps", type=int, default=1000)
    p.add_argument("--repeats", type=int, default=7)
    args = p.parse_args()
    cfg = resolve(ExperimentConfig(task=args.task))
    jt = joint_trajectory(cfg.task, cfg.test_trajectories[-1], cfg.trajectory)
    masses = mass_schedule(cfg, jt.n_steps)
    n_steps = min(args.steps, jt.n_steps)
    dt = cfg.scene.time_step
    touches = (64, 256, 1024)

    def build(variant):
        builder = DiagramBuilder()
        station = make_station(builder, cfg.scene, cfg.sensing)
        tau = station.GetInputPort("arm.actuation")
        src = builder.AddSystem(ConstantVectorSource(np.zeros(3)))
        out = src.get_output_port()
        if variant.startswith("py_output"):
            for _ in range(2 if variant.endswith("x2") else 1):
                s = builder.AddSystem(PyOutput(3, with_input=True))
                builder.Connect(out, s.get_input_port())
                out = s.get_output_port()
        elif variant.startswith("py_touch_"):
            s = builder.AddSystem(PyOutput(3, kb=float(variant.rsplit("_", 1)[1]), with_input=True))
            builder.Connect(out, s.get_input_port())
            out = s.get_output_port()
        elif variant == "py_update":
            builder.AddSystem(PyUpdate(dt))
        builder.Connect(out, tau)
        diagram = builder.Build()
        return station, diagram, Simulator(diagram), src

    variants = ["station_alone", "py_output", "py_output_x2", "py_update"] + [f"py_touch_{kb}" for kb in touches]
    rigs = {v: build(v) for v in variants}
    times = {v: [] for v in variants}
    for _ in range(args.repeats):
        for v, (station, diagram, sim, src) in rigs.items():
            ctx = sim.get_mutable_context()
            ctx.SetTime(0.0)
            diagram.SetDefaultContext(ctx)
            tau_hold = station.reset(ctx, jt.q0(), masses[0], seed=0)
            src.get_mutable_source_value(src.GetMyMutableContextFromRoot(ctx)).SetFromVector(tau_hold)
            sim.Initialize()
            t0 = time.perf_counter()
            run_trial(sim, station, n_steps, lambda k, t: masses[k])
            times[v].append((time.perf_counter() - t0) / n_steps * 1e6)
    best = {v: float(np.min(t)) for v, t in times.items()}
    base = best["station_alone"]
    print(f"{'variant':>14} {'us/step':>9} {'added':>8}  note")
    for v, t in best.items():
        note = ""
        if v.startswith("py_touch_"):
            a = np.ones(int(float(v.rsplit("_", 1)[1]) * 1024 / 8))
            note = f"(the sum alone, hot: {timeit.timeit(a.sum, number=2000) / 2000 * 1e6:.1f} us)"
        print(f"{v:>14} {t:9.1f} {t - base:8.1f}  {note}")
    print(json.dumps({"task": cfg.task, "steps": n_steps, "us_per_step_min": best,
                      "added_us_per_step": {k: v - base for k, v in best.items()}}))


if __name__ == "__main__":
    main()
