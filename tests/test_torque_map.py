"""The torque map (eq. 9) as a LinearInMassMap alone: recovers g, h from two synthetic linear maps."""

import numpy as np
import pytest

from drake_tactile.linear_in_mass import LinearInMassModel
from drake_tactile.systems.linear_in_mass_map import LinearInMassMap


class AffineRegressor:
    """tau = A x + b with confidence c(x) = c0 + |x_0| (LWPR-like API)."""

    def __init__(self, A, b, c0):
        self.A, self.b, self.c0 = A, b, np.asarray(c0, float)
        self.n_in = A.shape[1]
        self.calls = 0

    def predict(self, X, return_conf=False):
        self.calls += 1
        Y = X @ self.A.T + self.b
        C = self.c0 + np.abs(X[:, :1])
        return (Y, C) if return_conf else Y


M1, M2 = 0.005, 0.03
RNG = np.random.default_rng(11)
G_A, G_B = RNG.normal(size=(3, 9)), RNG.normal(size=3)
H_A, H_B = 10 * RNG.normal(size=(3, 9)), 10 * RNG.normal(size=3)
C1, C2 = np.array([0.01, 0.02, 0.03]), np.array([0.04, 0.05, 0.06])


@pytest.fixture
def setup():
    r1 = AffineRegressor(G_A + M1 * H_A, G_B + M1 * H_B, C1)
    r2 = AffineRegressor(G_A + M2 * H_A, G_B + M2 * H_B, C2)
    model = LinearInMassModel(r1, r2, M1, M2, noise_var=1e-4)
    system = LinearInMassMap(model, output_name="tau")
    context = system.CreateDefaultContext()
    return system, context, r1, r2


def test_ports(setup):
    system, _, _, _ = setup
    assert system.get_input_port(0).get_name() == "x"
    assert system.get_input_port(0).size() == 9
    assert system.get_input_port(1).get_name() == "mass"
    names = [system.get_output_port(i).get_name()
             for i in range(system.num_output_ports())]
    assert names == ["tau", "g", "h", "variance"]
    assert system.y_port.size() == 3
    assert system.HasDirectFeedthrough(0, 0)
    assert system.HasDirectFeedthrough(1, 0)       # mass -> tau
    assert not system.HasDirectFeedthrough(1, 1)   # mass -/-> g
    assert not system.HasDirectFeedthrough(1, 2)   # mass -/-> h
    assert system.HasDirectFeedthrough(1, 3)       # mass -> variance


def test_recovers_g_h_and_tau(setup):
    system, context, _, _ = setup
    x = RNG.normal(size=9)
    m = 0.0123
    system.x_port.FixValue(context, x)
    system.mass_port.FixValue(context, [m])
    g_true, h_true = G_A @ x + G_B, H_A @ x + H_B
    np.testing.assert_allclose(system.g_port.Eval(context), g_true,
                               rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(system.h_port.Eval(context), h_true,
                               rtol=1e-9, atol=1e-10)
    np.testing.assert_allclose(system.y_port.Eval(context),
                               g_true + m * h_true, rtol=1e-9, atol=1e-12)
    # Sigma: lambda = (m - m1)/(m2 - m1); c_i = c0_i + |x_0|.
    lam = (m - M1) / (M2 - M1)
    c1, c2 = C1 + abs(x[0]), C2 + abs(x[0])
    np.testing.assert_allclose(
        system.variance_port.Eval(context),
        (1 - lam) ** 2 * c1 ** 2 + lam ** 2 * c2 ** 2 + 1e-4, rtol=1e-12)


def test_at_training_masses_reproduces_regressors(setup):
    system, context, r1, r2 = setup
    x = RNG.normal(size=9)
    system.x_port.FixValue(context, x)
    for m, reg, c in ((M1, r1, C1), (M2, r2, C2)):
        system.mass_port.FixValue(context, [m])
        np.testing.assert_allclose(system.y_port.Eval(context),
                                   reg.A @ x + reg.b, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(system.variance_port.Eval(context),
                                   (c + abs(x[0])) ** 2 + 1e-4, rtol=1e-12)


def test_one_prediction_per_x(setup):
    system, context, r1, r2 = setup
    r1.calls = r2.calls = 0
    system.x_port.FixValue(context, np.ones(9))
    system.mass_port.FixValue(context, [0.01])
    for port in (system.y_port, system.g_port, system.h_port,
                 system.variance_port):
        port.Eval(context)
    assert (r1.calls, r2.calls) == (1, 1)
    # A new mass re-uses the cached regression.
    system.mass_port.FixValue(context, [0.02])
    system.y_port.Eval(context)
    system.variance_port.Eval(context)
    assert (r1.calls, r2.calls) == (1, 1)
    # A new x triggers exactly one more prediction each.
    system.x_port.FixValue(context, 2 * np.ones(9))
    system.y_port.Eval(context)
    system.g_port.Eval(context)
    assert (r1.calls, r2.calls) == (2, 2)


def test_planned_map_is_bit_for_bit_the_map_along_a_path(setup):
    # make_planned_torque_map plays back g(x_k), h(x_k) and forms g + m h in Drake; it must
    # equal the LinearInMassMap fed x_k at t_k (and one ulp either side of t_k), for any mass.
    from drake_tactile.systems.torque_map import make_planned_torque_map
    system, context, _, _ = setup
    dt = 1e-3
    X = RNG.normal(size=(40, 9))
    planned = make_planned_torque_map(system.model, X, dt)
    assert planned.num_continuous_states() == 0 and planned.num_discrete_state_groups() == 0
    pctx = planned.CreateDefaultContext()
    mass_in, tau_out = planned.GetInputPort("mass"), planned.GetOutputPort("tau")
    for k, x in enumerate(X):
        m = RNG.uniform(0.0, 0.04)
        system.x_port.FixValue(context, x)
        system.mass_port.FixValue(context, [m])
        expected = system.y_port.Eval(context).copy()
        mass_in.FixValue(pctx, [m])
        for t in (k * dt, np.nextafter(k * dt, -1.0), np.nextafter(k * dt, 1.0)):
            pctx.SetTime(t)
            np.testing.assert_array_equal(tau_out.Eval(pctx), expected)
    pctx.SetTime(1.0)   # past the samples: the last row holds
    np.testing.assert_array_equal(tau_out.Eval(pctx), expected)
