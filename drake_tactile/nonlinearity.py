"""How far the torque along a path is from linear in the object's mass (the premise of the
single-mass pathways, eq. 9: tau = g(x) + m h(x)).

The paper's C4 ("the inference of mass based on a single hidden variable failed if more
variables varied") needs a context the linear-in-mass model cannot absorb. Along a given
hand path the model is exact when the torque at every step is affine in the mass; whatever
else the object does (a dumbbell's swing) is then a function of the path and the mass, and
g + m h holds it. This module measures that premise:

* :func:`linear_in_mass_fit` fits tau_k(m_i) = g_k + m_i h_k by least squares at every step
  k (and joint) over trials at constant masses m_i (closed form: h the covariance of tau
  and m over the variance of m);
* :func:`mass_nonlinearity` reports the residual's RMS relative to the RMS of the
  mass-dependent part (m_i - mean m) h_k: 0 where the torque is affine in the mass, 1 where
  the fit explains none of the mass's effect;
* :func:`torques_along_path` measures tau_k(m_i) with Drake: the oracle strategy (exact
  inverse dynamics with the true object, tracking to microns) at each constant mass, and
  the torque that moves the arm along the desired path with the object as it then moves
  (the trial's ``tau_oracle``), with the hinge's swing when the object has one.

Physics (the dumbbell): the hinge is at the held ball's centre, which the hand carries
along its path; the swing ball's equation about the hinge is
m_s l^2 theta_ddot = m_s l (a_hinge + g) x e(theta) - b theta_dot. Every term but the
damping b scales with the swing mass m_s, so with b = 0 theta(t) is the same for every mass
(for any fixed split between the balls) and the arm torque is exactly affine in the mass;
the damping over the swing's inertia (b / (m_s l^2), largest for light objects) is what
makes it nonlinear. tests/test_nonlinearity.py checks the fit on a pendulum whose solution
is known in closed form.
"""

from __future__ import annotations

import copy

import numpy as np

__all__ = ["linear_in_mass_fit", "mass_nonlinearity", "torques_along_path"]


def linear_in_mass_fit(masses, torques) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(g, h, residual) of the least-squares fit torques[i] = g + masses[i] h, separately at
    every sample (and column): ``masses`` (M,), at least 3 distinct values (2 fit exactly);
    ``torques`` (M, T) or (M, T, n). g, h have the shape of ``torques[0]``, the residual
    that of ``torques``."""
    m = np.asarray(masses, dtype=float)
    tau = np.asarray(torques, dtype=float)
    if m.ndim != 1 or tau.shape[:1] != m.shape:
        raise ValueError(f"masses (M,) and torques (M, ...) must agree, got {m.shape} and {tau.shape}")
    if np.unique(m).size < 3:
        raise ValueError(f"the fit needs at least 3 distinct masses (2 are fitted exactly), got {sorted(set(m))}")
    if not (np.all(np.isfinite(m)) and np.all(np.isfinite(tau))):
        raise ValueError("masses and torques must be finite")
    dm = (m - m.mean()).reshape((-1,) + (1,) * (tau.ndim - 1))
    mean = tau.mean(axis=0)
    h = (dm * (tau - mean)).sum(axis=0) / float((dm ** 2).sum())
    g = mean - m.mean() * h
    residual = tau - (g + m.reshape(dm.shape) * h)
    return g, h, residual


def mass_nonlinearity(masses, torques, window=None) -> dict:
    """The residual of :func:`linear_in_mass_fit` against the mass's effect.

    ``window``: a slice of the samples to score (default all). Returns ``relative`` (per
    column: RMS of the residual over masses and samples / RMS of (m_i - mean m) h over the
    same), ``relative_all`` (over all columns together), ``residual_rms`` and
    ``mass_part_rms`` per column [the torques' unit], and ``relative_by_step`` (T,): the
    same ratio at every sample over all columns (0 where the mass part vanishes)."""
    m = np.asarray(masses, dtype=float)
    tau = np.asarray(torques, dtype=float)
    tau = tau[..., None] if tau.ndim == 2 else tau
    _, h, res = linear_in_mass_fit(m, tau)
    part = (m - m.mean())[:, None, None] * h[None]
    if window is not None:
        res, part = res[:, window], part[:, window]
    res_rms = np.sqrt(np.mean(res ** 2, axis=(0, 1)))
    part_rms = np.sqrt(np.mean(part ** 2, axis=(0, 1)))
    by_step_part = np.sqrt(np.mean(part ** 2, axis=(0, 2)))
    by_step = np.divide(np.sqrt(np.mean(res ** 2, axis=(0, 2))), by_step_part,
                        out=np.zeros_like(by_step_part), where=by_step_part > 0)
    all_part = float(np.sqrt(np.mean(part ** 2)))
    return {"relative": (res_rms / np.where(part_rms > 0, part_rms, np.nan)).tolist(),
            "relative_all": float(np.sqrt(np.mean(res ** 2)) / all_part) if all_part > 0 else float("nan"),
            "residual_rms": res_rms.tolist(), "mass_part_rms": part_rms.tolist(),
            "relative_by_step": by_step}


def torques_along_path(config, trajectory: float, masses, *, trial: int = 0) -> dict:
    """tau_k(m_i) along ``trajectory`` of ``config`` (an ``ExperimentConfig``; resolved
    here) at each constant mass in ``masses``: per mass one trial of the oracle strategy
    with the schedule held at that mass, and its ``tau_oracle`` (exact inverse dynamics at
    the desired arm state, the object as it moves). Returns ``masses``, ``t`` (T,),
    ``torques`` (M, T, 3), ``hinge`` (M, T) when the object swings, and the oracle's hand
    RMSE per mass [m] (how closely "along the path" holds)."""
    from drake_tactile.resolve import resolve
    from drake_tactile.strategies import Models
    from drake_tactile.trials import run_test_trial

    masses = [float(m) for m in masses]
    out = {"masses": masses, "torques": [], "hinge": [], "hand_rmse_m": []}
    for m in masses:
        c = copy.deepcopy(config)
        c.strategies = ["oracle"]
        c.schedule.kind, c.schedule.times, c.schedule.values = "steps", [], [m]
        c = resolve(c)
        rec, traces = run_test_trial(c, Models(), "oracle", trajectory, trial)
        out["t"] = traces["t"]
        out["torques"].append(traces["tau_oracle"])
        if "hinge" in traces:
            out["hinge"].append(traces["hinge"])
        out["hand_rmse_m"].append(rec["ee_tracking_rmse_m"])
    out["torques"] = np.array(out["torques"])
    out["hinge"] = np.array(out["hinge"]) if out["hinge"] else None
    return out
