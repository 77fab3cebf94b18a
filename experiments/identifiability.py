#!/usr/bin/env python3
"""Which of the held object's 10 inertial parameters the task's trajectories identify.

    python experiments/identifiability.py --task ball|dumbbell [--excited 2] [--noise 1e-4] [--out FILE.json]
        [--config FILE.yaml] [--set sensing.model=realistic]

For every training and test trajectory of the task (``drake_tactile.trajectories``; the
planned path's q, v, vdot at every 1 ms step) it stacks Drake's exact payload regressor Y
(``drake_tactile.payload_regressor.PayloadRegressor``, pi in the grasp frame about its origin),
scales its columns by reference magnitudes (m_ref = 0.03, h_ref = m_ref r, I_ref = m_ref r^2,
r = 0.03 m the ball radius) and prints: the singular values, the condition number, the
numerical rank at the stated relative tolerance, the base parameters (QR with column
pivoting), and, at the torque noise ``--noise`` [N m], each singular direction's posterior
std over the whole trajectory in reference units (below 0.1: "identified"). ``--excited N``
also analyses the first N excited copies of each training trajectory (the multisine the
learned maps train on). The last line (and ``--out``) is one JSON object.
"""

import argparse
import json
import sys


from drake_tactile.artifacts import atomic_write_text
from drake_tactile.cli import add_config_arguments, checking, experiment_config, run
from drake_tactile.results_folder import check_output_file
from drake_tactile.inertial import PI_NAMES
from drake_tactile.payload_regressor import PayloadRegressor, identifiability, trajectory_samples
from drake_tactile.sensing import resolve_sensing
from drake_tactile.trajectories import excited_trajectory, joint_trajectory, trajectory_names, training_trajectories


def main(argv=None) -> int:
    return run(_main, argv, tool="identifiability")


def _main(argv) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--noise", type=float, default=None,
                   help="torque noise std [N m] for the posterior std (default: the sensing model's torque noise)")
    p.add_argument("--rank-tol", type=float, default=1e-8, help="relative singular-value tolerance of the rank")
    p.add_argument("--excited", type=int, default=0, help="excited copies of each training trajectory to add")
    add_config_arguments(p)
    p.add_argument("--out", default=None, help="write the JSON here too")
    args = p.parse_args(argv)
    with checking():
        cfg = experiment_config(args)
        if args.out:
            check_output_file(args.out, "--out")
    noise = resolve_sensing(cfg.sensing).torque_noise_std if args.noise is None else args.noise
    if not noise > 0:
        raise SystemExit("--noise must be > 0")
    tc = cfg.trajectory
    train = training_trajectories(cfg.task, tc)
    names = sorted(set(trajectory_names(cfg.task, tc)) | set(train))
    cases = []
    for name in names:
        role = "+".join(r for r, inside in (("train", name in train), ("test", True)) if inside)
        cases.append((f"{name:g}", role, joint_trajectory(cfg.task, name, tc)))
    for name in train:
        base = joint_trajectory(cfg.task, name, tc)
        for copy in range(1, args.excited + 1):
            cases.append((f"{name:g}~{copy}", "excited", excited_trajectory(base, cfg.data.excitation, copy)))
    reg = PayloadRegressor(cfg.scene)
    out = {"task": cfg.task, "tau_noise_std": noise, "rank_tolerance": args.rank_tol, "parameters": list(PI_NAMES),
           "trajectories": {}}
    print(f"{cfg.task}: scaled singular values of the stacked payload regressor (m_ref 0.03, r_ref 0.03 m); "
          f"posterior std at tau noise {noise:g} N m in reference units", file=sys.stderr)
    header = f"{'traj':>8} {'role':>10} {'n':>5}  " + " ".join(f"{'s' + str(i):>8}" for i in range(1, 11)) + \
        f"  {'cond':>8} {'rank':>4} {'ident':>5}"
    print(header, file=sys.stderr)
    for label, role, jt in cases:
        X = trajectory_samples(jt)
        Y, _ = reg.regressor_batch(X)
        r = identifiability(Y, rank_tolerance=args.rank_tol, tau_noise_std=noise)
        print(f"{label:>8} {role:>10} {r.n_samples:5d}  " + " ".join(f"{s:8.2e}" for s in r.singular_values)
              + f"  {r.condition_number:8.2e} {r.rank:4d} {r.n_identified:5d}", file=sys.stderr)
        print(f"{'':>26}std: " + " ".join(f"{s:8.2e}" for s in r.direction_std), file=sys.stderr)
        d = r.as_dict()
        d.pop("right_singular_vectors")
        d["role"] = role
        out["trajectories"][label] = d
    last = out["trajectories"][cases[-1][0]]
    print(f"base parameters (rank {last['rank']} at tol {args.rank_tol:g}): {', '.join(last['base_parameters'])}",
          file=sys.stderr)
    print("singular directions of the last trajectory (scaled parameters p' = p / p_ref), weakest last:",
          file=sys.stderr)
    for i, (text, std) in enumerate(zip(last["directions"], last["direction_std"])):
        print(f"  s{i + 1}: std {std:8.2e}  {text}", file=sys.stderr)
    text = json.dumps(out)
    if args.out:
        atomic_write_text(args.out, text + "\n")
    print(text)


if __name__ == "__main__":
    sys.exit(main())
