"""Runs a whole experiment: data -> learned maps -> test trials of every strategy -> results.

``run_experiment(config, out_dir)`` is the library API behind ``experiments/run_diagram.py``.
Data and trained models are cached on disk (``.cache/``) keyed by the configs that made
them; test trials run in up to ``config.data.workers`` processes; every trial's traces are
saved (``traces/*.npz``) so the figures are drawn from saved results (``plots.py``).

Metrics of a trial (``metrics.json``, documented in the README; computed by the pure
functions of :mod:`drake_tactile.metrics`, which documents the alignment of the logged
signals):

* ``mass_nmse``: mean (m_hat - m)^2 / max(var(m), floor) over the estimates from the
  filter's first update on (the prior sample excluded; null without an estimate);
  ``mass_nmse_first2000`` / ``mass_nmse_last2000``: the same over the first / last 2000
  steps; ``mass_nmse_incl_prior``: the whole trial including the prior;
  ``mass_settle_s``: the time from which the estimate stays within 10 % of the
  schedule's range of the truth (null if never); ``mass_var`` / ``mass_nmse_var_floor``:
  the trial's var(m) and the floor of the normaliser ((m2 - m1)^2 / 12 of the trained
  masses);
* ``ee_tracking_rmse_m`` / ``ee_tracking_max_m``: hand (grasp centre) position error
  against the desired path; ``ee_tracking_rmse_last2000_m`` over the last 2000 steps;
* ``torque_rmse_vs_oracle``: RMS over steps and joints of the applied torque minus the
  oracle's feed-forward at the same desired and measured state and the true mass [N m].
"""

import contextlib
import copy
import dataclasses
import multiprocessing
import platform
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from drake_tactile.artifacts import ResultsFolder
from drake_tactile.claims import write_claims
from drake_tactile.cli import die_with_parent, worker_pool
from drake_tactile.config import (INPUT_FILTER_HZ, ConfigError, ExperimentConfig, SceneConfig, changed_fields,
                                  check_config, config_hash, dump_config)
from drake_tactile.data import CollectionConfigs, collect, load_dataset
from drake_tactile.learning import (direct_model_path, evaluate_map, train_direct, train_direct_part,
                                    structured_labels, train_direct_structured, train_linear_in_mass)
from drake_tactile.metrics import TAIL, mass_var_floor, push_metrics, trial_metrics
from drake_tactile.page import write_index
from drake_tactile.progress import Progress, report, shared_progress
from drake_tactile.sensing import observation_noise_variances, resolve_sensing, with_model_defaults
from drake_tactile.simulation import run_trial
from drake_tactile.strategies import REGISTRY, Models, TestRig, build_test_rig, check_strategy, reset_rig, strategies_for
from drake_tactile.systems.oracle import OracleFeedforward
from drake_tactile.tasks import task_spec
from drake_tactile.trajectories import (
    arm_kinematics,
    joint_trajectory,
    trajectory_label,
    trajectory_names,
    training_trajectories,
    validation_trajectories,
)

def _log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


# ----------------------------------------------------------------------------- config


def resolve(config: ExperimentConfig) -> ExperimentConfig:
    """Fills the task-dependent defaults (strategies, trajectories, schedule) in a copy and
    checks everything that needs no data or models, so a bad config fails before any work:
    every field's type and range (:func:`~drake_tactile.config.check_config`; a
    :class:`~drake_tactile.config.ConfigError` names the key), then what depends on several
    fields. :func:`defaults_applied` lists the defaults that were filled in."""
    c = copy.deepcopy(config)
    check_config(c)
    with _as_config_error("task"):
        spec = task_spec(c.task)
    c.scene = dataclasses.replace(c.scene, task=c.task)
    c.learning = c.learning.with_task_defaults(spec.excited_copies, c.protocol)
    if c.learning.m2 == -1:
        c.learning.m2 = spec.m2
    if c.learning.m2 <= c.learning.m1:
        raise ConfigError(f"learning.m2: must be above learning.m1 = {c.learning.m1:g}, got {c.learning.m2:g}")
    if c.control.feedback_fraction == -1:
        c.control.feedback_fraction = spec.feedback_fraction
    for kind, hz in INPUT_FILTER_HZ[c.sensing.model].items():
        if getattr(c.learning, f"{kind}_input_filter_hz") == -1:
            setattr(c.learning, f"{kind}_input_filter_hz", hz)
    if not c.strategies:
        c.strategies = strategies_for(c.task)
    if len(set(c.strategies)) != len(c.strategies):
        dupes = sorted({s for s in c.strategies if c.strategies.count(s) > 1})
        raise ConfigError(f"strategies: duplicate strategies: {', '.join(dupes)}")
    for s in c.strategies:
        with _as_config_error("strategies"):
            check_strategy(s, c.task)
    with _as_config_error("test_trajectories"):
        if not c.test_trajectories:
            c.test_trajectories = trajectory_names(c.task, c.trajectory)
        if not c.training_trajectories:
            c.training_trajectories = training_trajectories(c.task, c.trajectory)
        if not c.validation_trajectories:
            c.validation_trajectories = validation_trajectories(c.task, c.trajectory)
    clash = sorted(set(c.validation_trajectories) & (set(c.training_trajectories) | set(c.test_trajectories)))
    if clash:
        raise ConfigError(f"validation_trajectories: {clash} are also training or test trajectories")
    sched = dataclasses.replace(c.schedule)
    if sched.kind == "linear":
        start, end = spec.schedule
        sched.start = start if sched.start == -1 else sched.start
        sched.end = end if sched.end == -1 else sched.end
    elif sched.kind == "sine":
        sched.start = 0.015 if sched.start == -1 else sched.start
    c.schedule = sched
    if abs(c.trajectory.time_step - c.scene.time_step) > 1e-15:
        raise ConfigError(f"trajectory.time_step: {c.trajectory.time_step} != scene.plant.time_step "
                          f"{c.scene.time_step} (the control step is the plant's)")
    with _as_config_error("sensing"):
        c.sensing = with_model_defaults(c.sensing)
        params = resolve_sensing(c.sensing)
    mb = c.control.model_based
    if mb.prefilter_hz == -1:
        mb.prefilter_hz = 0.5 * params.acceleration_cutoff_hz
    # The schedule and the trajectories (reach, IK) are checked here, before data or training.
    keys = ("test_trajectories", "training_trajectories") + (("validation_trajectories",) if c.split == "validation"
                                                              else ())
    for key in keys:
        for name in getattr(c, key):
            with _as_config_error(f"{key} {name:g}"):
                jt = joint_trajectory(c.task, name, c.trajectory)
            with _as_config_error("schedule"):
                mass_schedule(c, jt.n_steps)
    return c


@contextlib.contextmanager
def _as_config_error(key: str):
    """A ``ValueError`` of the block as a :class:`ConfigError` about ``key`` (resolve's checks
    that call into the scene, the trajectories or the sensing model)."""
    try:
        yield
    except ConfigError:
        raise
    except ValueError as err:
        raise ConfigError(f"{key}: {err}") from err


def defaults_applied(given: ExperimentConfig, resolved: ExperimentConfig) -> list[str]:
    """``key = value`` for every field ``resolve`` filled in (a -1 or empty "default" left in
    ``given``: the task's trajectories, schedule, labelled mass, gains and excited copies,
    the sensing model's values, ...), the run's first lines and config.yaml's heading."""
    notes = []
    for key, value in changed_fields(given, resolved):
        if key == "scene.task":
            continue
        text = f"{value:g}" if isinstance(value, float) else str(value)
        notes.append(f"{key} = {text} (default)")
    return notes


def trial_trajectories(config: ExperimentConfig) -> list[float]:
    """The trajectories the trials run on: the test or the validation ones (``config.split``;
    config must be resolved)."""
    return list(config.validation_trajectories if config.split == "validation" else config.test_trajectories)


def mass_schedule(config: ExperimentConfig, n_steps: int) -> np.ndarray:
    """The true mass of every control step of a test trial (config must be resolved)."""
    s = config.schedule
    dt = config.scene.time_step
    t = np.arange(n_steps) * dt
    if s.kind == "linear":
        m = s.start + (s.end - s.start) * np.arange(n_steps) / max(n_steps - 1, 1)
        m = np.clip(m, min(s.start, s.end), max(s.start, s.end))  # rounding must not leave [start, end]
    elif s.kind == "sine":
        m = s.start + s.amplitude * np.sin(2 * np.pi * t / s.period)
    else:
        m = np.asarray(s.values, dtype=float)[np.searchsorted(np.asarray(s.times, dtype=float), t, side="right")]
    if np.any(m < 0) or not np.all(np.isfinite(m)):
        raise ValueError("the mass schedule goes negative or non-finite")
    return m


def collection_configs(config: ExperimentConfig) -> CollectionConfigs:
    default = SceneConfig(task=config.task)
    overrides = {
        f.name: getattr(config.scene, f.name)
        for f in dataclasses.fields(SceneConfig)
        if f.name != "task" and getattr(config.scene, f.name) != getattr(default, f.name)
    }
    return CollectionConfigs(trajectory=config.trajectory, pid=config.pid, data=config.data, sensing=config.sensing,
                             seed=config.seed, scene_overrides=overrides)


# ----------------------------------------------------------------------------- models


def prepare_models(config: ExperimentConfig, progress: bool = True) -> tuple[Models, dict]:
    """Collects (cached) the data and trains (cached) the maps the strategies need.

    Returns the models and a ``regression`` record per map: ``nmse`` the held-out nMSE per
    output on the interleaved samples (the paper's split: every second sample of the
    training trajectories), ``nmse_whole_trajectory`` the nMSE per output on the PID data
    of the validation trajectories (whole trajectories the map never saw, at its masses;
    cached), its receptive fields and training time. With ``learning.direct_dagger_rounds``
    > 0 the direct map is the aggregated one (drake_tactile/dagger.py) and its record adds
    ``dagger`` (rounds, recorded samples, held-out nMSE on the PID and the recorded parts);
    the direct map's record has its ``samples`` and ``training_samples`` in either case."""
    wanted = {m for s in config.strategies for m in REGISTRY[s].needs}
    cc = collection_configs(config)
    m1, m2 = config.learning.m1, config.learning.m2
    models, regression = Models(), {}
    var_tau, var_s = observation_noise_variances(resolve_sensing(config.sensing))
    noise_tau = var_tau + config.control.torque_model_std**2
    noise_s = var_s + config.control.sensor_model_std**2
    datasets = {}

    def dataset(masses, kind):
        copies, hz = config.learning.excited_copies(kind), config.learning.input_filter(kind)
        key = (tuple(masses), copies, hz)
        if key not in datasets:
            datasets[key] = load_dataset(config.task, masses, config.training_trajectories, cc, copies=copies,
                                         input_filter_hz=hz, progress=progress)
        return datasets[key]

    def record(name, tm, masses, xy, kind):
        regression[name] = {"nmse": tm.nmse_test, "receptive_fields": tm.n_receptive_fields,
                            "train_seconds": tm.train_seconds}
        if tm.nmse_plain is not None:
            regression[name]["nmse_own_trajectories"] = tm.nmse_plain
        # Whole trajectories never trained on: the validation trajectories' PID data.
        paths = collect(config.task, masses, config.validation_trajectories, cc, progress=False)

        def load_xy():
            d = load_dataset(config.task, masses, config.validation_trajectories, cc, progress=False,
                             input_filter_hz=config.learning.input_filter(kind))
            parts = [xy(d, i) for i in range(len(masses))]
            return np.vstack([p[0] for p in parts]), np.vstack([p[1] for p in parts])

        regression[name]["nmse_whole_trajectory"] = evaluate_map(tm, paths, load_xy, progress, name)
        regression[name]["whole_trajectory_data"] = list(config.validation_trajectories)

    # The validation trajectories' PID data at every mass a wanted map has, recorded at once
    # (in parallel) before the maps are evaluated on them.
    val_masses = sorted(({m1, m2} if wanted & {"torque", "sensor"} else set())
                        | (set(config.learning.direct_masses) if wanted & {"direct", "direct_structured"} else set()))
    if val_masses:
        collect(config.task, val_masses, config.validation_trajectories, cc, progress=progress)
    # An untrained direct map is fitted in two processes (its data recorded first): a second
    # interpreter fits all its outputs but the last while the linear-in-mass maps train here,
    # then train_direct below fits the last and joins the helper's (LWPR.join_outputs; a
    # failed helper only means train_direct fits its outputs itself).
    helper, helper_columns = None, []
    if "direct" in wanted and wanted & {"torque", "sensor"} and config.learning.direct_dagger_rounds == 0 \
            and config.data.workers > 1 and not multiprocessing.current_process().daemon \
            and not direct_model_path(dataset(config.learning.direct_masses, "direct"),
                                      config.learning.direct).exists():
        helper_columns = list(range(DIRECT_OUTPUTS - 1))
        helper = _start_direct_training(config, helper_columns)

    def wait_helper() -> bool:
        code = helper.wait()
        if code != 0:
            print(f"  direct: the training process exited with code {code}; fitting its outputs here",
                  file=sys.stderr, flush=True)
        return code == 0

    try:
        for kind, target, noise_var in (("torque", "tau", noise_tau), ("sensor", "s", noise_s)):
            if kind in wanted:
                model, maps = train_linear_in_mass(kind, dataset([m1, m2], kind), target,
                                                   getattr(config.learning, kind), m1, m2, noise_var,
                                                   progress=progress)
                setattr(models, kind, model)
                for m, tm in zip((m1, m2), maps):
                    record(f"{kind}_m{m:g}", tm, [m],
                           lambda d, i, target=target: (d.x(i), d.contexts[i][target]), kind)
        if "direct_structured" in wanted:
            ds = dataset(config.learning.direct_masses, "direct_structured")
            models.direct_structured, tm = train_direct_structured(
                ds, config.learning.direct_structured, config.scene,
                pad_damping=config.learning.direct_structured_pad_damping,
                rate_cutoff_hz=config.learning.direct_structured_rate_cutoff_hz, progress=progress)
            record("direct_structured", tm, config.learning.direct_masses,
                   lambda d, i: (d.x(i), structured_labels(models.direct_structured, d, i)), "direct_structured")
        if "direct" in wanted:
            base = dataset(config.learning.direct_masses, "direct")
            rounds = config.learning.direct_dagger_rounds
            if rounds > 0:
                from drake_tactile.dagger import dagger_rounds

                last = dagger_rounds(config, base, rounds, progress=progress)
                tm = last.map
            else:
                tm = train_direct(base, config.learning.direct, progress=progress, helper_columns=helper_columns,
                                  wait_helper=wait_helper if helper is not None else None)
            models.direct = tm.model
            record("direct", tm, config.learning.direct_masses, lambda d, i: (d.xs(i), d.contexts[i]["tau"]), "direct")
            regression["direct"]["model_file"] = tm.path.name
            lengths = [len(c["t"]) for c in base.contexts]
            regression["direct"]["samples"] = last.samples if rounds > 0 else sum(lengths)
            regression["direct"]["training_samples"] = last.training_samples if rounds > 0 else \
                sum((n + 1) // 2 for n in lengths)
            if rounds > 0:
                regression["direct"]["dagger"] = {
                    "rounds": rounds, "recorded_samples": last.recorded_samples, "nmse_parts": last.nmse,
                    "recorded_files": [p.name for p in last.recorded]}
    finally:
        # Not needed any more (the map was found cached after all) or a failure here: the
        # helper must not outlive this call.
        if helper is not None and helper.poll() is None:
            helper.kill()
            helper.wait()
    return models, regression


DIRECT_OUTPUTS = 3
"""The direct map's outputs: the three arm joints' torques."""


def _start_direct_training(config: ExperimentConfig, columns) -> subprocess.Popen:
    """prepare_models' helper: a fresh interpreter (not a multiprocessing child, which would
    re-run the caller's main module) that fits the direct map's outputs ``columns``
    (:func:`~drake_tactile.learning.train_direct_part`); the config goes in on its stdin as
    YAML, the columns on its command line."""
    proc = subprocess.Popen([sys.executable, "-c", "import sys; from drake_tactile.experiment import "
                             "_train_direct_main; _train_direct_main(sys.stdin.read(), sys.argv[1:])",
                             *[str(c) for c in columns]], stdin=subprocess.PIPE, text=True,
                            start_new_session=True)  # Ctrl-C goes to the caller, which kills it
    proc.stdin.write(dump_config(config))
    proc.stdin.close()
    return proc


def _train_direct_main(config_yaml: str, columns) -> None:
    """The helper's body: the config (YAML) -> the direct map's outputs ``columns`` fitted
    into the model cache's part file."""
    from pydrake.common.yaml import yaml_load_typed

    die_with_parent()
    config = yaml_load_typed(schema=ExperimentConfig, data=config_yaml)
    base = load_dataset(config.task, config.learning.direct_masses, config.training_trajectories,
                        collection_configs(config), copies=config.learning.excited_copies("direct"), progress=False,
                        input_filter_hz=config.learning.input_filter("direct"))
    train_direct_part(base, config.learning.direct, [int(c) for c in columns])


# ----------------------------------------------------------------------------- trials


class TrialFailure(RuntimeError):
    """A trial that cannot be scored (e.g. the object is not in the grasp)."""


def trial_seed(config: ExperimentConfig, trial: int) -> int:
    """The measurement-noise seed of test trial ``trial`` (the trials differ only in it)."""
    return config.seed * 1000 + trial


def run_test_trial(config: ExperimentConfig, models: Models, strategy: str, trajectory: float, trial: int,
                   rig: TestRig | None = None) -> tuple[dict, dict]:
    """One closed-loop test trial; returns (metrics, traces). ``rig`` (a :func:`build_test_rig`
    of this strategy and trajectory) is reused when given: the station's noise is seeded per
    trial through the context, so one built diagram serves every trial."""
    jt = rig.jt if rig is not None else joint_trajectory(config.task, trajectory, config.trajectory)
    n_steps = jt.n_steps if config.test_steps <= 0 else min(jt.n_steps, config.test_steps)
    masses = mass_schedule(config, jt.n_steps)[:n_steps]
    if rig is None:
        rig = build_test_rig(strategy, config, jt, models)
    reset_rig(rig, config, masses[0], trial_seed(config, trial))
    offset = float(np.linalg.norm(rig.scene.object_displacement(rig.station.plant_context(rig.simulator.get_context()))))
    if not offset < config.control.object_loss_m:
        raise TrialFailure(f"object not held after settling: {offset * 1e3:.1f} mm from the grasp centre "
                           f"(bound {config.control.object_loss_m * 1e3:.1f} mm; mass {masses[0]:g})")
    t0 = time.perf_counter()
    run_trial(rig.simulator, rig.station, n_steps, lambda k, t: masses[k])
    wall = time.perf_counter() - t0
    return _metrics(config, rig, strategy, trajectory, trial, masses, n_steps, wall)


FIRST_UPDATE = 1
"""Index in the logged estimate ``m_hat`` (samples t_1 .. t_n) of the first filter update:
the filter skips t = 0, its first update (at t_1) is logged at t_2; ``m_hat[0]`` is the
prior (drake_tactile.metrics documents the alignment)."""


def _metrics(config, rig, strategy, trajectory, trial, masses, n_steps, wall):
    context = rig.simulator.get_context()
    logs = {k: lg.FindLog(context) for k, lg in rig.loggers.items()}
    # Logged at t_0 ... t_n: sample k+1 is the state after step k. Tracking uses t_1..t_n.
    state = logs["state"].data().T[1:n_steps + 1]
    arm_q = np.array([j.position_start() for j in rig.scene.arm_joints])
    kin = arm_kinematics(config.task)
    p = np.array([kin.position(q) for q in state[:, arm_q]])
    p_d = rig.jt.path.p[1:n_steps + 1]
    tau = logs["tau"].data().T[1:n_steps + 1]  # applied during step k (the latch, logged at t_{k+1})
    x_d = rig.x_desired[:n_steps]  # the desired source's output at t_k (no logger needed)
    x_all = logs["state"].data().T[:n_steps]
    oracle = _oracle(config.scene)
    tau_or = oracle.torques(x_d, x_all, masses[:n_steps])  # = [oracle.torque(...) for each k], batched
    t = np.arange(1, n_steps + 1) * config.scene.time_step
    m_hat = None
    if REGISTRY[strategy].estimates_mass:
        # m_hat[k], logged at t_{k+1}, has seen steps 0..k-1; it is compared with the true
        # mass of step k. m_hat[:FIRST_UPDATE] is the prior (the same value as at t_0).
        log = logs["mass_estimate"].data()
        m_hat = log[0][1:n_steps + 1]
        if not np.all(m_hat[:FIRST_UPDATE] == log[0][0]):
            raise RuntimeError("the logged mass estimate changed before its first update: the filter's timing "
                               "differs from the convention of drake_tactile.metrics")
    m1, m2 = config.learning.m1, config.learning.m2
    rec = {"strategy": strategy, "trajectory": float(trajectory), "trial": int(trial), "steps": int(n_steps)}
    rec.update(trial_metrics(t=t, m_true=masses[:n_steps], p=p, p_d=p_d, tau=tau, tau_oracle=tau_or, m_hat=m_hat,
                             first_update=FIRST_UPDATE, var_floor=mass_var_floor(m1, m2), range_floor=abs(m2 - m1),
                             tail=TAIL))
    if config.disturbance.active():
        d = config.disturbance
        rec["disturbance"] = {"force_N": list(d.force_N), "start_s": d.start_s, "duration_s": d.duration_s}
        rec.update(push_metrics(t, p, p_d, d.start_s, d.duration_s, masses[:n_steps], m_hat))
    rec.update({"wall_s": wall, "us_per_step": wall / n_steps * 1e6})
    traces = {"t": t, "m_true": masses, "p": p, "p_d": p_d,
              "tau": tau, "tau_oracle": tau_or, "s": logs["s"].data().T[1:n_steps + 1]}
    nq = rig.scene.plant.num_positions()
    traces["q"] = state[:, :nq].astype(np.float32)
    traces["object_offset"] = state[:, [j.position_start() for j in rig.scene.mount_joints]]
    if rig.scene.hinge is not None:
        traces["hinge"] = state[:, rig.scene.hinge.position_start()]
    for name in rig.parts.logs:  # a strategy's own signals, aligned as the state: t_1 .. t_n
        traces[name] = logs[name].data().T[1:n_steps + 1]
    if m_hat is not None:
        traces["m_hat"] = m_hat
        traces["m_var"] = logs["mass_estimate"].data()[1][1:n_steps + 1]
    return rec, traces


_ORACLES: dict = {}


def _oracle(scene_config: SceneConfig) -> OracleFeedforward:
    key = dump_config(scene_config)
    if key not in _ORACLES:
        _ORACLES[key] = OracleFeedforward(scene_config)
    return _ORACLES[key]


_WORKER: dict = {}
"""In a trial worker: the config, the models, the built rigs and the output folder (set by
:func:`_init_trial_worker`)."""


def _init_trial_worker(progress_init, progress_args, config_yaml: str, out_dir: str) -> None:
    from drake_tactile.config import ExperimentConfig as EC
    from pydrake.common.yaml import yaml_load_typed

    progress_init(*progress_args)
    config = yaml_load_typed(schema=EC, data=config_yaml)
    models, _ = prepare_models(config, progress=False)
    _WORKER.update(config=config, models=models, rigs={}, out=Path(out_dir))


def _run_combo(jobs) -> list[dict]:
    """The trials ``jobs`` of one (strategy, trajectory) in this worker (:data:`_WORKER`): one
    rig built for all of them and dropped after."""
    w = _WORKER
    results = []
    for strategy, trajectory, trial in jobs:
        rec = run_guarded_trial(w["config"], w["models"], strategy, trajectory, trial, w["rigs"], w["out"])
        results.append(rec)
        if rec["status"] == "ok":
            report(f"{strategy} {trajectory:g}: {rec['ee_tracking_rmse_m'] * 1e3:.3f} mm")
        else:
            report(f"{strategy} {trajectory:g}: failed")
            print(f"  {strategy} traj {trajectory:g} trial {trial}: FAILED: {rec['reason']}", file=sys.stderr,
                  flush=True)
    w["rigs"].clear()
    return results


def combos(jobs) -> list[list]:
    """``jobs`` (strategy, trajectory, trial) grouped by (strategy, trajectory), the groups in
    decreasing order of their strategy's ``cost_hint`` times their trial count (longest
    first: on a pool that hands out one group at a time, the last to finish is a short one)."""
    groups: dict = {}
    for job in jobs:
        groups.setdefault(job[:2], []).append(job)
    return sorted(groups.values(), key=lambda g: -REGISTRY[g[0][0]].cost_hint * len(g))


def trace_name(strategy: str, trajectory: float, trial: int) -> str:
    return f"{strategy}_traj{trajectory:g}_trial{trial}.npz"


def run_guarded_trial(config, models, strategy, trajectory, trial, rigs: dict, out_dir: Path | None = None,
                      traces_out: dict | None = None) -> dict:
    """:func:`run_test_trial` in its own error boundary: a trial that raises, or whose object
    leaves the grasp (:func:`object_lost`), comes back as a record with ``status: failed``
    and a ``reason``; the caller's other trials go on. ``rigs`` caches one built rig per
    (strategy, trajectory). The traces are saved to ``out_dir/traces/`` if given, and put
    in ``traces_out`` under their file name if that is given."""
    base = {"strategy": strategy, "trajectory": float(trajectory),
            "trajectory_label": trajectory_label(config.task, trajectory), "trial": int(trial)}
    try:
        key = (strategy, trajectory)
        if key not in rigs:
            rigs[key] = build_test_rig(strategy, config, joint_trajectory(config.task, trajectory, config.trajectory),
                                       models)
        rec, traces = run_test_trial(config, models, strategy, trajectory, trial, rigs[key])
    except TrialFailure as err:
        return {**base, "status": "failed", "reason": str(err)}
    except Exception as err:  # noqa: BLE001 - the boundary: any failure of one trial is recorded
        rigs.pop((strategy, trajectory), None)
        return {**base, "status": "failed", "reason": f"{type(err).__name__}: {err}".strip()}
    lost = object_lost(config, traces)
    if out_dir is not None:
        np.savez(Path(out_dir) / "traces" / trace_name(strategy, trajectory, trial), **traces)
    if traces_out is not None:
        traces_out[trace_name(strategy, trajectory, trial)] = traces
    if lost is not None:
        return {**base, **rec, "status": "failed", "reason": lost}
    return {**base, **rec, "status": "ok", "reason": None}


def object_lost(config: ExperimentConfig, traces: dict) -> str | None:
    """Why the trial counts as lost (the object left the grasp, or the state diverged), or None.

    Checked on the saved trace: the object's displacement from the grasp centre (the mount
    joints' coordinates, ``traces['object_offset']``) must stay below
    ``control.object_loss_m`` at every step; every logged signal must be finite."""
    for name in ("p", "tau", "s"):
        if not np.all(np.isfinite(traces[name])):
            return f"non-finite {name} during the trial (diverged)"
    offset = traces.get("object_offset")
    if offset is not None and offset.size:
        d = np.linalg.norm(offset, axis=1)
        k = int(np.argmax(d > config.control.object_loss_m)) if np.any(d > config.control.object_loss_m) else -1
        if k >= 0:
            return (f"object lost: {d[k] * 1e3:.1f} mm from the grasp centre at t = {traces['t'][k]:.3f} s "
                    f"(bound {config.control.object_loss_m * 1e3:.1f} mm; max {d.max() * 1e3:.1f} mm)")
    return None


# ----------------------------------------------------------------------------- experiment


def versions() -> dict:
    from importlib.metadata import PackageNotFoundError, version

    import numpy

    from drake_tactile.allocator import active_allocator

    try:
        drake = version("drake")
    except PackageNotFoundError:  # a pydrake built from source
        drake = "unknown"
    return {"python": platform.python_version(), "drake": drake,
            "numpy": numpy.__version__, "allocator": active_allocator()}


def run_experiment(config: ExperimentConfig, out_dir: Path, *, export_diagrams: Path | None = None,
                   replay=()) -> dict:
    """The whole experiment; writes results to ``out_dir`` and returns the metrics.

    The run is written into a temporary sibling folder and moved into place at the end
    (:class:`~drake_tactile.artifacts.ResultsFolder`, ``manifest.json`` last): an interrupted
    or failed run leaves ``out_dir`` as it was, so its config.yaml always describes the
    metrics.json beside it. ``replay``: strategies whose first trial on each test
    trajectory gets a 3-D replay in ``replays/`` (drake_tactile/replay.py)."""
    t_start = time.perf_counter()
    given, config = config, resolve(config)
    with ResultsFolder(out_dir, config_hash=config_hash(config)) as results_folder:
        out = results_folder.path
        (out / "traces").mkdir(parents=True, exist_ok=True)
        notes = defaults_applied(given, config)
        results_folder.write_text("config.yaml", "".join(f"# {n}\n" for n in notes) + dump_config(config))
        _log(f"{config.task}: running with")
        for n in notes:
            _log(f"  {n}")
        _log(f"[1/4] data + models for {config.task}: strategies {', '.join(config.strategies)}")
        t0 = time.perf_counter()
        models, regression = prepare_models(config)
        t_models = time.perf_counter() - t0
        _log(f"[2/4] diagrams -> {Path(out_dir) / 'diagrams'}")
        from drake_tactile.diagrams import export_strategy_diagrams

        export_strategy_diagrams(config, models, out / "diagrams")
        if export_diagrams is not None:
            export_strategy_diagrams(config, models, Path(export_diagrams))
        jobs = [(s, tr, k) for s in config.strategies for tr in trial_trajectories(config) for k in range(config.trials)]
        workers = max(1, min(config.data.workers, len(jobs)))
        _log(f"[3/4] {len(jobs)} test trials on {workers} worker(s)")
        t0 = time.perf_counter()
        groups = combos(jobs)
        cfg_yaml = dump_config(config)
        ctx, bar = multiprocessing.get_context("spawn"), Progress(len(jobs), "trials", "trial")
        with shared_progress(bar, ctx) as (init, initargs):
            if workers == 1:
                _WORKER.update(config=config, models=models, rigs={}, out=out)
                results = [r for g in groups for r in _run_combo(g)]
                _WORKER.clear()
            else:
                # One (strategy, trajectory) at a time to whichever worker is free: each
                # builds only the rigs of the groups it runs.
                with worker_pool(min(workers, len(groups)), initializer=_init_trial_worker,
                                 initargs=(init, initargs, cfg_yaml, str(out))) as pool:
                    results = [r for part in pool.imap_unordered(_run_combo, groups) for r in part]
        bar.close(f"trials: {len(jobs)} in {bar.elapsed:.1f} s on {workers} worker(s)")
        t_test = time.perf_counter() - t0
        order = {(s, tr, k): i for i, (s, tr, k) in enumerate(jobs)}
        results.sort(key=lambda r: order[(r["strategy"], r["trajectory"], r["trial"])])
        metrics = {
            "task": config.task,
            "task_info": task_spec(config.task).info(),
            "split": config.split,
            "trajectories": trial_trajectories(config),
            "config_hash": config_hash(config),
            "versions": versions(),
            "regression": regression,
            "trials": results,
            "summary": summarize(results),
            "timing_s": {"data_and_models": t_models, "test": t_test, "total": None},
        }
        _log("[4/4] figures")
        results_folder.write_json("metrics.json", metrics)
        from drake_tactile.figures import plot_results

        plot_results(out)
        metrics["timing_s"]["total"] = time.perf_counter() - t_start
        results_folder.write_json("metrics.json", metrics)
        if replay:
            from drake_tactile.replay import write_replays

            written = write_replays(out, list(replay))
            _log(f"{len(written)} replay(s) in {Path(out_dir) / 'replays'}")
        write_claims(out)  # claims.json, claims.md: the paper's claims checked against these metrics
        write_index(out)  # index.html: tables, figures, diagrams and replays on one page
    return metrics


SUMMARY_KEYS = ("ee_tracking_rmse_m", "ee_tracking_max_m", "ee_tracking_rmse_last2000_m", "mass_nmse",
                "mass_nmse_first2000", "mass_nmse_last2000", "mass_nmse_incl_prior", "mass_settle_s",
                "torque_rmse_vs_oracle", "ee_tracking_rmse_push_m", "ee_tracking_rmse_after_push_m",
                "mass_bias_push", "mass_bias_after_push", "us_per_step")
"""The trial figures summarised per (strategy, trajectory)."""


def summarize(results: list[dict]) -> list[dict]:
    """Per (strategy, trajectory): mean, min, max and standard deviation (population, over
    trials) of the main metrics, and ``n`` the trials that had the figure (a trial's None,
    e.g. a never-settling estimate, is left out; all None gives None)."""
    rows = {}
    for r in results:
        rows.setdefault((r["strategy"], r["trajectory"]), []).append(r)
    out = []
    for (s, tr), all_rs in rows.items():
        rs = [r for r in all_rs if r.get("status", "ok") == "ok"]
        row = {"strategy": s, "trajectory": tr, "trials": len(rs), "failed": len(all_rs) - len(rs)}
        for k in SUMMARY_KEYS:
            vals = [r[k] for r in rs if r.get(k) is not None]
            row[k] = {"mean": float(np.mean(vals)), "min": float(np.min(vals)), "max": float(np.max(vals)),
                      "std": float(np.std(vals)), "n": len(vals)} if vals else None
        out.append(row)
    return out


def summary_table(metrics: dict) -> str:
    lines = [f"{'strategy':>14} {'traj':>6} {'ee rmse [mm]':>13} {'last2000 [mm]':>14} {'mass nMSE (min..max)':>26} "
             f"{'tau rmse':>9} {'failed':>6}"]
    for row in metrics["summary"]:
        if row["trials"] == 0:
            lines.append(f"{row['strategy']:>14} {row['trajectory']:>6g} {'all trials failed':>63} {row['failed']:>6}")
            continue
        m = row["mass_nmse"]
        mass = f"{m['mean']:.2e} ({m['min']:.1e}..{m['max']:.1e})" if m else "-"
        lines.append(
            f"{row['strategy']:>14} {row['trajectory']:>6g} {row['ee_tracking_rmse_m']['mean'] * 1e3:>13.3f} "
            f"{row['ee_tracking_rmse_last2000_m']['mean'] * 1e3:>14.3f} {mass:>26} "
            f"{row['torque_rmse_vs_oracle']['mean']:>9.4f} {row['failed']:>6}"
        )
    return "\n".join(lines)
