"""The batched rig (drake_tactile/rig.py's build_batch_rig): K trials in one plant and one
simulator give each trial what it gets alone.

The tolerance: the copies share one SAP problem, whose stopping rule sees all of them, and
copy k's geometry sits COPY_SPACING_M k from the origin, so a batched trial leaves its
single run by rounding, not bit for bit. Measured here on 600-step trials (ideal sensing)
as <= 1e-12 relative on the hand path, torques and pad readings; :data:`TOL` bounds it with
room for a longer trial's growth. A batch of one is the single rig, bit for bit.
"""

import dataclasses

import numpy as np
import pytest
from pydrake.systems.framework import DiagramBuilder

from drake_tactile.config import ExperimentConfig, SceneConfig
from drake_tactile.experiment import batches, combos
from drake_tactile.resolve import resolve
from drake_tactile.rig import build_batch_rig, build_rig, reset_rig
from drake_tactile.scene import COPY_SPACING_M, build_scene, build_scenes, copy_state_indices
from drake_tactile.simulation import run_trial
from drake_tactile.strategies import Models
from drake_tactile.trajectories import joint_trajectory
from drake_tactile.trials import mass_schedule, object_lost, run_guarded_batch, run_test_batch, trial_seed

TOL = 1e-9
STEPS = 600


def _config(task="ball", steps=STEPS, **disturbance):
    cfg = ExperimentConfig(task=task, test_steps=steps)
    for k, v in disturbance.items():
        setattr(cfg.disturbance, k, v)
    return resolve(cfg)


def _rel(a, b) -> float:
    return float(np.max(np.abs(a - b)) / max(np.max(np.abs(a)), 1e-300))


def _alone(cfg, strategy, trajectory, trial):
    (out,) = run_test_batch(cfg, Models(), strategy, [(trajectory, trial)])
    return out


def test_copies_of_the_scene_share_one_plant_and_keep_a_single_scenes_layout():
    single = build_scene(DiagramBuilder(), SceneConfig(task="dumbbell"))
    scenes = build_scenes(DiagramBuilder(), SceneConfig(task="dumbbell"), 3)
    plant = scenes[0].plant
    nq, nv = single.plant.num_positions(), single.plant.num_velocities()
    assert plant.num_positions() == 3 * nq and plant.num_velocities() == 3 * nv
    assert all(s.plant is plant for s in scenes)
    # copy 0 is indexed as the single scene; copy k's state gathers the same joints' coordinates
    assert [j.position_start() for j in scenes[0].arm_joints] == [j.position_start() for j in single.arm_joints]
    assert scenes[0].hinge.position_start() == single.hinge.position_start()
    ctx = plant.CreateDefaultContext()
    x = np.arange(plant.num_multibody_states(), dtype=float)
    plant.SetPositionsAndVelocities(ctx, x)
    for k, scene in enumerate(scenes):
        xk = x[copy_state_indices(scene, scenes[0])]
        assert xk.size == nq + nv
        for a, a0 in zip(scene.arm_joints, scenes[0].arm_joints):
            assert xk[a0.position_start()] == a.get_angle(ctx)
            assert xk[nq + a0.velocity_start()] == a.get_angular_rate(ctx)
        assert xk[scenes[0].hinge.position_start()] == scene.hinge.get_angle(ctx)
    # each base where it is placed, and no contact pair between copies
    for k, scene in enumerate(scenes):
        base = plant.GetFrameByName("lwr_link_0", scene.arm).CalcPoseInWorld(ctx).translation()
        np.testing.assert_array_equal(base, [COPY_SPACING_M * k, 0.0, 0.0])
    inspector = scenes[0].scene_graph.model_inspector()
    copy_of = {}
    for k, scene in enumerate(scenes):
        for mi in (scene.arm, scene.gripper, scene.object):
            for b in plant.GetBodyIndices(mi):
                for g in plant.GetCollisionGeometriesForBody(plant.get_body(b)):
                    copy_of[g] = k
    pairs = inspector.GetCollisionCandidates()
    assert pairs and all(copy_of[a] == copy_of[b] for a, b in pairs)
    assert len(pairs) % 3 == 0  # the same candidate pairs in every copy


def test_a_batch_of_one_steps_exactly_as_the_single_trial_loop():
    """run_test_batch of one trial against the rig stepped by simulation.run_trial, the loop
    the data collection uses (a second code path): every logged sample equal."""
    cfg = _config(steps=300)
    rig = build_rig("pid_low_gain", cfg, joint_trajectory("ball", 0.95, cfg.trajectory), Models())
    masses = mass_schedule(cfg, rig.jt.n_steps)
    reset_rig(rig, cfg, masses[0], trial_seed(cfg, 2))
    run_trial(rig.simulator, rig.station, 300, lambda k, t: masses[k])
    ctx = rig.simulator.get_context()
    state = rig.loggers["state"].FindLog(ctx).data().T
    s = rig.loggers["s"].FindLog(ctx).data().T
    rec, traces = _alone(cfg, "pid_low_gain", 0.95, 2)
    np.testing.assert_array_equal(traces["s"], s[1:301])
    nq = rig.station.num_positions
    np.testing.assert_array_equal(traces["q"], state[1:301, :nq].astype(np.float32))
    assert rec["batch"] == 1


@pytest.mark.parametrize("strategy", ["pid_low_gain", "oracle"])
def test_batched_trials_match_the_same_trials_alone(strategy):
    """Three trajectories, three seeds, one lane pushed: each lane as its trial alone."""
    cfg = _config()
    pushed = _config(force_N=[0.0, 0.0, -2.0], start_s=0.2, duration_s=0.1)
    jobs = [(0.9, 0), (1.0, 1), (0.95, 2)]
    configs = [cfg, pushed, cfg]
    outs = run_test_batch(cfg, Models(), strategy, jobs, configs=configs)
    for c, job, (rec, traces) in zip(configs, jobs, outs):
        rec1, traces1 = _alone(c, strategy, *job)
        assert rec["batch"] == 3 and rec["steps"] == rec1["steps"] == STEPS
        for key in ("p", "tau", "s", "v_arm", "object_offset"):
            assert _rel(traces1[key], traces[key]) < TOL, key
        assert rec["ee_tracking_rmse_m"] == pytest.approx(rec1["ee_tracking_rmse_m"], rel=1e-6)
        assert rec["torque_rmse_vs_oracle"] == pytest.approx(rec1["torque_rmse_vs_oracle"], rel=1e-6, abs=1e-12)
    # the push moved the pushed lane's object and no other
    off = [np.max(np.linalg.norm(t["object_offset"], axis=1)) for _, t in outs]
    assert off[1] > 2 * max(off[0], off[2])


def test_an_object_lost_in_one_copy_leaves_the_others_results():
    cfg = _config()
    thrown = _config(force_N=[0.0, 0.0, 40.0], start_s=0.1, duration_s=0.05)
    jobs = [(0.9, 0), (0.95, 1), (1.0, 2)]
    outs = run_test_batch(cfg, Models(), "oracle", jobs, configs=[cfg, thrown, cfg])
    assert object_lost(thrown, outs[1][1]) is not None
    assert object_lost(cfg, outs[0][1]) is None and object_lost(cfg, outs[2][1]) is None
    for i in (0, 2):
        _, traces1 = _alone(cfg, "oracle", *jobs[i])
        for key in ("p", "tau", "s"):
            assert _rel(traces1[key], outs[i][1][key]) < TOL, key


def test_a_batch_whose_simulation_raises_runs_each_trial_alone(monkeypatch):
    import drake_tactile.trials as trials

    cfg = _config(steps=100)

    original = trials.run_test_batch

    def broken(config, models, strategy, jobs, *args, **kwargs):
        if len(jobs) > 1:  # a batch fails; a trial alone runs
            raise RuntimeError("the shared step failed")
        return original(config, models, strategy, jobs, *args, **kwargs)

    monkeypatch.setattr(trials, "run_test_batch", broken)
    records = run_guarded_batch(cfg, Models(), "pid_low_gain", [(0.9, 0), (1.0, 1)], {})
    assert [r["status"] for r in records] == ["ok", "ok"]
    assert all(r["batch_failed"] == "RuntimeError: the shared step failed" for r in records)
    assert [r["batch"] for r in records] == [1, 1]


def test_lanes_must_share_the_robot():
    cfg = _config()
    other = dataclasses.replace(cfg, scene=dataclasses.replace(cfg.scene, pad_stiffness=2 * cfg.scene.pad_stiffness))
    jt = joint_trajectory("ball", 0.95, cfg.trajectory)
    with pytest.raises(ValueError, match="must share"):
        build_batch_rig("pid_low_gain", [cfg, other], [jt, jt], Models())
    with pytest.raises(ValueError, match="one config per trajectory"):
        build_batch_rig("pid_low_gain", [cfg], [jt, jt], Models())


def test_units_of_work_are_one_strategy_each_cut_into_near_equal_batches():
    jobs = [(s, tr, k) for s in ("pid_low_gain", "inertial") for tr in (0.9, 0.95, 1.0) for k in range(3)]
    jobs.append(("oracle", 1.0, 0))
    units = combos(jobs, 4)
    assert sorted(j for u in units for j in u) == sorted(jobs)
    assert [u[0][0] for u in units] == ["inertial", "pid_low_gain", "oracle"]  # cost_hint x trials, longest first
    # trial-major, so each batch holds one trial of every trajectory: 9 trials in
    # ceil(9 / 4) = 3 batches of 3, all on the trajectories (0.9, 0.95, 1.0)
    parts = batches(units[0], 4)
    assert [len(b) for b in parts] == [3, 3, 3]
    assert all([j[1] for j in b] == [0.9, 0.95, 1.0] and len({j[2] for j in b}) == 1 for b in parts)
    assert [len(b) for b in batches(list(range(10)), 4)] == [3, 4, 3]
    assert [len(b) for b in batches(list(range(8)), 4)] == [4, 4]
    assert batches([7], 4) == [[7]]
    # unbatched: one unit per (strategy, trajectory)
    assert len(combos(jobs, 1)) == 7
