"""The metrics of one test trial, as pure functions of its logged arrays (no Drake).

Conventions (the arrays of ``experiment.run_test_trial``, n = the trial's steps):

* ``m_true[k]``: the true object mass during control step k (k = 0 .. n-1).
* ``m_hat[k]``: the mass estimate logged at t_{k+1} = (k+1) dt, compared with
  ``m_true[k]``. The filter's update at t_j consumes the measurement of step j-1 and is
  logged at t_{j+1}, so ``m_hat[k]`` has seen the steps 0 .. k-1; ``m_hat[0]`` has seen
  none: it is the filter's prior m0. ``first_update`` is the index of the first element
  of ``m_hat`` that a filter update produced (1 in this pipeline); the elements before it
  are the prior.
* ``t[k]``: the time [s] at which ``m_hat[k]`` was logged, (k + 1) dt.
* ``p[k]``, ``p_d[k]`` (n, 3): the hand (grasp centre) position after step k and the
  desired one at the same time [m].
* ``tau[k]``, ``tau_oracle[k]`` (n, n_joints): the torque applied during step k and the
  oracle's feed-forward for the same step (desired and measured state, true mass) [N m].

Mass nMSE: mean over a window of (m_hat[k] - m_true[k])^2, divided by the variance of
m_true over the whole trial, floored at ``var_floor`` (:func:`mass_var_floor`: the
variance of a uniform sweep over the trained mass range [m1, m2], (m2 - m1)^2 / 12), so
that a constant or near-constant schedule still gives a finite figure on the scale of the
paper's sweeps. ``mass_nmse`` and the ``first2000`` / ``last2000`` windows count only the
estimates from ``first_update`` on (the prior is the filter's initial guess, not an
inference); ``mass_nmse_incl_prior`` is the whole trial including the prior. A figure that
cannot be computed (empty window, non-finite values) is None, never NaN.
"""

from __future__ import annotations

import math

import numpy as np

TAIL = 2000
"""Steps of the first / last window (the dumbbell's heavy, swinging part is the last)."""
SETTLE_FRACTION = 0.1
"""``mass_settle_s``: the estimate must stay within this fraction of the mass range."""


def _finite_or_none(x) -> float | None:
    x = float(x)
    return x if math.isfinite(x) else None


def _as_1d(name: str, a) -> np.ndarray:
    a = np.asarray(a, dtype=float)
    if a.ndim != 1:
        raise ValueError(f"{name} must be 1-D, got shape {a.shape}")
    return a


def mass_var_floor(m1: float, m2: float) -> float:
    """(m2 - m1)^2 / 12: the variance of a mass swept uniformly over [m1, m2] (the trained
    labelled masses); the floor of the nMSE's normaliser."""
    if not (math.isfinite(m1) and math.isfinite(m2)) or m2 == m1:
        raise ValueError(f"need finite, distinct m1, m2; got {m1}, {m2}")
    return (m2 - m1) ** 2 / 12.0


def mass_normaliser(m_true, var_floor: float) -> float:
    """max(var(m_true), var_floor): the nMSE's denominator."""
    if not (math.isfinite(var_floor) and var_floor > 0):
        raise ValueError(f"var_floor must be finite and > 0, got {var_floor}")
    return max(float(np.var(_as_1d("m_true", m_true))), float(var_floor))


def nmse(est, true, denominator: float) -> float | None:
    """mean (est - true)^2 / denominator; None for an empty window or a non-finite result."""
    est, true = _as_1d("est", est), _as_1d("true", true)
    if est.shape != true.shape:
        raise ValueError(f"est and true differ in shape: {est.shape} vs {true.shape}")
    if est.size == 0 or not denominator > 0:
        return None
    return _finite_or_none(np.mean((est - true) ** 2) / denominator)


def settle_time(t, m_hat, m_true, tolerance: float) -> float | None:
    """t[k] of the first k from which |m_hat[j] - m_true[j]| <= tolerance for every j >= k;
    None if the last estimate is outside (it never settles)."""
    t, m_hat, m_true = _as_1d("t", t), _as_1d("m_hat", m_hat), _as_1d("m_true", m_true)
    if not (t.shape == m_hat.shape == m_true.shape):
        raise ValueError(f"t, m_hat, m_true differ in shape: {t.shape}, {m_hat.shape}, {m_true.shape}")
    if t.size == 0:
        return None
    inside = np.abs(m_hat - m_true) <= tolerance  # NaN compares False: outside
    if not inside[-1]:
        return None
    outside = np.flatnonzero(~inside)
    k = 0 if outside.size == 0 else int(outside[-1]) + 1
    return float(t[k])


def mass_metrics(t, m_true, m_hat, first_update: int, var_floor: float, range_floor: float,
                 tail: int = TAIL) -> dict:
    """The mass-estimate figures of a trial (module docstring for the conventions).

    Args:
        t, m_true, m_hat: (n,) arrays, aligned as in the module docstring.
        first_update: index of the first element of m_hat produced by a filter update
            (0 <= first_update <= n); the elements before it are the prior.
        var_floor: floor of the nMSE's normaliser (:func:`mass_var_floor`).
        range_floor: floor of the schedule's range for the settle tolerance (the trained
            range m2 - m1): tolerance = SETTLE_FRACTION * max(ptp(m_true), range_floor).
        tail: steps of the first / last window.

    Returns ``mass_nmse`` (estimates from first_update on), ``mass_nmse_first2000`` (steps
    first_update .. tail-1), ``mass_nmse_last2000`` (steps max(n - tail, first_update) ..
    n-1), ``mass_nmse_incl_prior`` (all n), ``mass_settle_s``, and the normalisers used
    (``mass_var``, ``mass_nmse_var_floor``, ``mass_settle_tolerance``).
    """
    t, m_true, m_hat = _as_1d("t", t), _as_1d("m_true", m_true), _as_1d("m_hat", m_hat)
    n = m_true.size
    if not (t.size == n == m_hat.size):
        raise ValueError(f"t, m_true, m_hat differ in length: {t.size}, {n}, {m_hat.size}")
    if not (0 <= int(first_update) <= n):
        raise ValueError(f"first_update must be in [0, {n}], got {first_update}")
    if tail < 1:
        raise ValueError(f"tail must be >= 1, got {tail}")
    if not (math.isfinite(range_floor) and range_floor > 0):
        raise ValueError(f"range_floor must be finite and > 0, got {range_floor}")
    f = int(first_update)
    den = mass_normaliser(m_true, var_floor)
    tol = SETTLE_FRACTION * max(float(np.ptp(m_true)) if n else 0.0, float(range_floor))
    lo = max(n - tail, f)
    return {
        "mass_nmse": nmse(m_hat[f:], m_true[f:], den),
        "mass_nmse_first2000": nmse(m_hat[f:tail], m_true[f:tail], den),
        "mass_nmse_last2000": nmse(m_hat[lo:], m_true[lo:], den),
        "mass_nmse_incl_prior": nmse(m_hat, m_true, den),
        "mass_settle_s": settle_time(t, m_hat, m_true, tol),
        "mass_var": _finite_or_none(np.var(m_true)) if n else None,
        "mass_nmse_var_floor": float(var_floor),
        "mass_settle_tolerance": tol,
    }


def tracking_metrics(p, p_d, tail: int = TAIL) -> dict:
    """Hand tracking: ``ee_tracking_rmse_m``, ``ee_tracking_max_m`` and
    ``ee_tracking_rmse_last2000_m`` (the last ``tail`` steps) of |p - p_d| [m]."""
    p, p_d = np.asarray(p, dtype=float), np.asarray(p_d, dtype=float)
    if p.shape != p_d.shape or p.ndim != 2 or p.shape[0] == 0:
        raise ValueError(f"p and p_d must be equal (n, d) arrays with n >= 1, got {p.shape}, {p_d.shape}")
    err = np.linalg.norm(p - p_d, axis=1)
    return {
        "ee_tracking_rmse_m": _finite_or_none(np.sqrt(np.mean(err**2))),
        "ee_tracking_max_m": _finite_or_none(err.max()),
        "ee_tracking_rmse_last2000_m": _finite_or_none(np.sqrt(np.mean(err[-tail:] ** 2))),
    }


def torque_rmse(tau, tau_oracle) -> float | None:
    """RMS over steps and joints of tau - tau_oracle [N m]."""
    tau, tau_oracle = np.asarray(tau, dtype=float), np.asarray(tau_oracle, dtype=float)
    if tau.shape != tau_oracle.shape or tau.size == 0:
        raise ValueError(f"tau and tau_oracle must be equal non-empty arrays, got {tau.shape}, {tau_oracle.shape}")
    return _finite_or_none(np.sqrt(np.mean((tau - tau_oracle) ** 2)))


MASS_KEYS = ("mass_nmse", "mass_nmse_first2000", "mass_nmse_last2000", "mass_nmse_incl_prior", "mass_settle_s")
"""The per-trial mass figures (None for a strategy without an estimate)."""


def trial_metrics(*, t, m_true, p, p_d, tau, tau_oracle, m_hat=None, first_update: int = 1,
                  var_floor: float, range_floor: float, tail: int = TAIL) -> dict:
    """All figures of one trial: tracking, torque against the oracle, and (with ``m_hat``)
    the mass figures; without an estimate the mass figures are None and the normalisers
    are still reported."""
    rec = tracking_metrics(p, p_d, tail)
    rec["torque_rmse_vs_oracle"] = torque_rmse(tau, tau_oracle)
    if m_hat is None:
        m_true = _as_1d("m_true", m_true)
        rec.update({k: None for k in MASS_KEYS})
        rec["mass_var"] = _finite_or_none(np.var(m_true)) if m_true.size else None
        rec["mass_nmse_var_floor"] = float(var_floor)
    else:
        rec.update(mass_metrics(t, m_true, m_hat, first_update, var_floor, range_floor, tail))
    return rec


def push_metrics(t: np.ndarray, p: np.ndarray, p_d: np.ndarray, start_s: float, duration_s: float,
                 m_true: np.ndarray | None = None, m_hat: np.ndarray | None = None,
                 after_s: float = 1.0) -> dict:
    """Figures of an external push on [start_s, start_s + duration_s) (trial times ``t``,
    the sample times of ``p``): the hand RMSE during the push (``ee_tracking_rmse_push_m``)
    and over the ``after_s`` seconds after it (``ee_tracking_rmse_after_push_m``), and, with
    an estimate, its mean error against the truth during the push and after it
    (``mass_bias_push``, ``mass_bias_after_push``: what the estimate makes of the push).
    A window with no samples gives None."""
    t = np.asarray(t, dtype=float)
    err = np.linalg.norm(np.asarray(p) - np.asarray(p_d), axis=1)
    end = start_s + duration_s
    during = (t >= start_s) & (t < end)
    after = (t >= end) & (t < end + after_s)

    def rms(mask):
        return float(np.sqrt(np.mean(err[mask] ** 2))) if mask.any() else None

    out = {"ee_tracking_rmse_push_m": rms(during), "ee_tracking_rmse_after_push_m": rms(after),
           "mass_bias_push": None, "mass_bias_after_push": None}
    if m_hat is not None and m_true is not None:
        d = np.asarray(m_hat, dtype=float) - np.asarray(m_true, dtype=float)
        out["mass_bias_push"] = float(d[during].mean()) if during.any() else None
        out["mass_bias_after_push"] = float(d[after].mean()) if after.any() else None
    return out


def mean_sd(values) -> tuple[float | None, float | None]:
    """(mean, sample standard deviation (n - 1)) of ``values``: the one summary convention of
    the project (trial summaries, sweep tables, DAgger); (None, None) for none, s.d. None for
    one value."""
    vals = np.asarray(list(values), dtype=float)
    if vals.size == 0:
        return None, None
    return float(np.mean(vals)), (float(np.std(vals, ddof=1)) if vals.size > 1 else None)
