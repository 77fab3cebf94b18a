"""The resolved config: every default filled in once, everything checked before any work.

``resolve(config)`` returns a copy of an ``ExperimentConfig`` in which no field is left at a
"default" marker (-1, an empty list): the task's (drake_tactile/tasks.py: trajectories,
schedule, labelled mass, feedback gains, excited copies), the sensing model's and the
input filters' defaults are written in, and every value has been checked (its type and
range, drake_tactile.config.check_config; then what depends on several fields: the
strategies that apply, the trajectories the arm can reach, the mass schedule, an
estimator period on the plant's grid). Nothing
downstream works a default out again. ``defaults_applied`` lists what was filled in.
"""

import contextlib
import copy
import dataclasses
import os

from drake_tactile.config import (INPUT_FILTER_HZ, OBSERVATION_FILTER_HZ, ConfigError, ExperimentConfig, SceneConfig, changed_fields,
                                  check_config)
from drake_tactile.data import CollectionConfigs
from drake_tactile.sensing import resolve_sensing, with_model_defaults
from drake_tactile.strategies import check_strategy, strategies_for
from drake_tactile.systems.sample_buffer import check_grid
from drake_tactile.tasks import task_spec
from drake_tactile.trajectories import joint_trajectory, trajectory_names, training_trajectories, validation_trajectories
from drake_tactile.trials import mass_schedule

__all__ = ["resolve", "defaults_applied", "trial_trajectories", "collection_configs", "max_workers"]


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
    if c.control.kalman.m0 == -1:
        c.control.kalman.m0 = spec.prior_mass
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
    if c.control.observation_filter_hz == -1:
        c.control.observation_filter_hz = OBSERVATION_FILTER_HZ[c.sensing.model]
    d = c.disturbance
    if d.hinge_offset_deg != 0.0 and spec.hinge is None:
        raise ConfigError(f"disturbance.hinge_offset_deg: the {c.task} task's object has no hinge")
    if d.duration_s == 0 and any(f != 0.0 for f in d.force_N):
        raise ConfigError(f"disturbance.duration_s: 0 with force_N {list(d.force_N)}: no push would act; give its "
                          "duration (and start_s)")
    if c.data.workers > max_workers():
        raise ConfigError(f"data.workers: {c.data.workers} worker processes on a machine of {os.cpu_count()} cores; "
                          f"at most {max_workers()} (4 a core)")
    # The schedule and the trajectories (reach, IK) are checked here, before data or training.
    keys = ("test_trajectories", "training_trajectories") + (("validation_trajectories",) if c.split == "validation"
                                                              else ())
    for key in keys:
        for name in getattr(c, key):
            with _as_config_error(f"{key} {name:g}"):
                jt = joint_trajectory(c.task, name, c.trajectory)
            with _as_config_error("schedule"):
                mass_schedule(c, jt.n_steps)
            with _as_config_error("control.estimator_period_steps"):
                check_grid(c.control.estimator_period_steps, c.scene.time_step, jt.n_steps + 10)
            if key != "training_trajectories" and c.disturbance.active():
                n = jt.n_steps if c.test_steps <= 0 else min(jt.n_steps, c.test_steps)
                end = n * c.scene.time_step
                if c.disturbance.start_s >= end:
                    raise ConfigError(f"disturbance.start_s: the push starts at {c.disturbance.start_s:g} s, after the "
                                      f"trials on {name:g} end ({end:g} s); start it within the trial")
    return c


def max_workers() -> int:
    """The most worker processes a run or a sweep may start: 4 a core (more only queue for
    the cores and cost memory: each holds a plant and its maps)."""
    return 4 * (os.cpu_count() or 1)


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


def collection_configs(config: ExperimentConfig, kind: str = "torque") -> CollectionConfigs:
    """The configs of the PID recordings that map ``kind`` learns from: the run's station,
    path, PID, data and sensing; for a task whose mass distribution moves, the direct maps'
    unlabelled contexts are recorded with the weight moving (``CollectionConfigs.moving``),
    the labelled maps' with it at shift 0."""
    default = SceneConfig(task=config.task)
    overrides = {
        f.name: getattr(config.scene, f.name)
        for f in dataclasses.fields(SceneConfig)
        if f.name != "task" and getattr(config.scene, f.name) != getattr(default, f.name)
    }
    moving = task_spec(config.task).distribution is not None and kind in ("direct", "direct_structured")
    return CollectionConfigs(trajectory=config.trajectory, pid=config.pid, data=config.data, sensing=config.sensing,
                             seed=config.seed, scene_overrides=overrides, moving=moving)
