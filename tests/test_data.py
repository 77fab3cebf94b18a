"""Data collection: file round trip, measured acceleration, s linear in mass, cache, errors."""

import importlib.metadata
import time

import numpy as np
import pytest

from drake_tactile.config import DataConfig, SensingConfig
from drake_tactile.data import CollectionConfigs, collect
from drake_tactile.datafile import ARRAYS, load_trial
from drake_tactile.dataset import load_dataset, split_alternate

NOISE_FREE = SensingConfig(torque_noise_std=0.0, tactile_noise_std=0.0)
SHORT = CollectionConfigs(data=DataConfig(max_steps=400, workers=1), sensing=NOISE_FREE)
"""The physics checks below want the noise-free ideal measurement."""


@pytest.fixture(scope="module")
def short_ball(tmp_path_factory):
    cache = tmp_path_factory.mktemp("data")
    t0 = time.perf_counter()
    paths = collect("ball", [0.005, 0.015, 0.03], [1.0], SHORT, cache_dir=cache, progress=False)
    return cache, paths, time.perf_counter() - t0


def test_round_trip_and_format(short_ball):
    _, paths, _ = short_ball
    arrays, meta = load_trial(paths[0])
    assert set(arrays) == set(ARRAYS)
    n = 400
    assert arrays["q"].shape == (n, 3) and arrays["s"].shape == (n, 5) and arrays["t"].shape == (n,)
    assert np.allclose(arrays["t"], np.arange(n) * 1e-3) and np.all(arrays["mass"] == 0.005)
    for key in ("config", "drake_version", "seed", "noise_seed", "git_commit", "tracking"):
        assert key in meta
    assert meta["drake_version"] == importlib.metadata.version("drake")  # the installed Drake


def test_measured_acceleration_matches_velocity_record(short_ball):
    arrays, _ = load_trial(short_ball[1][2])
    assert np.allclose(np.diff(arrays["v"], axis=0) / 1e-3, arrays["vdot"][:-1], atol=1e-9)
    assert np.abs(arrays["vdot"]).max() > 0.1  # the arm accelerates


def test_sensors_linear_in_mass(short_ball):
    _, paths, _ = short_ball
    recs = [load_trial(p)[0] for p in paths]
    m = np.array([r["mass"][0] for r in recs])
    S = np.stack([r["s"] for r in recs])  # (masses, N, 5)
    k = slice(100, 400)
    A = np.stack([np.ones_like(m), m], axis=1)
    r2 = []
    for t in range(k.start, k.stop, 7):
        for ch in range(5):
            y = S[:, t, ch]
            coef, *_ = np.linalg.lstsq(A, y, rcond=None)
            ss = np.sum((y - y.mean()) ** 2)
            r2.append(1 - np.sum((y - A @ coef) ** 2) / ss if ss > 1e-18 else 1.0)
    assert min(r2) >= 0.999


def test_cache_hit_and_split(short_ball):
    cache, paths, cold = short_ball
    t0 = time.perf_counter()
    again = collect("ball", [0.005, 0.015, 0.03], [1.0], SHORT, cache_dir=cache, progress=False)
    assert again == paths and time.perf_counter() - t0 < 0.5
    ds = load_dataset("ball", [0.005], [1.0], SHORT, cache_dir=cache, progress=False)
    train, test = split_alternate(ds.contexts[0])
    assert len(train["t"]) == 200 and len(test["t"]) == 200 and train["t"][0] == 0 and test["t"][0] == 1e-3
    assert ds.x(0).shape == (400, 9) and ds.xs(0).shape == (400, 14)


def test_bad_input():
    with pytest.raises(ValueError, match="mass"):
        collect("ball", [-0.01], [1.0], SHORT)
    with pytest.raises(ValueError, match="ball, dumbbell"):
        collect("cube", [0.01])
    with pytest.raises(ValueError, match="small"):
        collect("ball", [0.01], ["huge"])


def test_dumbbell_short(tmp_path):
    cfg = CollectionConfigs(data=DataConfig(max_steps=300, workers=1))
    (path,) = collect("dumbbell", [0.06], [0.65], cfg, cache_dir=tmp_path, progress=False)
    arrays, meta = load_trial(path)
    assert arrays["q"].shape == (300, 3) and meta["task"] == "dumbbell"


@pytest.mark.slow
def test_full_ball_context_has_10000_points(tmp_path):
    ds = load_dataset("ball", [0.005], None, CollectionConfigs(), cache_dir=tmp_path, progress=False)
    assert ds.contexts[0]["q"].shape == (10000, 3)


def test_trial_keys_of_plain_and_excited_copies():
    from drake_tactile.config import ExcitationConfig
    from drake_tactile.data import trial_key, trial_name

    other = CollectionConfigs(data=DataConfig(max_steps=400, workers=1, excitation=ExcitationConfig(acc=3.0)),
                              sensing=NOISE_FREE)
    # a plain trial does not depend on the excitation signal; an excited copy does
    assert trial_key("ball", 0.005, 1.0, SHORT) == trial_key("ball", 0.005, 1.0, other)
    assert trial_key("ball", 0.005, 1.0, SHORT, 1) != trial_key("ball", 0.005, 1.0, other, 1)
    assert trial_key("ball", 0.005, 1.0, SHORT, 1) != trial_key("ball", 0.005, 1.0, SHORT, 2)
    assert "_x2_" in trial_name("ball", 0.005, 1.0, SHORT, 2) and "_x" not in trial_name("ball", 0.005, 1.0, SHORT)
    # the sensing model is part of the key: realistic data never stand in for ideal data
    realistic = CollectionConfigs(data=SHORT.data, sensing=SensingConfig(model="realistic"))
    assert trial_key("ball", 0.005, 1.0, SHORT) != trial_key("ball", 0.005, 1.0, realistic)


def test_dataset_with_excited_copies(short_ball):
    cache, paths, _ = short_ball
    ds = load_dataset("ball", [0.005], [1.0], SHORT, copies=1, cache_dir=cache, progress=False)
    assert ds.paths[0] == paths[0] and len(ds.context_paths(0)) == 2  # the plain trial is reused
    c = ds.contexts[0]
    assert c["q"].shape == (800, 3) and ds.plain[0].tolist() == [True] * 400 + [False] * 400
    plain, excited = c["vdot"][:400], c["vdot"][400:]
    assert np.std(excited - plain) > 0.1  # the copy's acceleration differs from the plain run's
    meta = load_trial(ds.paths[1])[1]
    assert meta["excitation_copy"] == 1
    with pytest.raises(ValueError, match="copies"):
        collect("ball", [0.005], [1.0], SHORT, copies=-1, cache_dir=cache)


def test_the_offline_filter_has_zero_phase_and_the_butterworth_gain_squared():
    """zero_phase_lowpass on a sine of f = 5 Hz at f_c = 10 Hz: the same phase, and the gain of
    a 2nd-order Butterworth run twice, 1 / (1 + (f / f_c)^4) = 16 / 17; the offline estimates
    differentiate the filtered position (v = its central difference)."""
    from drake_tactile.dataset import offline_estimates, zero_phase_lowpass

    dt, f, fc = 1e-3, 5.0, 10.0
    t = np.arange(6000) * dt
    x = np.sin(2 * np.pi * f * t + 0.3)
    y = zero_phase_lowpass(x, dt, fc)
    basis = np.column_stack([np.sin(2 * np.pi * f * t), np.cos(2 * np.pi * f * t)])[1000:-1000]
    (a, b), *_ = np.linalg.lstsq(basis, y[1000:-1000], rcond=None)
    assert np.hypot(a, b) == pytest.approx(16 / 17, rel=1e-4)
    assert np.arctan2(b, a) == pytest.approx(0.3, abs=1e-6)
    rec = {"q": np.column_stack([x] * 3), "tau": np.column_stack([x] * 3), "s": np.column_stack([x] * 5),
           "v": np.zeros((6000, 3)), "vdot": np.zeros((6000, 3)), "t": t}
    out = offline_estimates(rec, dt, fc)
    np.testing.assert_allclose(out["q"][:, 0], y, rtol=0, atol=1e-15)
    np.testing.assert_allclose(out["v"][1:-1, 0], (y[2:] - y[:-2]) / (2 * dt), rtol=1e-12)
    assert np.all(rec["v"] == 0)  # the recording itself is left as it was
