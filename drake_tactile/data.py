"""Training data recorded under pure PID control (paper 6.5), cached on disk.

One trial = one (mass context, trajectory): the arm follows the trajectory's joint spline
under :mod:`drake_tactile.pid` control (fed by the station's measured state) with the
object's mass held constant. The samples are exactly the signals the estimators get at test
time, from the same station (drake_tactile/station.py) with the same sensing model: sample
k is ``arm.sample`` (the measured state at the start of control step k and the step's
acceleration), ``arm.torque_measured`` (the torque applied during it, as the torque
sensors read it) and ``tactile.s`` at the end of the step, logged every step with
``VectorLogSink``s. The first logged sample (t = 0, no completed step) is invalid and
dropped, so N steps give N samples. Each trial's sensor noise is seeded from the
experiment's seed (``CollectionConfigs.seed``) and the trial's key.

The files' format and checks: drake_tactile/datafile.py; datasets: drake_tactile/dataset.py.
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
from drake_tactile.cache import DATA_DIR, entry_lock
from drake_tactile.datafile import (FORMAT_VERSION, InvalidDataFile, drake_version, load_trial, save_trial,
                                  trial_file_problem)
from drake_tactile.config import (
    DataConfig,
    ExcitationConfig,
    ExperimentConfig,
    PidConfig,
    SceneConfig,
    SensingConfig,
    TrajectoryConfig,
    config_hash,
    dump_config,
)
from drake_tactile.progress import Progress
from drake_tactile.sensing import canonical_sensing
from drake_tactile.simulation import run_trial
from drake_tactile.rig import Rig, build_rig, reset_rig
from drake_tactile.strategies import Models
from drake_tactile.tasks import check_task, task_spec
from drake_tactile.trajectories import (
    JointTrajectory,
    arm_kinematics,
    excited_trajectory,
    joint_trajectory,
    parse_trajectory,
    training_trajectories,
)

# --------------------------------------------------------------------------- configs


@dataclass
class CollectionConfigs:
    """Everything that determines a recorded trial except task, mass and trajectory."""

    trajectory: TrajectoryConfig = dataclasses.field(default_factory=TrajectoryConfig)
    pid: PidConfig = dataclasses.field(default_factory=PidConfig)
    data: DataConfig = dataclasses.field(default_factory=DataConfig)
    sensing: SensingConfig = dataclasses.field(default_factory=SensingConfig)
    """The station's sensing model (the same at test)."""
    seed: int = 0
    """The experiment's seed (``ExperimentConfig.seed``): seeds the recorded trials' noise."""
    scene_overrides: dict = dataclasses.field(default_factory=dict)
    """Fields of SceneConfig other than ``task`` to change (e.g. pad stiffness)."""
    moving: bool = False
    """For a task whose mass distribution moves: the weight moves on the task's schedule
    during each recording (the direct maps' unlabelled contexts); else it stays at shift 0."""

    def scene(self, task: str) -> SceneConfig:
        return dataclasses.replace(SceneConfig(task=task), **self.scene_overrides)


def check_mass(mass) -> float:
    """A context mass as float; negative or non-finite is a ``ValueError``. (Zero is allowed:
    ``set_object_mass`` raises it to the scene's mass floor, 1e-6.)"""
    try:
        m = float(mass)
    except (TypeError, ValueError):
        raise ValueError(f"mass must be a number, got {mass!r}") from None
    if not np.isfinite(m) or m < 0:
        raise ValueError(f"mass must be finite and >= 0, got {mass!r}")
    return m


def trial_key(task: str, mass: float, trajectory: float, configs: CollectionConfigs, copy: int = 0) -> str:
    """Hash of everything that determines a trial's data (``workers`` excluded; the
    excitation signal only for an excited copy, ``copy`` >= 1; the sensing model in its
    canonical form, so a default written out and one left at -1 are the same data)."""
    data = dataclasses.replace(configs.data, workers=0, excitation=ExcitationConfig())
    extra = f"v{FORMAT_VERSION} {task} m={mass!r} traj={trajectory!r} seed={configs.seed}"
    if copy:
        extra += f" excited copy {copy}: {dump_config(configs.data.excitation)}"
    if configs.moving:
        extra += " weight moving on the task's schedule"
    sensing = canonical_sensing(configs.sensing)
    return config_hash(configs.scene(task), configs.trajectory, configs.pid, data, sensing, length=12) + "_" + \
        hashlib.sha256(extra.encode()).hexdigest()[:8]


def trial_name(task: str, mass: float, trajectory: float, configs: CollectionConfigs, copy: int = 0) -> str:
    tag = (f"_x{copy}" if copy else "") + ("_moving" if configs.moving else "")
    return f"{task}_m{mass:.4f}_traj{trajectory:g}{tag}_{trial_key(task, mass, trajectory, configs, copy)}"


def trial_trajectory(task: str, trajectory: float, configs: CollectionConfigs, copy: int = 0) -> JointTrajectory:
    """The joint trajectory of a trial: the task's own (``copy`` 0) or its excited copy."""
    jt = joint_trajectory(task, trajectory, configs.trajectory)
    return jt if copy == 0 else excited_trajectory(jt, configs.data.excitation, copy)


# --------------------------------------------------------------------------- diagram


def collection_config(task: str, configs: CollectionConfigs) -> ExperimentConfig:
    """The experiment config of a PID recording: the station and path of ``configs``, the
    training PID at its full gains with its integral and no feed-forward (the
    ``pid_low_gain`` strategy at feedback fraction 1), no push."""
    config = ExperimentConfig(task=task, scene=configs.scene(task), trajectory=configs.trajectory, pid=configs.pid,
                              data=configs.data, sensing=configs.sensing, seed=configs.seed)
    config.control.feedback_fraction = 1.0
    return config


COLLECTION_LOGS = ("arm.sample", "arm.torque_measured")
"""The station ports a recording logs besides the pads (``s``): the sample and the torque
as the sensors read them."""


def build_collection_rig(task: str, jt: JointTrajectory, configs: CollectionConfigs) -> Rig:
    """The rig of a PID recording (:func:`collection_config`), built as every test rig is
    (:func:`~drake_tactile.rig.build_rig`), logging :data:`COLLECTION_LOGS`."""
    scene_config = configs.scene(task)
    if abs(configs.trajectory.time_step - scene_config.time_step) > 1e-15:
        raise ValueError(f"trajectory time_step {configs.trajectory.time_step} != plant time_step "
                         f"{scene_config.time_step}")
    rig = build_rig("pid_low_gain", collection_config(task, configs), jt, Models(), log_ports=COLLECTION_LOGS)
    rig.diagram.set_name(f"pid_collection_{task}")
    return rig


def initialize_trial(rig: Rig, mass: float, seed: int = 0, shift: float = 0.0) -> np.ndarray:
    """Starts a recording at ``mass`` (:func:`~drake_tactile.rig.reset_rig`: the station
    reset, pads and object at rest with the arm still at the trajectory's start pose, sensors
    latched and seeded from ``seed``, the PID integral holding the arm against gravity).
    Returns the hold torque."""
    return reset_rig(rig, None, check_mass(mass), seed, shift)


def record_trial(rig: Rig, mass: float, n_steps: int | None = None, mass_fn=None, seed: int = 0,
                 shifts=None) -> dict:
    """Runs one PID trial (``n_steps`` steps, default the whole trajectory) and returns the
    sample arrays (:data:`ARRAYS`), first invalid sample dropped. ``shifts``: the moving
    weight's shift at every step (a task whose mass distribution moves; the mass then holds
    at ``mass`` unless ``mass_fn`` is given)."""
    n_steps = rig.jt.n_steps if n_steps is None else int(n_steps)
    initialize_trial(rig, mass, seed, 0.0 if shifts is None else float(shifts[0]))
    if shifts is not None:
        mass_fn = mass_fn or (lambda k, t: mass)
        masses = run_trial(rig.simulator, rig.station, n_steps, mass_fn, shift_fn=lambda k, t: shifts[k])
    else:
        masses = run_trial(rig.simulator, rig.station, n_steps, mass_fn)
    context = rig.simulator.get_context()
    logs = {k: lg.FindLog(context) for k, lg in rig.loggers.items()}
    times = logs["arm.sample"].sample_times()
    if times.size != n_steps + 1:
        raise RuntimeError(f"expected {n_steps + 1} logged samples, got {times.size}")
    x = logs["arm.sample"].data()[:, 1:].T
    n = rig.station.n_joints
    dt = rig.station.time_step
    return {
        "q": x[:, :n].copy(),
        "v": x[:, n:2 * n].copy(),
        "vdot": x[:, 2 * n:].copy(),
        "tau": logs["arm.torque_measured"].data()[:, 1:].T.copy(),
        "s": logs["s"].data()[:, 1:].T.copy(),
        "mass": masses.copy(),
        "t": np.arange(n_steps) * dt,
    }


def trial_seed(key: str, base_seed: int) -> int:
    """The noise seed of a recorded trial: from the experiment's seed and the trial's key."""
    return int(hashlib.sha256(f"{base_seed} {key}".encode()).hexdigest()[:8], 16)


def tracking_errors(rig: Rig, arrays: dict) -> dict:
    """PID tracking: joint error q_k - q_d(t_k) [rad] and hand error |p(q_k) - p_d(t_k)| [m]."""
    jt = rig.jt
    n = arrays["q"].shape[0]
    q_d = jt.q[:n]
    e_q = arrays["q"] - q_d
    kin = arm_kinematics(rig.scene.task)
    p = np.array([kin.position(q) for q in arrays["q"]])
    e_p = np.linalg.norm(p - jt.path.p[:n], axis=1)
    return {
        "joint_rmse": np.sqrt(np.mean(e_q**2, axis=0)).tolist(),
        "joint_max": np.max(np.abs(e_q), axis=0).tolist(),
        "hand_rmse": float(np.sqrt(np.mean(e_p**2))),
        "hand_max": float(np.max(e_p)),
    }


# --------------------------------------------------------------------------- collection


def _collect_one(job) -> tuple[str, float, dict]:
    """Worker: record one (task, mass, trajectory) trial and write it. Returns (path, wall
    time, tracking errors)."""
    task, mass, trajectory, copy, configs, path = job
    with entry_lock(Path(path)):  # another process sharing the cache may have recorded it meanwhile
        try:
            return path, 0.0, load_trial(path)[1]["tracking"]
        except (InvalidDataFile, OSError, KeyError, TypeError):
            pass
        return _record_one(task, mass, trajectory, copy, configs, path)


def _record_one(task, mass, trajectory, copy, configs, path) -> tuple[str, float, dict]:
    t0 = time.perf_counter()
    jt = trial_trajectory(task, trajectory, configs, copy)
    rig = build_collection_rig(task, jt, configs)
    n_steps = jt.n_steps if configs.data.max_steps <= 0 else min(jt.n_steps, configs.data.max_steps)
    key = trial_key(task, mass, trajectory, configs, copy)
    seed = trial_seed(key, configs.seed)
    dist = task_spec(task).distribution
    if configs.moving and dist is None:
        raise ValueError(f"the {task} task's object has no moving weight")
    arrays = record_trial(rig, mass, n_steps, seed=seed, shifts=dist.shifts(n_steps) if configs.moving else None)
    errors = tracking_errors(rig, arrays)
    metadata = {
        "task": task,
        "mass": mass,
        "mass_set": float(arrays["mass"][0]),
        "trajectory": trajectory,
        "excitation_copy": int(copy),
        "weight_moving": bool(configs.moving),
        "n_samples": int(n_steps),
        "key": key,
        "noise_seed": seed,
        "format_version": FORMAT_VERSION,
        "drake_version": drake_version(),
        "git_commit": git_commit(),
        "seed": configs.seed,
        "created": time.strftime("%Y-%m-%dT%H:%M:%S"),
        "config": {
            "scene": dump_config(configs.scene(task)),
            "trajectory": dump_config(configs.trajectory),
            "pid": dump_config(configs.pid),
            "data": dump_config(configs.data),
            "sensing": dump_config(configs.sensing),
        },
        "peak_hand_speed": jt.path.peak_speed,
        "peak_hand_acceleration": jt.path.peak_acceleration,
        "tracking": errors,
        "wall_time_s": time.perf_counter() - t0,
        "arrays": {
            "q": "measured joint angles at the start of step k [rad]",
            "v": "measured joint velocities at the start of step k [rad/s]",
            "vdot": "measured acceleration over step k (ideal: (v_{k+1} - v_k)/dt) [rad/s^2]",
            "tau": "torque applied during step k, as the torque sensors read it [N m]",
            "s": "pad readings at the end of step k (t_{k+1}) [m]",
            "mass": "true object mass during step k (after the 1e-6 floor)",
            "t": "t_k = k dt, start of step k [s]",
        },
    }
    save_trial(Path(path), arrays, metadata)
    return path, time.perf_counter() - t0, errors


def _log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def collect(
    task: str,
    masses,
    trajectories=None,
    configs: CollectionConfigs | None = None,
    *,
    copies: int = 0,
    cache_dir=None,
    progress: bool = True,
    pool=None,
) -> list[Path]:
    """Records (or finds in the cache) one file per (mass context, trajectory, copy); returns
    the paths ordered mass-major, then trajectory, then copy (0 = the trajectory itself,
    1..``copies`` its excited copies, :func:`trial_trajectory`).

    ``trajectories`` default to the task's two training trajectories. Uncached trials run on
    ``pool`` (a :class:`~drake_tactile.pool.Pool`; None: in this process); each trajectory's
    workspace is checked (reach, IK) before any simulation. Progress goes to stderr.
    """
    check_task(task)
    configs = configs or CollectionConfigs()
    masses = [check_mass(m) for m in masses]
    if not masses:
        raise ValueError("no masses given")
    if copies < 0:
        raise ValueError(f"copies must be >= 0, got {copies}")
    if trajectories is None:
        trajectories = training_trajectories(task, configs.trajectory)
    trajectories = [parse_trajectory(task, tr, configs.trajectory) for tr in trajectories]
    cache_dir = Path(cache_dir) if cache_dir is not None else DATA_DIR
    jobs, paths = [], []
    for m in masses:
        for tr in trajectories:
            for r in range(copies + 1):
                path = cache_dir / (trial_name(task, m, tr, configs, r) + ".npz")
                paths.append(path)
                if path.exists() or path.with_suffix(".json").exists():
                    problem = trial_file_problem(path)
                    if problem is None:
                        continue
                    _log(f"data cache: {problem}; recording it again")
                jobs.append((task, m, tr, r, configs, str(path)))
    if not jobs:
        if progress:
            _log(f"collect {task}: all {len(paths)} trials cached in {cache_dir}")
        return paths
    # Reject paths the arm cannot follow before any simulation (raises WorkspaceError).
    for tr in sorted({j[2] for j in jobs}):
        joint_trajectory(task, tr, configs.trajectory)
    workers = 1 if pool is None else min(pool.size, len(jobs))
    bar = Progress(len(jobs), f"collect {task}", "trial", enabled=progress)
    worst = [0.0]

    results = map(_collect_one, jobs) if pool is None else pool.map_unordered(_collect_one, jobs)
    for _, _, err in results:
        worst[0] = max(worst[0], err["hand_rmse"])
        bar.update(1, f"hand rmse {err['hand_rmse'] * 1e3:.3f} mm")
    bar.close(f"collect {task}: recorded {len(jobs)} of {len(paths)} trials ({len(paths) - len(jobs)} cached) "
              f"in {bar.elapsed:.1f} s on {workers} worker(s), worst hand rmse {worst[0] * 1e3:.3f} mm -> {cache_dir}")
    return paths
