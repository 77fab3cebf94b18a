"""The paper's result figures, drawn from a saved results folder (metrics.json + traces/).

Ball: Figs. 7-10 (mass estimate against truth per trajectory, dynamics and tactile, with
the nMSE min/max over trials as an inset) and Fig. 11 (hand paths). Dumbbell: Fig. 12
(mass inference while the dumbbell swings), Fig. 13 (hand paths) and the hinge angle.
"""

import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from drake_tactile.artifacts import save_figure  # noqa: E402
from drake_tactile.strategies import REGISTRY  # noqa: E402
from drake_tactile.tasks import task_info  # noqa: E402


def _save(fig, path: Path) -> Path:
    return save_figure(fig, path, dpi=120)


def _trace(out_dir: Path, strategy, trajectory, trial=0):
    path = out_dir / "traces" / f"{strategy}_traj{trajectory:g}_trial{trial}.npz"
    return dict(np.load(path)) if path.is_file() else None


def plot_mass_estimates(out_dir: Path, metrics: dict, strategy: str, fname: str, title: str) -> Path | None:
    trials = [r for r in metrics["trials"] if r["strategy"] == strategy and r.get("status", "ok") == "ok"
              and r.get("mass_nmse") is not None]
    if not trials:
        return None
    trajectories = sorted({r["trajectory"] for r in trials})
    fig, axes = plt.subplots(1, len(trajectories), figsize=(4.2 * len(trajectories), 3.4), squeeze=False)
    for ax, tr in zip(axes[0], trajectories):
        rs = [r for r in trials if r["trajectory"] == tr]
        for r in rs:
            d = _trace(out_dir, strategy, tr, r["trial"])
            ax.plot(d["t"], d["m_hat"], lw=0.8, alpha=0.8, label=f"estimate (trial {r['trial']})")
        ax.plot(d["t"], d["m_true"], "k--", lw=1.2, label="true mass")
        vals = [r["mass_nmse"] for r in rs]
        ax.set_title(f"trajectory {tr:g}: nMSE {np.mean(vals):.2e} [{min(vals):.1e}, {max(vals):.1e}]", fontsize=8)
        ax.set_xlabel("time [s]")
        ax.set_ylabel("mass")
        top = max(d["m_true"].max(), 1e-3) * 1.6
        ax.set_ylim(-0.2 * top, top)
    axes[0][0].legend(fontsize=6)
    fig.suptitle(title, fontsize=10)
    return _save(fig, out_dir / fname)


def plot_hand_paths(out_dir: Path, metrics: dict, fname: str, title: str, plane=(1, 2)) -> Path:
    trials = metrics["trials"]
    trajectories = sorted({r["trajectory"] for r in trials})
    strategies = list(dict.fromkeys(r["strategy"] for r in trials))
    fig, ax = plt.subplots(figsize=(6, 6))
    styles = {name: (spec.color, spec.linestyle) for name, spec in REGISTRY.items()}
    labelled = set()
    for tr in trajectories:
        for s in strategies:
            d = _trace(out_dir, s, tr)
            if d is None:
                continue
            if tr == trajectories[0]:
                ax.plot(d["p_d"][:, plane[0]], d["p_d"][:, plane[1]], "k-", lw=2.5, alpha=0.25,
                        label="target" if "target" not in labelled else None)
                labelled.add("target")
            color, ls = styles.get(s, ("k", "-"))
            ax.plot(d["p"][:, plane[0]], d["p"][:, plane[1]], color=color, ls=ls, lw=1,
                    label=s if s not in labelled else None)
            labelled.add(s)
        if tr != trajectories[0]:
            d = _trace(out_dir, strategies[0], tr)
            if d is not None:
                ax.plot(d["p_d"][:, plane[0]], d["p_d"][:, plane[1]], "k-", lw=2.5, alpha=0.25)
    ax.set_xlabel("xyz"[plane[0]] + " [m]")
    ax.set_ylabel("xyz"[plane[1]] + " [m]")
    ax.set_aspect("equal", adjustable="datalim")
    if ax.get_legend_handles_labels()[0]:  # none when every trial failed
        ax.legend(fontsize=7)
    ax.set_title(title, fontsize=10)
    return _save(fig, out_dir / fname)


def plot_hinge(out_dir: Path, metrics: dict, fname: str = "hinge_angle.png") -> Path | None:
    trials = [r for r in metrics["trials"] if r["trial"] == 0]
    fig, ax = plt.subplots(figsize=(7, 3))
    any_ = False
    for r in trials:
        d = _trace(out_dir, r["strategy"], r["trajectory"])
        if d is not None and "hinge" in d:
            ax.plot(d["t"], d["hinge"], lw=0.8, label=f"{r['strategy']} {r['trajectory']:g}")
            any_ = True
    if not any_:
        plt.close(fig)
        return None
    ax.set_xlabel("time [s]")
    ax.set_ylabel("hinge angle [rad]")
    ax.legend(fontsize=6, ncol=3)
    return _save(fig, out_dir / fname)


def trailing_rms(x: np.ndarray, window: int) -> np.ndarray:
    """RMS of ``x`` over the last ``window`` samples up to and including each one (over the
    samples there are, for the first ``window - 1``)."""
    if window < 1:
        raise ValueError(f"window must be >= 1, got {window}")
    c = np.concatenate([[0.0], np.cumsum(np.asarray(x, dtype=float) ** 2)])
    i = np.arange(1, len(c))
    lo = np.maximum(i - window, 0)
    return np.sqrt((c[i] - c[lo]) / (i - lo))


def plot_tracking_error(out_dir: Path, metrics: dict, fname: str = "tracking_error.png", window: int = 50) -> Path | None:
    """Hand error |p - p_d| [mm] over time, one panel per trajectory, one line per strategy:
    the mean over the ok trials of the error's trailing RMS over ``window`` steps (log
    scale), shaded between the trials' smallest and largest."""
    ok = [r for r in metrics["trials"] if r.get("status", "ok") == "ok"]
    if not ok:
        return None
    trajectories = sorted({r["trajectory"] for r in ok})
    strategies = [s for s in REGISTRY if any(r["strategy"] == s for r in ok)]
    fig, axes = plt.subplots(len(trajectories), 1, figsize=(8, 2.6 * len(trajectories)), squeeze=False, sharex=True)
    for ax, tr in zip(axes[:, 0], trajectories):
        floor = np.inf
        for s in strategies:
            curves, t = [], None
            for r in ok:
                if r["strategy"] != s or r["trajectory"] != tr:
                    continue
                d = _trace(out_dir, s, tr, r["trial"])
                if d is None:
                    continue
                curves.append(1e3 * trailing_rms(np.linalg.norm(d["p"] - d["p_d"], axis=1), window))
                t = d["t"]
            if not curves:
                continue
            c = np.vstack(curves)
            late = c[:, t >= t[0] + 0.1]
            if late.size and np.any(late > 0):
                floor = min(floor, late[late > 0].min())
            spec = REGISTRY[s]
            ax.plot(t, c.mean(axis=0), color=spec.color, ls=spec.linestyle, lw=1, label=spec.label or s)
            if len(curves) > 1:
                ax.fill_between(t, c.min(axis=0), c.max(axis=0), color=spec.color, alpha=0.2, lw=0)
        ax.set_yscale("log")
        if np.isfinite(floor):  # the first 0.1 s start from zero error: not shown below the rest
            ax.set_ylim(bottom=0.5 * floor)
        ax.set_ylabel("hand error [mm]")
        ax.set_title(f"trajectory {tr:g}: trailing RMS over {window} steps, mean over trials (band: min-max)", fontsize=8)
        ax.grid(True, which="major", alpha=0.3)
    axes[-1, 0].set_xlabel("time [s]")
    axes[0, 0].legend(fontsize=6, ncol=4)
    return _save(fig, out_dir / fname)


def plot_results(out_dir) -> list[Path]:
    """All figures of a results folder; returns the files written."""
    out_dir = Path(out_dir)
    metrics = json.loads((out_dir / "metrics.json").read_text())
    written = []
    written.append(plot_inertial_estimates(out_dir, metrics))
    written.append(plot_tracking_error(out_dir, metrics))
    info = task_info(metrics)
    names = info["figures"]
    written += [plot_mass_estimates(out_dir, metrics, "dynamics", *names["mass_dynamics"]),
                plot_mass_estimates(out_dir, metrics, "tactile", *names["mass_tactile"]),
                plot_hand_paths(out_dir, metrics, *names["hand_paths"], plane=tuple(info["hand_plane"]))]
    if info["hinge"]:
        written.append(plot_hinge(out_dir, metrics))
    return [p for p in written if p is not None]


def true_pi_trace(config_yaml: str, q: np.ndarray, masses: np.ndarray, every: int = 10, shifts=None):
    """The held object's true pi at every ``every``-th logged step (its mass and, for the
    dumbbell, its hinge angle from the trace's plant positions; for a moving weight, its
    ``shifts``): (indices, (n, 10))."""
    from pydrake.common.yaml import yaml_load_typed
    from pydrake.systems.framework import DiagramBuilder

    from drake_tactile.config import ExperimentConfig
    from drake_tactile.inertial import object_pi
    from drake_tactile.scene import build_scene, set_object_context

    config = yaml_load_typed(schema=ExperimentConfig, data=config_yaml)
    scene = build_scene(DiagramBuilder(), config.scene)
    ctx = scene.plant.CreateDefaultContext()
    idx = np.arange(0, q.shape[0], every)
    out = np.empty((idx.size, 10))
    for j, k in enumerate(idx):
        scene.plant.SetPositions(ctx, np.asarray(q[k], dtype=float))
        set_object_context(scene, ctx, float(masses[k]), 0.0 if shifts is None else float(shifts[k]))
        out[j] = object_pi(scene, ctx)
    return idx, out


def plot_inertial_estimates(out_dir: Path, metrics: dict, fname: str = "inertial_pi_vs_truth.png") -> Path | None:
    """The ``inertial`` strategy's 10 estimated parameters against the truth over trial 0 of
    the first test trajectory (the truth of a swinging dumbbell changes with its hinge)."""
    trials = [r for r in metrics["trials"] if r["strategy"] == "inertial" and r.get("status", "ok") == "ok"]
    if not trials:
        return None
    r = min(trials, key=lambda r: (r["trajectory"], r["trial"]))
    d = _trace(out_dir, "inertial", r["trajectory"], r["trial"])
    if d is None or "pi_hat" not in d or "q" not in d:
        return None
    from drake_tactile.inertial import PI_NAMES

    idx, truth = true_pi_trace((out_dir / "config.yaml").read_text(), d["q"], d["m_true"],
                               shifts=d["shift"] if "shift" in d else None)
    fig, axes = plt.subplots(2, 5, figsize=(15, 5.2), sharex=True)
    for i, ax in enumerate(axes.flat):
        ax.plot(d["t"], d["pi_hat"][:, i], lw=0.9, label="estimate")
        ax.plot(d["t"][idx], truth[:, i], "k--", lw=1.0, label="truth")
        ax.set_title(PI_NAMES[i], fontsize=9)
        ax.tick_params(labelsize=7)
    for ax in axes[1]:
        ax.set_xlabel("time [s]")
    axes[0][0].legend(fontsize=7)
    fig.suptitle(f"inertial: the object's parameters (grasp frame, SI / paper units), {metrics['task']} "
                 f"trajectory {r['trajectory']:g}, trial {r['trial']}", fontsize=10)
    return _save(fig, out_dir / fname)


def estimate_series(trace: dict, time_step: float, offline_hz: float) -> dict:
    """The velocity and acceleration of one realistic trial four ways, each row the step k it
    describes (k = 1 .. n - 2), from a trace with the matched filter's logs
    (``position_measured``, ``sample``, ``observed_x``, ``v_arm``; strategies.py): ``truth``
    (the plant's v_k and step acceleration (v_{k+1} - v_k) / dt), ``causal`` (the station's
    sample: v^ and a^ by the causal filtered differences), ``offline`` (the measured positions
    through :func:`drake_tactile.dataset.offline_estimates` at ``offline_hz``, as the maps'
    training data; its central differences describe the motion half a step after the plant's
    semi-implicit v_k and a_k, tests/test_matched_observation.py) and ``kalman`` (the matched
    filter's sample, what the Kalman filter reads).
    Each value a pair (v (n - 2, 3), a (n - 2, 3)); also ``t`` (n - 2)."""
    from drake_tactile.dataset import offline_estimates

    for key in ("position_measured", "sample", "observed_x", "v_arm"):
        if key not in trace:
            raise ValueError(f"the trace has no {key!r}: run a Kalman pathway with control.observation_filter_hz > 0")
    dt = float(time_step)
    # trace row i is logged at t_{i+1}: v_arm[i] = v_{i+1}; sample, observed_x [i] = step i;
    # position_measured[i] = q^_{i+1}
    v_true = trace["v_arm"]
    n = len(v_true)
    k = np.arange(1, n - 1)                       # steps described
    truth = (v_true[k - 1], (v_true[k] - v_true[k - 1]) / dt)
    sample, seen = trace["sample"], trace["observed_x"]
    causal = (sample[k, 3:6], sample[k, 6:9])
    kalman = (seen[k, 3:6], seen[k, 6:9])
    qm = trace["position_measured"]
    zeros = np.zeros((n, 3))
    off = offline_estimates({"q": qm, "tau": zeros, "s": np.zeros((n, 5))}, dt, offline_hz)
    # offline rows j describe q^_{j+1}: v at t_{j+1}, vdot of step j + 1
    offline = (off["v"][k - 1], off["vdot"][k - 1])
    return {"t": k * dt, "truth": truth, "causal": causal, "offline": offline, "kalman": kalman}


def plot_estimates(series: dict, path: Path, joint: int = 1, window=(1.0, 1.6), title: str = "") -> Path:
    """v and a of one joint over ``window`` [s], the four series of :func:`estimate_series`,
    with each estimate's RMS error against the truth over the whole trial in the legend."""
    t = series["t"]
    sel = (t >= window[0]) & (t <= window[1])
    styles = {"truth": ("k", 1.6, "truth"), "causal": ("tab:red", 0.8, "causal (the station's sample)"),
              "offline": ("tab:blue", 1.0, "offline zero-phase (training data)"),
              "kalman": ("tab:green", 1.0, "matched filter (the Kalman filter's sample)")}
    fig, axes = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    for row, (ax, label) in enumerate(zip(axes, (f"v, joint {joint + 1} [rad/s]", f"a, joint {joint + 1} [rad/s²]"))):
        ref = series["truth"][row][:, joint]
        for name, (color, lw, text) in styles.items():
            y = series[name][row][:, joint]
            err = "" if name == "truth" else f" (RMS error {np.sqrt(np.mean((y - ref) ** 2)):.3g})"
            ax.plot(t[sel], y[sel], color=color, lw=lw, label=text + err)
        ax.set_ylabel(label)
        ax.legend(fontsize=7, loc="best")
    axes[1].set_xlabel("time [s]")
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    return _save(fig, path)
