"""Figures from saved data and results (matplotlib, Agg backend)."""

from __future__ import annotations

from pathlib import Path

import numpy as np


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

    from drake_tactile.data import load_trial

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
    fig.tight_layout()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=130)
    plt.close(fig)
    return out
