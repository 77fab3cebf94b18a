"""DAgger-style data aggregation for the direct map (closed-loop covariate shift).

The direct map (sec. 5; ``learning.direct``) is trained on PID data, but in closed loop it
drives the arm to states the PID never visited. Round r = 1 .. R here runs the ``direct``
strategy's own test rig (:func:`~drake_tactile.rig.build_rig`) with the map of
round r - 1 on the **training** trajectories only, under the experiment's mass schedule
(``config.schedule``: the states the learned controller visits at test, mass changing
during the motion), ``learning.direct_dagger_trials`` trials per trajectory, each seeded
from the experiment's seed and the recording's key (so never a test trial's seed). Every
step gives a correctly labelled sample of the inverse dynamics at a state the learned
controller visits, recorded exactly as the PID data are (drake_tactile/data.py): the
station's ``arm.sample`` (q^, v^, a^ of step k), ``tactile.s`` at the step's end and, as the
label, ``arm.torque_measured`` (the torque the arm received in step k, feed-forward + PD
feedback, as the torque sensors read it: the label the PID data carry). No expert is
needed. The map of round r is then trained **from scratch** on the aggregate (the PID data
and every recorded round; the paper's split in each file: even samples train, odd ones
test): the model is a function of its data set alone, the data are shuffled together, and
LWPR's forgetting (``final_lambda``) does not weigh the last round over the PID data. Every
round's map has the same LWPR parameters, including the input and output normalisation,
which stays that of round 0 (the PID training data's ranges; :func:`round_params`): the
closed-loop data span wider ranges, and normalising by them would widen every receptive
field, so the rounds would differ in resolution as well as in data.

Pushes (``config.disturbance``) are not applied while recording: the maps train without
them, as the PID data do. A recording whose object leaves the grasp (``control.object_loss_m``)
or whose signals go non-finite keeps the samples before that step.

Caches: a recorded trial is one data file in the format of drake_tactile/data.py
(``<task>_dagger_r<round>_traj<line>_trial<k>_<key>.npz`` + ``.json``, checked on read as
every data file is); its key hashes the key of the map that drove it (which covers every
data file that map was trained on and its LWPR parameters), the configs that make the
closed loop (scene, trajectory, PID gains, data, sensing, test controller, schedule), the
seed, the round, the trajectory and the trial. The map of round r is cached as every map
(drake_tactile/learning.py), kind ``direct_dagger``, keyed by the sha256 of all its data
files and the parameters. A rerun loads everything; only the final round's map is loaded
when every recording is cached.
"""

from __future__ import annotations

import dataclasses
import hashlib
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from drake_tactile.artifacts import git_commit
from drake_tactile.cache import DATA_DIR, MODEL_DIR
from drake_tactile.config import ExcitationConfig, ExperimentConfig, config_hash, dump_config
from drake_tactile.data import trial_seed
from drake_tactile.datafile import FORMAT_VERSION, drake_version, load_trial, save_trial, trial_file_problem
from drake_tactile.dataset import Dataset, split_alternate
from drake_tactile.learning import TrainedMap, fit_map, input_ranges, model_key, nmse, train_direct
from drake_tactile.metrics import TAIL
from drake_tactile.simulation import run_trial
from drake_tactile.rig import build_rig, reset_rig
from drake_tactile.strategies import Models
from drake_tactile.trajectories import arm_kinematics, joint_trajectory
from drake_tactile.trials import TrialFailure, mass_schedule, shift_schedule

DAGGER_VERSION = 1
"""Bumped when the meaning of a recorded round changes (a new key for every recording)."""
RECORDED_PORTS = ("arm.sample", "arm.torque_measured")
"""Station ports logged besides the rig's own ``tactile.s``."""


def _log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def recording_config(config: ExperimentConfig) -> ExperimentConfig:
    """The config a DAgger trial runs under: ``config`` without the external push."""
    return dataclasses.replace(config, disturbance=type(config.disturbance)())


def recording_key(config: ExperimentConfig, parent_key: str, round_: int, trajectory: float, trial: int) -> str:
    """Hash of everything that makes one recorded DAgger trial (module docstring)."""
    data = dataclasses.replace(config.data, workers=0, excitation=ExcitationConfig())
    extra = (f"dagger v{DAGGER_VERSION} data v{FORMAT_VERSION} {config.task} parent={parent_key} round={round_} "
             f"traj={float(trajectory)!r} trial={int(trial)} seed={config.seed}")
    return config_hash(config.scene, config.trajectory, config.pid, data, config.sensing, config.control,
                       config.schedule, length=12) + "_" + hashlib.sha256(extra.encode()).hexdigest()[:8]


def recording_name(config: ExperimentConfig, parent_key: str, round_: int, trajectory: float, trial: int) -> str:
    return (f"{config.task}_dagger_r{round_}_traj{trajectory:g}_trial{trial}_"
            f"{recording_key(config, parent_key, round_, trajectory, trial)}")


def _first_bad_step(config: ExperimentConfig, rig, arrays: dict, n_steps: int) -> tuple[int, str | None]:
    """(number of samples to keep, why fewer than ``n_steps`` or None)."""
    context = rig.simulator.get_context()
    state = rig.loggers["state"].FindLog(context).data().T[1:n_steps + 1]  # the state at t_{k+1}
    mounts = [j.position_start() for j in rig.scene.mount_joints]
    bad = np.zeros(n_steps, dtype=bool)
    why = {}
    if mounts:
        d = np.linalg.norm(state[:, mounts], axis=1)
        lost = ~(d < config.control.object_loss_m)
        if lost.any():
            why[int(np.argmax(lost))] = f"object lost ({d[np.argmax(lost)] * 1e3:.1f} mm from the grasp centre)"
        bad |= lost
    for k in ("q", "v", "vdot", "tau", "s"):
        nonfinite = ~np.isfinite(arrays[k]).all(axis=1)
        if nonfinite.any():
            why.setdefault(int(np.argmax(nonfinite)), f"non-finite {k}")
        bad |= nonfinite
    if not bad.any():
        return n_steps, None
    k = int(np.argmax(bad))
    return k, f"{why.get(k, 'bad sample')} at step {k}"


def record_dagger_trial(config: ExperimentConfig, direct_model, trajectory: float, seed: int, rig=None) -> tuple[dict, dict]:
    """One closed-loop trial of the ``direct`` strategy with ``direct_model`` on
    ``trajectory`` under the mass schedule (``config`` resolved; at most ``data.max_steps``
    steps if > 0), noise seeded with ``seed``. Returns (arrays in the data file format,
    info: steps run, samples kept, why truncated, hand RMSE, the rig). ``rig``: a rig of
    this model and trajectory to reuse."""

    config = recording_config(config)
    jt = joint_trajectory(config.task, trajectory, config.trajectory)
    n_steps = jt.n_steps if config.data.max_steps <= 0 else min(jt.n_steps, config.data.max_steps)
    masses = mass_schedule(config, jt.n_steps)[:n_steps]
    shifts = shift_schedule(config, jt.n_steps)
    shifts = None if shifts is None else shifts[:n_steps]
    if rig is None:
        rig = build_rig("direct", config, jt, Models(direct=direct_model), log_ports=RECORDED_PORTS)
    reset_rig(rig, config, masses[0], seed, 0.0 if shifts is None else shifts[0])
    context = rig.simulator.get_context()
    offset = float(np.linalg.norm(rig.scene.object_displacement(rig.station.plant_context(context))))
    if not offset < config.control.object_loss_m:
        raise TrialFailure(f"DAgger trial on {trajectory:g}: object not held after settling ({offset * 1e3:.1f} mm)")
    set_masses = run_trial(rig.simulator, rig.station, n_steps, lambda k, t: masses[k],
                           shift_fn=None if shifts is None else (lambda k, t: shifts[k]))
    logs = {k: rig.loggers[k].FindLog(context) for k in (*RECORDED_PORTS, "s")}
    if logs["arm.sample"].sample_times().size != n_steps + 1:
        raise RuntimeError(f"expected {n_steps + 1} logged samples, got {logs['arm.sample'].sample_times().size}")
    n = rig.station.n_joints
    x = logs["arm.sample"].data()[:, 1:].T
    arrays = {
        "q": x[:, :n].copy(), "v": x[:, n:2 * n].copy(), "vdot": x[:, 2 * n:].copy(),
        "tau": logs["arm.torque_measured"].data()[:, 1:].T.copy(),
        "s": logs["s"].data()[:, 1:].T.copy(),
        "mass": set_masses.copy(),
        "t": np.arange(n_steps) * config.scene.time_step,
    }
    keep, why = _first_bad_step(config, rig, arrays, n_steps)
    arrays = {k: a[:keep] for k, a in arrays.items()}
    state = rig.loggers["state"].FindLog(context).data().T[1:keep + 1]
    arm_q = [j.position_start() for j in rig.scene.arm_joints]
    kin = arm_kinematics(config.task)
    e = np.linalg.norm(np.array([kin.position(q) for q in state[:, arm_q]]) - jt.path.p[1:keep + 1], axis=1) \
        if keep else np.zeros(0)
    info = {"steps_run": int(n_steps), "samples_kept": int(keep), "truncated": why,
            "hand_rmse_m": float(np.sqrt(np.mean(e**2))) if keep else None,
            "hand_rmse_last2000_m": float(np.sqrt(np.mean(e[-TAIL:] ** 2))) if keep else None, "rig": rig}
    return arrays, info


@dataclass
class DaggerRound:
    """One round's map and the data it was trained on."""

    round: int
    map: TrainedMap
    """The map trained on the aggregate of this round (round 0: the paper's map)."""
    key: str
    """Its model cache key (the parent key of the next round's recordings)."""
    recorded: list[Path]
    """The data files recorded in this round (empty for round 0)."""
    samples: int
    """Samples of the aggregate (PID data and every round so far)."""
    training_samples: int
    """Of them, the training half (even samples of every file)."""
    recorded_samples: int
    """Samples recorded under the learned controller, this round and the earlier ones."""
    nmse: dict
    """Held-out nMSE per output: ``all`` (the odd samples of the aggregate), ``pid`` (of
    the PID data only, comparable with round 0), ``dagger`` (of the recorded rounds only;
    None in round 0)."""


def _aggregate(base: Dataset, recorded: list[dict]):
    """Training and held-out (X, Y) of the PID data and the recorded arrays, with the
    held-out rows' origin (True: PID)."""
    parts = [{"X": base.xs(i), "Y": base.contexts[i]["tau"]} for i in range(len(base.masses))]
    origin = [True] * len(parts)
    for a in recorded:
        parts.append({"X": np.hstack([a["q"], a["v"], a["vdot"], a["s"]]), "Y": a["tau"]})
        origin.append(False)
    halves = [split_alternate(p) for p in parts]
    X_train, Y_train = (np.vstack([h[0][k] for h in halves]) for k in ("X", "Y"))
    X_test, Y_test = (np.vstack([h[1][k] for h in halves]) for k in ("X", "Y"))
    pid_rows = np.concatenate([np.full(h[1]["X"].shape[0], o) for h, o in zip(halves, origin)])
    return X_train, Y_train, X_test, Y_test, pid_rows


def round_params(params, X_train, Y_train):
    """``params`` with the normalisation of round 0 (the PID training data's ranges, as
    :func:`~drake_tactile.learning.make_lwpr` takes them) where it is not given, so that
    every round's map has the same parameters and the rounds differ in their data only."""
    return dataclasses.replace(params, norm_in=list(params.norm_in) or input_ranges(X_train).tolist(),
                               norm_out=list(params.norm_out) or input_ranges(Y_train).tolist())


def round_key(base: Dataset, recorded_digests: list[str], params, round_: int) -> str:
    """Model cache key of round ``round_``'s map: round 0 is the paper's map (the key of
    :func:`~drake_tactile.learning.train_direct`), later rounds hash the digests of the PID
    data and of every recorded file, the parameters and the round."""
    if round_ == 0:
        return model_key("direct", base.file_digests(), params, base.input_key)
    return model_key("direct_dagger", base.file_digests() + list(recorded_digests), params, f"round {round_}{base.input_key}")


def dagger_rounds(config: ExperimentConfig, base: Dataset, rounds: int, *, data_dir=None,
                  model_dir=MODEL_DIR, progress: bool = True) -> DaggerRound:
    """The direct map after ``rounds`` rounds of aggregation (module docstring), from the
    PID dataset ``base`` (its contexts: ``learning.direct_masses``); ``config`` resolved.
    Returns the last round."""
    if isinstance(rounds, bool) or not isinstance(rounds, int) or rounds < 0:
        raise ValueError(f"rounds must be an integer >= 0, got {rounds!r}")
    params = config.learning.direct
    data_dir = Path(data_dir) if data_dir is not None else DATA_DIR
    recorded_paths: list[Path] = []
    recorded_arrays: list[dict] = []
    digests: list[str] = []
    model = None  # the map of round r - 1 once loaded or trained
    this_round: list[Path] = []

    X_base, Y_base = _aggregate(base, [])[:2]
    fixed = round_params(params, X_base, Y_base)

    def train(r):
        X_train, Y_train, X_test, Y_test, pid_rows = _aggregate(base, recorded_arrays)
        if r == 0:
            tm = train_direct(base, params, model_dir=model_dir, progress=progress)
        else:
            tm = fit_map("direct_dagger", X_train, Y_train, X_test, Y_test, fixed,
                            round_key(base, digests, fixed, r), model_dir, progress)
        y_hat = np.asarray(tm.model.predict(X_test)).reshape(Y_test.shape)
        parts = {"all": nmse(Y_test, y_hat).tolist(), "pid": nmse(Y_test[pid_rows], y_hat[pid_rows]).tolist(),
                 "dagger": nmse(Y_test[~pid_rows], y_hat[~pid_rows]).tolist() if (~pid_rows).any() else None}
        n_rec = sum(a["t"].shape[0] for a in recorded_arrays)
        return DaggerRound(r, tm, round_key(base, digests, params if r == 0 else fixed, r), list(this_round),
                           X_train.shape[0] + X_test.shape[0], X_train.shape[0], n_rec, parts)

    for r in range(1, rounds + 1):
        parent = round_key(base, digests, params if r == 1 else fixed, r - 1)
        jobs = [(tr, k) for tr in config.training_trajectories for k in range(config.learning.direct_dagger_trials)]
        paths = [data_dir / (recording_name(config, parent, r, tr, k) + ".npz") for tr, k in jobs]
        missing = []
        for (tr, k), path in zip(jobs, paths):
            if path.exists() or path.with_suffix(".json").exists():
                problem = trial_file_problem(path)
                if problem is None:
                    continue
                _log(f"data cache: {problem}; recording it again")
            missing.append((tr, k, path))
        if missing:
            if model is None or model.round != r - 1:
                model = train(r - 1)
            rigs = {}
            for tr, k, path in missing:
                key = recording_key(config, parent, r, tr, k)
                seed = trial_seed(key, config.seed)
                t0 = time.perf_counter()
                arrays, info = record_dagger_trial(config, model.map.model, tr, seed, rigs.get(tr))
                rigs[tr] = info.pop("rig")
                meta = {"task": config.task, "kind": "dagger", "round": r, "parent_model_key": parent,
                        "trajectory": float(tr), "trial": int(k), "key": key, "noise_seed": seed,
                        "format_version": FORMAT_VERSION, "dagger_version": DAGGER_VERSION,
                        "drake_version": drake_version(), "git_commit": git_commit(), "seed": config.seed,
                        "created": time.strftime("%Y-%m-%dT%H:%M:%S"),
                        "config": {"scene": dump_config(config.scene), "trajectory": dump_config(config.trajectory),
                                   "pid": dump_config(config.pid), "data": dump_config(config.data),
                                   "sensing": dump_config(config.sensing), "control": dump_config(config.control),
                                   "schedule": dump_config(config.schedule)},
                        **info, "wall_time_s": time.perf_counter() - t0,
                        "arrays": {"q, v, vdot": "arm.sample of step k (measured)",
                                   "tau": "arm.torque_measured: the torque applied during step k (feed-forward + "
                                          "PD feedback), as the torque sensors read it [N m]",
                                   "s": "tactile.s at the end of step k [m]", "mass": "true mass during step k",
                                   "t": "t_k = k dt [s]"}}
                save_trial(path, arrays, meta)
                if progress:
                    _log(f"dagger round {r}: {config.task} line {tr:g} trial {k}: {info['samples_kept']} samples, "
                         f"hand RMSE {info['hand_rmse_m'] * 1e3:.3f} mm (last {TAIL}: "
                         f"{info['hand_rmse_last2000_m'] * 1e3:.3f} mm)"
                         + (f"; truncated: {info['truncated']}" if info["truncated"] else ""))
        elif progress:
            _log(f"dagger round {r}: all {len(paths)} recordings cached")
        this_round = paths
        for path in paths:
            arrays, meta = load_trial(path)
            recorded_paths.append(path)
            recorded_arrays.append(arrays)
            digests.append(meta["npz_sha256"])
    return train(rounds)


__all__ = ["DAGGER_VERSION", "DaggerRound", "dagger_rounds", "record_dagger_trial", "recording_key", "round_key"]
