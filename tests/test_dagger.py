"""DAgger rounds of the direct map: labels are the applied torque at the measured state,
sample counts add up over rounds, recordings and maps are cached under keys that follow
the round and the data, bad config values are one-line errors."""

import dataclasses

import numpy as np
import pytest

from drake_tactile.config import ExperimentConfig, LwprParams, apply_override
from drake_tactile.dagger import dagger_rounds, record_dagger_trial, recording_key, round_key
from drake_tactile.dagger_study import line_summary, recommend_rounds
from drake_tactile.datafile import load_trial
from drake_tactile.dataset import load_dataset
from drake_tactile.resolve import collection_configs, resolve
from drake_tactile.learning import train_direct
from drake_tactile.sensing import resolve_sensing

STEPS = 300


def _config(**sensing):
    c = ExperimentConfig(task="dumbbell")
    c.strategies = ["direct"]
    c.training_trajectories = [0.45]
    c.learning.direct_masses = [0.01, 0.05]
    c.learning.direct = LwprParams(init_D=50.0, n_epochs=1)
    c.data.max_steps = STEPS
    c.data.workers = 1
    c.sensing = dataclasses.replace(c.sensing, **sensing)
    return resolve(c)


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    config = _config()
    data_dir, model_dir = tmp_path_factory.mktemp("data"), tmp_path_factory.mktemp("models")
    base = load_dataset(config.task, config.learning.direct_masses, config.training_trajectories,
                        collection_configs(config), cache_dir=data_dir, progress=False)
    return config, base, data_dir, model_dir


def test_labels_are_the_applied_torque_at_the_measured_state(setup):
    config, base, _, model_dir = setup
    # Noise-free torque sensors: the label must then be the applied torque itself.
    quiet = _config(torque_noise_std=0.0, tactile_noise_std=0.0)
    model = train_direct(base, quiet.learning.direct, model_dir=model_dir, progress=False).model
    arrays, info = record_dagger_trial(quiet, model, 0.45, seed=7)
    assert info["samples_kept"] == STEPS and info["truncated"] is None
    rig = info["rig"]
    context = rig.simulator.get_context()
    applied = rig.loggers["tau"].FindLog(context).data().T[1:]  # at t_{k+1}: applied in step k
    state = rig.loggers["state"].FindLog(context).data().T  # plant state at t_k
    arm_q = [j.position_start() for j in rig.scene.arm_joints]
    nq = rig.scene.plant.num_positions()
    arm_v = [nq + j.velocity_start() for j in rig.scene.arm_joints]
    np.testing.assert_array_equal(arrays["tau"], applied[:STEPS])
    assert np.abs(applied[:STEPS]).max() > 0.1  # a real torque (gravity), not zeros on both sides
    # ideal sensing: the measured sample is the plant's state at the step's start, and the
    # acceleration the velocity difference over the step
    np.testing.assert_allclose(arrays["q"], state[:STEPS, arm_q], atol=1e-12)
    np.testing.assert_allclose(arrays["v"], state[:STEPS, arm_v], atol=1e-12)
    dt = config.scene.time_step
    np.testing.assert_allclose(arrays["vdot"], np.diff(state[:STEPS + 1, arm_v], axis=0) / dt, atol=1e-6)
    # with the torque sensors' default noise the label is the applied torque plus that noise
    noisy, info = record_dagger_trial(_config(tactile_noise_std=0.0), model, 0.45, seed=7)
    command = info["rig"].loggers["tau"].FindLog(info["rig"].simulator.get_context()).data().T[1:STEPS + 1]
    sigma = resolve_sensing(config.sensing).torque_noise_std
    assert sigma > 0 and 0.8 * sigma < (noisy["tau"] - command).std() < 1.2 * sigma


def test_rounds_aggregate_and_are_cached(setup, capsys):
    config, base, data_dir, model_dir = setup
    n_base = sum(len(c["t"]) for c in base.contexts)
    first = dagger_rounds(config, base, 1, data_dir=data_dir, model_dir=model_dir, progress=False)
    second = dagger_rounds(config, base, 2, data_dir=data_dir, model_dir=model_dir, progress=False)
    rec1 = [load_trial(p) for p in first.recorded]
    rec2 = [load_trial(p) for p in second.recorded]
    assert [m["round"] for _, m in rec1] == [1] and [m["round"] for _, m in rec2] == [2]
    n1 = sum(len(a["t"]) for a, _ in rec1)
    n2 = sum(len(a["t"]) for a, _ in rec2)
    assert n1 == n2 == STEPS  # one line, one trial, no truncation
    assert (first.samples, second.samples) == (n_base + n1, n_base + n1 + n2)
    assert second.recorded_samples == n1 + n2
    assert second.training_samples == sum((len(c["t"]) + 1) // 2 for c in base.contexts) + (n1 + 1) // 2 \
        + (n2 + 1) // 2
    # the second round was driven by the first round's map
    assert rec2[0][1]["parent_model_key"] == first.key
    assert not first.map.cached and not second.map.cached
    # every round keeps round 0's normalisation: the PID training data's ranges
    paper = train_direct(base, config.learning.direct, model_dir=model_dir, progress=False).model
    X0 = np.vstack([base.xs(i)[0::2] for i in range(len(base.masses))])
    np.testing.assert_allclose(paper.norm_in, np.ptp(X0, axis=0))
    for m in (first.map.model, second.map.model):
        np.testing.assert_array_equal(m.norm_in, paper.norm_in)
        np.testing.assert_array_equal(m.norm_out, paper.norm_out)
    # a rerun loads everything: no recording, cached maps, same keys
    files = sorted(p.name for p in data_dir.iterdir())
    capsys.readouterr()
    again = dagger_rounds(config, base, 2, data_dir=data_dir, model_dir=model_dir, progress=True)
    assert sorted(p.name for p in data_dir.iterdir()) == files
    assert again.map.cached and again.key == second.key
    assert "round 2: all 1 recordings cached" in capsys.readouterr().err


def test_keys_follow_round_parent_and_data(setup):
    config, base, _, _ = setup
    params = config.learning.direct
    k = recording_key(config, "a" * 16, 1, 0.45, 0)
    assert k != recording_key(config, "a" * 16, 2, 0.45, 0)
    assert k != recording_key(config, "b" * 16, 1, 0.45, 0)
    assert k != recording_key(config, "a" * 16, 1, 0.65, 0)
    assert k != recording_key(config, "a" * 16, 1, 0.45, 1)
    assert k != recording_key(dataclasses.replace(config, seed=1), "a" * 16, 1, 0.45, 0)
    other = dataclasses.replace(config, schedule=dataclasses.replace(config.schedule, end=0.05))
    assert k != recording_key(other, "a" * 16, 1, 0.45, 0)
    d = ["c" * 64]
    assert round_key(base, d, params, 1) != round_key(base, d, params, 2)
    assert round_key(base, d, params, 1) != round_key(base, ["e" * 64], params, 1)
    changed = dataclasses.replace(base, digests=["f" * 64] + base.file_digests()[1:])
    assert round_key(base, d, params, 1) != round_key(changed, d, params, 1)
    assert round_key(base, d, params, 0) != round_key(changed, d, params, 0)


@pytest.mark.parametrize("field,value", [("direct_dagger_rounds", -1), ("direct_dagger_trials", 0)])
def test_bad_dagger_config_is_a_one_line_error(field, value):
    c = ExperimentConfig(task="dumbbell")
    setattr(c.learning, field, value)
    with pytest.raises(ValueError) as err:
        resolve(c)
    assert f"learning.{field}" in str(err.value) and "\n" not in str(err.value)
    with pytest.raises(ValueError, match=f"learning.{field}: expected an integer"):
        apply_override(ExperimentConfig(), f"learning.{field}=two")


def _rec(tr, k, rmse, status="ok"):
    return {"trajectory": tr, "trial": k, "status": status, "ee_tracking_rmse_last2000_m": rmse}


def test_line_summary_and_the_rounds_chosen_on_validation():
    recs = [_rec(0.5, 0, 1.0), _rec(0.5, 1, 3.0), _rec(0.55, 0, 2.0), _rec(0.55, 1, None, "failed")]
    s = line_summary(recs)
    assert s["0.5"] == {"mean": 2.0, "sd": 2.0 ** 0.5, "n": 2, "failed": 0}  # sample s.d. of (1, 3)
    assert s["0.55"] == {"mean": 2.0, "sd": None, "n": 1, "failed": 1}

    def entry(r, val, failed=0, test=0.0):
        return {"round": r, "validation": {"0.5": {"mean": val, "failed": failed}},
                "test": {"0.45": {"mean": test, "failed": 0}}}

    # the test line never decides; a round with a failed validation trial is skipped; a tie
    # goes to fewer rounds
    rounds = [entry(0, 3.0, test=0.1), entry(1, 1.0, test=9.0), entry(2, 0.5, failed=1), entry(3, 1.0)]
    assert recommend_rounds(rounds, [0.5]) == 1
    with pytest.raises(ValueError, match="no round"):
        recommend_rounds([entry(0, 1.0, failed=1)], [0.5])
