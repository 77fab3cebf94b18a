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

File format (one per trial): ``<name>.npz`` with exactly the arrays

    q (N, 3) [rad], v (N, 3) [rad/s], vdot (N, 3) [rad/s^2], tau (N, 3) [N m],
    s (N, 5) [m], mass (N,) [paper units], t (N,) [s] (t_k = k dt, the step's start)

all float64 and finite (``mass`` >= 0, ``t`` increasing), and ``<name>.json`` metadata
(configs, Drake version, seed, git commit, PID tracking errors, and ``npz_sha256``, the
sha256 of the npz file's bytes). The npz is written deterministically (fixed zip
timestamps), so equal arrays give equal bytes and the digest is a content hash. Both files
are written atomically (temporary file + rename; the npz last). The name holds a hash of
everything that made it (:func:`trial_key`). A cached entry is used only if it passes
:func:`load_trial`'s checks (readable, exactly these arrays with these shapes, dtypes and
ranges, the digest matching); otherwise :func:`collect` reports it on stderr, one line
naming the file and the reason, and records it again.

Dataset: :func:`load_dataset` concatenates a context's trajectories (ball: 2 x 5000 =
10000 points; dumbbell: 2 x 6000 = 12000); :func:`split_alternate` is the paper's split
(every second point trains, the others test). Beyond the paper, a dataset may add
``copies`` excited copies of each trajectory (:func:`trial_trajectory`,
``config.ExcitationConfig``): the same PID recording on the path plus a small smooth
multisine, so that the acceleration varies independently of (q, v).
"""

from __future__ import annotations

import dataclasses
import hashlib
import io
import sys
import time
import zipfile
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from drake_tactile.artifacts import git_commit
from drake_tactile.cache import DATA_DIR, Entry, EntryProblem
from drake_tactile.cli import worker_pool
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
from drake_tactile.strategies import Models, Rig, build_rig, reset_rig
from drake_tactile.tasks import check_task
from drake_tactile.trajectories import (
    JointTrajectory,
    arm_kinematics,
    excited_trajectory,
    joint_trajectory,
    parse_trajectory,
    training_trajectories,
)

ARRAYS = ("q", "v", "vdot", "tau", "s", "mass", "t")
"""The arrays of every data file, in this order."""
COLUMNS = {"q": 3, "v": 3, "vdot": 3, "tau": 3, "s": 5, "mass": None, "t": None}
"""Columns of each array (None: 1-D); every array has one row per sample."""
FORMAT_VERSION = 2
"""Bumped when the meaning of the recorded data changes (invalidates the cache)."""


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
    sensing = canonical_sensing(configs.sensing)
    return config_hash(configs.scene(task), configs.trajectory, configs.pid, data, sensing, length=12) + "_" + \
        hashlib.sha256(extra.encode()).hexdigest()[:8]


def trial_name(task: str, mass: float, trajectory: float, configs: CollectionConfigs, copy: int = 0) -> str:
    tag = f"_x{copy}" if copy else ""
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
    (:func:`~drake_tactile.strategies.build_rig`), logging :data:`COLLECTION_LOGS`."""
    scene_config = configs.scene(task)
    if abs(configs.trajectory.time_step - scene_config.time_step) > 1e-15:
        raise ValueError(f"trajectory time_step {configs.trajectory.time_step} != plant time_step "
                         f"{scene_config.time_step}")
    rig = build_rig("pid_low_gain", collection_config(task, configs), jt, Models(), log_ports=COLLECTION_LOGS)
    rig.diagram.set_name(f"pid_collection_{task}")
    return rig


def initialize_trial(rig: Rig, mass: float, seed: int = 0) -> np.ndarray:
    """Starts a recording at ``mass`` (:func:`~drake_tactile.strategies.reset_rig`: the station
    reset, pads and object at rest with the arm still at the trajectory's start pose, sensors
    latched and seeded from ``seed``, the PID integral holding the arm against gravity).
    Returns the hold torque."""
    return reset_rig(rig, None, check_mass(mass), seed)


def record_trial(rig: Rig, mass: float, n_steps: int | None = None, mass_fn=None, seed: int = 0) -> dict:
    """Runs one PID trial (``n_steps`` steps, default the whole trajectory) and returns the
    sample arrays (:data:`ARRAYS`), first invalid sample dropped."""
    n_steps = rig.jt.n_steps if n_steps is None else int(n_steps)
    initialize_trial(rig, mass, seed)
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


# --------------------------------------------------------------------------- files


def drake_version() -> str:
    """The installed Drake's version (provenance of a recording)."""
    try:
        from importlib.metadata import version

        return version("drake")
    except Exception:  # noqa: BLE001
        return "unknown"


class InvalidDataFile(ValueError):
    """A data file (or its metadata) that cannot be used; the message names the file."""


_NPZ_READ_ERRORS = (zipfile.BadZipFile, zipfile.LargeZipFile, EOFError, ValueError, KeyError, OSError,
                    zlib.error, MemoryError, NotImplementedError)


def check_trial_arrays(arrays: dict, source="arrays") -> int:
    """Checks the arrays of one trial against the file format (exactly :data:`ARRAYS`, float64,
    one row per sample with :data:`COLUMNS` columns, finite, ``mass`` >= 0, ``t`` strictly
    increasing); returns the number of samples. Raises :class:`InvalidDataFile` naming
    ``source`` and the array."""
    missing, extra = sorted(set(ARRAYS) - set(arrays)), sorted(set(arrays) - set(ARRAYS))
    if missing or extra:
        raise InvalidDataFile(f"{source}: arrays must be exactly {list(ARRAYS)}; missing {missing}, unexpected {extra}")
    n = None
    for k in ARRAYS:
        a = arrays[k]
        if not isinstance(a, np.ndarray) or a.dtype != np.float64:
            raise InvalidDataFile(f"{source}: array {k!r}: dtype {getattr(a, 'dtype', type(a).__name__)} (expected float64)")
        if n is None:
            n = a.shape[0] if a.ndim else 0
        want = (n,) if COLUMNS[k] is None else (n, COLUMNS[k])
        if n < 1:
            raise InvalidDataFile(f"{source}: array {k!r}: shape {a.shape}, no samples")
        if a.shape != want:
            raise InvalidDataFile(f"{source}: array {k!r}: shape {a.shape} (expected {want}: {n} samples as in 'q')")
        if not np.isfinite(a).all():
            row = int(np.argwhere(~np.isfinite(a))[0][0])
            raise InvalidDataFile(f"{source}: array {k!r}: non-finite value at sample {row}")
    if (arrays["mass"] < 0).any():
        raise InvalidDataFile(f"{source}: array 'mass': negative mass")
    if n > 1 and not (np.diff(arrays["t"]) > 0).all():
        raise InvalidDataFile(f"{source}: array 't': times not strictly increasing")
    return n


def npz_bytes(arrays: dict, names=ARRAYS) -> bytes:
    """The bytes of an uncompressed .npz of ``arrays[name]`` for ``names`` (what ``np.savez``
    writes, with a fixed zip timestamp, so equal arrays give equal bytes)."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_STORED, allowZip64=True) as zf:
        for k in names:
            info = zipfile.ZipInfo(f"{k}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            info.external_attr = 0o600 << 16
            with zf.open(info, "w", force_zip64=True) as f:
                np.lib.format.write_array(f, np.asanyarray(arrays[k]), allow_pickle=False)
    return buf.getvalue()


def trial_entry(path) -> Entry:
    """The cache entry of a data file: the npz and its .json metadata (``npz_sha256``)."""
    return Entry(Path(path), digest_field="npz_sha256")


def save_trial(path: Path, arrays: dict, metadata: dict) -> Path:
    """Writes ``path`` (.npz, exactly :data:`ARRAYS`, checked by :func:`check_trial_arrays`)
    and its .json metadata, with ``npz_sha256``, ``bytes`` and ``n_samples`` added, each
    atomically (the metadata first: an interrupted write leaves an entry that reads as
    damaged)."""
    path = Path(path)
    n = check_trial_arrays(arrays, f"{path} (recorded data)")
    trial_entry(path).write(npz_bytes(arrays), dict(metadata, n_samples=n), sidecar_first=True)
    return path


def load_trial(path) -> tuple[dict, dict]:
    """(arrays, metadata) of a data file written by :func:`save_trial`, checked: the
    metadata is a JSON object with ``npz_sha256``, the npz is readable with the arrays
    :func:`check_trial_arrays` accepts, ``n_samples`` and ``key`` (if recorded) match, and
    the npz's sha256 is ``npz_sha256`` (drake_tactile.cache.Entry). Raises
    :class:`InvalidDataFile` naming the file and the reason (``FileNotFoundError`` if the
    npz does not exist)."""
    path = Path(path)
    entry = trial_entry(path)
    data = path.read_bytes()
    try:
        metadata = entry.read_sidecar()
    except EntryProblem as err:
        raise InvalidDataFile(str(err)) from None
    if not data:
        raise InvalidDataFile(f"{path}: empty file")
    try:
        z = np.load(io.BytesIO(data), allow_pickle=False)
    except _NPZ_READ_ERRORS as err:
        raise InvalidDataFile(f"{path}: unreadable npz ({type(err).__name__}: {err})") from None
    if not isinstance(z, np.lib.npyio.NpzFile):
        raise InvalidDataFile(f"{path}: not an npz archive (a single {type(z).__name__})")
    arrays = {}
    with z:
        for name in z.files:
            try:
                arrays[name] = z[name]
            except _NPZ_READ_ERRORS as err:
                raise InvalidDataFile(f"{path}: array {name!r} unreadable ({type(err).__name__}: {err})") from None
    n = check_trial_arrays(arrays, path)
    if metadata.get("n_samples", n) != n:
        raise InvalidDataFile(f"{path}: {n} samples, its metadata says {metadata['n_samples']}")
    key = metadata.get("key")
    if key is not None and not path.stem.endswith(str(key)):
        raise InvalidDataFile(f"{path}: metadata key {key!r} is not this file's")
    try:
        entry.check_digest(data, metadata)
    except EntryProblem as err:
        raise InvalidDataFile(str(err)) from None
    return arrays, metadata


def trial_file_problem(path) -> str | None:
    """Why the data entry at ``path`` (npz + json) cannot be used, or None if it can (the
    checks of :func:`load_trial`)."""
    try:
        load_trial(path)
    except InvalidDataFile as err:
        return str(err)
    except OSError as err:
        return f"{path}: unreadable ({type(err).__name__}: {err})"
    return None


# --------------------------------------------------------------------------- collection


def _collect_one(job) -> tuple[str, float, dict]:
    """Worker: record one (task, mass, trajectory) trial and write it. Returns (path, wall
    time, tracking errors)."""
    task, mass, trajectory, copy, configs, path = job
    t0 = time.perf_counter()
    jt = trial_trajectory(task, trajectory, configs, copy)
    rig = build_collection_rig(task, jt, configs)
    n_steps = jt.n_steps if configs.data.max_steps <= 0 else min(jt.n_steps, configs.data.max_steps)
    key = trial_key(task, mass, trajectory, configs, copy)
    seed = trial_seed(key, configs.seed)
    arrays = record_trial(rig, mass, n_steps, seed=seed)
    errors = tracking_errors(rig, arrays)
    metadata = {
        "task": task,
        "mass": mass,
        "mass_set": float(arrays["mass"][0]),
        "trajectory": trajectory,
        "excitation_copy": int(copy),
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
) -> list[Path]:
    """Records (or finds in the cache) one file per (mass context, trajectory, copy); returns
    the paths ordered mass-major, then trajectory, then copy (0 = the trajectory itself,
    1..``copies`` its excited copies, :func:`trial_trajectory`).

    ``trajectories`` default to the task's two training trajectories. Uncached trials run in
    up to ``configs.data.workers`` processes; each trajectory's workspace is checked (reach,
    IK) before any simulation. Progress goes to stderr.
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
    workers = max(1, min(int(configs.data.workers), len(jobs)))
    bar = Progress(len(jobs), f"collect {task}", "trial", enabled=progress)
    worst = [0.0]

    def report(i, result):
        _, _, err = result
        worst[0] = max(worst[0], err["hand_rmse"])
        bar.update(1, f"hand rmse {err['hand_rmse'] * 1e3:.3f} mm")

    if workers == 1:
        for i, job in enumerate(jobs, 1):
            report(i, _collect_one(job))
    else:
        with worker_pool(workers) as pool:
            for i, result in enumerate(pool.imap_unordered(_collect_one, jobs), 1):
                report(i, result)
    bar.close(f"collect {task}: recorded {len(jobs)} of {len(paths)} trials ({len(paths) - len(jobs)} cached) "
              f"in {bar.elapsed:.1f} s on {workers} worker(s), worst hand rmse {worst[0] * 1e3:.3f} mm -> {cache_dir}")
    return paths


# --------------------------------------------------------------------------- datasets


@dataclass
class Dataset:
    """Per mass context, the concatenation of its trajectories' samples."""

    task: str
    masses: list[float]
    trajectories: list[float]
    contexts: list[dict]
    """contexts[i]: the arrays (:data:`ARRAYS`) of masses[i], its trials concatenated."""
    paths: list[Path]
    """Trial files, mass-major, then trajectory, then excitation copy."""
    copies: int = 0
    """Excited copies per trajectory (0: the paper's data)."""
    plain: list | None = None
    """plain[i]: bool mask of context i's samples that come from the task's own trajectories
    (not from an excited copy)."""
    digests: list | None = None
    """sha256 of each file in ``paths`` (the ``npz_sha256`` :func:`load_trial` verified);
    None: computed from the files on demand."""
    input_filter_hz: float = 0.0
    """> 0: the arrays are the offline zero-phase estimates of :func:`offline_estimates`, not
    the recorded causal ones."""

    @property
    def input_key(self) -> str:
        """What a model cache key adds for the inputs' preparation ("" for the recorded ones)."""
        return "" if self.input_filter_hz == 0 else f"\noffline filter {self.input_filter_hz!r} Hz zero-phase, q tau s"

    def context_paths(self, i: int) -> list[Path]:
        n = len(self.trajectories) * (self.copies + 1)
        return self.paths[i * n:(i + 1) * n]

    def file_digests(self) -> list[str]:
        """sha256 of every file in ``paths`` (the model cache's key)."""
        if self.digests is None:
            self.digests = [hashlib.sha256(Path(p).read_bytes()).hexdigest() for p in self.paths]
        return list(self.digests)

    def context_digests(self, i: int) -> list[str]:
        n = len(self.trajectories) * (self.copies + 1)
        return self.file_digests()[i * n:(i + 1) * n]

    def x(self, i: int) -> np.ndarray:
        """Regression input (q, v, vdot) of context i, (N, 9)."""
        c = self.contexts[i]
        return np.hstack([c["q"], c["v"], c["vdot"]])

    def xs(self, i: int) -> np.ndarray:
        """Sensor-augmented input (q, v, vdot, s) of context i, (N, 14)."""
        return np.hstack([self.x(i), self.contexts[i]["s"]])


def zero_phase_lowpass(x: np.ndarray, time_step: float, cutoff_hz: float) -> np.ndarray:
    """``x`` (n, ...) through a 2nd-order Butterworth low-pass at ``cutoff_hz``, run forward
    and backward along axis 0 (zero phase: no lag; gain 1 / (1 + (f / f_c)^4))."""
    from scipy.signal import butter, filtfilt

    x = np.asarray(x, dtype=float)
    b, a = butter(2, cutoff_hz, fs=1.0 / time_step)
    return filtfilt(b, a, x, axis=0, padtype="odd", padlen=min(len(x) - 1, 3 * int(1.0 / (cutoff_hz * time_step))))


def offline_estimates(recording: dict, time_step: float, cutoff_hz: float) -> dict:
    """A recording's arrays as a practitioner prepares training data offline: the measured
    joint positions, the measured torque and the pad readings through the same
    :func:`zero_phase_lowpass` (both sides of every map alike), v by central differences of
    the filtered q and vdot by the step's forward difference (vdot_k = (v_{k+1} - v_k) / dt,
    the convention of the recorded sample). The recording on disk is left as it is."""
    out = dict(recording)
    q = zero_phase_lowpass(recording["q"], time_step, cutoff_hz)
    v = np.gradient(q, time_step, axis=0)
    vdot = np.empty_like(v)
    vdot[:-1] = (v[1:] - v[:-1]) / time_step
    vdot[-1] = vdot[-2]
    out.update(q=q, v=v, vdot=vdot, tau=zero_phase_lowpass(recording["tau"], time_step, cutoff_hz),
               s=zero_phase_lowpass(recording["s"], time_step, cutoff_hz))
    return out


def load_dataset(task: str, masses, trajectories=None, configs: CollectionConfigs | None = None, *,
                 copies: int = 0, cache_dir=None, progress: bool = True, input_filter_hz: float = 0.0) -> Dataset:
    """Collects (cached) and loads the data of ``masses`` x ``trajectories`` x (the
    trajectory and its ``copies`` excited copies). ``input_filter_hz`` > 0: every
    recording prepared by :func:`offline_estimates`."""
    configs = configs or CollectionConfigs()
    masses = [check_mass(m) for m in masses]
    if trajectories is None:
        trajectories = training_trajectories(task, configs.trajectory)
    trajectories = [parse_trajectory(task, tr, configs.trajectory) for tr in trajectories]
    paths = collect(task, masses, trajectories, configs, copies=copies, cache_dir=cache_dir, progress=progress)
    contexts, plain, digests = [], [], []
    per_context = len(trajectories) * (copies + 1)
    for i in range(len(masses)):
        records = [load_trial(p) for p in paths[i * per_context:(i + 1) * per_context]]
        parts = [r[0] for r in records]
        if input_filter_hz > 0:
            parts = [offline_estimates(p, configs.trajectory.time_step, input_filter_hz) for p in parts]
        digests += [r[1]["npz_sha256"] for r in records]
        contexts.append({k: np.concatenate([p[k] for p in parts]) for k in ARRAYS})
        plain.append(np.concatenate([np.full(len(p["t"]), j % (copies + 1) == 0) for j, p in enumerate(parts)]))
    return Dataset(task, masses, trajectories, contexts, paths, copies, plain, digests, float(input_filter_hz))


def split_alternate(arrays: dict) -> tuple[dict, dict]:
    """The paper's split (6.5): even-indexed points train, odd-indexed points test."""
    return ({k: np.asarray(a)[0::2] for k, a in arrays.items()},
            {k: np.asarray(a)[1::2] for k, a in arrays.items()})

