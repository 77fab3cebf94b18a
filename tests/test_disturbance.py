"""An external push on the held ball during a short fixed-mass trial: the hand leaves its
path by about what the low-gain PD's stiffness predicts, and the pads read the push as their
springs predict (the push and the object's changed inertial force, eqs. 12-13)."""

import numpy as np
import pytest
from pydrake.systems.framework import DiagramBuilder

from drake_tactile.config import ExperimentConfig, SceneConfig
from drake_tactile.models import prepare_models
from drake_tactile.resolve import resolve
from drake_tactile.trials import run_test_trial
from drake_tactile.inspection import predicted_sensor_slope
from drake_tactile.scene import build_scene
from drake_tactile.trajectories import arm_kinematics

F = np.array([0.0, 0.0, -0.6])
"""About twice the ball's weight (0.03 x 9.81 N), straight down, from 0.1 s for 0.2 s."""


def _config(push: bool) -> ExperimentConfig:
    cfg = ExperimentConfig(task="ball", strategies=["fixed_mass"], test_trajectories=[1.0], trials=1, test_steps=400)
    cfg.data.max_steps = 400  # the recordings of --quick (cli.QUICK), shared with the end-to-end ball run
    for p in (cfg.learning.torque, cfg.learning.sensor):
        p.n_epochs = 1
    if push:
        cfg.disturbance.force_N = F.tolist()
        cfg.disturbance.start_s = 0.1
        cfg.disturbance.duration_s = 0.2
    return resolve(cfg)


@pytest.fixture(scope="module")
def runs():
    calm, pushed = _config(False), _config(True)
    models, _ = prepare_models(calm, progress=False)
    return [run_test_trial(c, models, "fixed_mass", 1.0, 0) for c in (calm, pushed)], pushed


def test_push_moves_the_hand_off_the_path(runs):
    ((rec0, tr0), (rec1, tr1)), cfg = runs
    dev = np.linalg.norm(tr1["p"] - tr0["p"], axis=1)
    # Quasi-static deflection of the low-gain PD (joint stiffness K = 1 % of kp) under the
    # push: dp = J K^-1 J^T F at the pose where the push starts.
    kin = arm_kinematics("ball")
    arm = [0, 1, 2]
    k_on = 100
    J = kin.jacobian(tr1["q"][k_on][arm].astype(float))
    K = np.diag(cfg.control.feedback_fraction * np.asarray(cfg.pid.kp))
    dp = np.linalg.norm(J @ np.linalg.solve(K, J.T @ F))
    assert dev[:99].max() < 1e-9  # identical before the push
    assert 0.5 * dp < dev[100:300].max() < 2.5 * dp, (dev.max(), dp)  # a lightly damped step response
    assert rec1["ee_tracking_max_m"] > 10 * rec0["ee_tracking_max_m"]


def test_pads_read_the_push(runs):
    ((_, tr0), (_, tr1)), _ = runs
    scene = build_scene(DiagramBuilder(), SceneConfig(task="ball"))
    ctx = scene.plant.CreateDefaultContext()
    dt = 1e-3
    for k in range(120, 300, 20):
        scene.plant.SetPositions(ctx, tr1["q"][k].astype(float))
        # the hand's (and ball's) acceleration difference between the runs, 7-step average
        acc = [(p[k - 3:k + 4] - 2 * p[k - 4:k + 3] + p[k - 5:k + 2]) / dt**2 for p in (tr1["p"], tr0["p"])]
        da = (acc[0] - acc[1]).mean(axis=0)
        m = tr1["m_true"][k]
        predicted = predicted_sensor_slope(scene, ctx, gravity_W=F - m * da)
        measured = tr1["s"][k] - tr0["s"][k]
        big = np.abs(predicted) > 5e-5
        assert big.sum() >= 3
        np.testing.assert_array_equal(np.sign(measured[big]), np.sign(predicted[big]))
        np.testing.assert_allclose(measured[big], predicted[big], rtol=0.12)
        np.testing.assert_allclose(measured[~big], predicted[~big], atol=2e-5)
