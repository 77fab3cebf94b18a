"""Figures from saved data and results (matplotlib, Agg backend)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from drake_tactile.artifacts import save_figure


def sensor_projection(s_by_mass: list[np.ndarray]) -> tuple[list[np.ndarray], np.ndarray, np.ndarray]:
    """Projects each (N, 5) sensor record onto the first two principal components of all of
    them pooled. Returns (projections (N, 2) each, the components (2, 5), explained
    variance ratios (2,))."""
    pooled = np.concatenate(s_by_mass)
    mean = pooled.mean(axis=0)
    _, sv, vt = np.linalg.svd(pooled - mean, full_matrices=False)
    ratio = sv**2 / np.sum(sv**2)
    return [(s - mean) @ vt[:2].T for s in s_by_mass], vt[:2], ratio[:2]


def plot_sensor_projection(paths, out) -> Path:
    """Fig. 4: the 2-D PCA projection of the sensor values along one trajectory for each data
    file in ``paths`` (one mass each), coloured by mass. Writes a PNG; returns its path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from drake_tactile.datafile import load_trial

    records = [load_trial(p) for p in paths]
    records.sort(key=lambda r: r[1].get("mass", float(r[0]["mass"][0])))
    proj, _, ratio = sensor_projection([r[0]["s"] * 1e3 for r in records])
    fig, ax = plt.subplots(figsize=(5.5, 4.5))
    cmap = plt.get_cmap("viridis")
    for i, ((arrays, meta), xy) in enumerate(zip(records, proj)):
        ax.plot(xy[:, 0], xy[:, 1], color=cmap(i / max(1, len(records) - 1)), lw=1.2,
                label=f"m = {meta.get('mass', arrays['mass'][0]):g}")
        ax.plot(xy[0, 0], xy[0, 1], "o", color=cmap(i / max(1, len(records) - 1)), ms=4)
    traj = records[0][1].get("trajectory", "?")
    ax.set_xlabel(f"PC 1 of s [mm] ({100 * ratio[0]:.1f} %)")
    ax.set_ylabel(f"PC 2 of s [mm] ({100 * ratio[1]:.1f} %)")
    ax.set_title(f"Sensor values along the figure-8 (size {traj}), by ball mass")
    ax.legend(frameon=False)
    ax.grid(alpha=0.3)
    return save_figure(fig, out, dpi=130)


def plot_loop_gain(data: dict, out, title: str = "") -> Path:
    """The loop analysis of one trial (drake_tactile.loop_gain.analyse_trial's arrays):
    top, the torque jitter |tau_k - (tau_{k-1} + tau_{k+1}) / 2| per joint (trailing 50-step
    RMS); middle, the closed loop's spectral radius - 1, its sample-rate radius and the
    largest real eigenvalue of the Nyquist loop gain with the learned and with the physical
    d tau / d s (chatter at 1);
    bottom, |d tau / d s| learned over physical. Writes a PNG; returns its path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from drake_tactile.figures import trailing_rms
    from drake_tactile.loop_gain import torque_jitter

    t, dt = data["t"], float(data["t"][1] - data["t"][0])
    jit = torque_jitter(data["tau"])
    tk = data["step"] * dt
    learned = "nyquist_learned" in data
    fig, axes = plt.subplots(3 if learned else 2, 1, figsize=(7.5, 7.5 if learned else 5.5), sharex=True)
    for j in range(jit.shape[1]):
        axes[0].semilogy(t[1:-1], np.maximum(trailing_rms(jit[:, j], 50), 1e-9), lw=0.9, label=f"joint {j + 1}")
    axes[0].set_ylabel("torque jitter [N m]\n(50-step RMS)")
    axes[0].legend(fontsize=7, ncol=3)
    ax = axes[1]
    ax.plot(tk, np.asarray(data["spectral_radius"]) - 1.0, "C1.-", lw=0.8, ms=3,
            label="closed loop: spectral radius - 1 (> 0: a growing mode)")
    ax.plot(tk, data["sample_rate_radius"], "k.-", lw=0.8, ms=3, label="closed loop: largest |lambda|, Re < 0")
    if learned:
        ax.plot(tk, data["nyquist_learned"], "C3.-", lw=0.8, ms=3, label="loop gain at Nyquist, learned d tau/d s")
    ax.plot(tk, data["nyquist_physical"], "C2.-", lw=0.8, ms=3, label="loop gain at Nyquist, physical d tau/d s")
    ax.axhline(1.0, color="0.5", ls=":", lw=0.8)
    ax.set_yscale("symlog", linthresh=1e-3)
    ax.set_ylabel("gain")
    ax.legend(fontsize=7)
    if learned:
        axes[2].semilogy(tk, np.maximum(data["sensitivity_ratio"], 1e-4), "C0.-", lw=0.8, ms=3,
                         label="|d tau/d s| learned / physical")
        if "support" in data:
            axes[2].semilogy(tk, np.maximum(data["support"], 1e-4), "C1.-", lw=0.8, ms=3,
                             label="support: largest RF activation (min over outputs)")
            axes[2].axhline(1e-3, color="C1", ls=":", lw=0.8)
        axes[2].axhline(1.0, color="0.5", ls=":", lw=0.8)
        axes[2].set_ylim(5e-5, 20)
        axes[2].legend(fontsize=7)
        axes[2].set_ylabel("ratio / activation")
    axes[-1].set_xlabel("t [s]")
    if title:
        axes[0].set_title(title, fontsize=9)
    return save_figure(fig, out, dpi=110)
