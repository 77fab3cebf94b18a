"""LinearInMassModel: g, h recovery, the variance formula, validation."""

import numpy as np
import pytest

from drake_tactile.linear_in_mass import LinearInMassModel


class AffineRegressor:
    """y = A x + b with a fixed confidence bound c (LWPR-like predict)."""

    def __init__(self, A, b, c):
        self.A, self.b, self.c = (np.asarray(A, float), np.asarray(b, float),
                                  np.asarray(c, float))
        self.n_in = self.A.shape[1]
        self.calls = 0
        self.batch_calls = 0

    def predict(self, X, return_conf=False):
        self.batch_calls += 1
        Y = X @ self.A.T + self.b
        C = np.broadcast_to(self.c, Y.shape).copy()
        return (Y, C) if return_conf else Y

    def predict_one(self, x):
        self.calls += 1
        return self.A @ x + self.b, self.c.copy()


class PredictOnly:
    """Only predict(); no predict_one, no n_in."""

    def __init__(self, A, b, c):
        self.A, self.b, self.c = A, b, c
        self.calls = 0

    def predict(self, X, return_conf=False):
        self.calls += 1
        Y = X @ self.A.T + self.b
        return Y, np.broadcast_to(self.c, Y.shape)


M1, M2 = 0.005, 0.03
RNG = np.random.default_rng(3)
G_A, G_B = RNG.normal(size=(3, 9)), RNG.normal(size=3)   # g(x) = G_A x + G_B
H_A, H_B = RNG.normal(size=(3, 9)), RNG.normal(size=3)   # h(x) = H_A x + H_B


def make(m1=M1, m2=M2, c1=(0.1, 0.2, 0.3), c2=(0.4, 0.5, 0.6), **kw):
    # Regressors at m1, m2 built from known g, h: y_i = g + m_i h.
    r1 = AffineRegressor(G_A + m1 * H_A, G_B + m1 * H_B, c1)
    r2 = AffineRegressor(G_A + m2 * H_A, G_B + m2 * H_B, c2)
    return LinearInMassModel(r1, r2, m1, m2, **kw), r1, r2


def test_recovers_g_and_h():
    model, _, _ = make()
    assert (model.n_in, model.n_out) == (9, 3)
    x = RNG.normal(size=9)
    g, h = model.evaluate(x)
    np.testing.assert_allclose(g, G_A @ x + G_B, rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(h, H_A @ x + H_B, rtol=1e-10, atol=1e-10)
    m = 0.0123
    np.testing.assert_allclose(model.predict(x, m),
                               (G_A + m * H_A) @ x + G_B + m * H_B,
                               rtol=1e-10, atol=1e-10)


def test_variance_hand_numbers():
    # m1 = 1, m2 = 3, c1 = 2, c2 = 4 (one output), noise_var 0.5.
    r1 = AffineRegressor([[1.0]], [0.0], [2.0])
    r2 = AffineRegressor([[2.0]], [0.0], [4.0])
    model = LinearInMassModel(r1, r2, 1.0, 3.0, noise_var=0.5)
    x = np.array([0.7])
    # m = m1: lambda 0 -> c1^2 = 4
    np.testing.assert_allclose(model.variance(x, 1.0), [4.5], rtol=1e-14)
    # m = m2: lambda 1 -> c2^2 = 16
    np.testing.assert_allclose(model.variance(x, 3.0), [16.5], rtol=1e-14)
    # m = 2: lambda 1/2 -> 4/4 + 16/4 = 5
    np.testing.assert_allclose(model.variance(x, 2.0), [5.5], rtol=1e-14)
    # m = 4: lambda 3/2 -> (1/4) 4 + (9/4) 16 = 37  (extrapolation)
    np.testing.assert_allclose(model.variance(x, 4.0), [37.5], rtol=1e-14)
    # m = 0: lambda -1/2 -> (9/4) 4 + (1/4) 16 = 13
    np.testing.assert_allclose(model.variance(x, 0.0), [13.5], rtol=1e-14)


def test_variance_matches_monte_carlo():
    # Second method: sample y1 ~ N(mu1, c1^2), y2 ~ N(mu2, c2^2) independently
    # and take the empirical variance of g + m h.
    model, _, _ = make(noise_var=0.0)
    x = RNG.normal(size=9)
    g, h, c1, c2 = model.components(x)
    y1, y2 = g + M1 * h, g + M2 * h
    rng = np.random.default_rng(0)
    N = 400_000
    s1 = y1 + c1 * rng.standard_normal((N, 3))
    s2 = y2 + c2 * rng.standard_normal((N, 3))
    for m in (0.0, 0.0175, 0.04):
        hs = (s2 - s1) / (M2 - M1)
        ys = s1 - M1 * hs + m * hs
        emp = ys.var(axis=0)
        # std error of a variance estimate: var * sqrt(2/N) ~ 0.22 %
        np.testing.assert_allclose(model.variance(x, m), emp, rtol=0.015)


def test_noise_var_per_output_and_one_prediction_per_regressor():
    model, r1, r2 = make(noise_var=[1.0, 2.0, 3.0])
    x = RNG.normal(size=9)
    r1.calls = r2.calls = r1.batch_calls = r2.batch_calls = 0
    g, h, c1, c2 = model.components(x)
    var = model.variance_from_conf(c1, c2, M1)
    # one single-sample prediction per regressor, predict_one preferred
    assert (r1.calls, r2.calls, r1.batch_calls, r2.batch_calls) == (1, 1, 0, 0)
    np.testing.assert_allclose(var, np.square([0.1, 0.2, 0.3]) + [1, 2, 3],
                               rtol=1e-14)
    g2, h2 = model.evaluate(x)
    np.testing.assert_array_equal(g, g2)
    np.testing.assert_array_equal(h, h2)


def test_falls_back_to_predict():
    A1, A2 = np.eye(2), 2 * np.eye(2)
    r1 = PredictOnly(A1, np.zeros(2), np.array([1.0, 1.0]))
    r2 = PredictOnly(A2, np.ones(2), np.array([1.0, 1.0]))
    model = LinearInMassModel(r1, r2, 0.0, 1.0, n_in=2)
    g, h = model.evaluate(np.array([1.0, -2.0]))
    # y1 = x, y2 = 2x + 1 -> h = x + 1, g = y1 = x (m1 = 0)
    np.testing.assert_allclose(h, [2.0, -1.0], rtol=1e-14)
    np.testing.assert_allclose(g, [1.0, -2.0], rtol=1e-14)
    assert r1.calls >= 1 and r2.calls >= 1


@pytest.mark.parametrize("m1, m2", [(0.03, 0.005), (0.01, 0.01),
                                    (np.nan, 0.03), (0.0, np.inf)])
def test_rejects_bad_masses(m1, m2):
    with pytest.raises(ValueError, match="m1"):
        make(m1=m1, m2=m2)


def test_rejects_bad_inputs():
    model, _, _ = make()
    with pytest.raises(ValueError, match="9 entries"):
        model.evaluate(np.zeros(8))
    with pytest.raises(ValueError, match="noise_var"):
        make(noise_var=[1.0, 2.0])
    with pytest.raises(ValueError, match="noise_var"):
        make(noise_var=-1.0)
    r = PredictOnly(np.eye(2), np.zeros(2), np.ones(2))
    with pytest.raises(ValueError, match="n_in"):
        LinearInMassModel(r, r, 0.0, 1.0)
    # Output shapes disagree between the two regressors.
    r1 = AffineRegressor(np.eye(2), np.zeros(2), [1.0, 1.0])
    r2 = AffineRegressor(np.ones((3, 2)), np.zeros(3), [1.0, 1.0, 1.0])
    with pytest.raises(ValueError, match="output shape"):
        LinearInMassModel(r1, r2, 0.0, 1.0)
