"""PID training control: integral holds the arm at t = 0; tracking within the stated bound."""

import numpy as np
import pytest

from drake_tactile.data import (
    CollectionConfigs,
    build_collection_rig,
    initialize_trial,
    record_trial,
    tracking_errors,
)
from drake_tactile.pid import hold_torque
from drake_tactile.trajectories import joint_trajectory

HAND_RMSE_BOUND = 1e-3  # [m], stated in PidConfig
HAND_MAX_BOUND = 2e-3


def test_integral_starts_at_hold_torque():
    rig = build_collection_rig("ball", joint_trajectory("ball", 1.0), CollectionConfigs())
    tau_hold = initialize_trial(rig, 0.03)
    context = rig.simulator.get_context()
    pid = rig.composite.pid
    pid_out = pid.get_output_port_control().Eval(pid.GetMyContextFromRoot(context))
    assert np.allclose(pid_out, tau_hold, atol=1e-9)
    assert np.allclose(tau_hold, hold_torque(rig.scene, rig.scene.plant.GetMyContextFromRoot(context)))
    assert np.abs(tau_hold).max() > 0.05  # gravity matters at the start pose


@pytest.mark.parametrize("task,name,mass", [("ball", 1.0, 0.03), ("dumbbell", 0.65, 0.06)])
def test_short_run_tracks(task, name, mass):
    rig = build_collection_rig(task, joint_trajectory(task, name), CollectionConfigs())
    arrays = record_trial(rig, mass, n_steps=1500)
    err = tracking_errors(rig, arrays)
    assert err["hand_rmse"] < HAND_RMSE_BOUND and err["hand_max"] < HAND_MAX_BOUND
    assert np.abs(np.diff(arrays["tau"], axis=0)).max() < 0.5  # no chatter


@pytest.mark.slow
@pytest.mark.parametrize("task,name,mass", [("ball", 0.9, 0.005), ("ball", 1.0, 0.03), ("dumbbell", 0.45, 0.005),
                                            ("dumbbell", 0.65, 0.06)])
def test_full_run_tracks(task, name, mass):
    rig = build_collection_rig(task, joint_trajectory(task, name), CollectionConfigs())
    err = tracking_errors(rig, record_trial(rig, mass))
    assert err["hand_rmse"] < HAND_RMSE_BOUND and err["hand_max"] < HAND_MAX_BOUND
