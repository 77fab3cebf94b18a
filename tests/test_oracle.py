"""OracleFeedforward: exact inverse dynamics with the true object."""

import numpy as np
import pytest
from pydrake.systems.framework import DiagramBuilder

from drake_tactile.config import SceneConfig
from drake_tactile.scene import build_scene, hanging_hinge_angle, set_object_mass, settled_state
from drake_tactile.systems.oracle import OracleFeedforward


@pytest.fixture(scope="module", params=["ball", "dumbbell"])
def setup(request):
    cfg = SceneConfig(task=request.param)
    return cfg, OracleFeedforward(cfg), build_scene(DiagramBuilder(), cfg)


def test_static_torque_is_the_weight_moment(setup):
    """At rest, the elbow torque equals the weight moment of everything beyond the elbow,
    computed by hand from body masses and CoM positions (a second method)."""
    cfg, oracle, scene = setup
    plant = scene.plant
    q = np.array([0.3, 0.5, 1.2])
    mass = 0.04
    ctx = plant.CreateDefaultContext()
    set_object_mass(scene, ctx, mass)
    plant.SetPositionsAndVelocities(ctx, settled_state(cfg, q, mass))
    plant.SetVelocities(ctx, np.zeros(plant.num_velocities()))  # exactly static
    if scene.hinge is not None:  # the swinging ball exactly at its hanging equilibrium
        scene.hinge.set_angle(ctx, hanging_hinge_angle(scene, ctx))
    x = plant.GetPositionsAndVelocities(ctx)
    tau = oracle.torque(np.concatenate([q, np.zeros(6)]), x, mass)
    # elbow torque about its axis: sum over bodies beyond the elbow of (p_com - p_elbow) x (m g) . axis
    elbow = scene.arm_joints[2]
    X_WE = elbow.frame_on_parent().CalcPoseInWorld(ctx)
    axis_W = X_WE.rotation().multiply(elbow.revolute_axis())
    g = plant.gravity_field().gravity_vector()
    beyond = set(plant.GetBodiesKinematicallyAffectedBy([elbow.index()]))
    moment = 0.0
    for b in beyond:
        body = plant.get_body(b)
        m = body.get_mass(ctx)
        if m == 0:
            continue
        p = body.CalcCenterOfMassInBodyFrame(ctx)
        p_W = body.EvalPoseInWorld(ctx).multiply(p)
        moment += np.cross(p_W - X_WE.translation(), m * g) @ axis_W
    assert tau[2] == pytest.approx(-moment, rel=1e-6, abs=1e-9)
    assert tau[0] == pytest.approx(0.0, abs=1e-9)  # yaw axis is vertical: gravity has no moment


def test_torque_grows_linearly_with_mass_at_rest(setup):
    cfg, oracle, scene = setup
    q = np.array([0.0, 0.4, 1.4])
    x = settled_state(cfg, q, 0.03)
    xd = np.concatenate([q, np.zeros(6)])
    t = [oracle.torque(xd, x, m) for m in (0.01, 0.03, 0.05)]
    np.testing.assert_allclose(t[1] - t[0], t[2] - t[1], rtol=1e-9, atol=1e-12)
    assert np.linalg.norm(t[2] - t[0]) > 1e-3


def test_ports_match_direct_call(setup):
    cfg, oracle, scene = setup
    ctx = oracle.CreateDefaultContext()
    q = np.array([0.1, 0.5, 1.3])
    x = settled_state(cfg, q, 0.02)
    xd = np.concatenate([q, [0.5, -0.3, 0.2], [1.0, 2.0, -3.0]])
    oracle.GetInputPort("x_desired").FixValue(ctx, xd)
    oracle.GetInputPort("plant_state").FixValue(ctx, x)
    oracle.GetInputPort("mass").FixValue(ctx, [0.02])
    np.testing.assert_allclose(oracle.GetOutputPort("tau").Eval(ctx), oracle.torque(xd, x, 0.02), rtol=0, atol=0)


def test_batch_torques_equal_the_per_sample_torque(setup):
    # torques() (the post-hoc metric) must give torque() row by row, bit for bit.
    cfg, oracle, scene = setup
    rng = np.random.default_rng(7)
    base = settled_state(cfg, np.array([0.2, 0.4, 1.0]), 0.02)
    n = 25
    X = base + rng.normal(size=(n, base.size)) * 1e-3
    XD = rng.normal(size=(n, 9))
    masses = np.concatenate([np.full(5, 0.02), rng.uniform(0.0, 0.06, n - 5)])
    one = np.array([oracle.torque(XD[k], X[k], masses[k]) for k in range(n)])
    np.testing.assert_array_equal(oracle.torques(XD, X, masses), one)
