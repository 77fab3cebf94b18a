"""Mass from the pads' physics (drake_tactile.tactile_physics) and its filter
(systems/tactile_mass.py), against settled scenes, kinematics by finite differences and
the Kalman update by hand."""

import dataclasses

import numpy as np
import pytest

from drake_tactile.config import SceneConfig
from drake_tactile.scene import _combined_contact_stiffness, settled_state
from drake_tactile.systems.tactile_mass import TactilePhysicsMassEstimator
from drake_tactile.tactile_physics import TactilePhysics, external_force_identifiable, mass_force_update
from drake_tactile.trajectories import joint_trajectory

G0 = 9.81
SETTLE_TOL = 1e-6  # settled_state's default speed tolerance [m/s, rad/s]


@pytest.fixture(scope="module", params=["ball", "dumbbell"])
def physics(request):
    return TactilePhysics(SceneConfig(task=request.param))


def mass_least_squares(tp, x, s) -> float:
    """The mass of one sample by generalised least squares on the force balance F = m b
    (no external force): m = h^T y / h^T h of the whitened model y = m h + noise."""
    y, h, *_ = tp.whitened(x, s)
    return float(h @ y / (h @ h))


def _readings(tp, x_plant):
    ctx = tp.plant.CreateDefaultContext()
    tp.plant.SetPositionsAndVelocities(ctx, x_plant)
    return tp.scene.pad_positions(ctx) - tp.pad_rest, ctx


def _settle_tolerance(tp, mass, x_plant):
    """The mass error a settled (not perfectly static) scene allows, from the settle
    routine's speed tolerance v_tol (every speed below it, the remaining ones zeroed):
    each pad's damping d v_tol, and each body's inertial force m omega v_tol at the fastest
    mode it takes part in: the object on the pads' springs (omega_o^2 = lambda_max(N^T N)
    k_eff / m), each pad between its spring and the contact (omega_p^2 = (kappa + k_c)/m_p);
    for the dumbbell also the swinging ball's pendulum force (m/2) omega_s L |theta_dot|
    (omega_s^2 = g/L, L = 0.12) at the hinge rate left in the state. Divided by g."""
    scene = tp.scene
    cfg = scene.config
    k_c = _combined_contact_stiffness(tp.plant, scene.scene_graph, scene.pad_joints[0].child_body(), scene.object_bodies[0])
    k_eff = 1.0 / (1.0 / cfg.pad_stiffness + 1.0 / k_c)
    lam = np.linalg.eigvalsh(tp.N.T @ tp.N)[-1]
    m_held = mass if scene.hinge is None else mass / 2
    omega_o = np.sqrt(lam * k_eff / m_held)
    omega_p = np.sqrt((cfg.pad_stiffness + k_c) / tp.pad_masses)
    force = SETTLE_TOL * (len(tp.N) * cfg.pad_damping + m_held * omega_o + np.sum(tp.pad_masses * omega_p))
    if scene.hinge is not None:
        L = 0.12
        theta_dot = abs(x_plant[tp.plant.num_positions() + scene.hinge.velocity_start()])
        force += (mass / 2) * np.sqrt(G0 / L) * L * max(theta_dot, SETTLE_TOL)
    return force / G0


@pytest.mark.parametrize("q", [[0.0, 0.4, 1.4], [0.3, 0.8, 0.9]])
def test_settled_scene_gives_the_true_mass(physics, q):
    tp = physics
    x = np.concatenate([q, np.zeros(6)])
    for mass in (1e-6, 0.01, 0.03, 0.06):
        x_plant = settled_state(tp.scene.config, q, mass)
        s, _ = _readings(tp, x_plant)
        tol = _settle_tolerance(tp, mass, x_plant)
        assert mass_least_squares(tp, x, s) == pytest.approx(mass, abs=tol)
        # The bound is not vacuous: below 0.2 % of the heavier masses.
        if mass >= 0.01:
            assert tol < 2e-3 * mass
    # Preload: at m -> 0 every pad still pushes with newtons, yet they cancel.
    x_plant = settled_state(tp.scene.config, q, 1e-6)
    s, _ = _readings(tp, x_plant)
    f = tp.pad_forces(s, tp.kinematics(x)[1])
    assert f.min() > 1.5 and np.linalg.norm(tp.N.T @ f) < 1e-5


def test_pad_mass_bias_matches_its_formula(physics):
    # Without the pad-mass term (1), the static estimate is biased by m_p |b|^2 / (b^T (N^T N)^-1 b)
    # (the pads' weight read as object weight through the GLS weights).
    tp = physics
    plain = TactilePhysics(tp.scene.config, pad_mass_correction=False)
    q = [0.3, 0.8, 0.9]
    x = np.concatenate([q, np.zeros(6)])
    x_plant = settled_state(tp.scene.config, q, 0.03)
    s, _ = _readings(tp, x_plant)
    b = tp.kinematics(x)[0]
    bias = 0.002 * (b @ b) / (b @ np.linalg.solve(tp.N.T @ tp.N, b))
    assert bias > 2.5e-3  # ~ 2 m_p: large against the ball's 0.03
    tol = 2 * _settle_tolerance(tp, 0.03, x_plant)
    assert mass_least_squares(plain, x, s) - mass_least_squares(tp, x, s) == pytest.approx(bias, abs=tol)


def test_estimate_does_not_depend_on_the_spring_constant():
    # kappa enters the readings and the model alike; the contact compliance in series
    # needs no model: a softer and a stiffer pad spring give the same (true) mass.
    q = [0.0, 0.4, 1.4]
    x = np.concatenate([q, np.zeros(6)])
    for kappa in (500.0, 2000.0):
        cfg = dataclasses.replace(SceneConfig(task="ball"), pad_stiffness=kappa)
        tp = TactilePhysics(cfg)
        x_plant = settled_state(cfg, q, 0.03)
        s, _ = _readings(tp, x_plant)
        assert mass_least_squares(tp, x, s) == pytest.approx(0.03, abs=_settle_tolerance(tp, 0.03, x_plant))


def test_grasp_acceleration_equals_finite_differences():
    # b + g = a_G from J vdot + Jdot v equals the second difference of the grasp frame's
    # world position along the big eight (central differences, 0.1 ms).
    tp = TactilePhysics(SceneConfig(task="ball"))
    jt = joint_trajectory("ball", 1.0)
    plant, G = tp.plant, tp.scene.grasp_frame
    ctx = plant.CreateDefaultContext()

    def p_G(t):
        for joint, qi in zip(tp.scene.arm_joints, jt.traj.value(t).ravel()):
            joint.set_angle(ctx, qi)
        return G.CalcPoseInWorld(ctx).translation().copy()

    h = 1e-4
    for t in (1.3, 2.5, 3.7):
        b, _, R = tp.kinematics(jt.desired(t))
        a_fd = (p_G(t + h) - 2 * p_G(t) + p_G(t - h)) / h**2
        np.testing.assert_allclose(R @ b + tp.gravity_W, a_fd, rtol=0, atol=1e-4 * np.abs(a_fd).max() + 1e-5)
        assert np.abs(a_fd).max() > 0.1  # a real acceleration (the eight peaks at ~1 m/s^2)


def test_net_force_in_an_accelerating_hand():
    # The equivalence principle: a hand at rest under gravity g - a is a hand accelerating
    # at a under g (settled_state(gravity_W=...)). With the pads' c = (a - g) . n_i and
    # b = a - g written by hand (uniform acceleration), (2) returns the mass.
    tp = TactilePhysics(SceneConfig(task="ball"))
    q = [0.0, 0.4, 1.4]
    g = tp.gravity_W
    a = np.array([3.0, -2.0, 4.0])
    x_plant = settled_state(tp.scene.config, q, 0.03, gravity_W=g - a)
    s, _ = _readings(tp, x_plant)
    R_WG = tp.kinematics(np.concatenate([q, np.zeros(6)]))[2]
    b_G = R_WG.T @ (a - g)
    c = tp.N @ b_G
    F = tp.N.T @ tp.pad_forces(s, c)
    m = float(b_G @ np.linalg.solve(tp.force_cov, F) / (b_G @ np.linalg.solve(tp.force_cov, b_G)))
    # The settle bound is a force bound over g; here the load is |a - g|.
    assert m == pytest.approx(0.03, abs=_settle_tolerance(tp, 0.03, x_plant) * G0 / np.linalg.norm(a - g))


def test_external_force_identifiability():
    g = np.array([0.0, 0.0, -9.81])
    static = np.tile(-g, (50, 1))
    assert external_force_identifiable(static)["rank"] == 3
    rng = np.random.default_rng(0)
    moving = -g + rng.normal(size=(50, 3))
    assert external_force_identifiable(moving)["rank"] == 4


def test_joint_filter_recovers_mass_and_push_only_when_the_hand_accelerates():
    rng = np.random.default_rng(1)
    m, F_ext = 0.03, np.array([0.05, -0.02, 0.1])
    R = np.eye(3)
    cov = 1e-6 * np.eye(3)
    for moving in (True, False):
        z, P = np.array([0.0175, 0, 0, 0]), np.diag([1e-2, 1, 1, 1])
        for _ in range(2000):
            b = np.array([0, 0, 9.81]) + (rng.normal(size=3) * 3 if moving else 0)
            F = m * b + F_ext + rng.normal(size=3) * 1e-3
            z, P = mass_force_update(z, P, F, b, R, cov, np.zeros(4))
        if moving:
            assert z[0] == pytest.approx(m, abs=1e-4)
            np.testing.assert_allclose(z[1:], F_ext, atol=2e-3)
        else:
            # The horizontal push is found; mass and vertical push only in their sum along b.
            np.testing.assert_allclose(z[1:3], F_ext[:2], atol=2e-3)
            assert z[0] * 9.81 + z[3] == pytest.approx(m * 9.81 + F_ext[2], abs=2e-3)
            assert abs(z[0] - m) > 1e-3


def test_estimator_update_by_hand():
    # A static arm, readings made up: the update is eqs. 10-11 on y = L^-1 F, h = L^-1 b,
    # unit variance, with F = N^T (-kappa s - m_p (a_i - g).n_i) and b = -g in G, the pads'
    # accelerations zero at rest.
    tp = TactilePhysics(SceneConfig(task="ball"), sensor_noise_std=2e-6)
    est = TactilePhysicsMassEstimator(tp, m0=0.02, Q0=1e-3, Omega=1e-9)
    assert [est.get_output_port(i).get_name() for i in range(3)] == ["mass", "mass_variance", "external_force"]
    assert not est.HasAnyDirectFeedthrough()
    q = np.array([0.3, 0.8, 0.9])
    x = np.concatenate([q, np.zeros(6)])
    s = -tp.pad_rest * 0.98 + np.array([1e-5, -2e-5, 0.0, 3e-5, 1e-5])
    ctx = est.CreateDefaultContext()
    est.x_port.FixValue(ctx, x)
    est.s_port.FixValue(ctx, s)
    ctx.SetTime(est.time_step)
    update = est.EvalUniquePeriodicDiscreteUpdate(ctx)
    R_WG = tp.scene.grasp_frame.CalcPoseInWorld(_readings(tp, _q_state(tp, q))[1]).rotation().matrix()
    b = R_WG.T @ np.array([0.0, 0.0, 9.81])
    F = tp.N.T @ (-tp.kappa * s - 0.002 * (tp.N @ b))
    Sigma = (tp.kappa * 2e-6) ** 2 * tp.N.T @ tp.N
    # Scalar Kalman update with the full (3x3) observation covariance, written directly.
    P = 1e-3 + 1e-9
    info = 1 / P + b @ np.linalg.solve(Sigma, b)
    m = (b @ np.linalg.solve(Sigma, F) + 0.02 / P) / info
    assert update.get_vector(0).GetAtIndex(0) == pytest.approx(m, rel=1e-9)
    assert update.get_vector(1).GetAtIndex(0) == pytest.approx(1 / info, rel=1e-9)
    np.testing.assert_allclose(update.get_vector(2).value(), R_WG @ (F - m * b), rtol=1e-7, atol=1e-9)


def _q_state(tp, q):
    ctx = tp.plant.CreateDefaultContext()
    for joint, qi in zip(tp.scene.arm_joints, q):
        joint.set_angle(ctx, qi)
    return tp.plant.GetPositionsAndVelocities(ctx)


def test_guards():
    with pytest.raises(ValueError):
        TactilePhysics(SceneConfig(), sensor_noise_std=0.0, force_model_std=0.0)
    tp = TactilePhysics(SceneConfig())
    with pytest.raises(ValueError):
        tp.pad_forces(np.zeros(4), np.zeros(5))
    with pytest.raises(ValueError):
        tp.kinematics(np.zeros(8))
    est = TactilePhysicsMassEstimator(tp)
    ctx = est.CreateDefaultContext()
    est.x_port.FixValue(ctx, np.zeros(9))
    est.s_port.FixValue(ctx, np.full(5, np.nan))
    ctx.SetTime(est.time_step)
    with pytest.raises(RuntimeError, match="non-finite input"):
        est.EvalUniquePeriodicDiscreteUpdate(ctx)


def test_prefilter_first_order_response():
    # Two readings: the filter starts at the first sample's (F, b), then
    # F_f = a F_1 + (1 - a) F_2 (and b likewise), a = exp(-2 pi f dt); with f = 200 Hz the
    # warm-up is ceil(3 / (2 pi 0.2)) = 3 samples, so the third update is the first, on the
    # filtered pair of samples (1, 2, 2).
    from drake_tactile.systems.kalman import kalman_mass_update

    tp = TactilePhysics(SceneConfig(task="ball"))
    f, dt = 200.0, 1e-3
    a = np.exp(-2 * np.pi * f * dt)
    est = TactilePhysicsMassEstimator(tp, m0=0.02, Q0=1e-3, Omega=0.0, prefilter_hz=f)
    ctx = est.CreateDefaultContext()
    x = np.array([0.3, 0.8, 0.9, 0, 0, 0, 0, 0, 0])
    s1 = -tp.pad_rest * 0.98
    s2 = s1 + np.array([2e-5, -1e-5, 0.0, 1e-5, 3e-5])
    est.x_port.FixValue(ctx, x)
    for k, s in enumerate((s1, s2, s2)):
        est.s_port.FixValue(ctx, s)
        ctx.SetTime((k + 1) * dt)
        update = est.EvalUniquePeriodicDiscreteUpdate(ctx)
        for i in range(update.num_groups()):
            ctx.SetDiscreteState(i, update.get_vector(i).value())
        if k < 2:
            assert est.mass_port.Eval(ctx)[0] == 0.02  # warming up
    F1, b, _ = tp.net_force(x, s1)
    F2, _, _ = tp.net_force(x, s2)
    F = a * (a * F1 + (1 - a) * F2) + (1 - a) * F2
    m, _ = kalman_mass_update(0.02, 1e-3, tp.L_inv @ F, np.zeros(3), tp.L_inv @ b, np.ones(3), 0.0)
    assert est.mass_port.Eval(ctx)[0] == pytest.approx(m, rel=1e-12)


def test_kinematics_equal_drakes_spatial_accelerations_of_every_body(physics):
    # A second method for the compiled rigid shifts: Drake's CalcSpatialAccelerationsFromVdot
    # of the private plant (pads held at their preload positions, zero pad and object
    # motion), the pads' centres of mass at their body origins, G's acceleration the palm's
    # shifted to G.
    tp = physics
    plant, ctx = tp.plant, tp.plant.CreateDefaultContext()
    rng = np.random.default_rng(11)
    q0 = plant.GetPositions(tp._ctx)
    arm_q = [j.position_start() for j in tp.scene.arm_joints]
    arm_v = [j.velocity_start() for j in tp.scene.arm_joints]
    G = tp.scene.grasp_frame
    for _ in range(5):
        x = np.concatenate([np.array([0.2, 0.5, 1.3]) + rng.normal(size=3) * 0.4, rng.normal(size=3) * 2.0,
                            rng.normal(size=3) * 5.0])
        q, v, vdot = q0.copy(), np.zeros(plant.num_velocities()), np.zeros(plant.num_velocities())
        q[arm_q], v[arm_v], vdot[arm_v] = x[:3], x[3:6], x[6:]
        plant.SetPositions(ctx, q)
        plant.SetVelocities(ctx, v)
        A = plant.CalcSpatialAccelerationsFromVdot(ctx, vdot)
        X_WP = G.body().EvalPoseInWorld(ctx)
        w_WP = G.body().EvalSpatialVelocityInWorld(ctx).rotational()
        p_PG_W = X_WP.rotation().multiply(G.GetFixedPoseInBodyFrame().translation())
        a_G = A[int(G.body().index())].Shift(p_PG_W, w_WP).translational()
        R_WG = X_WP.rotation().matrix() @ G.GetFixedPoseInBodyFrame().rotation().matrix()
        g = tp.gravity_W
        c_drake = np.array([(A[int(j.child_body().index())].translational() - g) @ (R_WG @ n)
                            for j, n in zip(tp.scene.pad_joints, tp.N)])
        b, c, R = tp.kinematics(x)
        scale = np.abs(a_G - g).max()
        np.testing.assert_allclose(R, R_WG, rtol=0, atol=1e-15)
        np.testing.assert_allclose(b, R_WG.T @ (a_G - g), rtol=0, atol=1e-13 * scale)
        np.testing.assert_allclose(c, c_drake, rtol=0, atol=1e-13 * np.abs(c_drake).max())
