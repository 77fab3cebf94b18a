"""Trajectories: rest at both ends, one-peak speed, IK accuracy, size scaling, bad input."""

import numpy as np
import pytest

from drake_tactile.config import TrajectoryConfig
from drake_tactile.paths import speed_profile
from drake_tactile.trajectories import (
    WorkspaceError,
    arm_kinematics,
    hand_path,
    joint_trajectory,
    parse_trajectory,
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


def test_excitation_offsets_amplitude_rest_and_seed():
    from drake_tactile.config import ExcitationConfig
    from drake_tactile.trajectories import excitation_offsets

    t = np.arange(6001) * 1e-3
    one = ExcitationConfig(acc=2.0, freqs_hz=[5.0], joint_spread=0.0, ramp_s=0.3, seed=4)
    d = excitation_offsets(t, one, copy=1, name=1.0)
    w = 2 * np.pi * 5.0
    mid = (t > 0.35) & (t < 5.65)  # full window: one sine of amplitude acc / w^2 per joint
    acc = np.gradient(np.gradient(d, t, axis=0), t, axis=0)
    np.testing.assert_allclose(np.abs(d[mid]).max(axis=0), 2.0 / w**2, rtol=1e-3)
    np.testing.assert_allclose(np.abs(acc[mid]).max(axis=0), 2.0, rtol=2e-3)
    vel = np.gradient(d, t, axis=0)
    assert np.abs(d[[0, -1]]).max() < 1e-15 and np.abs(vel[[0, -1]]).max() < 1e-3 * 2.0 / w
    np.testing.assert_array_equal(d, excitation_offsets(t, one, copy=1, name=1.0))  # seeded
    assert not np.allclose(d, excitation_offsets(t, one, copy=2, name=1.0))       # copies differ
    assert not np.allclose(d[:, 0], d[:, 1])                                       # joints differ (phases)
    with pytest.raises(ValueError, match=">= 1"):
        excitation_offsets(t, one, copy=0, name=1.0)
    with pytest.raises(ValueError, match="freqs_hz"):
        excitation_offsets(t, ExcitationConfig(freqs_hz=[]), copy=1, name=1.0)


def test_excited_trajectory_rests_at_ends_and_stays_near_the_path():
    from drake_tactile.config import ExcitationConfig
    from drake_tactile.trajectories import excited_trajectory

    jt = joint_trajectory("ball", 0.9)
    e = ExcitationConfig()
    ex = excited_trajectory(jt, e, 1)
    assert ex.excitation_copy == 1 and ex.n_steps == jt.n_steps
    bound = sum(e.acc / (2 * np.pi * f) ** 2 for f in e.freqs_hz)  # |offset| <= sum of amplitudes (joint 0)
    assert 0.3 * bound < np.abs(ex.q - jt.q).max() <= bound * 1.0000001
    for t in (0.0, ex.duration):
        np.testing.assert_allclose(ex.desired(t)[3:6], 0.0, atol=1e-12)
    np.testing.assert_allclose(ex.q[0], jt.q[0], atol=1e-15)
    kin = arm_kinematics("ball")
    np.testing.assert_allclose(ex.path.p[1234], kin.position(ex.q[1234]), atol=1e-12)
    # the desired acceleration now varies off the task's own: several rad/s^2
    k = np.arange(500, 4500, 7)
    a0 = np.array([jt.desired(i * 1e-3)[6:] for i in k])
    a1 = np.array([ex.desired(i * 1e-3)[6:] for i in k])
    assert np.all(np.std(a1 - a0, axis=0) > 1.5)
    with pytest.raises(ValueError, match="excited copy"):
        excited_trajectory(ex, e, 2)


def test_ik_solution_is_cached_on_disk_bit_for_bit_and_a_damaged_entry_is_solved_again(tmp_path, monkeypatch):
    import drake_tactile.trajectories as T

    monkeypatch.setattr(T, "IK_DIR", tmp_path)
    cfg = TrajectoryConfig()
    path = hand_path("dumbbell", 0.5, cfg)
    kin = arm_kinematics("dumbbell")
    q, err = T._solve_path("dumbbell", path, cfg)  # solved and written
    entry = T.ik_entry("dumbbell", path, cfg)
    assert entry.exists() and err.max() <= 1e-6
    for k in range(0, len(q), 211):  # the forward kinematics puts the hand on the path
        assert np.linalg.norm(kin.position(q[k]) - path.p[k]) <= 1e-6
    solve = T.solve_ik

    def no_solving(*args, **kwargs):
        raise AssertionError("solved again")

    monkeypatch.setattr(T, "solve_ik", no_solving)
    q2, err2 = T._solve_path("dumbbell", path, cfg)  # read, not solved
    assert np.array_equal(q2, q) and np.array_equal(err2, err)
    # what made it is its key: another path or other IK settings are other entries
    assert T.ik_entry("dumbbell", hand_path("dumbbell", 0.55, cfg), cfg).path != entry.path
    assert T.ik_entry("dumbbell", path, TrajectoryConfig(ik_tolerance=1e-10)).path != entry.path
    monkeypatch.setattr(T, "solve_ik", solve)
    entry.path.write_bytes(b"not an npz")
    q3, _ = T._solve_path("dumbbell", path, cfg)
    assert np.array_equal(q3, q)
