#!/usr/bin/env python3
"""Per-call cost of the payload regressor's implementations and of the model-based filters'
per-step arithmetic (drake_tactile.payload_regressor, systems/inertial_estimator.py,
drake_tactile.tactile_physics).

    python benchmarks/regressor_cost.py [--calls 300] [--repeats 7]

Timed at 20 states of the big eight (each call a new state, so Drake's caches are cold as
in the loop), the minimum over ``--repeats`` interleaved rounds (the machine is shared):

  regressor[newton_euler|inverse_dynamics|autodiff]   Y(x) and tau_arm(x)
  tau_arm                                             tau_arm(x) alone (one inverse dynamics)
  ekf_update[1 pass]                                  one EKF update (given Y, tau_arm)
  tactile_physics.whitened                            y, h of the pads' force balance at (x, s)

The last line is one JSON object of microseconds per call.
"""

import argparse
import json
import time

import numpy as np

from drake_tactile.config import SceneConfig
from drake_tactile.inertial import sphere_pi
from drake_tactile.payload_regressor import METHODS, PayloadRegressor
from drake_tactile.systems.inertial_estimator import default_prior, ekf_update, DEFAULT_OMEGA
from drake_tactile.tactile_physics import TactilePhysics
from drake_tactile.trajectories import joint_trajectory


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--calls", type=int, default=300)
    p.add_argument("--repeats", type=int, default=7)
    args = p.parse_args()
    reg = PayloadRegressor()
    tp = TactilePhysics(SceneConfig())
    jt = joint_trajectory("ball", 1.0)
    X = np.array([jt.desired(t) for t in np.linspace(0.5, 4.5, 20)])
    Ys = [reg.regressor(x) for x in X]
    theta, P = default_prior()
    Om = np.diag(DEFAULT_OMEGA)
    r = np.full(3, 1e-6)
    s = -tp.pad_rest * 0.99
    pi = sphere_pi(0.03)
    cases = {f"regressor[{m}]": (lambda m=m: [reg.regressor(x, m) for x in X]) for m in METHODS}
    cases["tau_arm"] = lambda: [reg.tau_arm(x) for x in X]
    cases["ekf_update[1 pass]"] = lambda: [ekf_update(theta, P, Y @ pi + t, Y, t, r, Om) for Y, t in Ys]
    cases["tactile_physics.whitened"] = lambda: [tp.whitened(x, s) for x in X]
    best = {k: np.inf for k in cases}
    for _ in range(args.repeats):
        for name, fn in cases.items():
            n = max(1, args.calls // len(X)) if "autodiff" not in name else max(1, args.calls // (4 * len(X)))
            t0 = time.perf_counter()
            for _ in range(n):
                fn()
            best[name] = min(best[name], (time.perf_counter() - t0) / (n * len(X)) * 1e6)
    for name, us in best.items():
        print(f"{name:>34}: {us:8.1f} us/call")
    print(json.dumps({k: round(v, 2) for k, v in best.items()}))


if __name__ == "__main__":
    main()
