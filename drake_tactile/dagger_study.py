"""The DAgger study (experiments/dagger.py): every round of drake_tactile/dagger.py's
aggregation judged in closed loop on the validation and the test trajectories, beside a
reference strategy; the rounds recommended are chosen on the validation trajectories only.
Writes ``dagger.json`` (after every round, reused by a rerun), ``dagger.csv`` and a curve.
"""

from __future__ import annotations

import dataclasses
import json
import sys
import time
from pathlib import Path

import numpy as np

from drake_tactile.artifacts import atomic_write_text, git_commit, save_figure, strict_json_dumps, versions
from drake_tactile.config import ExperimentConfig, config_hash, dump_config
from drake_tactile.cache import MODEL_DIR
from drake_tactile.metrics import TAIL, mean_sd
from drake_tactile.models import prepare_models
from drake_tactile.pool import Pool
from drake_tactile.strategies import Models
from drake_tactile.trials import run_guarded_trial


def _log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


STUDY_REFERENCE = "dynamics"
"""The strategy the direct map's rounds are compared with (the paper's claim C5)."""


def _eval_group(jobs, config: ExperimentConfig, strategy: str, models: Models) -> list[dict]:
    """The trials ``jobs`` (trajectory, trial) of one strategy on one trajectory, in
    whichever process runs them (one rig for all)."""
    rigs: dict = {}
    out = []
    for trajectory, trial in jobs:
        rec = run_guarded_trial(config, models, strategy, trajectory, trial, rigs)
        rec.pop("trajectory_label", None)
        ok = rec["status"] == "ok"
        _log(f"  {strategy} {trajectory:g} trial {trial}: " + (
            f"last-{TAIL} hand RMSE {rec['ee_tracking_rmse_last2000_m'] * 1e3:.3f} mm" if ok
            else f"failed: {rec['reason']}"))
        out.append({k: rec.get(k) for k in ("strategy", "trajectory", "trial", "status", "reason",
                                            "ee_tracking_rmse_m", "ee_tracking_rmse_last2000_m", "wall_s")})
    return out


def run_trials(config: ExperimentConfig, strategy: str, trajectories, models: Models, pool: Pool | None = None
               ) -> list[dict]:
    """``config.trials`` trials of ``strategy`` with ``models`` on each of ``trajectories``,
    one trajectory at a time to each worker of ``pool`` (None: here); one record per trial
    (status, reason, hand RMSE whole and over the last :data:`~drake_tactile.metrics.TAIL`
    steps, wall time), in (trajectory, trial) order."""
    jobs = [(float(tr), k) for tr in trajectories for k in range(config.trials)]
    groups = [[j for j in jobs if j[0] == float(tr)] for tr in dict.fromkeys(float(t) for t in trajectories)]
    pool = pool or Pool(1)
    parts = list(pool.map_unordered(_eval_group, groups, config, strategy, models))
    order = {j: i for i, j in enumerate(jobs)}
    return sorted((r for p in parts for r in p), key=lambda r: order[(r["trajectory"], r["trial"])])


def line_summary(records: list[dict]) -> dict:
    """Per trajectory (key: its name as text): the last-TAIL hand RMSE [m] of the ok trials,
    ``mean`` and ``sd`` (sample standard deviation over trials; None with fewer than 2),
    ``n`` ok trials, ``failed``."""
    out = {}
    for tr in dict.fromkeys(r["trajectory"] for r in records):
        rs = [r for r in records if r["trajectory"] == tr]
        vals = [r["ee_tracking_rmse_last2000_m"] for r in rs if r["status"] == "ok"]
        mean, sd = mean_sd(vals)
        out[f"{tr:g}"] = {"mean": mean, "sd": sd, "n": len(vals), "failed": len(rs) - len(vals)}
    return out


def recommend_rounds(rounds: list[dict], validation: list[float]) -> int:
    """The number of rounds with the lowest mean (over the validation trajectories) of the
    mean last-TAIL hand RMSE, among the rounds whose validation trials all succeeded; the
    fewer rounds on a tie. Chosen on the validation trajectories only."""
    best, best_val = None, None
    for entry in rounds:
        lines = [entry["validation"][f"{tr:g}"] for tr in validation]
        if any(s["failed"] or s["mean"] is None for s in lines):
            continue
        val = float(np.mean([s["mean"] for s in lines]))
        if best_val is None or val < best_val:
            best, best_val = entry["round"], val
    if best is None:
        raise ValueError("no round had all its validation trials succeed")
    return best


def _round_config(config: ExperimentConfig, strategy: str, rounds: int | None = None) -> ExperimentConfig:
    learning = config.learning if rounds is None else dataclasses.replace(config.learning, direct_dagger_rounds=rounds)
    return dataclasses.replace(config, strategies=[strategy], learning=learning)


def run_study(config: ExperimentConfig, rounds: int, out_dir, *, progress: bool = True) -> dict:
    """The direct map after 0 .. ``rounds`` rounds, each evaluated in closed loop on the
    validation and the test trajectories (``config.trials`` trials each), with the
    reference strategy's figures on the same trajectories. Writes ``out_dir/dagger.json``
    after every round (a round or reference whose config hash is already there is reused),
    then ``dagger.csv`` and ``dagger_curve.png`` (drawn from the saved JSON). Returns the
    JSON's content. ``config`` is resolved. One process pool (drake_tactile/pool.py, of
    ``config.data.workers`` processes) serves the whole study."""
    with Pool(config.data.workers) as pool:
        return _run_study(config, rounds, out_dir, progress, pool)


def _run_study(config: ExperimentConfig, rounds: int, out_dir, progress: bool, pool: Pool) -> dict:
    if isinstance(rounds, bool) or not isinstance(rounds, int) or rounds < 0:
        raise ValueError(f"rounds must be an integer >= 0, got {rounds!r}")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    json_path = out_dir / "dagger.json"
    previous = {}
    if json_path.is_file():
        try:
            old = json.loads(json_path.read_text())
            previous = {e["config_hash"]: e for e in old.get("rounds", []) + [old.get("reference") or {}]
                        if isinstance(e, dict) and "config_hash" in e}
        except (ValueError, KeyError, TypeError):
            previous = {}
    validation, test = list(config.validation_trajectories), list(config.test_trajectories)
    t_start = time.perf_counter()
    doc = {"task": config.task, "trials": config.trials, "validation_trajectories": validation,
           "test_trajectories": test, "training_trajectories": list(config.training_trajectories),
           "reference_strategy": STUDY_REFERENCE, "tail_steps": TAIL,
           "dagger_trials_per_line": config.learning.direct_dagger_trials,
           "config": dump_config(_round_config(config, "direct", 0)), "versions": versions(),
           "git_commit": git_commit(), "reference": None, "rounds": [], "recommended_rounds": None, "wall_s": None}

    def save():
        atomic_write_text(json_path, strict_json_dumps(doc, indent=1))

    def evaluate(cfg, strategy, models):
        recs = run_trials(cfg, strategy, validation + test, models, pool)
        return {"validation": line_summary([r for r in recs if r["trajectory"] in validation]),
                "test": line_summary([r for r in recs if r["trajectory"] in test]), "trials": recs}

    ref_cfg = _round_config(config, STUDY_REFERENCE)
    h = config_hash(ref_cfg)
    if h in previous:
        doc["reference"] = previous[h]
        _log(f"reference {STUDY_REFERENCE}: reused from {json_path}")
    else:
        _log(f"reference {STUDY_REFERENCE}: models, then {config.trials} trial(s) on each of {validation + test}")
        ref_models, _ = prepare_models(ref_cfg, progress=progress, pool=pool)
        t0 = time.perf_counter()
        doc["reference"] = {"config_hash": h, "strategy": STUDY_REFERENCE, **evaluate(ref_cfg, STUDY_REFERENCE, ref_models),
                            "eval_wall_s": time.perf_counter() - t0}
    save()
    for r in range(rounds + 1):
        cfg = _round_config(config, "direct", r)
        h = config_hash(cfg)
        if h in previous:
            doc["rounds"].append(previous[h])
            _log(f"round {r}: reused from {json_path}")
            save()
            continue
        _log(f"round {r}: the direct map after {r} DAgger round(s)")
        t0 = time.perf_counter()
        models, regression = prepare_models(cfg, progress=progress, pool=pool)
        t_models = time.perf_counter() - t0
        reg = regression["direct"]
        model_path = MODEL_DIR / reg["model_file"]
        t0 = time.perf_counter()
        ev = evaluate(cfg, "direct", Models(direct=models.direct))
        entry = {"round": r, "config_hash": h, "samples": reg["samples"], "training_samples": reg["training_samples"],
                 "recorded_samples": reg.get("dagger", {}).get("recorded_samples", 0),
                 "receptive_fields": reg["receptive_fields"], "nmse_heldout": reg["nmse"],
                 "nmse_heldout_pid": reg.get("dagger", {}).get("nmse_parts", {}).get("pid", reg["nmse"]),
                 "nmse_heldout_recorded": reg.get("dagger", {}).get("nmse_parts", {}).get("dagger"),
                 "nmse_validation_pid": reg["nmse_whole_trajectory"], "model_file": model_path.name,
                 "models_wall_s": t_models, "eval_wall_s": time.perf_counter() - t0, **ev}
        doc["rounds"].append(entry)
        save()
        summary = ", ".join(f"{k} {v['mean'] * 1e3:.3f}" if v["mean"] is not None else f"{k} failed"
                            for part in ("validation", "test") for k, v in ev[part].items())
        _log(f"round {r}: last-{TAIL} hand RMSE [mm] {summary}")
    doc["recommended_rounds"] = {
        "rounds": recommend_rounds(doc["rounds"], validation), "chosen_on": "validation",
        "trajectories": validation,
        "criterion": f"lowest mean over the validation trajectories of the mean last-{TAIL} hand RMSE "
                     "(rounds whose validation trials all succeeded; fewer rounds on a tie)"}
    doc["wall_s"] = time.perf_counter() - t_start
    save()
    write_csv(doc, out_dir / "dagger.csv")
    plot_study(json_path, out_dir / "dagger_curve.png")
    return doc


def write_csv(doc: dict, path) -> Path:
    """One row per (round, trajectory): the direct map's last-TAIL hand RMSE (mean, sd, ok
    trials, failed) beside the reference's, and the round's data and map figures."""
    import csv
    import io


    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    n_out = len(doc["rounds"][0]["nmse_heldout"]) if doc["rounds"] else 0
    w.writerow(["round", "split", "trajectory", "direct_rmse_last_mm_mean", "direct_rmse_last_mm_sd", "direct_ok",
                "direct_failed", f"{doc['reference_strategy']}_rmse_last_mm_mean",
                f"{doc['reference_strategy']}_rmse_last_mm_sd", "samples", "training_samples", "recorded_samples",
                "receptive_fields_max"] + [f"nmse_heldout_{j}" for j in range(n_out)])

    def mm(v):
        return "" if v is None else f"{v * 1e3:.6g}"

    for e in doc["rounds"]:
        for split in ("validation", "test"):
            for tr, s in e[split].items():
                ref = doc["reference"][split].get(tr, {}) if doc["reference"] else {}
                w.writerow([e["round"], split, tr, mm(s["mean"]), mm(s["sd"]), s["n"], s["failed"],
                            mm(ref.get("mean")), mm(ref.get("sd")), e["samples"], e["training_samples"],
                            e["recorded_samples"], max(e["receptive_fields"])]
                           + [f"{v:.6g}" for v in e["nmse_heldout"]])
    return atomic_write_text(Path(path), buf.getvalue())


def plot_study(json_path, png_path) -> Path:
    """The last-TAIL hand RMSE against the round per trajectory (error bars: the sample s.d.
    over trials), the reference strategy as a dashed line per trajectory, from the saved
    ``dagger.json``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from drake_tactile.trajectories import trajectory_label

    doc = json.loads(Path(json_path).read_text())
    fig, ax = plt.subplots(figsize=(7, 4.5))
    colors = plt.get_cmap("tab10")
    rounds = [e["round"] for e in doc["rounds"]]
    i = 0
    for split in ("validation", "test"):
        for tr in [f"{t:g}" for t in doc[f"{split}_trajectories"]]:
            c = colors(i % 10)
            i += 1
            ys = [e[split][tr]["mean"] for e in doc["rounds"]]
            sds = [e[split][tr]["sd"] or 0.0 for e in doc["rounds"]]
            x = [r for r, y in zip(rounds, ys) if y is not None]
            y = [v * 1e3 for v in ys if v is not None]
            err = [s * 1e3 for s, v in zip(sds, ys) if v is not None]
            label = f"{trajectory_label(doc['task'], float(tr))} ({split})"
            ax.errorbar(x, y, yerr=err, color=c, marker="o" if split == "test" else "s", capsize=3,
                        ls="-" if split == "test" else "-.", label=label)
            ref = (doc["reference"] or {}).get(split, {}).get(tr, {}).get("mean")
            if ref is not None:
                ax.axhline(ref * 1e3, color=c, ls="--", lw=1)
    ax.set_yscale("log")
    ax.set_xticks(rounds)
    ax.set_xlabel("DAgger rounds")
    ax.set_ylabel(f"hand RMSE, last {doc['tail_steps']} steps [mm]")
    rec = doc.get("recommended_rounds") or {}
    ax.set_title(f"{doc['task']}: direct map per round (solid), {doc['reference_strategy']} (dashed)"
                 + (f"; chosen on validation: {rec['rounds']}" if rec else ""), fontsize=9)
    ax.legend(fontsize=7)
    ax.grid(True, which="both", alpha=0.3)
    return save_figure(fig, png_path, dpi=120)
