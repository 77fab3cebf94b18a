"""The control loop evaluates each feed-forward once a step, and the logged torque is the
one the plant received: tau_k = tau_ff,k + Kp (q_d,k - q_k) + Kd (v_d,k - v_k), recomputed
here by hand from the logged plant state, the plan and the feed-forward the system produced."""

import numpy as np
import pytest

from drake_tactile.config import ExperimentConfig
from drake_tactile.resolve import resolve
from drake_tactile.rig import build_rig, reset_rig
from drake_tactile.simulation import run_trial
from drake_tactile.strategies import Models
from drake_tactile.systems.direct_map import DirectMap
from drake_tactile.systems.oracle import OracleFeedforward
from drake_tactile.trajectories import joint_trajectory
from drake_tactile.trials import mass_schedule

STEPS = 120


class _AffineRegressor:
    """tau = W z + b with conf 1 (a regressor the DirectMap takes by ``predict``)."""

    def __init__(self, n_z, bias):
        self.W = np.zeros((3, n_z))
        self.W[:, 0:3] = 0.05 * np.eye(3)  # reads q_d only: the pads' (noisy) readings do not enter
        self.b = np.asarray(bias, dtype=float)

    def predict(self, Z, return_conf=False):
        y = Z @ self.W.T + self.b
        return (y, np.ones_like(y)) if return_conf else y


def _run(strategy, models, system_class, monkeypatch):
    calls = []
    original = system_class._calc_tau

    def spy(self, context, output):
        original(self, context, output)
        calls.append((context.get_time(), output.CopyToVector()))

    monkeypatch.setattr(system_class, "_calc_tau", spy)
    cfg = resolve(ExperimentConfig(task="ball"))
    jt = joint_trajectory(cfg.task, cfg.test_trajectories[0], cfg.trajectory)
    masses = mass_schedule(cfg, jt.n_steps)
    rig = build_rig(strategy, cfg, jt, models)
    reset_rig(rig, cfg, masses[0], seed=0)
    calls.clear()
    run_trial(rig.simulator, rig.station, STEPS, lambda k, t: masses[k])
    context = rig.simulator.get_context()
    logs = {name: logger.FindLog(context).data().T for name, logger in rig.loggers.items()}
    return cfg, rig, calls, logs


@pytest.mark.parametrize("strategy", ["oracle", "direct"])
def test_one_evaluation_a_step_and_the_logged_torque_is_the_plants(strategy, monkeypatch):
    if strategy == "oracle":
        cfg, rig, calls, logs = _run("oracle", Models(), OracleFeedforward, monkeypatch)
    else:
        models = Models(direct=_AffineRegressor(14, [0.0, -0.6, -0.3]))
        cfg, rig, calls, logs = _run("direct", models, DirectMap, monkeypatch)
    times = np.array([t for t, _ in calls])
    # one evaluation a step, at the step's start t_k, k = 0 .. STEPS-1
    assert np.allclose(times, np.arange(STEPS) * cfg.scene.time_step, rtol=0, atol=1e-12)
    ff = np.array([y for _, y in calls])
    n = rig.station.n_joints
    kp = cfg.control.feedback_fraction * np.asarray(cfg.pid.kp)
    kd = cfg.control.feedback_fraction * np.asarray(cfg.pid.kd)
    # the ideal sensors: q^ = q, v^ = v; plant.state row k is the state the update at t_k reads
    arm_q = np.array([j.position_start() for j in rig.station.scene.arm_joints])
    n_q = rig.station.scene.plant.num_positions()
    arm_v = n_q + np.array([j.velocity_start() for j in rig.station.scene.arm_joints])
    X = logs["state"]
    xd = rig.x_desired
    tau = ff + kp * (xd[:STEPS, :n] - X[:STEPS, arm_q]) + kd * (xd[:STEPS, n:2 * n] - X[:STEPS, arm_v])
    # the logged torque at t_{k+1} is the torque applied in step k
    logged = logs["tau"][1:STEPS + 1]
    assert np.abs(logged - tau).max() <= 1e-12 * np.abs(tau).max()
    assert np.abs(tau).max() > 0.1
