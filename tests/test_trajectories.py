"""Trajectories: rest at both ends, one-peak speed, IK accuracy, size scaling, bad input."""

import numpy as np
import pytest

from drake_tactile.config import TrajectoryConfig
from drake_tactile.trajectories import (
    WorkspaceError,
    arm_kinematics,
    hand_path,
    joint_trajectory,
    parse_trajectory,
    speed_profile,
    training_trajectories,
)


def n_local_maxima(x):
    d = np.diff(x)
    return int(np.sum((d[:-1] > 0) & (d[1:] <= 0)))


def test_speed_profile_one_peak_rest_at_ends():
    tau = np.linspace(0, 1, 5001)
    sigma, dsigma, ddsigma = speed_profile(tau)
    assert sigma[0] == 0 and abs(sigma[-1] - 1) < 1e-15
    assert abs(dsigma[0]) < 1e-15 and abs(dsigma[-1]) < 1e-12 and abs(ddsigma[0]) < 1e-12 and abs(ddsigma[-1]) < 1e-9
    assert n_local_maxima(dsigma) == 1 and np.argmax(dsigma) == 2500


@pytest.mark.parametrize("task,name", [("ball", 0.9), ("ball", 1.0), ("dumbbell", 0.45), ("dumbbell", 0.65)])
def test_paths_start_and_end_at_rest(task, name):
    path = hand_path(task, name)
    for k in (0, -1):
        assert np.linalg.norm(path.v[k]) < 1e-9 and np.linalg.norm(path.a[k]) < 1e-6
    assert n_local_maxima(path.path_rate) == 1
    if task == "ball":  # arc-length timing: the hand speed itself has one peak
        assert n_local_maxima(np.linalg.norm(path.v, axis=1)) == 1
        assert np.allclose(path.p[0], path.p[-1], atol=1e-9)
    else:  # 5000 steps swing + 1000 hold at the centre
        assert len(path.t) == 6001
        assert np.allclose(path.p[5000:], path.p[0], atol=1e-9)
        assert np.ptp(path.p[:, 1]) == 0 and np.ptp(path.p[:, 2]) == 0  # horizontal line
    # analytic velocity agrees with the positions' finite differences
    fd = np.gradient(path.p, path.t, axis=0)
    assert np.max(np.abs(fd[1:-1] - path.v[1:-1])) < 1e-3


def test_sizes_scale_about_the_centre():
    cfg = TrajectoryConfig()
    c = np.asarray(cfg.eight.center)
    big = hand_path("ball", 1.0).p - c
    for s in (0.9, 0.95):
        assert np.allclose(hand_path("ball", s).p - c, s * big, atol=1e-9)
    assert np.isclose(np.ptp(hand_path("ball", 0.9).p[:, 2]), 0.9 * 2 * cfg.eight.half_height, rtol=1e-6)


@pytest.mark.parametrize("task,name", [("ball", 0.9), ("ball", 1.0), ("dumbbell", 0.45), ("dumbbell", 0.65)])
def test_ik_and_spline_accuracy(task, name):
    jt = joint_trajectory(task, name)
    assert jt.ik_error.max() <= 1e-6
    assert np.all(jt.q[:, 2] > 0.1)  # elbow-bent branch throughout
    kin = arm_kinematics(task)
    for k in range(0, jt.n_steps + 1, 97):
        assert np.linalg.norm(kin.position(jt.q[k]) - jt.path.p[k]) <= 1e-6
        assert np.allclose(jt.traj.value(jt.path.t[k]).ravel(), jt.q[k], atol=1e-12)
    # spline starts and ends at rest
    for t in (0.0, jt.duration):
        assert np.allclose(jt.traj.EvalDerivative(t, 1).ravel(), 0, atol=1e-6)
    assert jt.desired(0.5).shape == (9,)


def test_training_and_names():
    assert training_trajectories("ball") == [0.9, 1.0]
    assert training_trajectories("dumbbell") == [0.45, 0.65]
    assert parse_trajectory("ball", "big") == 1.0 and parse_trajectory("dumbbell", "low") == 0.45
    with pytest.raises(ValueError, match="small"):
        parse_trajectory("ball", "huge")
    with pytest.raises(ValueError, match="ball, dumbbell"):
        hand_path("cube", 1.0)
    with pytest.raises(ValueError):
        parse_trajectory("ball", -1.0)


def test_out_of_workspace_rejected_with_reason():
    with pytest.raises(WorkspaceError, match="outside the reachable shell"):
        joint_trajectory("ball", 2.5)
    with pytest.raises(WorkspaceError, match="from the shoulder"):
        joint_trajectory("dumbbell", 1.5)
