"""Replays from saved traces: the trace's plant positions, frame choice, camera, errors."""

import re

import numpy as np
import pytest

from drake_tactile.config import ExperimentConfig, SceneConfig, dump_config
from drake_tactile.replay import camera_pose, frame_indices, load_trace, scene_config_of, write_replay, write_replays


@pytest.fixture(scope="module")
def ball_trial():
    from drake_tactile.resolve import resolve
    from drake_tactile.trials import run_test_trial
    from drake_tactile.strategies import Models

    config = resolve(ExperimentConfig(task="ball", test_steps=60))
    _, trace = run_test_trial(config, Models(), "pid_low_gain", config.test_trajectories[0], 0)
    return config, trace


def test_trace_q_is_the_plant_state_behind_the_hand_path(ball_trial):
    # The hand path p was computed from the logged arm angles; recomputing it from the arm
    # columns of the saved q (float32) gives the same path to float32 precision.
    from drake_tactile.scene import build_scene
    from drake_tactile.trajectories import arm_kinematics
    from pydrake.systems.framework import DiagramBuilder

    config, trace = ball_trial
    scene = build_scene(DiagramBuilder(), config.scene)
    q = trace["q"]
    assert q.dtype == np.float32 and q.shape == (60, scene.plant.num_positions())
    cols = [j.position_start() for j in scene.arm_joints]
    kin = arm_kinematics("ball")
    p = np.array([kin.position(row) for row in q[:, cols].astype(float)])
    np.testing.assert_allclose(p, trace["p"], atol=2e-6)
    # The readings are s = q_pad - rest plus the sensor noise (ideal model: white, std tactile_noise_std).
    from drake_tactile.sensing import resolve_sensing

    std = resolve_sensing(config.sensing).tactile_noise_std
    pads = [j.position_start() for j in scene.pad_joints]
    noise = trace["s"] - (q[:, pads] - scene.pad_rest)
    assert np.max(np.abs(noise)) < 6 * std
    assert np.std(noise) == pytest.approx(std, rel=0.2)


def test_frame_indices_pick_the_nearest_sample():
    t = np.arange(1, 101) * 1e-3  # samples at 1 ms ... 100 ms
    times, idx = frame_indices(t, fps=50.0)
    np.testing.assert_allclose(times, [0.0, 0.02, 0.04, 0.06, 0.08, 0.10])
    assert idx.tolist() == [0, 19, 39, 59, 79, 99]  # t[19] = 0.020 s, ...
    with pytest.raises(ValueError, match="fps"):
        frame_indices(t, 0.0)
    with pytest.raises(ValueError, match="increasing"):
        frame_indices(t[::-1], 50.0)


def test_camera_looks_at_the_path_side_on():
    # A horizontal line along x at y = 0.2: the camera is on the +y side (away from the base
    # at the origin), mostly across the line (10 deg turn, 20 deg up), aimed at its middle.
    x = np.linspace(0.35, 0.75, 50)
    path = np.column_stack([x, np.full_like(x, 0.2), np.full_like(x, 0.65)])
    camera, target = camera_pose(path, margin=0.0)
    np.testing.assert_allclose(target, [0.55, 0.2, 0.65])
    d = (camera - target) / np.linalg.norm(camera - target)
    assert d[1] == pytest.approx(np.cos(np.radians(20)) * np.cos(np.radians(10)))
    assert d[2] == pytest.approx(np.sin(np.radians(20)))
    assert abs(d[0]) == pytest.approx(np.cos(np.radians(20)) * np.sin(np.radians(10)))
    assert np.linalg.norm(camera - target) == pytest.approx(1.3 * 0.2)


def test_scene_config_from_each_kind_of_config(tmp_path):
    c = ExperimentConfig(task="dumbbell")
    c.scene.pad_stiffness = 1200.0
    (tmp_path / "config.yaml").write_text(dump_config(c))
    for given in (c, tmp_path / "config.yaml", str(tmp_path / "config.yaml")):
        sc = scene_config_of(given)
        assert sc.task == "dumbbell" and sc.pad_stiffness == 1200.0
    assert scene_config_of(SceneConfig(task="ball")).task == "ball"
    with pytest.raises(TypeError):
        scene_config_of(3)


def test_write_replay_from_a_trace_file_writes_one_self_contained_page(ball_trial, tmp_path):
    config, trace = ball_trial
    run = tmp_path / "run"
    (run / "traces").mkdir(parents=True)
    (run / "config.yaml").write_text(dump_config(config))
    np.savez(run / "traces" / "pid_low_gain_traj0.9_trial0.npz", **trace)
    out = write_replay(run / "traces" / "pid_low_gain_traj0.9_trial0.npz", out_html=tmp_path / "r.html", fps=100.0)
    text = out.read_text()
    assert "<html" in text and "replay-overlay" in text
    # Self-contained: no external script, style sheet or image; the scene is fetched from data: URLs.
    assert not re.search(r"<(script|img|link)\b[^>]*\b(src|href)=", text)
    fetched = re.findall(r"""fetch\(\s*["'](\w+):""", text)
    assert fetched and set(fetched) == {"data"}
    data = re.search(r'<script id="replay-data" type="application/json">(.*?)</script>', text, re.S).group(1)
    import json

    readout = json.loads(data)
    # 60 samples (1..60 ms) at 100 fps: frames at 0, 10, ..., 60 ms
    assert readout["t"] == pytest.approx([0.0, 0.01, 0.02, 0.03, 0.04, 0.05, 0.06])
    assert readout["m_true"][-1] == pytest.approx(trace["m_true"][59], abs=1e-6)
    assert readout["m_hat"] is None


def test_write_replay_rejects_bad_input(ball_trial, tmp_path):
    config, trace = ball_trial
    with pytest.raises(ValueError, match="needs its config"):
        write_replay(trace, None, tmp_path / "x.html")
    no_q = {k: v for k, v in trace.items() if k != "q"}
    with pytest.raises(ValueError, match="'q'"):
        write_replay(no_q, config, tmp_path / "x.html")
    with pytest.raises(ValueError, match="different scenes"):
        write_replay(trace, ExperimentConfig(task="dumbbell"), tmp_path / "x.html")
    with pytest.raises(FileNotFoundError):
        load_trace(tmp_path / "missing.npz")
    assert not (tmp_path / "x.html").exists()


def test_write_replays_names_missing_strategies(ball_trial, tmp_path):
    config, trace = ball_trial
    (tmp_path / "traces").mkdir()
    (tmp_path / "config.yaml").write_text(dump_config(config))
    for trial in (1, 0):
        np.savez(tmp_path / "traces" / f"pid_low_gain_traj0.9_trial{trial}.npz", **trace)
    with pytest.raises(ValueError, match="tactile"):
        write_replays(tmp_path, ["pid_low_gain", "tactile"], progress=False)
    written = write_replays(tmp_path, "pid_low_gain", progress=False)
    assert [p.name for p in written] == ["pid_low_gain_traj0.9_trial0.html"]  # the first trial only
