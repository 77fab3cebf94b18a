"""KalmanMassEstimator alone: eqs. 10-11 by hand, convergence, guards."""

import numpy as np
import pytest

from pydrake.systems.analysis import Simulator

from drake_tactile.linear_in_mass import LinearInMassModel
from drake_tactile.systems.kalman import KalmanConfig, KalmanMassEstimator, MassPrior
from drake_tactile.systems.linear_in_mass_map import LinearInMassMap


def fix(system, context, y, g, h, var):
    system.observation_port.FixValue(context, y)
    system.g_port.FixValue(context, g)
    system.h_port.FixValue(context, h)
    system.variance_port.FixValue(context, var)


def step(system, context):
    """Apply one periodic discrete update in place at the next tick t + dt (the t = 0
    update is skipped by default); return (m, Q)."""
    context.SetTime(context.get_time() + system.time_step)
    update = system.EvalUniquePeriodicDiscreteUpdate(context)
    for i in range(update.num_groups()):   # [m] and [Q]
        context.SetDiscreteState(i, update.get_vector(i).value())
    return (system.mass_port.Eval(context)[0],
            system.mass_variance_port.Eval(context)[0])


def test_ports_and_no_feedthrough():
    system = KalmanMassEstimator(3)
    names = [system.get_input_port(i).get_name() for i in range(4)]
    assert names == ["observation", "g", "h", "variance"]
    assert [system.get_output_port(i).get_name() for i in range(2)] == [
        "mass", "mass_variance"]
    assert not system.HasAnyDirectFeedthrough()
    context = system.CreateDefaultContext()
    cfg = KalmanConfig()
    assert (cfg.m0, cfg.Q0, cfg.Omega) == (-1.0, 1e-2, 1e-9)  # m0: the task's prior, filled in by resolve
    assert system.mass_port.Eval(context)[0] == 0.0175  # the paper's tasks' prior (DEFAULT_PRIOR_MASS)
    assert system.mass_variance_port.Eval(context)[0] == cfg.Q0


def test_hand_recursion_three_steps():
    # n = 2, h = [1, 2], Sigma = diag(1, 4) -> h' S^-1 h = 1 + 4/4 = 2;
    # y - g = [2, 2] -> h' S^-1 (y - g) = 2 + 4/4 = 3.
    # Q0 = Omega = 0.5, m0 = 0.
    # t1: P = 1,     info = 1 + 2 = 3,        Q = 1/3,   m = 3/3 = 1
    # t2: P = 5/6,   info = 6/5 + 2 = 16/5,   Q = 5/16,  m = (3 + 6/5)/(16/5)
    #                                                      = 21/16
    # t3: P = 13/16, info = 16/13 + 2 = 42/13, Q = 13/42,
    #     m = (3 + (21/16)(16/13)) / (42/13) = 60/42 = 10/7
    system = KalmanMassEstimator(2, m0=0.0, Q0=0.5, Omega=0.5)
    context = system.CreateDefaultContext()
    g = np.array([0.3, -0.7])
    fix(system, context, g + [2.0, 2.0], g, [1.0, 2.0], [1.0, 4.0])
    expected = [(1.0, 1 / 3), (21 / 16, 5 / 16), (10 / 7, 13 / 42)]
    for m_hand, Q_hand in expected:
        m, Q = step(system, context)
        assert m == pytest.approx(m_hand, rel=1e-13)
        assert Q == pytest.approx(Q_hand, rel=1e-13)


def test_converges_and_matches_covariance_form():
    # Synthetic tau = g + m h + noise along a "trajectory" of random g, h;
    # Sigma = the true noise variance.
    m_true, n, N = 0.012, 3, 1500
    sigma = np.array([0.02, 0.01, 0.005])
    rng = np.random.default_rng(42)
    system = KalmanMassEstimator(n, m0=0.0175, Q0=1e-2, Omega=1e-9)
    context = system.CreateDefaultContext()
    m_ref, Q_ref = 0.0175, 1e-2   # second method: covariance-form filter
    for _ in range(N):
        g = rng.normal(size=n)
        h = 5.0 * rng.normal(size=n)
        y = g + m_true * h + sigma * rng.standard_normal(n)
        fix(system, context, y, g, h, sigma ** 2)
        m, Q = step(system, context)
        P = Q_ref + 1e-9
        S = P * np.outer(h, h) + np.diag(sigma ** 2)
        K = P * np.linalg.solve(S, h)          # gain, S symmetric
        m_ref = m_ref + K @ (y - g - m_ref * h)
        Q_ref = P - P * (K @ h)
    assert m == pytest.approx(m_ref, rel=1e-8)
    assert Q == pytest.approx(Q_ref, rel=1e-6)
    # Converged: within 4 posterior std of the truth, and that bound is
    # tight (below 10 % of the mass; with Omega = 1e-9 the steady state is
    # Q ~ sqrt(Omega / h'S^-1h) ~ 3e-8) so the assertion can fail.
    assert abs(m - m_true) < 4 * np.sqrt(Q)
    assert 4 * np.sqrt(Q) < 0.1 * m_true
    assert abs(m - 0.0175) > 100 * abs(m - m_true)   # moved off the prior


def test_skip_first_in_simulation():
    # Fixed inputs; dt = 1 ms. With skip_first the update at t = 0 is
    # skipped: after AdvanceTo(dt) the state is the prior, after 2 dt one
    # update (the one at t = dt) has happened.
    for skip, n_after_one_step in ((True, 0), (False, 1)):
        system = KalmanMassEstimator(2, m0=0.0, Q0=0.5, Omega=0.5,
                                     skip_first=skip)
        simulator = Simulator(system)
        context = simulator.get_mutable_context()
        fix(system, context, [2.0, 2.0], [0.0, 0.0], [1.0, 2.0], [1.0, 4.0])
        simulator.Initialize()
        simulator.AdvanceTo(1e-3)
        m = system.mass_port.Eval(context)[0]
        assert m == pytest.approx([0.0, 1.0][n_after_one_step], rel=1e-13)
        simulator.AdvanceTo(2e-3)
        m = system.mass_port.Eval(context)[0]
        assert m == pytest.approx([1.0, 21 / 16][n_after_one_step], rel=1e-13)


def test_guards():
    system = KalmanMassEstimator(2)
    context = system.CreateDefaultContext()
    context.SetTime(system.time_step)
    fix(system, context, [1.0, 1.0], [0.0, 0.0], [1.0, 1.0], [1.0, 0.0])
    with pytest.raises(RuntimeError, match="variance must be > 0"):
        system.EvalUniquePeriodicDiscreteUpdate(context)
    fix(system, context, [1.0, np.nan], [0.0, 0.0], [1.0, 1.0], [1.0, 1.0])
    with pytest.raises(RuntimeError, match="non-finite observation"):
        system.EvalUniquePeriodicDiscreteUpdate(context)
    fix(system, context, [1.0, 1.0], [0.0, 0.0], [np.inf, 1.0], [1.0, 1.0])
    with pytest.raises(RuntimeError, match="non-finite h"):
        system.EvalUniquePeriodicDiscreteUpdate(context)
    floored = KalmanMassEstimator(2, var_floor=1e-6)
    c2 = floored.CreateDefaultContext()
    c2.SetTime(floored.time_step)
    fix(floored, c2, [1.0, 1.0], [0.0, 0.0], [1.0, 1.0], [1.0, np.nan])
    with pytest.raises(RuntimeError, match="non-finite variance"):
        floored.EvalUniquePeriodicDiscreteUpdate(c2)
    with pytest.raises(ValueError):
        KalmanMassEstimator(2, Q0=0.0)
    with pytest.raises(ValueError):
        KalmanMassEstimator(0)


def test_infinite_variance_ignores_that_output():
    # Sigma = diag(1, inf): only output 0 counts. h0 = 2, y0 - g0 = 1,
    # Q0 = 1, Omega = 0: info = 1 + 4 = 5, m = (2 + 0)/5 = 0.4, Q = 0.2;
    # output 1 (y1 = 1e6, h1 = 3) must not matter.
    system = KalmanMassEstimator(2, m0=0.0, Q0=1.0, Omega=0.0)
    context = system.CreateDefaultContext()
    fix(system, context, [1.0, 1e6], [0.0, 0.0], [2.0, 3.0], [1.0, np.inf])
    m, Q = step(system, context)
    assert m == pytest.approx(0.4, rel=1e-14)
    assert Q == pytest.approx(0.2, rel=1e-14)


def test_var_floor_and_m_floor():
    # var_floor = 1: Sigma = diag(1, 1), h = [1, 1], y - g = [-3, -3],
    # Q0 = 1, Omega = 0: info = 1 + 2 = 3, m = (-6 + 0)/3 = -2 -> floor 1e-6.
    system = KalmanMassEstimator(2, m0=0.0, Q0=1.0, Omega=0.0,
                                 var_floor=1.0, m_floor=1e-6)
    context = system.CreateDefaultContext()
    fix(system, context, [-3.0, -3.0], [0.0, 0.0], [1.0, 1.0], [0.0, -5.0])
    m, Q = step(system, context)
    assert m == 1e-6
    assert Q == pytest.approx(1 / 3, rel=1e-14)
    k = KalmanConfig(m0=0.0, Q0=1.0, Omega=0.0)
    system2 = KalmanMassEstimator(2, time_step=1e-3, m0=k.m0, Q0=k.Q0, Omega=k.Omega, var_floor=1.0)
    context2 = system2.CreateDefaultContext()
    fix(system2, context2, [-3.0, -3.0], [0.0, 0.0], [1.0, 1.0], [0.0, -5.0])
    assert step(system2, context2)[0] == pytest.approx(-2.0, rel=1e-14)
    system2.set_initial(context2, MassPrior(0.5, 0.25))
    assert system2.mass_port.Eval(context2)[0] == 0.5
    assert system2.mass_variance_port.Eval(context2)[0] == 0.25


class _Affine:
    """y = A x + b with confidence c0 + |x_0| (LWPR-like predict API)."""

    def __init__(self, A, b, c0):
        self.A, self.b, self.c0, self.n_in = A, b, np.asarray(c0, float), A.shape[1]

    def predict(self, X, return_conf=False):
        Y = X @ self.A.T + self.b
        return (Y, self.c0 + np.abs(X[:, :1])) if return_conf else Y


def _affine_model():
    rng = np.random.default_rng(2)
    gA, gb, hA, hb = rng.normal(size=(3, 9)), rng.normal(size=3), 10 * rng.normal(size=(3, 9)), 10 * rng.normal(size=3)
    m1, m2 = 0.005, 0.03
    r1 = _Affine(gA + m1 * hA, gb + m1 * hb, [0.01, 0.02, 0.03])
    r2 = _Affine(gA + m2 * hA, gb + m2 * hb, [0.04, 0.05, 0.06])
    return LinearInMassModel(r1, r2, m1, m2, noise_var=1e-4), (gA, gb, hA, hb)


def test_observation_model_ports_and_hand_update():
    model, (gA, gb, hA, hb) = _affine_model()
    system = KalmanMassEstimator(3, m0=0.01, Q0=0.2, Omega=1e-3, observation_model=model)
    assert [system.get_input_port(i).get_name() for i in range(system.num_input_ports())] == ["observation", "x"]
    assert system.x_port.size() == 9 and system.g_port is None
    assert not system.HasAnyDirectFeedthrough()
    context = system.CreateDefaultContext()
    x = np.linspace(-1.0, 1.0, 9)
    y = np.array([0.3, -0.2, 0.5])
    system.observation_port.FixValue(context, y)
    system.x_port.FixValue(context, x)
    # By hand: g, h of the affine maps; Sigma at the current estimate m = 0.01
    # (lambda = 0.2, c_i = c0_i + |x_0| = c0_i + 1).
    g, h = gA @ x + gb, hA @ x + hb
    lam = (0.01 - 0.005) / 0.025
    var = (1 - lam) ** 2 * (np.array([0.01, 0.02, 0.03]) + 1) ** 2 + lam ** 2 * (np.array([0.04, 0.05, 0.06]) + 1) ** 2 + 1e-4
    P = 0.2 + 1e-3
    info = 1 / P + np.sum(h * h / var)
    m_hand = (np.sum(h * (y - g) / var) + 0.01 / P) / info
    m, Q = step(system, context)
    assert m == pytest.approx(m_hand, rel=1e-12)
    assert Q == pytest.approx(1 / info, rel=1e-12)


def test_observation_model_equals_map_wired_into_the_four_port_filter():
    # The fused mode must give exactly what a TorqueMap wired into the g, h, variance
    # inputs (its mass input fed by the filter's own estimate) gives, step after step.
    from pydrake.systems.framework import DiagramBuilder
    model, _ = _affine_model()
    rng = np.random.default_rng(9)
    builder = DiagramBuilder()
    tmap = builder.AddSystem(LinearInMassMap(model, output_name="tau"))
    wired = builder.AddSystem(KalmanMassEstimator(3, m0=0.01, Q0=0.2, Omega=1e-6))
    fused = builder.AddSystem(KalmanMassEstimator(3, m0=0.01, Q0=0.2, Omega=1e-6, observation_model=model))
    for name in ("g", "h", "variance"):
        builder.Connect(tmap.GetOutputPort(name), wired.GetInputPort(name))
    builder.Connect(wired.mass_port, tmap.mass_port)
    builder.ExportInput(tmap.x_port, "x_map")
    builder.ExportInput(fused.x_port, "x_fused")
    builder.ExportInput(wired.observation_port, "y_wired")
    builder.ExportInput(fused.observation_port, "y_fused")
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    for k in range(1, 30):
        x, y = rng.normal(size=9), rng.normal(size=3)
        for port, v in (("x_map", x), ("x_fused", x), ("y_wired", y), ("y_fused", y)):
            diagram.GetInputPort(port).FixValue(context, v)
        simulator.AdvanceTo(k * 1e-3)
        for a, b in ((wired.mass_port, fused.mass_port), (wired.mass_variance_port, fused.mass_variance_port)):
            assert a.Eval(wired.GetMyContextFromRoot(context))[0] == b.Eval(fused.GetMyContextFromRoot(context))[0]
    assert fused.mass_port.Eval(fused.GetMyContextFromRoot(context))[0] != 0.01   # it did update


def test_observation_model_size_mismatch():
    model, _ = _affine_model()
    with pytest.raises(ValueError, match="outputs"):
        KalmanMassEstimator(5, observation_model=model)


def test_update_grid_is_the_plants_and_t0_is_skipped():
    """The event sits on the plant's k dt grid (offset 0, not dt: (k+1) dt would differ from
    k dt by a rounding error and split the simulator's steps); skip_first makes t = 0 a
    no-op and skip_first=False updates there."""
    for skip in (True, False):
        system = KalmanMassEstimator(1, m0=0.0, Q0=1.0, Omega=0.0, skip_first=skip)
        attr = system.GetUniquePeriodicDiscreteUpdateAttribute()
        assert attr.period_sec() == system.time_step and attr.offset_sec() == 0.0
        context = system.CreateDefaultContext()
        fix(system, context, [2.0], [0.0], [1.0], [1.0])
        update = system.EvalUniquePeriodicDiscreteUpdate(context)  # at t = 0
        # one step with P = 1, info = 2: m = 2 / 2 = 1, Q = 1/2
        assert (update.get_vector(0).value()[0], update.get_vector(1).value()[0]) == \
            ((0.0, 1.0) if skip else (1.0, 0.5))
