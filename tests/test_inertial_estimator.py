"""InertialParameterEstimator (EKF over the log-Cholesky theta) and InertialFeedforward."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from drake_tactile.config import SceneConfig
from drake_tactile.inertial import pi_from_theta, sphere_pi, theta_from_pi
from drake_tactile.payload_regressor import PayloadRegressor, identifiability, reference_scale
from drake_tactile.systems.inertial_estimator import (
    DEFAULT_OMEGA,
    InertialFeedforward,
    InertialParameterEstimator,
    InertialPrior,
    default_prior,
    ekf_update,
)
from drake_tactile.systems.oracle import OracleFeedforward
from drake_tactile.trajectories import joint_trajectory


@pytest.fixture(scope="module")
def reg():
    return PayloadRegressor()


def _step(system, context):
    """One periodic update at the next tick (the t = 0 one is skipped by default)."""
    context.SetTime(context.get_time() + system.time_step)
    update = system.EvalUniquePeriodicDiscreteUpdate(context)
    for i in range(update.num_groups()):
        context.SetDiscreteState(i, update.get_vector(i).value())


def test_ports_and_no_feedthrough(reg):
    est = InertialParameterEstimator(reg)
    assert [est.get_input_port(i).get_name() for i in range(2)] == ["x", "tau"]
    assert [est.get_output_port(i).get_name() for i in range(5)] == ["pi", "mass", "theta", "covariance",
                                                                      "mass_variance"]
    assert not est.HasAnyDirectFeedthrough()
    ctx = est.CreateDefaultContext()
    theta0, P0 = default_prior()
    np.testing.assert_allclose(est.pi_port.Eval(ctx), sphere_pi(0.0175), rtol=1e-12)
    assert est.mass_port.Eval(ctx)[0] == pytest.approx(0.0175, rel=1e-12)
    np.testing.assert_array_equal(est.covariance_port.Eval(ctx), P0.ravel())
    # m = e^(2 alpha): var(m) ~ (2 m)^2 var(alpha).
    assert est.mass_variance_port.Eval(ctx)[0] == pytest.approx((2 * 0.0175) ** 2 * P0[0, 0], rel=1e-12)


def test_first_update_on_a_static_arm_is_the_closed_form_kalman_update(reg):
    # Static arm (v = vdot = 0): the measurement is tau = Y pi(theta) + tau_arm, Y from the
    # static regressor. The EKF update by hand: H = Y dpi/dtheta (here by central finite
    # differences of pi(theta), not the analytic Jacobian), P- = P0 + Omega,
    # K = P- H^T (H P- H^T + R)^-1, theta+ = theta0 + K (tau - Y pi(theta0) - tau_arm),
    # P+ = (1 - K H) P-.
    x = np.array([0.3, 0.6, 1.1, 0, 0, 0, 0, 0, 0])
    Y, tau_arm = reg.regressor(x)
    tau = Y @ sphere_pi(0.03) + tau_arm + np.array([1e-4, -2e-4, 5e-5])
    theta0, P0 = default_prior()
    r = np.array([1e-8, 2e-8, 3e-8])
    est = InertialParameterEstimator(reg, tau_var=r, iterations=1)
    ctx = est.CreateDefaultContext()
    est.x_port.FixValue(ctx, x)
    est.tau_port.FixValue(ctx, tau)
    _step(est, ctx)
    eps = 1e-7
    D = np.array([(pi_from_theta(theta0 + eps * e) - pi_from_theta(theta0 - eps * e)) / (2 * eps) for e in np.eye(10)]).T
    H = Y @ D
    Pm = P0 + np.diag(DEFAULT_OMEGA)
    K = Pm @ H.T @ np.linalg.inv(H @ Pm @ H.T + np.diag(r))
    theta1 = theta0 + K @ (tau - Y @ pi_from_theta(theta0) - tau_arm)
    P1 = (np.eye(10) - K @ H) @ Pm
    np.testing.assert_allclose(est.theta_port.Eval(ctx), theta1, rtol=0, atol=1e-7 * np.abs(theta1).max())
    np.testing.assert_allclose(est.covariance_port.Eval(ctx).reshape(10, 10), P1, rtol=0, atol=1e-6 * np.abs(P1).max())
    np.testing.assert_allclose(est.pi_port.Eval(ctx), pi_from_theta(est.theta_port.Eval(ctx)), rtol=1e-14)
    assert est.mass_port.Eval(ctx)[0] == est.pi_port.Eval(ctx)[0]
    # One linearised step overshoots through m = e^(2 alpha) (0.0175 -> ~0.036 for 0.03);
    # the iterated update (default) lands near 0.03.
    assert est.mass_port.Eval(ctx)[0] > 0.0175 * np.exp(2 * 0.5 * np.log(0.03 / 0.0175))
    iterated = InertialParameterEstimator(reg, tau_var=r)
    ctx2 = iterated.CreateDefaultContext()
    iterated.x_port.FixValue(ctx2, x)
    iterated.tau_port.FixValue(ctx2, tau)
    _step(iterated, ctx2)
    assert abs(iterated.mass_port.Eval(ctx2)[0] - 0.03) < 0.05 * abs(est.mass_port.Eval(ctx)[0] - 0.03)


def test_skip_first_in_simulation(reg):
    x = np.array([0.3, 0.6, 1.1, 0, 0, 0, 0, 0, 0])
    Y, tau_arm = reg.regressor(x)
    tau = Y @ sphere_pi(0.03) + tau_arm
    theta0, _ = default_prior()
    for skip, updates_after_one_step in ((True, 0), (False, 1)):
        est = InertialParameterEstimator(reg, skip_first=skip)
        sim = Simulator(est)
        ctx = sim.get_mutable_context()
        est.x_port.FixValue(ctx, x)
        est.tau_port.FixValue(ctx, tau)
        sim.Initialize()
        sim.AdvanceTo(1e-3)
        moved = not np.array_equal(est.theta_port.Eval(ctx), theta0)
        assert moved == bool(updates_after_one_step)


def test_noise_free_trajectory_converges_to_the_identifiable_part(reg):
    # Samples of the big eight's first 1.5 s, torques from Y pi_true exactly: the filter's pi
    # must predict the torques of every sample (the identifiable part of pi) and the mass.
    jt = joint_trajectory("ball", 1.0)
    X = np.array([jt.desired(t) for t in jt.path.t[:1500:3]])
    Yb, tb = reg.regressor_batch(X)
    pi_true = sphere_pi(0.03, center=(0.002, 0.0, -0.003))
    theta, P = default_prior()
    r = np.full(3, 1e-8)
    for k in range(len(X)):
        theta, P = ekf_update(theta, P, Yb[k] @ pi_true + tb[k], Yb[k], tb[k], r, np.zeros(10), iterations=5)
    pi = pi_from_theta(theta)
    assert pi[0] == pytest.approx(0.03, rel=1e-4)
    # The torque error over all samples is far below the noise the filter assumed.
    resid = np.einsum("nij,j->ni", Yb, pi - pi_true)
    assert np.sqrt(np.mean(resid**2)) < 1e-2 * np.sqrt(r[0])
    # The well-identified directions (top 4 of the scaled SVD: mass and first moment) are
    # pinned tighter than the weakest (inertia) one.
    ident = identifiability(Yb)
    V, D = ident.right_singular_vectors, ident.scale
    err = V @ ((pi - pi_true) / D)
    assert np.abs(err[:4]).max() < 1e-4
    assert np.abs(err[-1]) > np.abs(err[0])


def test_static_poses_identify_mass_and_two_first_moments_only(reg):
    # Noise-free static samples at varied poses: tau = J^T [h x (-g); -m g] identifies m,
    # hx, hz (tests/test_inertial.py: rank 3). The filter must reach them, and leave the
    # centre of mass along the pitch axis (t2 = c_y) and the shape (d_i, s_ij) exactly at
    # the prior: their measurement Jacobian is zero and the prior covariance diagonal.
    rng = np.random.default_rng(11)
    pi_true = sphere_pi(0.03, center=(0.004, 0.002, -0.003))
    theta0, P = default_prior()
    theta = theta0
    r = np.full(3, 1e-8)
    for _ in range(300):
        x = np.concatenate([[0.2, 0.5, 1.3] + rng.normal(size=3) * 0.5, np.zeros(6)])
        Y, tau_arm = reg.regressor(x)
        theta, P = ekf_update(theta, P, Y @ pi_true + tau_arm, Y, tau_arm, r, np.zeros(10), iterations=5)
    pi = pi_from_theta(theta)
    ref = reference_scale()  # m 0.03, h 9e-4: the identified ones to 1e-5 of their scale
    np.testing.assert_allclose((pi / ref)[[0, 1, 3]], (pi_true / ref)[[0, 1, 3]], rtol=0, atol=1e-5)
    # (to rounding: the static Y's hy column is ~1e-17, not exactly 0)
    np.testing.assert_allclose(theta[[1, 2, 3, 4, 5, 6, 8]], theta0[[1, 2, 3, 4, 5, 6, 8]], rtol=0, atol=1e-15)
    assert abs(pi[2]) < 1e-15 and pi_true[2] == pytest.approx(6e-5)


def test_guards(reg):
    with pytest.raises(ValueError):
        InertialParameterEstimator(reg, tau_var=0.0)
    with pytest.raises(ValueError):
        InertialParameterEstimator(reg, P0=-np.ones(10))
    with pytest.raises(ValueError):
        InertialParameterEstimator(reg, iterations=0)
    est = InertialParameterEstimator(reg)
    ctx = est.CreateDefaultContext()
    est.x_port.FixValue(ctx, np.full(9, np.nan))
    est.tau_port.FixValue(ctx, np.zeros(3))
    ctx.SetTime(est.time_step)
    with pytest.raises(RuntimeError, match="non-finite input"):
        est.EvalUniquePeriodicDiscreteUpdate(ctx)


def test_iterated_update_reaches_the_posterior_mode_from_a_far_prior(reg):
    # From a prior 10x too light, one EKF pass linearises far from the answer (and
    # overshoots); iterated to convergence, the update lands on the posterior mode, where
    # the gradient of |tau - h(theta)|^2_R^-1 + |theta - theta0|^2_P^-1 vanishes.
    x = np.array([0.3, 0.6, 1.1, 0.5, -0.3, 0.2, 1.0, 2.0, -3.0])
    Y, tau_arm = reg.regressor(x)
    tau = Y @ sphere_pi(0.03) + tau_arm
    theta0, P0 = theta_from_pi(sphere_pi(0.003)), default_prior()[1]
    r = np.full(3, 1e-6)

    def gradient(theta):
        eps = 1e-7
        D = np.array([(pi_from_theta(theta + eps * e) - pi_from_theta(theta - eps * e)) / (2 * eps) for e in np.eye(10)]).T
        return -(Y @ D).T @ ((tau - Y @ pi_from_theta(theta) - tau_arm) / r), np.linalg.solve(P0, theta - theta0)

    one, _ = ekf_update(theta0, P0, tau, Y, tau_arm, r, np.zeros(10), iterations=1)
    mode, _ = ekf_update(theta0, P0, tau, Y, tau_arm, r, np.zeros(10), iterations=50, linearization_tol=1e-9)
    g_data, g_prior = gradient(mode)
    assert np.abs(g_data + g_prior).max() < 1e-5 * np.abs(g_prior).max()
    g_data1, g_prior1 = gradient(one)
    assert np.abs(g_data1 + g_prior1).max() > 1e3 * np.abs(g_data + g_prior).max()
    assert pi_from_theta(one)[0] > 0.3  # the single pass overshoots by an order of magnitude
    assert pi_from_theta(mode)[0] == pytest.approx(0.03, rel=1e-3)


def test_feedforward_is_the_full_inverse_dynamics(reg):
    ff = InertialFeedforward(reg)
    assert ff.HasDirectFeedthrough(0, 0) and ff.HasDirectFeedthrough(1, 0)
    ctx = ff.CreateDefaultContext()
    x = np.array([0.1, 0.5, 1.3, 0.5, -0.3, 0.2, 1.0, 2.0, -3.0])
    ff.x_port.FixValue(ctx, x)
    ff.pi_port.FixValue(ctx, sphere_pi(0.02))
    tau = ff.tau_port.Eval(ctx)
    np.testing.assert_array_equal(tau, reg.torque(x, sphere_pi(0.02)))
    # Against the oracle's full plant (ball at the centre, pads where the regressor holds them).
    oracle = OracleFeedforward(SceneConfig(task="ball"))
    from drake_tactile.scene import build_scene, place_object
    from pydrake.systems.framework import DiagramBuilder

    scene = build_scene(DiagramBuilder(), SceneConfig(task="ball"))
    c = scene.plant.CreateDefaultContext()
    place_object(scene, c)
    tau_full = oracle.torque(x, scene.plant.GetPositionsAndVelocities(c), 0.02)
    np.testing.assert_allclose(tau, tau_full, rtol=0, atol=1e-9 * np.abs(tau_full).max())


def test_planned_feedforward_equals_the_leaf_system(reg):
    # Along a known path, the TrajectoryAffineSystem's tau_arm_k + Y_k pi is the
    # InertialFeedforward's output at x_d[k] (to rounding: C++ vs numpy sums), during all
    # of step k; with a unit payload and a mass input, tau_arm_k + m Y_k pi_1.
    from drake_tactile.systems.inertial_estimator import make_planned_inertial_feedforward

    jt = joint_trajectory("ball", 1.0)
    X = np.array([jt.desired(t) for t in jt.path.t[:40]])
    pi = sphere_pi(0.02, center=(0.001, 0.0, -0.002))
    d = make_planned_inertial_feedforward(reg, X, 1e-3)
    ctx = d.CreateDefaultContext()
    d.GetInputPort("pi").FixValue(ctx, pi)
    d_m = make_planned_inertial_feedforward(reg, X, 1e-3, unit_payload=sphere_pi(1.0))
    ctx_m = d_m.CreateDefaultContext()
    d_m.GetInputPort("mass").FixValue(ctx_m, [0.02])
    for k, t in ((0, 0.0), (7, 7e-3), (7, 7.4e-3), (39, 39e-3), (39, 0.5)):
        ctx.SetTime(t)
        ctx_m.SetTime(t)
        expected = reg.torque(X[k], pi)
        np.testing.assert_allclose(d.GetOutputPort("tau").Eval(ctx), expected, rtol=0, atol=1e-15)
        np.testing.assert_allclose(d_m.GetOutputPort("tau").Eval(ctx_m), reg.torque(X[k], sphere_pi(0.02)),
                                   rtol=0, atol=1e-15)
    with pytest.raises(ValueError):
        make_planned_inertial_feedforward(reg, X[:, :8], 1e-3)


def test_prefilter_waits_then_matches_the_raw_update_on_a_constant_input(reg):
    # A constant (x, tau): the low-pass of a constant is the constant, so once the filter
    # has warmed up (ceil(3 / (2 pi f dt)) samples) the update equals the unfiltered one;
    # before that the state stays at the prior.
    x = np.array([0.3, 0.6, 1.1, 0.5, -0.3, 0.2, 1.0, 2.0, -3.0])
    Y, tau_arm = reg.regressor(x)
    tau = Y @ sphere_pi(0.03) + tau_arm
    f = 50.0
    warmup = int(np.ceil(3.0 / (2 * np.pi * f * 1e-3)))
    assert warmup == 10
    est = InertialParameterEstimator(reg, prefilter_hz=f, tau_var=1e-6)
    ctx = est.CreateDefaultContext()
    est.x_port.FixValue(ctx, x)
    est.tau_port.FixValue(ctx, tau)
    theta0, P0 = default_prior()
    for _ in range(warmup - 1):
        _step(est, ctx)
    np.testing.assert_array_equal(est.theta_port.Eval(ctx), theta0)
    _step(est, ctx)
    expected, _ = ekf_update(theta0, P0, tau, Y, tau_arm, np.full(3, 1e-6), DEFAULT_OMEGA, 5, 0.1)
    np.testing.assert_allclose(est.theta_port.Eval(ctx), expected, rtol=0, atol=1e-12)
    with pytest.raises(ValueError):
        InertialParameterEstimator(reg, prefilter_hz=-1.0)


def test_prior_pi_is_reported_exactly(reg):
    # m = e^(2 alpha) returns a prior mass only to rounding; set_initial's pi0 is reported
    # as given (the logged estimate starts at the prior), and must match pi(theta0).
    est = InertialParameterEstimator(reg)
    ctx = est.CreateDefaultContext()
    assert est.mass_port.Eval(ctx)[0] == 0.0175
    pi0 = sphere_pi(0.02)
    est.set_initial(ctx, InertialPrior(theta_from_pi(pi0), default_prior()[1], pi0))
    assert est.mass_port.Eval(ctx)[0] == 0.02
    np.testing.assert_array_equal(est.pi_port.Eval(ctx), pi0)
    with pytest.raises(ValueError, match="is not pi"):
        est.set_initial(ctx, InertialPrior(theta_from_pi(pi0), default_prior()[1], sphere_pi(0.03)))
