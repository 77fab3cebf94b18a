"""drake_tactile.inertial and drake_tactile.payload_regressor: the payload regressor against the full plant's inverse dynamics,
the log-Cholesky parametrisation, identifiability on constructed regressors."""

import numpy as np
import pytest
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.framework import DiagramBuilder

from drake_tactile.config import SceneConfig
from drake_tactile.inertial import (
    PI_NAMES,
    is_physically_consistent,
    object_pi,
    pi_from_spatial_inertia,
    pi_from_theta,
    pi_theta_jacobian,
    pseudo_inertia,
    rotational_inertia_matrix,
    spatial_inertia_from_pi,
    sphere_pi,
    theta_from_pi,
)
from drake_tactile.payload_regressor import (
    METHODS,
    PayloadRegressor,
    identifiability,
    reference_scale,
    wrench_regressor,
)
from drake_tactile.scene import build_scene, place_object
from drake_tactile.systems.oracle import OracleFeedforward


@pytest.fixture(scope="module")
def reg():
    return PayloadRegressor()


@pytest.fixture(scope="module")
def oracle():
    return OracleFeedforward(SceneConfig(task="ball"))


def _full_state(reg, displacement=(0.0, 0.0, 0.0)):
    """The ball scene's full plant state with the pads where the regressor holds them and
    the ball displaced by ``displacement`` in G (all speeds 0)."""
    scene = build_scene(DiagramBuilder(), SceneConfig(task="ball"))
    ctx = scene.plant.CreateDefaultContext()
    place_object(scene, ctx)
    for joint, p in zip(scene.pad_joints, reg.pad_positions):
        joint.set_translation(ctx, p)
    for joint, d in zip(scene.mount_joints, displacement):
        joint.set_translation(ctx, d)
    return scene.plant.GetPositionsAndVelocities(ctx)


def _random_x(rng):
    return np.concatenate([[0.2, 0.5, 1.3] + rng.normal(size=3) * 0.4, rng.normal(size=3) * 2.0, rng.normal(size=3) * 5.0])


@pytest.mark.parametrize("method", METHODS)
def test_regressor_equals_full_inverse_dynamics_for_a_held_ball(reg, oracle, method):
    # The oracle's construction: the full plant (arm, gripper, pads, mount, ball) with the
    # ball moving rigidly with the hand, gravity included. Y pi_true + tau_arm must match.
    rng = np.random.default_rng(3)
    x_full = _full_state(reg)
    for mass in (0.005, 0.03, 0.06):
        x = _random_x(rng)
        tau_full = oracle.torque(x, x_full, mass)
        # The ball's inertia scales with its mass (set_object_mass keeps the unit inertia).
        tau = reg.torque(x, sphere_pi(mass), method)
        np.testing.assert_allclose(tau, tau_full, rtol=0, atol=1e-9 * np.abs(tau_full).max())


def test_regressor_first_moment_and_parallel_axis(reg, oracle):
    # The ball held off-centre (mount displaced by c, its relative motion zero) is a payload
    # with h = m c and I = I_c + m (|c|^2 1 - c c^T): the oracle's full plant must agree.
    rng = np.random.default_rng(4)
    c = np.array([0.004, -0.003, 0.006])
    x_full = _full_state(reg, c)
    for _ in range(3):
        x = _random_x(rng)
        tau_full = oracle.torque(x, x_full, 0.04)
        tau = reg.torque(x, sphere_pi(0.04, center=c))
        np.testing.assert_allclose(tau, tau_full, rtol=0, atol=1e-9 * np.abs(tau_full).max())
    # And the first moment matters at this scale (the test can fail).
    assert np.abs(reg.torque(x, sphere_pi(0.04)) - tau_full).max() > 1e-6


def test_static_mass_column_is_the_weight_through_the_jacobian(reg):
    # At rest, a point mass m at G needs tau = -J_v(G)^T m g: Y[:, m] = -J_v^T g.
    q = np.array([0.3, 0.6, 1.1])
    Y, _ = reg.regressor(np.concatenate([q, np.zeros(6)]))
    plant = reg.plant
    ctx = plant.CreateDefaultContext()
    plant.SetPositions(ctx, reg._q0)
    for joint, qi in zip(reg.scene.arm_joints, q):
        joint.set_angle(ctx, qi)
    Jv = plant.CalcJacobianTranslationalVelocity(ctx, JacobianWrtVariable.kV, reg.scene.grasp_frame, np.zeros(3),
                                                 plant.world_frame(), plant.world_frame())
    Jv = Jv[:, [j.velocity_start() for j in reg.scene.arm_joints]]
    np.testing.assert_allclose(Y[:, 0], -Jv.T @ plant.gravity_field().gravity_vector(), rtol=1e-12, atol=1e-14)
    # At rest the inertia columns vanish (no angular velocity or acceleration).
    assert np.abs(Y[:, 4:]).max() == 0.0


def test_batch_equals_single(reg):
    rng = np.random.default_rng(5)
    X = np.array([_random_x(rng) for _ in range(4)])
    Yb, tb = reg.regressor_batch(X)
    for k in range(len(X)):
        Y, t = reg.regressor(X[k])
        np.testing.assert_allclose(Yb[k], Y, rtol=1e-13, atol=1e-15)
        np.testing.assert_allclose(tb[k], t, rtol=1e-13, atol=1e-15)


def test_wrench_regressor_by_hand():
    # A point mass m at c = (0, 0, r) on a body spinning at w = (0, 0, 1) with no angular
    # acceleration, G at rest: centripetal force 0 (c on the axis); with w = (1, 0, 0)
    # the mass circles the x axis: f = m w x (w x c) = -m r z.
    m, r = 2.0, 0.5
    pi = sphere_pi(m, radius=0.0, center=(0.0, 0.0, r))
    F = wrench_regressor(np.array([1.0, 0.0, 0.0]), np.zeros(3), np.zeros(3)) @ pi
    np.testing.assert_allclose(F[3:], [0.0, 0.0, -m * r], atol=1e-15)
    np.testing.assert_allclose(F[:3], 0.0, atol=1e-15)  # n = w x (I w) = 0: I w parallel to w
    # Under gravity alone (a - g = (0, 0, 9.81)): f = m (a - g), n = h x (a - g) = 0 (h parallel).
    F = wrench_regressor(np.zeros(3), np.zeros(3), np.array([9.81, 0.0, 0.0])) @ pi
    np.testing.assert_allclose(F[3:], [m * 9.81, 0.0, 0.0], atol=1e-14)
    np.testing.assert_allclose(F[:3], [0.0, m * r * 9.81, 0.0], atol=1e-14)  # (0,0,mr) x (9.81,0,0)


def test_pi_conversions_roundtrip():
    pi = sphere_pi(0.05, center=(0.01, -0.02, 0.005))
    M = spatial_inertia_from_pi(pi)
    np.testing.assert_allclose(pi_from_spatial_inertia(M), pi, rtol=1e-14, atol=1e-18)
    I = rotational_inertia_matrix(pi)
    c = np.array([0.01, -0.02, 0.005])
    np.testing.assert_allclose(I, 0.4 * 0.05 * 0.03**2 * np.eye(3) + 0.05 * (c @ c * np.eye(3) - np.outer(c, c)))
    with pytest.raises(ValueError):
        spatial_inertia_from_pi(np.zeros(10))
    with pytest.raises(ValueError):
        rotational_inertia_matrix(np.ones(9))


def test_object_pi_of_the_dumbbell():
    # Held ball at G, swing ball 0.12 m along G's x turned by the hinge angle about G's y
    # (x towards -z): the composite pi by hand.
    scene = build_scene(DiagramBuilder(), SceneConfig(task="dumbbell"))
    ctx = scene.plant.CreateDefaultContext()
    place_object(scene, ctx)
    for b in scene.object_bodies:
        b.SetMass(ctx, 0.02)
    angle = 0.7
    scene.hinge.set_angle(ctx, angle)
    c_swing = 0.12 * np.array([np.cos(angle), 0.0, -np.sin(angle)])
    expected = sphere_pi(0.02) + sphere_pi(0.02, center=c_swing)
    np.testing.assert_allclose(object_pi(scene, ctx), expected, rtol=1e-12, atol=1e-18)


# ----------------------------------------------------------------------- log-Cholesky


def test_theta_jacobian_against_finite_differences():
    rng = np.random.default_rng(6)
    for _ in range(5):
        theta = rng.normal(size=10) * 0.7
        pi, D = pi_theta_jacobian(theta)
        np.testing.assert_allclose(pi, pi_from_theta(theta), rtol=1e-14, atol=1e-16)
        eps = 1e-6
        fd = np.array([(pi_from_theta(theta + eps * e) - pi_from_theta(theta - eps * e)) / (2 * eps)
                       for e in np.eye(10)]).T
        np.testing.assert_allclose(D, fd, rtol=0, atol=1e-8 * np.abs(D).max())


def test_theta_roundtrip_and_consistency():
    rng = np.random.default_rng(7)
    for _ in range(20):
        theta = rng.normal(size=10) * 1.5
        pi = pi_from_theta(theta)
        assert is_physically_consistent(pi)
        # Triangle inequalities and positivity of the central principal moments, checked
        # directly (not through the pseudo-inertia).
        m, c = pi[0], pi[1:4] / pi[0]
        Ic = rotational_inertia_matrix(pi) - m * (c @ c * np.eye(3) - np.outer(c, c))
        k = np.linalg.eigvalsh(Ic)
        assert m > 0 and k[0] > 0 and k[0] + k[1] >= k[2] * (1 - 1e-9)
        np.testing.assert_allclose(theta_from_pi(pi), theta, rtol=0, atol=1e-8)


def test_ball_theta_by_hand():
    # Solid sphere: m = e^(2 alpha), t = c = 0, e^(2 d_i) = r^2 / 5 (second moment per mass).
    m, r = 0.03, 0.03
    theta = theta_from_pi(sphere_pi(m, r))
    np.testing.assert_allclose(theta[0], 0.5 * np.log(m), rtol=1e-14)
    np.testing.assert_allclose(theta[1:4], 0.5 * np.log(r**2 / 5), rtol=1e-13)
    np.testing.assert_allclose(theta[4:], 0.0, atol=1e-15)
    # The pseudo-inertia of a sphere: diag(m r^2/5 (x3), m).
    np.testing.assert_allclose(pseudo_inertia(sphere_pi(m, r)), np.diag([m * r**2 / 5] * 3 + [m]), rtol=1e-14)


def test_inconsistent_pi_is_rejected():
    bad_mass = sphere_pi(0.03)
    bad_mass[0] = -0.03
    triangle = sphere_pi(0.03)
    triangle[4:7] = [1e-5, 1e-5, 3e-5]  # Izz > Ixx + Iyy
    for pi in (bad_mass, triangle):
        assert not is_physically_consistent(pi)
        with pytest.raises(ValueError, match="not physically consistent"):
            theta_from_pi(pi)


# ----------------------------------------------------------------------- identifiability


def test_identifiability_names_a_dependent_pair():
    # tau sees hx and hz only through hx + 2 hz: rank 9, one base parameter ~ hx + 2 hz.
    rng = np.random.default_rng(8)
    Y = rng.normal(size=(200, 10))
    i_hx, i_hz = PI_NAMES.index("hx"), PI_NAMES.index("hz")
    Y[:, i_hz] = 2.0 * Y[:, i_hx]
    r = identifiability(Y, tau_noise_std=1e-4)
    assert r.rank == 9
    pair = [row for row in r.base_matrix if abs(row[i_hx]) > 1e-12 or abs(row[i_hz]) > 1e-12]
    assert len(pair) == 1
    np.testing.assert_allclose(pair[0][i_hz] / pair[0][i_hx], 2.0, rtol=1e-10)
    # Every base parameter predicts the torque: Y pi = Y_base-part(beta) for random pi.
    pi = rng.normal(size=10)
    beta = r.base_matrix @ pi
    pi_alt = np.linalg.lstsq(r.base_matrix, beta, rcond=None)[0]  # another pi with the same beta
    np.testing.assert_allclose(Y @ pi_alt, Y @ pi, rtol=1e-9, atol=1e-9)
    assert r.condition_number > 0 and r.direction_std.shape == (10,)


def test_static_poses_identify_mass_and_two_first_moments(reg):
    # At rest tau = J^T [h x (-g); -m g]: no inertia term. Gravity has no moment about the
    # vertical yaw axis, and a first moment along the pitch axes (parallel; G's y axis)
    # has no moment about them: from static poses only m, hx, hz are identifiable (rank 3).
    plant, scene = reg.plant, reg.scene
    ctx = plant.CreateDefaultContext()
    plant.SetPositions(ctx, reg._q0)
    pitch = scene.arm_joints[1]
    R_WG = scene.grasp_frame.CalcPoseInWorld(ctx).rotation()
    axis_W = pitch.frame_on_parent().CalcPoseInWorld(ctx).rotation().multiply(pitch.revolute_axis())
    np.testing.assert_allclose(np.abs(R_WG.inverse().multiply(axis_W)), [0.0, 1.0, 0.0], atol=1e-12)
    rng = np.random.default_rng(9)
    X = np.array([np.concatenate([[0.2, 0.5, 1.3] + rng.normal(size=3) * 0.5, np.zeros(6)]) for _ in range(30)])
    Y, _ = reg.regressor_batch(X)
    r = identifiability(Y)
    assert r.rank == 3
    assert r.base_parameters == ["m", "hx", "hz"]
    assert reference_scale()[0] == 0.03


def test_true_pi_trace_of_a_settled_ball():
    """The figure's truth: the ball's mass, its first moment m times its (small) offset in
    the grasp, and a solid sphere's inertia 2/5 m r^2 (plus the offset's parallel-axis term)."""
    from drake_tactile.config import ExperimentConfig, SceneConfig, dump_config
    from drake_tactile.figures import true_pi_trace
    from drake_tactile.scene import build_scene, settled_state
    from drake_tactile.trajectories import joint_trajectory
    from pydrake.systems.framework import DiagramBuilder

    cfg = ExperimentConfig(task="ball")
    m = 0.02
    x = settled_state(SceneConfig(task="ball"), joint_trajectory("ball", 1.0).q0(), m)
    scene = build_scene(DiagramBuilder(), SceneConfig(task="ball"))
    q = x[:scene.plant.num_positions()][None, :]
    _, pi = true_pi_trace(dump_config(cfg), q, np.array([m]), every=1)
    offset = np.array([q[0, j.position_start()] for j in scene.mount_joints])
    assert pi[0, 0] == pytest.approx(m, rel=1e-12)
    np.testing.assert_allclose(pi[0, 1:4], m * offset, atol=1e-15)
    r = 0.03
    I0 = 0.4 * m * r**2
    np.testing.assert_allclose(pi[0, 4:7], I0 + m * (offset @ offset - offset**2), rtol=1e-6)
