"""The trial metrics (drake_tactile.metrics) and the mass schedule against hand-computed traces."""

import math

import numpy as np
import pytest

from drake_tactile.config import ExperimentConfig
from drake_tactile.resolve import resolve
from drake_tactile.trials import mass_schedule, summarize
from drake_tactile.metrics import (
    mass_metrics,
    mass_var_floor,
    nmse,
    settle_time,
    torque_rmse,
    tracking_metrics,
    trial_metrics,
)

DT = 1e-3
M1, M2 = 0.005, 0.03
FLOOR = (M2 - M1) ** 2 / 12  # 5.208e-5


def _t(n):
    return np.arange(1, n + 1) * DT


def _linear(n, start=0.03, end=0.0):
    return start + (end - start) * np.arange(n) / (n - 1)


def _mass(m_true, m_hat, first=1, tail=2000):
    return mass_metrics(_t(len(m_true)), m_true, m_hat, first, FLOOR, M2 - M1, tail)


def test_var_floor_is_that_of_a_uniform_sweep():
    assert mass_var_floor(M1, M2) == pytest.approx(0.025**2 / 12)
    # the continuous uniform variance approximates a fine linear sweep's
    assert mass_var_floor(M1, M2) == pytest.approx(np.var(_linear(100001, M1, M2)), rel=1e-4)
    with pytest.raises(ValueError):
        mass_var_floor(0.01, 0.01)


def test_linear_schedule_with_an_offset_estimate_excludes_the_prior():
    n = 5000
    m = _linear(n)
    m_hat = m + 1e-3
    m_hat[0] = 0.0175  # the prior, 0.0125 below the truth
    var = 0.03**2 * (n + 1) / (12 * (n - 1))  # variance of n evenly spaced values over [0, 0.03]
    assert np.var(m) == pytest.approx(var)
    r = _mass(m, m_hat)
    assert r["mass_nmse"] == pytest.approx(1e-6 / var)
    assert r["mass_nmse_first2000"] == pytest.approx(1e-6 / var)
    assert r["mass_nmse_last2000"] == pytest.approx(1e-6 / var)
    # the prior's sample: (0.0125^2 - 1e-6) / n / var more over the whole trial (4.2e-4 + ...)
    assert r["mass_nmse_incl_prior"] == pytest.approx(((n - 1) * 1e-6 + 0.0125**2) / n / var)
    assert r["mass_nmse_incl_prior"] - r["mass_nmse"] == pytest.approx(4.15e-4, rel=1e-2)
    assert r["mass_var"] == pytest.approx(var)
    assert r["mass_nmse_var_floor"] == pytest.approx(FLOOR)


def test_windows_normalise_by_the_whole_trial():
    n = 6000
    m = _linear(n, 0.0, 0.06)
    m_hat = m.copy()
    m_hat[4000:] += 0.006  # wrong only in the last 2000 steps
    var = np.var(m)
    r = _mass(m, m_hat)
    assert r["mass_nmse_first2000"] == 0.0
    assert r["mass_nmse_last2000"] == pytest.approx(0.006**2 / var)
    assert r["mass_nmse"] == pytest.approx(0.006**2 / var * 2000 / 5999)


def test_the_estimate_is_compared_with_the_same_steps_truth():
    # An estimate one step late (m_hat[k] = m[k-1]) costs exactly one step of the slope.
    n = 3000
    m = _linear(n)
    d = 0.03 / (n - 1)
    m_hat = np.concatenate([[0.0175], m[:-1]])
    r = _mass(m, m_hat)
    assert r["mass_nmse"] == pytest.approx(d**2 / np.var(m))
    r_aligned = _mass(m, m)
    assert r_aligned["mass_nmse"] == 0.0


def test_constant_schedule_gives_a_finite_figure_on_the_floor():
    m = np.full(4000, 0.02)
    r = _mass(m, m + 0.002)
    assert r["mass_nmse"] == pytest.approx(0.002**2 / FLOOR)  # 0.0768
    assert r["mass_var"] == 0.0
    # tolerance 10 % of the trained range (0.0025): an offset of 0.002 is settled from the start
    assert r["mass_settle_tolerance"] == pytest.approx(0.0025)
    assert r["mass_settle_s"] == pytest.approx(DT)


def test_settle_time_of_a_step_like_estimate():
    n = 2000
    m = _linear(n)  # range 0.03: tolerance 0.003
    m_hat = m + 0.01
    m_hat[300:] = m[300:] + 0.001
    m_hat[500] = m[500] + 0.005  # one excursion after the step
    r = _mass(m, m_hat)
    assert r["mass_settle_tolerance"] == pytest.approx(0.003)
    assert r["mass_settle_s"] == pytest.approx(502 * DT)  # m_hat[501] is logged at t = 0.502 s
    m_hat[-1] = m[-1] + 0.004
    assert _mass(m, m_hat)["mass_settle_s"] is None
    assert settle_time(_t(3), [0.0, 1.0, 0.0], [0.0, 0.0, 0.0], 0.5) == pytest.approx(3 * DT)


def test_short_trial_windows_and_empty_window():
    m = _linear(400)
    m_hat = m + 1e-3
    r = _mass(m, m_hat)
    assert r["mass_nmse_first2000"] == pytest.approx(r["mass_nmse"])
    assert r["mass_nmse_last2000"] == pytest.approx(r["mass_nmse"])
    r0 = _mass(m[:1], m_hat[:1])  # one sample, the prior only
    assert r0["mass_nmse"] is None and r0["mass_nmse_first2000"] is None and r0["mass_nmse_last2000"] is None
    assert r0["mass_nmse_incl_prior"] is not None


def test_never_nan():
    m = _linear(5000)
    m_hat = m.copy()
    m_hat[10] = np.nan
    r = _mass(m, m_hat)
    for k in ("mass_nmse", "mass_nmse_first2000", "mass_nmse_incl_prior"):
        assert r[k] is None
    assert r["mass_nmse_last2000"] == 0.0  # the NaN lies outside the last 2000 steps
    assert r["mass_settle_s"] == pytest.approx(12 * DT)  # a NaN counts as outside the tolerance


def test_bad_inputs_are_errors():
    m = _linear(100)
    with pytest.raises(ValueError, match="differ"):
        mass_metrics(_t(100), m, m[:-1], 1, FLOOR, 0.025)
    with pytest.raises(ValueError, match="first_update"):
        mass_metrics(_t(100), m, m, 101, FLOOR, 0.025)
    with pytest.raises(ValueError, match="var_floor"):
        mass_metrics(_t(100), m, m, 1, 0.0, 0.025)
    with pytest.raises(ValueError):
        nmse(np.zeros(3), np.zeros(4), 1.0)


def test_tracking_of_a_known_offset_path():
    n = 5000
    p_d = np.column_stack([np.full(n, 0.55), 0.07 * np.sin(np.linspace(0, 6, n)), np.linspace(0.2, 0.9, n)])
    p = p_d + np.array([0.0, 0.003, 0.004])  # 5 mm everywhere
    p[-2000:, 0] += 0.012  # the last 2000 steps: 13 mm
    r = tracking_metrics(p, p_d)
    assert r["ee_tracking_max_m"] == pytest.approx(0.013)
    assert r["ee_tracking_rmse_last2000_m"] == pytest.approx(0.013)
    assert r["ee_tracking_rmse_m"] == pytest.approx(math.sqrt((3000 * 0.005**2 + 2000 * 0.013**2) / 5000))


def test_torque_rmse_against_the_oracle():
    tau_or = np.random.default_rng(0).normal(size=(1000, 3))
    tau = tau_or + np.array([1.0, 2.0, -2.0])
    assert torque_rmse(tau, tau_or) == pytest.approx(math.sqrt(3.0))
    with pytest.raises(ValueError):
        torque_rmse(tau[:, :2], tau_or)


def test_trial_without_an_estimate_has_null_mass_figures():
    n = 100
    z = np.zeros((n, 3))
    r = trial_metrics(t=_t(n), m_true=_linear(n), p=z, p_d=z, tau=z, tau_oracle=z, var_floor=FLOOR,
                      range_floor=0.025)
    assert r["mass_nmse"] is None and r["mass_settle_s"] is None and r["mass_nmse_incl_prior"] is None
    assert r["ee_tracking_rmse_m"] == 0.0 and r["torque_rmse_vs_oracle"] == 0.0
    assert r["mass_nmse_var_floor"] == FLOOR


def test_summary_over_trials_skips_missing_figures():
    rs = [{"strategy": "tactile", "trajectory": 0.9, "trial": k, "mass_settle_s": v, "mass_nmse": 1e-4 * (k + 1)}
          for k, v in enumerate([0.5, None, 1.5])]
    row = summarize(rs)[0]
    # the sample s.d. (n - 1): deviations +-0.5 -> sqrt(0.5 / 1); -1, 0, 1 (e-4) -> sqrt(2 / 2) e-4
    assert row["mass_settle_s"] == {"mean": 1.0, "min": 0.5, "max": 1.5, "std": pytest.approx(np.sqrt(0.5)), "n": 2}
    assert row["mass_nmse"]["mean"] == pytest.approx(2e-4)
    assert row["mass_nmse"]["std"] == pytest.approx(1e-4)
    one = summarize(rs[:1])[0]
    assert one["mass_nmse"]["std"] is None  # one trial has no spread
    assert row["ee_tracking_rmse_m"] is None


def test_mass_schedules():
    cfg = resolve(ExperimentConfig(task="ball"))
    m = mass_schedule(cfg, 5001)
    assert m[0] == 0.03 and m[-1] == 0.0 and m[2500] == pytest.approx(0.015)
    d = resolve(ExperimentConfig(task="dumbbell"))
    assert mass_schedule(d, 11)[[0, 5, 10]] == pytest.approx([0.0, 0.03, 0.06])
    steps = ExperimentConfig(task="ball")
    steps.schedule.kind, steps.schedule.times, steps.schedule.values = "steps", [0.5, 1.0], [0.01, 0.02, 0.005]
    m = mass_schedule(resolve(steps), 2000)  # t_k = k ms
    assert m[499] == 0.01 and m[500] == 0.02 and m[999] == 0.02 and m[1000] == 0.005
    sine = ExperimentConfig(task="ball")
    sine.schedule.kind = "sine"
    m = mass_schedule(resolve(sine), 2001)  # 0.015 + 0.01 sin(2 pi t / 2 s)
    assert m[500] == pytest.approx(0.025) and m[1500] == pytest.approx(0.005) and m[2000] == pytest.approx(0.015)
    bad = ExperimentConfig(task="ball")
    bad.schedule.kind, bad.schedule.times, bad.schedule.values = "steps", [0.5], [0.01]
    with pytest.raises(ValueError, match="len"):
        resolve(bad)


def test_push_metrics_windows_by_hand():
    from drake_tactile.metrics import push_metrics

    t = np.arange(1, 11) * 0.1  # 0.1 ... 1.0 s
    p_d = np.zeros((10, 3))
    p = np.zeros((10, 3))
    p[3:5, 0] = [3e-3, 4e-3]  # t = 0.4, 0.5: the push window [0.35, 0.55)
    p[5:7, 1] = 1e-3          # t = 0.6, 0.7: after it
    m_true = np.full(10, 0.02)
    m_hat = m_true + np.r_[np.zeros(3), 0.01, 0.03, -0.002, -0.002, np.zeros(3)]
    out = push_metrics(t, p, p_d, 0.35, 0.2, m_true, m_hat, after_s=0.2)
    assert out["ee_tracking_rmse_push_m"] == pytest.approx(np.sqrt((9e-6 + 16e-6) / 2))
    assert out["ee_tracking_rmse_after_push_m"] == pytest.approx(1e-3)
    assert out["mass_bias_push"] == pytest.approx(0.02)
    assert out["mass_bias_after_push"] == pytest.approx(-0.002)
    none = push_metrics(t, p, p_d, 5.0, 0.1)
    assert none["ee_tracking_rmse_push_m"] is None and none["mass_bias_push"] is None


def test_trailing_rms_by_hand():
    from drake_tactile.figures import trailing_rms
    # window 2 over [3, 4, 0, 0]: sqrt(9/1), sqrt((9+16)/2), sqrt((16+0)/2), 0
    np.testing.assert_allclose(trailing_rms(np.array([3.0, 4.0, 0.0, 0.0]), 2),
                               [3.0, np.sqrt(12.5), np.sqrt(8.0), 0.0])
    # a constant error is its own RMS from the first sample on, whatever the window
    np.testing.assert_allclose(trailing_rms(np.full(7, -2.0), 5), np.full(7, 2.0))
    with pytest.raises(ValueError, match="window"):
        trailing_rms(np.ones(3), 0)
