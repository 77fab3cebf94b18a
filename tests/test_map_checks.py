"""map_checks: the learned-vs-true inertia ratio is 1 for a map with the true inertia."""

import numpy as np
import pytest
from pydrake.systems.framework import DiagramBuilder

from drake_tactile.config import ExperimentConfig
from drake_tactile.resolve import resolve
from drake_tactile.map_checks import inertia_identification
from drake_tactile.scene import build_scene, set_object_mass, settled_state
from drake_tactile.trajectories import joint_trajectory


class MassMatrixMap:
    """A stand-in regressor whose d tau / d vdot is the arm block of Drake's mass matrix
    (CalcMassMatrix with the object at ``mass``; the pads and the object mount at rest
    relative to the hand), times ``scale``."""

    def __init__(self, config, mass, scale):
        self.scene = build_scene(DiagramBuilder(), config.scene)
        self.ctx = self.scene.plant.CreateDefaultContext()
        set_object_mass(self.scene, self.ctx, mass)
        self.state = settled_state(config.scene, joint_trajectory("ball", 1.0).q0(), mass)
        self.v = [j.velocity_start() for j in self.scene.arm_joints]
        self.q = [j.position_start() for j in self.scene.arm_joints]
        self.scale = scale

    def predict_J(self, x):
        s = self.state.copy()
        s[self.q] = x[:3]
        self.scene.plant.SetPositionsAndVelocities(self.ctx, s)
        M = self.scene.plant.CalcMassMatrix(self.ctx)[np.ix_(self.v, self.v)]
        J = np.zeros((3, 9))
        J[:, 6:9] = self.scale * M
        return np.zeros(3), J


@pytest.mark.parametrize("scale", [1.0, 0.25])
def test_inertia_ratio_of_the_true_mass_matrix(scale):
    cfg = resolve(ExperimentConfig(task="ball"))
    r = inertia_identification(cfg, MassMatrixMap(cfg, 0.03, scale), 0.03, 1.0, n_points=5)
    np.testing.assert_allclose(r, scale, rtol=1e-9)


class PadPhysicsDirectMap:
    """A stand-in direct map whose d tau / d s is ``scale`` times the torque that balances the
    pads' spring forces (checked against Drake's generalised forces in
    tests/test_structured_direct.py)."""

    def __init__(self, config, scale):
        self.scene = build_scene(DiagramBuilder(), config.scene)
        self.ctx = self.scene.plant.CreateDefaultContext()
        self.scale = scale

    def predict_J(self, z):
        from drake_tactile.tactile_physics import spring_torque_matrix

        for joint, q in zip(self.scene.arm_joints, z[:3]):
            joint.set_angle(self.ctx, q)
        J = np.zeros((3, 14))
        J[:, 9:] = self.scale * spring_torque_matrix(self.scene, self.ctx)
        return np.zeros(3), J


@pytest.mark.parametrize("scale", [1.0, -0.5])
def test_sensor_gain_of_the_pads_physics(scale):
    from drake_tactile.map_checks import sensor_gain_check

    cfg = resolve(ExperimentConfig(task="ball"))
    r = sensor_gain_check(cfg, PadPhysicsDirectMap(cfg, scale), np.zeros((5000, 5)), 1.0, n_points=4)
    np.testing.assert_allclose(r, scale, rtol=1e-9)
