"""The sensor map (eq. 14) as a LinearInMassMap alone: s = s0(x) + m phi(x) from two sensor maps."""

import numpy as np

from drake_tactile.linear_in_mass import LinearInMassModel
from drake_tactile.systems.linear_in_mass_map import LinearInMassMap


class AffineRegressor:
    """s = A x + b, constant confidence c, with a predict_one fast path."""

    def __init__(self, A, b, c):
        self.A, self.b, self.c = A, b, np.asarray(c, float)
        self.n_in = A.shape[1]

    def predict(self, X, return_conf=False):
        Y = X @ self.A.T + self.b
        return Y, np.broadcast_to(self.c, Y.shape)

    def predict_one(self, x):
        return self.A @ x + self.b, self.c.copy()


def test_sensor_map_values():
    # 5 pads, x of size 9. s0 and phi chosen; the regressors are built from
    # them at m1 = 0.005, m2 = 0.03.
    rng = np.random.default_rng(5)
    S_A, S_B = rng.normal(size=(5, 9)), rng.normal(size=5)
    P_A, P_B = rng.normal(size=(5, 9)), rng.normal(size=5)
    m1, m2 = 0.005, 0.03
    c1, c2 = np.full(5, 2e-3), np.full(5, 1e-3)
    model = LinearInMassModel(
        AffineRegressor(S_A + m1 * P_A, S_B + m1 * P_B, c1),
        AffineRegressor(S_A + m2 * P_A, S_B + m2 * P_B, c2), m1, m2)
    system = LinearInMassMap(model, output_name="s")
    assert system.y_port.get_name() == "s"
    assert system.y_port.size() == 5
    assert system.x_port.size() == 9
    context = system.CreateDefaultContext()
    x = rng.normal(size=9)
    system.x_port.FixValue(context, x)
    system.mass_port.FixValue(context, [0.02])
    s0, phi = S_A @ x + S_B, P_A @ x + P_B
    np.testing.assert_allclose(system.g_port.Eval(context), s0,
                               rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(system.h_port.Eval(context), phi,
                               rtol=1e-9, atol=1e-10)
    np.testing.assert_allclose(system.y_port.Eval(context), s0 + 0.02 * phi,
                               rtol=1e-9, atol=1e-12)
    # m = 0.02: lambda = 0.6 -> 0.16 * 4e-6 + 0.36 * 1e-6 = 1.0e-6
    np.testing.assert_allclose(system.variance_port.Eval(context),
                               np.full(5, 1.0e-6), rtol=1e-12)
    # m = 0: s = s0, and Sigma = (1.2)^2 4e-6 + (0.2)^2 1e-6 = 5.8e-6
    system.mass_port.FixValue(context, [0.0])
    np.testing.assert_allclose(system.y_port.Eval(context), s0,
                               rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(system.variance_port.Eval(context),
                               np.full(5, 5.8e-6), rtol=1e-12)
