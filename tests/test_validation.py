"""Validation trajectories (neither training nor test) and the whole-trajectory nMSE."""

import dataclasses
import json

import numpy as np
import pytest

from drake_tactile.config import ExperimentConfig, apply_override
from drake_tactile.resolve import resolve, trial_trajectories
from drake_tactile.learning import TrainedMap, evaluate_map
from drake_tactile.trajectories import joint_trajectory


@pytest.mark.parametrize("task, expected", [("ball", [0.925]), ("dumbbell", [0.5])])
def test_default_validation_trajectories_are_neither_training_nor_test_and_reachable(task, expected):
    cfg = resolve(ExperimentConfig(task=task))
    assert cfg.validation_trajectories == expected
    assert not set(expected) & (set(cfg.training_trajectories) | set(cfg.test_trajectories))
    assert trial_trajectories(cfg) == cfg.test_trajectories
    for tr in expected:
        jt = joint_trajectory(task, tr, cfg.trajectory)  # raises WorkspaceError if unreachable
        assert jt.n_steps == (5000 if task == "ball" else 6000)
    val = ExperimentConfig(task=task)
    apply_override(val, "split=validation")
    assert trial_trajectories(resolve(val)) == expected


def test_validation_clashes_and_bad_split_are_errors():
    with pytest.raises(ValueError, match="also training or test"):
        resolve(ExperimentConfig(task="ball", validation_trajectories=[0.95]))
    with pytest.raises(ValueError, match="also training or test"):
        resolve(ExperimentConfig(task="dumbbell", validation_trajectories=[0.45]))
    with pytest.raises(ValueError, match="split: must be one of test, validation"):
        resolve(ExperimentConfig(task="ball", split="train"))
    # a test set that takes the default validation trajectory needs an explicit one
    with pytest.raises(ValueError, match="validation"):
        resolve(ExperimentConfig(task="ball", test_trajectories=[0.925]))
    cfg = resolve(ExperimentConfig(task="ball", test_trajectories=[0.925], validation_trajectories=[0.975]))
    assert cfg.validation_trajectories == [0.975]


class _Doubler:
    def predict(self, X):
        return 2.0 * X


def test_whole_trajectory_nmse_is_computed_once_and_cached(tmp_path):
    rng = np.random.default_rng(1)
    X = rng.normal(size=(500, 2))
    noise = rng.normal(scale=0.1, size=X.shape)
    Y = 2.0 * X + noise
    calls = []

    def load_xy():
        calls.append(1)
        return X, Y

    tm = TrainedMap(_Doubler(), [0.0], [1], 0.0, False, path=tmp_path / "torque_m0.005_abc.lwpr.npz")
    data = [tmp_path / "ball_m0.0050_traj0.925_key.npz"]
    expected = (np.mean(noise**2, axis=0) / np.var(Y, axis=0)).tolist()
    assert evaluate_map(tm, data, load_xy, progress=False) == pytest.approx(expected)
    assert evaluate_map(tm, data, load_xy, progress=False) == pytest.approx(expected)
    assert len(calls) == 1  # the second call read the cache
    cached = list(tmp_path.glob("torque_m0.005_abc.eval_*.json"))
    assert len(cached) == 1 and json.loads(cached[0].read_text())["data"] == [data[0].name]
    # other data files: a new evaluation
    evaluate_map(tm, [tmp_path / "other.npz"], load_xy, progress=False)
    assert len(calls) == 2
    # without a model file there is no cache
    evaluate_map(dataclasses.replace(tm, path=None), data, load_xy, progress=False)
    assert len(calls) == 3
