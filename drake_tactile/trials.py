"""One test trial: its seed, the mass schedule, the run, its metrics and traces, the error
boundary around it; and the summary of many.

Metrics of a trial (``metrics.json``, documented in docs/tools.md; computed by the pure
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

Summaries (:func:`summarize`) give the mean, min, max and the sample standard deviation
(n - 1) over the ok trials.
"""

import time
from pathlib import Path

import numpy as np

from drake_tactile.config import ExperimentConfig, SceneConfig, dump_config
from drake_tactile.metrics import TAIL, mass_var_floor, mean_sd, push_metrics, trial_metrics
from drake_tactile.simulation import run_batch
from drake_tactile.rig import BatchRig, Rig, build_batch_rig, build_rig, reset_batch
from drake_tactile.strategies import REGISTRY, Models
from drake_tactile.systems.oracle import OracleFeedforward
from drake_tactile.tasks import task_spec
from drake_tactile.trajectories import arm_kinematics, joint_trajectory, trajectory_label

__all__ = ["TrialFailure", "trial_seed", "mass_schedule", "run_test_trial", "run_test_batch", "run_guarded_trial",
           "run_guarded_batch", "run_unit", "object_lost",
           "trace_name", "summarize", "summary_table", "SUMMARY_KEYS", "FIRST_UPDATE"]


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


def shift_schedule(config: ExperimentConfig, n_steps: int) -> np.ndarray | None:
    """Where the moving weight of a task whose mass distribution moves is during every control
    step of a test trial (its ``Distribution.schedule``); None for the other tasks."""
    dist = task_spec(config.task).distribution
    return None if dist is None else config.schedule.shift_scale * dist.shifts(n_steps)


class TrialFailure(RuntimeError):
    """A trial that cannot be scored (e.g. the object is not in the grasp)."""


def trial_seed(config: ExperimentConfig, trial: int) -> int:
    """The measurement-noise seed of test trial ``trial`` (the trials differ only in it)."""
    return config.seed * 1000 + trial


def run_test_trial(config: ExperimentConfig, models: Models, strategy: str, trajectory: float, trial: int,
                   rig: Rig | None = None) -> tuple[dict, dict]:
    """One closed-loop test trial; returns (metrics, traces). ``rig`` (a :func:`build_rig`
    of this strategy and trajectory) is reused when given: the station's noise is seeded per
    trial through the context, so one built diagram serves every trial."""
    if rig is None:
        batch = None
    else:
        batch = BatchRig(strategy, rig.diagram, rig.simulator, [rig])
    (out,) = run_test_batch(config, models, strategy, [(trajectory, trial)], batch)
    if isinstance(out, TrialFailure):
        raise out
    return out


def _lane_plan(config: ExperimentConfig, jt):
    n_steps = jt.n_steps if config.test_steps <= 0 else min(jt.n_steps, config.test_steps)
    masses = mass_schedule(config, jt.n_steps)[:n_steps]
    shifts = shift_schedule(config, jt.n_steps)
    return n_steps, masses, None if shifts is None else shifts[:n_steps]


def run_test_batch(config: ExperimentConfig, models: Models, strategy: str, jobs: list,
                   batch: BatchRig | None = None, configs: list | None = None) -> list:
    """The test trials ``jobs`` ([(trajectory, trial)], K of them) of ``strategy`` stepped
    together in one batched rig (drake_tactile/rig.py; ``batch``, a :func:`build_batch_rig`
    of these trajectories, is reused when given). Returns per job its (metrics, traces), or
    the :class:`TrialFailure` of a trial whose object is not held after settling (its copy
    still runs with the others; its results are not scored). ``wall_s`` of a trial is the
    batch's wall time; ``us_per_step`` the batch's wall time over all its trials' steps (a
    trial-step's share), with ``batch`` the number of trials stepped together. ``configs``:
    one config per job where the trials differ in more than trajectory and seed (e.g. a push
    or a mass schedule of their own; :func:`~drake_tactile.rig.build_batch_rig` says what
    they must share); default ``config`` for all."""
    jobs = [(float(tr), int(k)) for tr, k in jobs]
    configs = [config] * len(jobs) if configs is None else list(configs)
    if len(configs) != len(jobs):
        raise ValueError(f"{len(configs)} configs for {len(jobs)} trials")
    if batch is None:
        jts = [joint_trajectory(c.task, tr, c.trajectory) for c, (tr, _) in zip(configs, jobs)]
        batch = build_batch_rig(strategy, configs, jts, models)
    if len(batch.lanes) != len(jobs):
        raise ValueError(f"a batch of {len(batch.lanes)} lanes cannot run {len(jobs)} trials")
    plans = [_lane_plan(c, lane.jt) for c, lane in zip(configs, batch.lanes)]
    reset_batch(batch, configs, [m[0] for _, m, _ in plans], [trial_seed(c, k) for c, (_, k) in zip(configs, jobs)],
                [0.0 if sh is None else sh[0] for _, _, sh in plans],
                [np.radians(c.disturbance.hinge_offset_deg) for c in configs])
    context = batch.simulator.get_context()
    unheld = []
    for c, lane, (_, masses, _) in zip(configs, batch.lanes, plans):
        offset = float(np.linalg.norm(lane.scene.object_displacement(lane.station.plant_context(context))))
        unheld.append(None if offset < c.control.object_loss_m else TrialFailure(
            f"object not held after settling: {offset * 1e3:.1f} mm from the grasp centre "
            f"(bound {c.control.object_loss_m * 1e3:.1f} mm; mass {masses[0]:g})"))
    if len(jobs) == 1 and unheld[0] is not None:
        return unheld
    t0 = time.perf_counter()
    run_batch(batch.simulator, [lane.station for lane in batch.lanes], [n for n, _, _ in plans],
              [(lambda j, t, m=m: m[j]) for _, m, _ in plans],
              [None if sh is None else (lambda j, t, sh=sh: sh[j]) for _, _, sh in plans])
    wall = time.perf_counter() - t0
    share = wall / max(sum(n for n, _, _ in plans), 1)
    out = []
    for c, lane, (trajectory, trial), (n_steps, masses, shifts), failure in zip(configs, batch.lanes, jobs, plans,
                                                                                 unheld):
        if failure is not None:
            out.append(failure)
            continue
        rec, traces = _metrics(c, lane, strategy, trajectory, trial, masses, n_steps, wall, shifts)
        rec.update({"us_per_step": share * 1e6, "batch": len(jobs)})
        out.append((rec, traces))
    return out


FIRST_UPDATE = 1
"""Index in the logged estimate ``m_hat`` (samples t_1 .. t_n) of the first filter update:
the filter skips t = 0, its first update (at t_1) is logged at t_2; ``m_hat[0]`` is the
prior (drake_tactile.metrics documents the alignment)."""


def _metrics(config, rig, strategy, trajectory, trial, masses, n_steps, wall, shifts=None):
    context = rig.simulator.get_context()
    logs = {k: lg.FindLog(context) for k, lg in rig.loggers.items()}
    # Logged at t_0 ... t_n: sample k+1 is the state after step k. Tracking uses t_1..t_n.
    state = logs["state"].data().T[1:n_steps + 1]
    layout = rig.station.state_scene  # its joints index the logged state (a single station's layout)
    arm_q = np.array([j.position_start() for j in layout.arm_joints])
    kin = arm_kinematics(config.task)
    p = np.array([kin.position(q) for q in state[:, arm_q]])
    p_d = rig.jt.path.p[1:n_steps + 1]
    tau = logs["tau"].data().T[1:n_steps + 1]  # applied during step k (the latch, logged at t_{k+1})
    x_d = rig.x_desired[:n_steps]  # the desired source's output at t_k (no logger needed)
    x_all = logs["state"].data().T[:n_steps]
    oracle = _oracle(config.scene)
    tau_or = oracle.torques(x_d, x_all, masses[:n_steps], shifts)  # = [oracle.torque(...) for each k], batched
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
    nq = rig.station.num_positions
    traces["q"] = state[:, :nq].astype(np.float32)
    traces["v_arm"] = state[:, [nq + j.velocity_start() for j in layout.arm_joints]]
    traces["object_offset"] = state[:, [j.position_start() for j in layout.mount_joints]]
    if layout.hinge is not None:
        traces["hinge"] = state[:, layout.hinge.position_start()]
    if shifts is not None:
        traces["shift"] = shifts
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
            rigs[key] = build_rig(strategy, config, joint_trajectory(config.task, trajectory, config.trajectory),
                                       models)
        rec, traces = run_test_trial(config, models, strategy, trajectory, trial, rigs[key])
    except TrialFailure as err:
        return {**base, "status": "failed", "reason": str(err)}
    except Exception as err:  # noqa: BLE001 - the boundary: any failure of one trial is recorded
        rigs.pop((strategy, trajectory), None)
        return {**base, "status": "failed", "reason": f"{type(err).__name__}: {err}".strip()}
    return _guarded_record(config, base, rec, traces, strategy, trajectory, trial, out_dir, traces_out)


def run_guarded_batch(config, models, strategy, jobs, rigs: dict, out_dir: Path | None = None,
                      traces_out: dict | None = None) -> list[dict]:
    """:func:`run_guarded_trial` for the trials ``jobs`` ([(trajectory, trial)]) of
    ``strategy`` stepped together in one batched rig (:func:`run_test_batch`; ``rigs`` caches
    one per tuple of trajectories). A trial whose object is not held, is lost or diverges is
    a failed record with its reason and the others are scored as usual. A batch whose
    simulation raises (one copy's failure stops the shared simulator) is run again one
    trial at a time, so each trial gets its own result or its own reason; its records say
    ``batch_failed``. One job is :func:`run_guarded_trial` itself."""
    jobs = [(float(tr), int(k)) for tr, k in jobs]
    if len(jobs) == 1:
        return [run_guarded_trial(config, models, strategy, *jobs[0], rigs, out_dir, traces_out)]
    key = (strategy, tuple(tr for tr, _ in jobs))
    try:
        if key not in rigs:
            jts = [joint_trajectory(config.task, tr, config.trajectory) for tr, _ in jobs]
            rigs[key] = build_batch_rig(strategy, [config] * len(jobs), jts, models)
        outs = run_test_batch(config, models, strategy, jobs, rigs[key])
    except Exception as err:  # noqa: BLE001 - the batch's boundary: each trial is run again alone
        rigs.pop(key, None)
        reason = f"{type(err).__name__}: {err}".strip()
        singles = {}
        return [{**run_guarded_trial(config, models, strategy, tr, k, singles, out_dir, traces_out),
                 "batch_failed": reason} for tr, k in jobs]
    records = []
    for (trajectory, trial), out in zip(jobs, outs):
        base = {"strategy": strategy, "trajectory": trajectory,
                "trajectory_label": trajectory_label(config.task, trajectory), "trial": trial}
        if isinstance(out, TrialFailure):
            records.append({**base, "status": "failed", "reason": str(out)})
            continue
        rec, traces = out
        records.append(_guarded_record(config, base, rec, traces, strategy, trajectory, trial, out_dir, traces_out))
    return records


def run_unit(config, models, unit, rigs: dict, out_dir: Path | None = None, traces_out: dict | None = None) -> list:
    """The trials of one unit of work (``unit`` = [(strategy, trajectory, trial)]:
    :func:`drake_tactile.experiment.combos`): with ``config.batch`` K > 1 (one strategy) in
    consecutive batches of at most K (:func:`drake_tactile.experiment.batches`, each
    :func:`run_guarded_batch`, a batched rig built once per tuple of trajectories and reset
    for each batch), else one trial at a time on a rig per (strategy, trajectory); records in
    ``unit``'s order."""
    if config.batch > 1:
        from drake_tactile.experiment import batches

        strategies = {s for s, _, _ in unit}
        if len(strategies) != 1:
            raise ValueError(f"a batch runs one strategy, got {sorted(strategies)}")
        return [rec for part in batches(list(unit), config.batch)
                for rec in run_guarded_batch(config, models, part[0][0], [(tr, k) for _, tr, k in part], rigs,
                                             out_dir, traces_out)]
    return [run_guarded_trial(config, models, s, tr, k, rigs, out_dir, traces_out) for s, tr, k in unit]


def _guarded_record(config, base, rec, traces, strategy, trajectory, trial, out_dir, traces_out) -> dict:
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


SUMMARY_KEYS = ("ee_tracking_rmse_m", "ee_tracking_max_m", "ee_tracking_rmse_last2000_m", "mass_nmse",
                "mass_nmse_first2000", "mass_nmse_last2000", "mass_nmse_incl_prior", "mass_settle_s",
                "torque_rmse_vs_oracle", "ee_tracking_rmse_push_m", "ee_tracking_rmse_after_push_m",
                "mass_bias_push", "mass_bias_after_push", "us_per_step")
"""The trial figures summarised per (strategy, trajectory)."""


def summarize(results: list[dict]) -> list[dict]:
    """Per (strategy, trajectory): mean, min, max and the sample standard deviation over
    trials (:func:`~drake_tactile.metrics.mean_sd`; None with one trial) of the main metrics,
    and ``n`` the trials that had the figure (a trial's None, e.g. a never-settling estimate,
    is left out; all None gives None)."""
    rows = {}
    for r in results:
        rows.setdefault((r["strategy"], r["trajectory"]), []).append(r)
    out = []
    for (s, tr), all_rs in rows.items():
        rs = [r for r in all_rs if r.get("status", "ok") == "ok"]
        row = {"strategy": s, "trajectory": tr, "trials": len(rs), "failed": len(all_rs) - len(rs)}
        for k in SUMMARY_KEYS:
            vals = [r[k] for r in rs if r.get(k) is not None]
            mean, sd = mean_sd(vals)
            row[k] = {"mean": mean, "min": float(np.min(vals)), "max": float(np.max(vals)),
                      "std": sd, "n": len(vals)} if vals else None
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
