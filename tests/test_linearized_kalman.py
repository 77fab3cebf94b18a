"""The linearised Kalman filter alone: one update against eqs. 10-11 by hand
(kalman_mass_update at the measured x), its alignment with the plan, the t = 0 no-op;
LinearInMassModel.jacobians against finite differences."""

import numpy as np
import pytest

from drake_tactile.linear_in_mass import LinearInMassModel
from drake_tactile.systems.kalman import MassPrior, kalman_mass_update
from drake_tactile.systems.linearized_kalman import make_linearized_kalman


class Quadratic:
    """y = A x + b + q (x . x) (per output q), conf c: a smooth stand-in regressor with an
    analytic Jacobian."""

    def __init__(self, rng, n_out, n_in, c, curvature):
        self.A, self.b = rng.normal(size=(n_out, n_in)), rng.normal(size=n_out)
        self.q = curvature * rng.normal(size=n_out)
        self.c, self.n_in = np.asarray(c, dtype=float), n_in

    def _y(self, x):
        return self.A @ x + self.b + self.q * (x @ x)

    def predict_one(self, x):
        return self._y(x), self.c.copy()

    def predict(self, X, return_conf=False):
        Y = np.array([self._y(x) for x in X])
        return (Y, np.tile(self.c, (len(X), 1))) if return_conf else Y

    def predict_J(self, x):
        """LWPR's convention: one sample (n_in,) -> (y, J); rows (n, n_in) -> stacked."""
        x = np.asarray(x, dtype=float)
        if x.ndim == 2:
            pairs = [self.predict_J(r) for r in x]
            return np.array([p[0] for p in pairs]), np.array([p[1] for p in pairs])
        return self._y(x), self.A + 2.0 * np.outer(self.q, x)


def _model(curvature, n_out=3, seed=0):
    rng = np.random.default_rng(seed)
    return LinearInMassModel(Quadratic(rng, n_out, 9, [0.1, 0.2, 0.3, 0.15, 0.25][:n_out], curvature),
                             Quadratic(rng, n_out, 9, [0.2, 0.1, 0.4, 0.3, 0.05][:n_out], curvature),
                             0.005, 0.03, noise_var=1e-4)


def _update(model, X, t, x_meas, y, m0=0.0175, Q0=1e-2, Omega=1e-9):
    d = make_linearized_kalman(model, X, 1e-3, Omega)
    ctx = d.CreateDefaultContext()
    d.set_initial(ctx, MassPrior(m0, Q0))
    d.GetInputPort("observation").FixValue(ctx, y)
    d.GetInputPort("x").FixValue(ctx, x_meas)
    ctx.SetTime(t)
    return d.EvalUniquePeriodicDiscreteUpdate(ctx).get_vector(0).value()


def _exact(model, x, y, m0=0.0175, Q0=1e-2, Omega=1e-9):
    g, h, c1, c2 = model.components(x)
    return kalman_mass_update(m0, Q0, y, g, h, model.variance_from_conf(c1, c2, m0), Omega)


@pytest.mark.parametrize("n_out", [3, 5])
def test_exact_for_a_linear_map_anywhere(n_out):
    # Linear regressors: the first-order expansion is exact at any measured x.
    model = _model(0.0, n_out)
    rng = np.random.default_rng(1)
    X = rng.normal(size=(6, 9))
    x_meas, y = X[3] + 0.5 * rng.normal(size=9), rng.normal(size=n_out)
    m, Q = _update(model, X, 4e-3, x_meas, y)
    m_ref, Q_ref = _exact(model, x_meas, y)
    assert m == pytest.approx(m_ref, rel=1e-12, abs=1e-15) and Q == pytest.approx(Q_ref, rel=1e-12)


def test_update_at_t_k_plus_1_uses_plan_row_k():
    # Curved map, measured x exactly on plan row 2: exact at t_3, not at t_2 (row 1).
    model = _model(0.3)
    rng = np.random.default_rng(2)
    X, y = rng.normal(size=(6, 9)), rng.normal(size=3)
    m_ref, Q_ref = _exact(model, X[2], y)
    m, Q = _update(model, X, 3e-3, X[2], y)
    assert m == pytest.approx(m_ref, rel=1e-12) and Q == pytest.approx(Q_ref, rel=1e-12)
    m_wrong, _ = _update(model, X, 2e-3, X[2], y)
    assert abs(m_wrong - m_ref) > 1e-6


def test_second_order_error_off_the_plan():
    # Off the plan by eps, the error of the update shrinks like eps^2.
    model = _model(0.3)
    rng = np.random.default_rng(3)
    X, y, d = rng.normal(size=(4, 9)), rng.normal(size=3), rng.normal(size=9)
    errs = [abs(_update(model, X, 2e-3, X[1] + e * d, y)[0] - _exact(model, X[1] + e * d, y)[0])
            for e in (1e-2, 5e-3)]
    assert errs[1] < errs[0] / 3.0


def test_t0_is_a_no_op_and_bad_prior():
    model = _model(0.1)
    X = np.zeros((3, 9))
    m, Q = _update(model, X, 0.0, X[0], np.ones(3), m0=0.02, Q0=0.5)
    assert (m, Q) == (0.02, 0.5)
    make_linearized_kalman(model, X, 1e-3, 1e-9)  # an all-zero plan is accepted
    with pytest.raises(ValueError, match="Q0 > 0"):
        MassPrior(0.0, 0.0)  # a prior is checked when made, before any estimator takes it
    with pytest.raises(ValueError, match="x_plan"):
        make_linearized_kalman(model, np.zeros((3, 4)), 1e-3, 1e-9)


def test_model_jacobians_match_finite_differences():
    model = _model(0.3, 5)
    x = np.random.default_rng(4).normal(size=9)
    Jg, Jh = model.jacobians(x)
    eps = 1e-6
    for i in range(9):
        e = np.zeros(9)
        e[i] = eps
        gp, hp = model.components(x + e)[:2]
        gm, hm = model.components(x - e)[:2]
        np.testing.assert_allclose(Jg[:, i], (gp - gm) / (2 * eps), rtol=1e-6, atol=1e-7)
        np.testing.assert_allclose(Jh[:, i], (hp - hm) / (2 * eps), rtol=1e-6, atol=1e-5)


def test_batched_components_and_jacobians_equal_the_single_sample_ones():
    model = _model(0.3, 5)
    X = np.random.default_rng(5).normal(size=(7, 9))
    g, h, c1, c2 = model.components_batch(X)
    G, H = model.jacobians_batch(X)
    for k, x in enumerate(X):
        for a, b in zip((g[k], h[k], c1[k], c2[k]), model.components(x)):
            np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-14)
        for a, b in zip((G[k], H[k]), model.jacobians(x)):
            np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-14)
