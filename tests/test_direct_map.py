"""DirectMap alone: tau = regressor([x, s]), one prediction per new input."""

import numpy as np

from drake_tactile.systems.direct_map import DirectMap


class LinearReg:
    """y = A z + b with conf = 0.1 |z|_1 (known by construction); counts predictions."""

    def __init__(self, n_in, n_out, seed=0):
        rng = np.random.default_rng(seed)
        self.A, self.b = rng.normal(size=(n_out, n_in)), rng.normal(size=n_out)
        self.calls = 0

    def predict_one(self, z):
        self.calls += 1
        return self.A @ z + self.b, np.full(self.b.size, 0.1 * np.abs(z).sum())


def test_output_is_the_regression_of_the_concatenated_input():
    reg = LinearReg(14, 3)
    dm = DirectMap(reg, n_x=9, n_s=5)
    ctx = dm.CreateDefaultContext()
    x, s = np.arange(9.0) / 10, -np.arange(5.0) / 1000
    dm.x_port.FixValue(ctx, x)
    dm.s_port.FixValue(ctx, s)
    z = np.concatenate([x, s])
    expected = reg.A @ z + reg.b
    calls = reg.calls
    np.testing.assert_allclose(dm.tau_port.Eval(ctx), expected, rtol=1e-12)
    np.testing.assert_allclose(dm.conf_port.Eval(ctx), 0.1 * np.abs(z).sum(), rtol=1e-12)
    assert reg.calls == calls + 1  # both outputs share one prediction
    dm.s_port.FixValue(ctx, s + 1e-3)  # a new sensor value is a new prediction
    np.testing.assert_allclose(dm.tau_port.Eval(ctx), reg.A @ np.concatenate([x, s + 1e-3]) + reg.b, rtol=1e-12)
    assert reg.calls == calls + 2


def _walk(rng, n, dim, step, jumps):
    """A control loop's queries: a random walk of ``step`` per sample in normalised units,
    with a few far jumps (each a rebuild of the near set)."""
    z = np.cumsum(rng.normal(scale=step / np.sqrt(dim), size=(n, dim)), axis=0) * 0.5
    z[jumps] += 3.0
    return z


def test_near_set_prediction_is_predict_one_bit_for_bit():
    # The near set skips the RFs that cannot be active within the radius of its anchor; the
    # predictions must stay predict_one's at every radius, across rebuilds and retraining,
    # and the set must be a real subset (else the bound degenerated to the full scan).
    from drake_tactile.lwpr import LWPR
    from drake_tactile.lwpr._packed import near_bounds, predict_one_near_into

    rng = np.random.default_rng(8)
    X = rng.uniform(-1.0, 1.0, size=(3000, 4))
    Y = np.column_stack([np.sin(3 * X[:, 0]) * X[:, 1], np.cos(2 * X[:, 2]) + X[:, 3]])
    reg = LWPR(init_D=60.0, n_epochs=1, random_state=2).fit(X[:2000], Y[:2000])
    Z = _walk(rng, 600, 4, 0.01, [200, 400])
    for radius in (0.0, 0.01, 0.05, 0.3):
        P, A, nrf = reg.prediction_pack()[:3]
        sdmax = np.zeros(P.shape[:2])
        near_bounds(A, nrf, sdmax)
        anchor, cand, ncand = np.zeros(5), np.zeros(P.shape[:2], dtype=np.int64), np.zeros(2, dtype=np.int64)
        y, c = np.zeros(2), np.zeros(2)
        work = (np.zeros(4), np.zeros(4), np.zeros(P.shape[1]), np.zeros(P.shape[1], dtype=np.int64))
        smallest = np.inf
        for z in Z:
            assert predict_one_near_into(*reg.prediction_pack(), z, y, c, *work, sdmax, radius, anchor, cand, ncand)
            y_ref, c_ref = reg.predict_one(z)
            assert np.array_equal(y, y_ref) and np.array_equal(c, c_ref)
            smallest = min(smallest, (ncand / nrf).max())
        if radius == 0.01:
            assert smallest < 0.5
    dm = DirectMap(reg, n_x=2, n_s=2)
    ctx = dm.CreateDefaultContext()
    for k, z in enumerate(Z[:300]):
        if k == 150:  # retrained: a new pack, the memo must follow it
            reg.partial_fit(X[2000:], Y[2000:] - 0.2)
        dm.x_port.FixValue(ctx, z[:2])
        dm.s_port.FixValue(ctx, z[2:])
        y_ref, c_ref = reg.predict_one(z)
        assert np.array_equal(dm.tau_port.Eval(ctx), y_ref) and np.array_equal(dm.conf_port.Eval(ctx), c_ref)
