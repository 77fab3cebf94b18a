"""The paper's claims, checked against an experiment's ``metrics.json``.

``evaluate_claims(metrics)`` returns one entry per claim: its id, the paper's words, the
figures measured, the thresholds used (value and rationale, from :data:`THRESHOLDS`, the
one place they are set) and a verdict:

* ``pass`` / ``fail``: the figures meet / miss the thresholds;
* ``not measured``: the claim applies to the task but the run lacks what it needs (a
  strategy, enough trials, an external-push run); never a pass;
* ``not applicable``: the claim is about the other task.

``drake_tactile.claims_report.write_claims(results_dir)`` writes ``claims.json`` and
``claims.md`` next to the ``metrics.json``. The figures are read from the trial records (``metrics["trials"]``):
``mass_nmse*`` exclude the filter's prior (drake_tactile.metrics). Trials with a
``disturbance`` (an external push) count only for C6.

C6's contract with a push run: a trial record with a non-empty ``disturbance`` (the push:
any JSON object describing it; ``metrics["disturbance"]`` applies to every trial that
has none of its own) and ``ee_tracking_rmse_push_m``, the hand RMSE over the push window
[m]. The direct map and the oracle must both have run the same (trajectory, push).
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass

import numpy as np

PASS, FAIL, NOT_MEASURED, NOT_APPLICABLE = "pass", "fail", "not measured", "not applicable"
VERDICTS = (PASS, FAIL, NOT_MEASURED, NOT_APPLICABLE)


@dataclass(frozen=True)
class Threshold:
    value: float
    unit: str
    rationale: str


THRESHOLDS: dict[str, Threshold] = {
    "accurate_mass_nmse": Threshold(
        0.01, "",
        "Mass nMSE at or below which an estimate counts as accurate (C1) and above which as failed (C4): "
        "an RMS error of 10 % of the schedule's standard deviation (ball 0.03 -> 0: 0.87e-3, 3 % of the "
        "largest mass), finer than Figs. 7-10 and 12 resolve, where accurate estimates overlap the truth."),
    "spread_ratio": Threshold(
        1.0, "",
        "C2: the tactile pathway's relative trial-to-trial spread of the mass nMSE ((max - min) / mean "
        "over trials) over the dynamics pathway's, on every eight; below 1 = it varies less. Relative, "
        "because the two pathways' nMSE levels may differ (the paper's were 'about the same', where "
        "relative and absolute spread agree)."),
    "min_trials": Threshold(
        3, "trials",
        "C2: fewest trials per (strategy, eight) for a spread; with fewer, min and max say little."),
    "tracks_rmse_m": Threshold(
        1e-3, "m",
        "C3: hand RMSE at or below which composite control tracks an eight: the estimates' results "
        "'overlap with the desired trajectory' in Fig. 11, where the 0.72 m tall eight leaves about 1 mm "
        "per line width."),
    "pid_fails_rmse_m": Threshold(
        5e-3, "m",
        "C3: hand RMSE at or above which low-gain PID fails to keep the ball on the eight: five times the "
        "tracking bound, visibly off the path at Fig. 11's scale."),
    "wrong_mass_ratio": Threshold(
        3.0, "",
        "C3: 'tracking was impaired' with the wrong fixed mass: its hand RMSE at least this many times the "
        "worse estimating pathway's on the same eight (a ratio, independent of the absolute level)."),
    "late_failure_ratio": Threshold(
        2.0, "",
        "C4: 'in the last part of the trial ... the mass inference was worst': the last-2000-step mass "
        "nMSE at least this many times the first-2000-step one (and above accurate_mass_nmse)."),
    "direct_better_ratio": Threshold(
        1.0, "",
        "C5: the direct map's last-2000-step hand RMSE over the dynamics pathway's, on every line; below "
        "1 = 'tracking was better with the direct mapping'."),
    "distribution_failure_ratio": Threshold(
        3.0, "",
        "C7: a single-mass pathway (dynamics, tactile, fused) 'fails' where the mass distribution moves when "
        "its hand RMSE over the last 2000 steps is at least this many times the touch map's on the same path "
        "(C3's wrong-mass ratio: an error the estimate does not remove); the touch map and the 10-parameter "
        "estimate 'track' within tracks_rmse_m."),
    "push_ratio": Threshold(
        0.5, "",
        "C6: the direct map's hand RMSE during the push over the oracle's in the same run. The oracle "
        "knows the object exactly but not the external force, so its push error is what the low-gain "
        "feedback alone allows; coping = the tactile feed-forward removes at least half of it."),
}
"""Every threshold of the claims, with its rationale (set from the paper and physics, not
from our runs)."""


@dataclass(frozen=True)
class Claim:
    id: str
    task: str | None
    """The task the claim is about; None: any."""
    text: str
    """The paper's words."""
    source: str
    summary: str
    """The claim in a few words (tables)."""
    strategy: str = "direct"
    """The direct map a claim about "the direct mapping" is checked on (C5, C6): the paper's
    ``direct``, or the structured ``direct_structured`` (the same claim asked of our map)."""
    requires: str | None = None
    """A flag of the task's ``task_info`` the claim needs (``distribution``: a task whose mass
    distribution moves on its own); None: none."""


CLAIMS = (
    Claim("C1", "ball",
          "For only one context variable, namely the mass of the manipulated object, both inference strategies "
          "(Sections 3 and 4) allowed to infer the unknown mass accurately (Figs. 7 to 10).", "Sec. 7.1",
          "both pathways infer the ball's mass"),
    Claim("C2", "ball",
          "The error of the inferred mass was about the same for dynamics and sensor pathway. However, the "
          "variation between trials was lower in the sensor case.", "Sec. 7.1",
          "the tactile pathway varies less between trials"),
    Claim("C3", "ball",
          "The results from both pathways overlap with the desired trajectory. [...] a PID controller with a "
          "PD-gain as low as the gain of the error feed-back for the composite controller was insufficient for "
          "keeping the ball on the eight figure. [...] without a correct mass estimate, tracking was impaired.",
          "Sec. 7.1, Fig. 11", "composite control with the estimate tracks; low-gain PID fails; the wrong mass impairs"),
    Claim("C4", "dumbbell",
          "The inference of mass based on a single hidden variable failed if more variables varied (Fig. 12). "
          "[...] In the last part of the trial, when the dumb-bell was heavy and swung, the mass inference was "
          "worst.", "Sec. 7.2, Fig. 12", "single-mass inference fails late on the swinging dumbbell"),
    Claim("C5", "dumbbell",
          "During the last part of the movement, tracking was better with the direct mapping from "
          "(theta, theta_dot, theta_ddot, s) onto torques.", "Sec. 7.2, Fig. 13",
          "the direct map tracks better than the dynamics pathway on the dumbbell"),
    Claim("C6", None,
          "the direct mapping onto torques with sensors as additional input [...] in principle could cope with "
          "arbitrary changes of the manipulated object (including external forces).", "Sec. 8 (and Sec. 5)",
          "the direct map copes with external forces"),
    Claim("C5s", "dumbbell",
          "C5 asked of the structured direct map (ours, beyond the paper): mu_0(theta, theta_dot, theta_ddot) + "
          "T(theta) (s + r s_dot), the pads' force through the hand's Jacobian.", "Sec. 7.2 (our map)",
          "the structured direct map tracks better than the dynamics pathway on the dumbbell",
          strategy="direct_structured"),
    Claim("C6s", None,
          "C6 asked of the structured direct map (ours, beyond the paper).", "Sec. 8 (our map)",
          "the structured direct map copes with external forces", strategy="direct_structured"),
    Claim("C7", None,
          "The inference of mass based on a single hidden variable failed if more variables varied [...] the sensor "
          "values contain the relevant effects of an unknown varying context, [e.g.] a change in mass distribution "
          "(asked of a task whose mass distribution moves on its own: beyond the paper's tasks).",
          "Secs. 4, 5 (a task of ours)", "single-mass inference fails where the mass distribution moves; touch copes",
          requires="distribution"),
    Claim("C7s", None,
          "C7 asked of the structured direct map (ours, beyond the paper).", "Secs. 4, 5 (our map)",
          "single-mass inference fails where the mass distribution moves; the structured direct map copes",
          strategy="direct_structured", requires="distribution"),
)


# ----------------------------------------------------------------------------- helpers


def _key(trajectory) -> str:
    return f"{float(trajectory):g}"


def _disturbance(metrics: dict, r: dict):
    d = r.get("disturbance")
    return d if d else (metrics.get("disturbance") or None)


def _undisturbed(metrics: dict) -> list[dict]:
    return [r for r in metrics.get("trials", []) if not _disturbance(metrics, r)]


def _values(trials, strategy, key) -> dict[str, list[float]]:
    """{trajectory: [the figure of every trial that has it]} of one strategy."""
    out: dict[str, list[float]] = {}
    for r in trials:
        if r["strategy"] == strategy:
            out.setdefault(_key(r["trajectory"]), [])
            v = r.get(key)
            if v is not None and math.isfinite(v):
                out[_key(r["trajectory"])].append(float(v))
    return out


def _trajectories(trials) -> list[str]:
    return sorted({_key(r["trajectory"]) for r in trials}, key=float)


def _thresholds(*names) -> dict:
    return {n: asdict(THRESHOLDS[n]) for n in names}


def _entry(claim: Claim, verdict: str, reason: str, measured: dict | None = None, thresholds=()) -> dict:
    assert verdict in VERDICTS
    return {"id": claim.id, "task": claim.task, "summary": claim.summary, "claim": claim.text, "source": claim.source,
            "measured": measured or {}, "thresholds": _thresholds(*thresholds), "verdict": verdict,
            "reason": reason}


def _missing(per_traj: dict, trajectories) -> list[str]:
    return [tr for tr in trajectories if not per_traj.get(tr)]


# ----------------------------------------------------------------------------- claims


def _c1(claim, metrics, trials):
    thr = THRESHOLDS["accurate_mass_nmse"].value
    trajs = _trajectories(trials)
    measured, bad, missing = {}, [], []
    for s in ("dynamics", "tactile"):
        v = _values(trials, s, "mass_nmse")
        if not v or _missing(v, trajs):
            missing.append(s)
            continue
        measured[s] = {tr: {"max": max(v[tr]), "mean": float(np.mean(v[tr])), "trials": len(v[tr])} for tr in trajs}
        bad += [f"{s} on {tr} (max {measured[s][tr]['max']:.2e})" for tr in trajs if measured[s][tr]["max"] > thr]
    names = ("accurate_mass_nmse",)
    if missing:
        return _entry(claim, NOT_MEASURED, f"no mass estimate of {', '.join(missing)} on every eight", measured, names)
    if bad:
        return _entry(claim, FAIL, f"mass nMSE above {thr:g}: " + "; ".join(bad), measured, names)
    worst = max(measured[s][tr]["max"] for s in measured for tr in trajs)
    return _entry(claim, PASS, f"every trial of both pathways on every eight at or below {thr:g} (worst {worst:.2e})",
                  measured, names)


def _spread(vals):
    mean = float(np.mean(vals))
    return (max(vals) - min(vals)) / mean if mean > 0 else None


def _c2(claim, metrics, trials):
    ratio_max = THRESHOLDS["spread_ratio"].value
    n_min = int(THRESHOLDS["min_trials"].value)
    names = ("spread_ratio", "min_trials")
    trajs = _trajectories(trials)
    v = {s: _values(trials, s, "mass_nmse") for s in ("dynamics", "tactile")}
    measured, short = {}, []
    for tr in trajs:
        row = {}
        for s in ("dynamics", "tactile"):
            vals = v[s].get(tr, [])
            if len(vals) < n_min:
                short.append(f"{s} on {tr} ({len(vals)} trials)")
                continue
            row[s] = {"mean": float(np.mean(vals)), "min": min(vals), "max": max(vals),
                      "range": max(vals) - min(vals), "relative_range": _spread(vals)}
        if len(row) == 2 and None not in (row["dynamics"]["relative_range"], row["tactile"]["relative_range"]):
            d = row["dynamics"]["relative_range"]
            row["ratio_tactile_over_dynamics"] = row["tactile"]["relative_range"] / d if d > 0 else None
        measured[tr] = row
    if short or not trajs:
        return _entry(claim, NOT_MEASURED, "too few trials: " + ("; ".join(short) or "no trials"), measured, names)
    if any(measured[tr].get("ratio_tactile_over_dynamics") is None for tr in trajs):
        return _entry(claim, NOT_MEASURED, "a zero mean nMSE or spread leaves the spread ratio undefined", measured,
                      names)
    r = {tr: measured[tr]["ratio_tactile_over_dynamics"] for tr in trajs}
    bad = [f"{tr} (ratio {r[tr]:.2f})" for tr in trajs if not r[tr] < ratio_max]
    if bad:
        return _entry(claim, FAIL, "the tactile pathway's relative spread is not below the dynamics pathway's on "
                      + ", ".join(bad), measured, names)
    listed = ", ".join(f"{r[tr]:.2f}" for tr in trajs)
    return _entry(claim, PASS, f"the tactile pathway's relative spread is below the dynamics pathway's on every eight "
                  f"(ratios {listed})", measured, names)


def _mean_per_traj(trials, strategy, key):
    return {tr: float(np.mean(v)) for tr, v in _values(trials, strategy, key).items() if v}


def _c3(claim, metrics, trials):
    names = ("tracks_rmse_m", "pid_fails_rmse_m", "wrong_mass_ratio")
    tracks = THRESHOLDS["tracks_rmse_m"].value
    fails = THRESHOLDS["pid_fails_rmse_m"].value
    ratio = THRESHOLDS["wrong_mass_ratio"].value
    trajs = _trajectories(trials)
    worst = {s: {tr: max(v) for tr, v in _values(trials, s, "ee_tracking_rmse_m").items() if v}
             for s in ("dynamics", "tactile")}
    pid = _mean_per_traj(trials, "pid_low_gain", "ee_tracking_rmse_m")
    fixed = _mean_per_traj(trials, "fixed_mass", "ee_tracking_rmse_m")
    measured = {"estimate_rmse_max_m": worst, "pid_low_gain_rmse_m": pid, "fixed_mass_rmse_m": fixed}
    missing = [s for s in ("dynamics", "tactile") if _missing(worst[s], trajs)]
    if missing or not pid or not fixed:
        lacking = missing + [s for s, d in (("pid_low_gain", pid), ("fixed_mass", fixed)) if not d]
        return _entry(claim, NOT_MEASURED, f"lacks {', '.join(lacking)}", measured, names)
    problems = []
    for s in ("dynamics", "tactile"):
        problems += [f"{s} {worst[s][tr] * 1e3:.2f} mm on {tr}" for tr in trajs if worst[s][tr] > tracks]
    problems += [f"low-gain PID only {v * 1e3:.2f} mm on {tr}" for tr, v in pid.items() if v < fails]
    ratios = {tr: fixed[tr] / max(worst["dynamics"][tr], worst["tactile"][tr], 1e-12) for tr in fixed if tr in trajs}
    measured["fixed_mass_over_worse_estimate"] = ratios
    problems += [f"fixed mass only {r:.1f}x the estimate on {tr}" for tr, r in ratios.items() if r < ratio]
    if problems:
        return _entry(claim, FAIL, "; ".join(problems), measured, names)
    return _entry(claim, PASS, f"both pathways within {tracks * 1e3:g} mm on every eight; low-gain PID "
                  f"{min(pid.values()) * 1e3:.1f} mm or more; fixed mass {min(ratios.values()):.0f}x or more",
                  measured, names)


def _c4(claim, metrics, trials):
    names = ("accurate_mass_nmse", "late_failure_ratio")
    acc = THRESHOLDS["accurate_mass_nmse"].value
    ratio = THRESHOLDS["late_failure_ratio"].value
    trajs = _trajectories(trials)
    measured, missing, holds, not_holding = {}, [], [], []
    for s in ("dynamics", "tactile"):
        first = _mean_per_traj(trials, s, "mass_nmse_first2000")
        last = _mean_per_traj(trials, s, "mass_nmse_last2000")
        if not first or any(tr not in first or tr not in last for tr in trajs):
            missing.append(s)
            continue
        measured[s] = {tr: {"first2000": first[tr], "last2000": last[tr],
                            "ratio": last[tr] / first[tr] if first[tr] > 0 else None} for tr in trajs}
        for tr in trajs:
            m = measured[s][tr]
            late = m["ratio"] is None or m["ratio"] >= ratio  # a perfect early estimate: any late error is worse
            times = "" if m["ratio"] is None else f", {m['ratio']:.1f}x first"
            (holds if m["last2000"] > acc and late else not_holding).append(f"{s} {tr} (last {m['last2000']:.1e}{times})")
    if missing:
        return _entry(claim, NOT_MEASURED, f"no mass estimate of {', '.join(missing)} on every line", measured, names)
    if not_holding:
        return _entry(claim, FAIL, "inference not failed late for " + ", ".join(not_holding), measured, names)
    lows = [measured[s][tr]["last2000"] for s in measured for tr in trajs]
    ratios = [measured[s][tr]["ratio"] for s in measured for tr in trajs if measured[s][tr]["ratio"] is not None]
    return _entry(claim, PASS, f"both pathways on every line: last-2000 nMSE {min(lows):.1e} or more"
                  + (f", {min(ratios):.1f}x the first 2000 or more" if ratios else ""), measured, names)


def _c5(claim, metrics, trials):
    names = ("direct_better_ratio",)
    ratio = THRESHOLDS["direct_better_ratio"].value
    trajs = _trajectories(trials)
    name = claim.strategy
    direct = _mean_per_traj(trials, name, "ee_tracking_rmse_last2000_m")
    dyn = _mean_per_traj(trials, "dynamics", "ee_tracking_rmse_last2000_m")
    measured = {f"{name}_last2000_rmse_m": direct, "dynamics_last2000_rmse_m": dyn}
    lacking = [s for s, d in ((name, direct), ("dynamics", dyn)) if any(tr not in d for tr in trajs)]
    if lacking or not trajs:
        return _entry(claim, NOT_MEASURED, f"lacks {', '.join(lacking) or 'trials'} on every line", measured, names)
    ratios = {tr: direct[tr] / dyn[tr] if dyn[tr] > 0 else None for tr in trajs}
    measured[f"{name}_over_dynamics"] = ratios
    bad = [f"{tr} ({direct[tr] * 1e3:.2f} vs {dyn[tr] * 1e3:.2f} mm)" for tr in trajs
           if ratios[tr] is None or not ratios[tr] < ratio]
    if bad:
        return _entry(claim, FAIL, f"{name} does not track better than dynamics over the last 2000 steps on "
                      + ", ".join(bad), measured, names)
    listed = ", ".join(f"{ratios[tr]:.2g}" for tr in trajs)
    return _entry(claim, PASS, f"{name} tracks better than dynamics over the last 2000 steps on every line "
                  f"(ratios {listed})", measured, names)


def _push_label(trajectory: str, d) -> str:
    """'1: [0, 0, -0.3] N' for a push with a force (the whole description otherwise)."""
    if isinstance(d, dict) and "force_N" in d:
        return f"{trajectory}: {list(d['force_N'])} N"
    return f"{trajectory}: {json.dumps(d, sort_keys=True)}"


def _c6(claim, metrics, trials_all):
    names = ("push_ratio",)
    ratio = THRESHOLDS["push_ratio"].value
    pushed = [r for r in trials_all if _disturbance(metrics, r) and r.get("ee_tracking_rmse_push_m") is not None]
    if not pushed:
        return _entry(claim, NOT_MEASURED, "no external-push trials in this run", {}, names)
    groups: dict[tuple, dict[str, list[float]]] = {}
    labels = {}
    for r in pushed:
        d = _disturbance(metrics, r)
        key = (_key(r["trajectory"]), json.dumps(d, sort_keys=True))
        labels[key] = d
        groups.setdefault(key, {}).setdefault(r["strategy"], []).append(float(r["ee_tracking_rmse_push_m"]))
    measured, bad, lacking = [], [], []
    for (tr, dj), by in sorted(groups.items()):
        row = {"trajectory": tr, "disturbance": labels[(tr, dj)],
               **{f"{s}_push_rmse_m": float(np.mean(v)) for s, v in sorted(by.items())}}
        name = claim.strategy
        if name in by and "oracle" in by:
            o = float(np.mean(by["oracle"]))
            row[f"{name}_over_oracle"] = float(np.mean(by[name])) / o if o > 0 else None
            if row[f"{name}_over_oracle"] is None or not row[f"{name}_over_oracle"] <= ratio:
                bad.append(f"{_push_label(tr, labels[(tr, dj)])} (ratio {row[f'{name}_over_oracle']:.2f})")
        else:
            lacking.append(_push_label(tr, labels[(tr, dj)]))
        measured.append(row)
    if lacking:
        return _entry(claim, NOT_MEASURED, f"push runs without both {name} and oracle: " + "; ".join(lacking),
                      {"pushes": measured}, names)
    if bad:
        return _entry(claim, FAIL, f"{name}'s push error is not below half the oracle's on " + "; ".join(bad),
                      {"pushes": measured}, names)
    return _entry(claim, PASS, f"on every push {name}'s error is at most {ratio:g}x the oracle's",
                  {"pushes": measured}, names)


SINGLE_MASS = ("dynamics", "tactile", "fused")
"""The pathways that infer one hidden mass (C7)."""


def _c7(claim, metrics, trials):
    names = ("distribution_failure_ratio", "tracks_rmse_m")
    ratio = THRESHOLDS["distribution_failure_ratio"].value
    tracks = THRESHOLDS["tracks_rmse_m"].value
    trajs = _trajectories(trials)
    touch = claim.strategy
    last = {s: _mean_per_traj(trials, s, "ee_tracking_rmse_last2000_m") for s in (*SINGLE_MASS, touch, "inertial")}
    measured = {f"{s}_last2000_rmse_m": v for s, v in last.items()}
    lacking = [s for s, d in last.items() if not trajs or any(tr not in d for tr in trajs)]
    if lacking:
        return _entry(claim, NOT_MEASURED, f"lacks {', '.join(lacking)} on every eight", measured, names)
    ratios = {s: {tr: last[s][tr] / last[touch][tr] if last[touch][tr] > 0 else None for tr in trajs}
              for s in SINGLE_MASS}
    measured[f"single_mass_over_{touch}"] = ratios
    problems = [f"{touch} {last[touch][tr] * 1e3:.2f} mm on {tr}" for tr in trajs if last[touch][tr] > tracks]
    problems += [f"inertial {last['inertial'][tr] * 1e3:.2f} mm on {tr}" for tr in trajs if last["inertial"][tr] > tracks]
    problems += [f"{s} only {ratios[s][tr]:.2f}x {touch} on {tr}" for s in SINGLE_MASS for tr in trajs
                 if ratios[s][tr] is None or ratios[s][tr] < ratio]
    if problems:
        return _entry(claim, FAIL, "over the last 2000 steps: " + "; ".join(problems), measured, names)
    low = min(ratios[s][tr] for s in SINGLE_MASS for tr in trajs)
    return _entry(claim, PASS, f"over the last 2000 steps every single-mass pathway tracks {low:.1f}x worse than "
                  f"{touch} or more, which tracks within {tracks * 1e3:g} mm as inertial does", measured, names)


_EVALUATORS = {"C1": _c1, "C2": _c2, "C3": _c3, "C4": _c4, "C5": _c5, "C5s": _c5, "C7": _c7, "C7s": _c7}


def evaluate_claims(metrics: dict) -> dict:
    """The claims report of one run's metrics (``metrics.json`` as a dict): ``task``,
    ``split`` and ``claims`` (a list of entries: id, task, claim, source, measured,
    thresholds, verdict, reason; module docstring)."""
    if not isinstance(metrics, dict) or "task" not in metrics or "trials" not in metrics:
        raise ValueError("metrics must be a metrics.json dict with 'task' and 'trials'")
    task = metrics["task"]
    undisturbed = _undisturbed(metrics)
    entries = []
    info = metrics.get("task_info") or {}
    for claim in CLAIMS:
        if claim.task is not None and claim.task != task:
            entries.append(_entry(claim, NOT_APPLICABLE, f"a claim about the {claim.task} task"))
        elif claim.requires is not None and not info.get(claim.requires):
            entries.append(_entry(claim, NOT_APPLICABLE, f"a claim about a task with a moving {claim.requires}"))
        elif claim.id in ("C6", "C6s"):
            entries.append(_c6(claim, metrics, metrics["trials"]))
        else:
            trials = undisturbed
            entries.append(_EVALUATORS[claim.id](claim, metrics, trials) if trials else
                           _entry(claim, NOT_MEASURED, "no undisturbed trials in this run"))
    return {"task": task, "split": metrics.get("split", "test"), "config_hash": metrics.get("config_hash"),
            "claims": entries}


C2_REPLICATES = Claim("C2r", "ball", CLAIMS[1].text, "Sec. 7.1 (over training replicates)",
                      "the tactile pathway varies less between training replicates")
"""C2 asked over independent training replicates (runs with other seeds: new data, new maps)
rather than over the test-noise draws of one training."""


def c2_over_replicates(runs: list[dict]) -> dict:
    """C2 over training replicates: ``runs`` are ball runs' metrics that differ in their seed
    (each its own training); each run's mean mass nMSE per (pathway, eight) is one sample, and
    the relative spread of those samples is compared as C2 compares trials'."""
    if any(m.get("task") != "ball" for m in runs):
        raise ValueError("C2 over replicates needs ball runs")
    samples = []
    for i, m in enumerate(runs):
        for s in ("dynamics", "tactile"):
            for tr, vals in _values(_undisturbed(m), s, "mass_nmse").items():
                if vals:
                    samples.append({"strategy": s, "trajectory": float(tr), "trial": i, "mass_nmse": float(np.mean(vals))})
    entry = _c2(C2_REPLICATES, {}, samples)
    entry["measured"]["replicates"] = len(runs)
    return entry
