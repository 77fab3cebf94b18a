"""The structured direct map (drake_tactile/structured_direct.py, systems/structured_direct_map.py):
its tactile term against Drake's own force machinery, its rate filter against the Drake
system that runs it, and the planned feed-forward system alone against numbers worked
out from its parts."""

import numpy as np
import pytest
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.tree import MultibodyForces
from pydrake.systems.framework import DiagramBuilder

from drake_tactile.config import SceneConfig
from drake_tactile.scene import build_scene
from drake_tactile.structured_direct import StructuredDirectModel, filtered_differences
from drake_tactile.systems.structured_direct_map import make_planned_structured_direct, reset_rate_filter
from drake_tactile.tactile_physics import spring_torque_matrix

DT = 1e-3


class AffineArm:
    """A stand-in for mu_0: tau = W x + b, so the expected feed-forward is known by hand."""

    def __init__(self, seed=0):
        rng = np.random.default_rng(seed)
        self.W, self.b = rng.normal(size=(3, 9)), rng.normal(size=3)

    def predict(self, X):
        return np.atleast_2d(X) @ self.W.T + self.b


@pytest.fixture(scope="module")
def scene():
    return build_scene(DiagramBuilder(), SceneConfig(task="ball"))


def test_the_tactile_term_is_the_torque_that_balances_the_pads_spring_forces(scene):
    """T(q) s = -(generalised force of the springs' push on the hand)[arm], where that push
    is the spatial force sum_i kappa s_i R_WG n_i applied at the grasp centre, converted by
    Drake's CalcGeneralizedForces (not by a Jacobian of ours)."""
    plant = scene.plant
    ctx = plant.CreateDefaultContext()
    rng = np.random.default_rng(3)
    kappa = scene.config.pad_stiffness
    for _ in range(4):
        q = rng.uniform([-0.5, -0.3, 0.6], [0.5, 0.5, 1.8])
        for joint, qi in zip(scene.arm_joints, q):
            joint.set_angle(ctx, qi)
        s = rng.normal(scale=1e-3, size=5)
        F_W = kappa * scene.grasp_frame.CalcPoseInWorld(ctx).rotation().matrix() @ scene.pad_axes_G.T @ s
        body = scene.grasp_frame.body()
        X_BG = scene.grasp_frame.GetFixedPoseInBodyFrame()
        R_BW = body.EvalPoseInWorld(ctx).rotation().inverse()
        forces = MultibodyForces(plant)
        body.AddInForce(ctx, X_BG.translation(), SpatialForce(np.zeros(3), R_BW @ F_W), body.body_frame(), forces)
        tau_gen = plant.CalcGeneralizedForces(ctx, forces)
        arm_v = [j.velocity_start() for j in scene.arm_joints]
        np.testing.assert_allclose(spring_torque_matrix(scene, ctx) @ s, -tau_gen[arm_v], rtol=1e-10, atol=1e-12)


def test_the_rate_filter_on_recorded_data_is_the_system_in_the_loop():
    model = StructuredDirectModel(AffineArm(), SceneConfig(task="ball"), rate_cutoff_hz=80.0)
    rng = np.random.default_rng(0)
    s = np.cumsum(rng.normal(scale=1e-5, size=(60, 5)), axis=0)
    t = np.concatenate([np.arange(30), np.arange(30)]) * DT  # two recordings
    offline = model.reading_rates(s, t)
    system = model.rate_filter(5)
    ctx = system.CreateDefaultContext()
    online = []
    for k in range(60):
        if t[k] == 0.0:  # a recording's start: the filter at rest at its first reading
            ctx.SetDiscreteState(np.concatenate([s[k], np.zeros(5)]))
        system.get_input_port().FixValue(ctx, s[k])
        online.append(system.get_output_port().Eval(ctx).copy())
        ctx.SetDiscreteState(system.EvalUniquePeriodicDiscreteUpdate(ctx).get_vector().CopyToVector())
    np.testing.assert_allclose(offline, np.array(online), rtol=1e-12, atol=1e-15)
    # by hand: a = exp(-2 pi 80 dt); y_1 = (1 - a)(s_1 - s_0)/dt
    a = np.exp(-2 * np.pi * 80.0 * DT)
    np.testing.assert_allclose(offline[1], (1 - a) * (s[1] - s[0]) / DT, rtol=1e-12)
    assert np.all(offline[[0, 30]] == 0.0)
    np.testing.assert_allclose(filtered_differences(s, t, 0.0, DT)[2], (s[2] - s[1]) / DT, rtol=1e-12)


def test_labels_recover_the_arm_part_exactly():
    model = StructuredDirectModel(AffineArm(1), SceneConfig(task="dumbbell"))
    rng = np.random.default_rng(1)
    X = rng.uniform(-1, 1, size=(20, 9)) + np.array([0, 0.2, 1.2] + [0] * 6)
    S, S_dot = rng.normal(scale=1e-3, size=(20, 5)), rng.normal(scale=1e-2, size=(20, 5))
    truth = AffineArm(7).predict(X)
    tau = truth + np.einsum("nij,nj->ni", model.tactile_matrices(X[:, :3]), S + model.rate_weight * S_dot)
    np.testing.assert_allclose(model.labels(X, S, S_dot, tau), truth, rtol=1e-12, atol=1e-12)
    assert model.rate_weight == pytest.approx(3.0 / 1000.0)  # pad damping / stiffness


def test_the_planned_feedforward_alone(scene):
    """The Diagram of systems/structured_direct_map.py with its input fixed: at step k it
    gives arm(x_k) + T(q_k) (s_k + r y_k), y the rate filter's output, all worked out here."""
    model = StructuredDirectModel(AffineArm(2), SceneConfig(task="ball"))
    rng = np.random.default_rng(2)
    n = 12
    X = np.column_stack([np.linspace(0.0, 0.3, n), np.linspace(0.2, 0.4, n), np.linspace(1.2, 1.4, n),
                         rng.normal(size=(n, 6))])
    system = make_planned_structured_direct(model, X, DT)
    ctx = system.CreateDefaultContext()
    s = -2e-3 + 1e-5 * np.arange(n)[:, None] * np.ones(5)  # a ramp: s_dot = 1e-2 m/s from step 1 on
    reset_rate_filter(system, ctx, s[0])
    for k in range(n):
        ctx.SetTime(k * DT)
        system.GetInputPort("s").FixValue(ctx, s[k])
        rate = 0.0 if k == 0 else 1e-2
        expected = model.arm.predict(X[k])[0] + model.tactile_matrix(X[k, :3]) @ (s[k] + model.rate_weight * rate)
        np.testing.assert_allclose(system.GetOutputPort("tau").Eval(ctx), expected, rtol=1e-9, atol=1e-12)
        ctx.SetDiscreteState(system.EvalUniquePeriodicDiscreteUpdate(ctx))


def test_the_model_pickles_for_worker_processes():
    import pickle

    model = StructuredDirectModel(AffineArm(3), SceneConfig(task="dumbbell"), rate_cutoff_hz=50.0)
    back = pickle.loads(pickle.dumps(model))
    q = np.array([0.1, 0.3, 1.4])
    np.testing.assert_array_equal(back.tactile_matrix(q), model.tactile_matrix(q))
    assert (back.rate_weight, back.rate_pole) == (model.rate_weight, model.rate_pole)
