"""The learned maps a run needs: data collected (cached), maps trained (cached), held-out checks.

``prepare_models(config, pool=pool)`` returns the :class:`~drake_tactile.strategies.Models`
the config's strategies need and a ``regression`` record per map (metrics.json). Uncached
data is recorded on the run's pool (drake_tactile/pool.py); on a parallel pool an untrained
direct map is fitted in two processes (a pool worker fits all its outputs but the last
while the linear-in-mass maps train here).
"""

import sys

import numpy as np

from drake_tactile.config import ExperimentConfig
from drake_tactile.data import collect
from drake_tactile.dataset import load_dataset
from drake_tactile.learning import (direct_model_path, evaluate_map, structured_labels, train_direct,
                                    train_direct_part, train_direct_structured, train_linear_in_mass)
from drake_tactile.resolve import collection_configs
from drake_tactile.sensing import observation_noise_variances, resolve_sensing
from drake_tactile.dagger import dagger_rounds
from drake_tactile.strategies import REGISTRY, Models

__all__ = ["prepare_models", "DIRECT_OUTPUTS"]


def prepare_models(config: ExperimentConfig, progress: bool = True, pool=None,
                   evaluate: bool = True) -> tuple[Models, dict]:
    """Collects (cached) the data and trains (cached) the maps the strategies need; the
    uncached data recorded and the direct map's helper run on ``pool`` (None: all here).

    Returns the models and a ``regression`` record per map: ``nmse`` the held-out nMSE per
    output on the interleaved samples (the paper's split: every second sample of the
    training trajectories), ``nmse_whole_trajectory`` the nMSE per output on the PID data
    of the validation trajectories (whole trajectories the map never saw, at its masses;
    cached; left out with ``evaluate`` False, which records no validation data), its
    receptive fields and training time. With ``learning.direct_dagger_rounds``
    > 0 the direct map is the aggregated one (drake_tactile/dagger.py) and its record adds
    ``dagger`` (rounds, recorded samples, held-out nMSE on the PID and the recorded parts);
    the direct map's record has its ``samples`` and ``training_samples`` in either case."""
    wanted = {m for s in config.strategies for m in REGISTRY[s].needs}
    ccs = {kind: collection_configs(config, kind) for kind in ("torque", "sensor", "direct", "direct_structured")}
    m1, m2 = config.learning.m1, config.learning.m2
    models, regression = Models(), {}
    var_tau, var_s = observation_noise_variances(resolve_sensing(config.sensing))
    noise_tau = var_tau + config.control.torque_model_std**2
    noise_s = var_s + config.control.sensor_model_std**2
    datasets = {}

    def dataset(masses, kind):
        copies, hz = config.learning.excited_copies(kind), config.learning.input_filter(kind)
        key = (tuple(masses), copies, hz, ccs[kind].moving)
        if key not in datasets:
            datasets[key] = load_dataset(config.task, masses, config.training_trajectories, ccs[kind], copies=copies,
                                         input_filter_hz=hz, progress=progress, pool=pool)
        return datasets[key]

    def record(name, tm, masses, xy, kind):
        regression[name] = {"nmse": tm.nmse_test, "receptive_fields": tm.n_receptive_fields,
                            "train_seconds": tm.train_seconds}
        if tm.nmse_plain is not None:
            regression[name]["nmse_own_trajectories"] = tm.nmse_plain
        if not evaluate:
            return
        # Whole trajectories never trained on: the validation trajectories' PID data.
        paths = collect(config.task, masses, config.validation_trajectories, ccs[kind], progress=False)

        def load_xy():
            d = load_dataset(config.task, masses, config.validation_trajectories, ccs[kind], progress=False,
                             input_filter_hz=config.learning.input_filter(kind))
            parts = [xy(d, i) for i in range(len(masses))]
            return np.vstack([p[0] for p in parts]), np.vstack([p[1] for p in parts])

        regression[name]["nmse_whole_trajectory"] = evaluate_map(tm, paths, load_xy, progress, name)
        regression[name]["whole_trajectory_data"] = list(config.validation_trajectories)

    # The validation trajectories' PID data at every mass a wanted map has, recorded at once
    # (in parallel) before the maps are evaluated on them.
    val = {}  # recorded with the weight moving -> (collection configs, masses)
    for kinds, masses in ((("torque", "sensor"), {m1, m2}), (("direct", "direct_structured"),
                                                             set(config.learning.direct_masses))):
        if wanted & set(kinds):
            configs = ccs[kinds[0]]
            val.setdefault(configs.moving, (configs, set()))[1].update(masses)
    for configs, masses in (val.values() if evaluate else ()):
        collect(config.task, sorted(masses), config.validation_trajectories, configs, progress=progress, pool=pool)
    # An untrained direct map is fitted in two processes (its data recorded first): a pool
    # worker fits all its outputs but the last while the linear-in-mass maps train here,
    # then train_direct below fits the last and joins the helper's (LWPR.join_outputs; a
    # failed helper only means train_direct fits its outputs itself).
    helper, helper_columns = None, []
    if "direct" in wanted and wanted & {"torque", "sensor"} and config.learning.direct_dagger_rounds == 0 \
            and pool is not None and pool.parallel \
            and not direct_model_path(dataset(config.learning.direct_masses, "direct"),
                                      config.learning.direct).exists():
        helper_columns = list(range(DIRECT_OUTPUTS - 1))
        helper = _start_direct_training(pool, config, helper_columns)

    def wait_helper() -> bool:
        try:
            helper.result()
        except Exception as err:  # noqa: BLE001 - any failure of the helper: its outputs are fitted here
            print(f"  direct: the training task failed ({type(err).__name__}: {err}); fitting its outputs here",
                  file=sys.stderr, flush=True)
            return False
        return True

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
        # helper is cancelled if it has not started (a running one ends with the pool).
        if helper is not None and not helper.done():
            helper.cancel()
    return models, regression


DIRECT_OUTPUTS = 3
"""The direct map's outputs: the three arm joints' torques."""


def _start_direct_training(pool, config: ExperimentConfig, columns):
    """prepare_models' helper on a worker of ``pool``: the direct map's outputs ``columns``
    fitted into the model cache's part file (:func:`_train_direct_part`). Returns its future."""
    return pool.submit(_train_direct_part, config, [int(c) for c in columns])


def _train_direct_part(config: ExperimentConfig, columns) -> str:
    """The helper's body: the resolved config -> the direct map's outputs ``columns`` fitted
    into the model cache's part file; returns its path."""
    base = load_dataset(config.task, config.learning.direct_masses, config.training_trajectories,
                        collection_configs(config, "direct"), copies=config.learning.excited_copies("direct"), progress=False,
                        input_filter_hz=config.learning.input_filter("direct"))
    return str(train_direct_part(base, config.learning.direct, columns))
