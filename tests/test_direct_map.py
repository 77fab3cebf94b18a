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
