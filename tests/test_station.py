"""The station: its ports, its reset, the ideal measurement against the plant, one sensing
model for training and test, and the external-force input against the pads' physics."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput

from drake_tactile.config import ExperimentConfig, SceneConfig, SensingConfig
from drake_tactile.data import CollectionConfigs, build_collection_rig, initialize_trial
from drake_tactile.resolve import resolve
from drake_tactile.inspection import predicted_sensor_slope, push_response
from drake_tactile.simulation import run_trial
from drake_tactile.station import INPUTS, OUTPUTS, make_station
from drake_tactile.rig import build_rig, reset_rig
from drake_tactile.strategies import Models
from drake_tactile.trajectories import joint_trajectory

NOISE_FREE = SensingConfig(torque_noise_std=0.0, tactile_noise_std=0.0)


def _station_rig(task="ball", sensing=NOISE_FREE):
    builder = DiagramBuilder()
    station = make_station(builder, SceneConfig(task=task), sensing)
    tau = builder.AddSystem(ConstantVectorSource(np.zeros(3)))
    builder.Connect(tau.get_output_port(), station.GetInputPort("arm.actuation"))
    logs = {k: LogVectorOutput(station.GetOutputPort(k), builder, 1e-3)
            for k in ("arm.sample", "arm.torque_measured", "arm.torque_applied", "plant.state", "arm.state_measured",
                      "tactile.s")}
    diagram = builder.Build()
    return station, diagram, tau, logs


def test_ports():
    station, _, _, _ = _station_rig()
    sizes = {"arm.actuation": 3, "object.external_force": 3}
    for name in INPUTS:
        assert station.GetInputPort(name).size() == sizes[name]
    sizes = {"arm.position_measured": 3, "arm.velocity_measured": 3, "arm.state_measured": 6,
             "arm.acceleration_measured": 3, "arm.sample": 9, "arm.torque_measured": 3, "tactile.s": 5,
             "arm.torque_applied": 3, "object.mass": 1, "plant.state": station.plant.num_multibody_states()}
    for name in OUTPUTS:
        port = station.GetOutputPort(name)
        if name in sizes:
            assert port.size() == sizes[name], name


def test_reset_and_ideal_measurement_against_the_plant():
    """Ideal sample at t_{k+1} = [q_k, v_k, (v_{k+1} - v_k)/dt]; torque = the one applied in step k."""
    station, diagram, tau_src, logs = _station_rig()
    sim = Simulator(diagram)
    ctx = sim.get_mutable_context()
    jt = joint_trajectory("ball", 1.0)
    tau_hold = station.reset(ctx, jt.q0(), 0.02, seed=0)
    sctx = station.system.GetMyContextFromRoot(ctx)
    assert station.GetOutputPort("object.mass").Eval(sctx)[0] == pytest.approx(0.02)
    np.testing.assert_allclose(station.GetOutputPort("arm.sample").Eval(sctx), np.r_[jt.q0(), np.zeros(6)])
    np.testing.assert_allclose(station.GetOutputPort("arm.torque_measured").Eval(sctx), tau_hold)
    # apply hold torque + a push on the shoulder so the arm moves
    applied = tau_hold + np.array([0.0, 0.05, -0.02])
    tau_src.get_mutable_source_value(tau_src.GetMyMutableContextFromRoot(ctx)).SetFromVector(applied)
    sim.Initialize()
    run_trial(sim, station, 30)
    X = logs["plant.state"].FindLog(ctx).data().T
    S = logs["arm.sample"].FindLog(ctx).data().T
    T = logs["arm.torque_measured"].FindLog(ctx).data().T
    arm_q = [j.position_start() for j in station.scene.arm_joints]
    nq = station.plant.num_positions()
    arm_v = [nq + j.velocity_start() for j in station.scene.arm_joints]
    for k in range(1, 29):
        q_k, v_k, v_k1 = X[k, arm_q], X[k, arm_v], X[k + 1, arm_v]
        np.testing.assert_allclose(S[k + 1, :3], q_k, atol=1e-15)
        np.testing.assert_allclose(S[k + 1, 3:6], v_k, atol=1e-15)
        np.testing.assert_allclose(S[k + 1, 6:], (v_k1 - v_k) / 1e-3, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(T[k + 1], applied, atol=1e-15)
    assert np.abs(S[5:, 6:]).max() > 0.1  # the arm accelerates


def test_torque_applied_is_the_command_and_measured_adds_the_sensor_noise():
    """``arm.torque_applied`` at t_{k+1} is exactly the torque the plant got in step k (t_0:
    the holding torque of the reset); ``arm.torque_measured`` is it plus white noise of the
    configured standard deviation."""
    sigma = 0.01
    station, diagram, tau_src, logs = _station_rig(sensing=SensingConfig(torque_noise_std=sigma))
    sim = Simulator(diagram)
    ctx = sim.get_mutable_context()
    tau_hold = station.reset(ctx, joint_trajectory("ball", 1.0).q0(), 0.02, seed=3)
    applied = tau_hold + np.array([0.01, -0.02, 0.03])
    tau_src.get_mutable_source_value(tau_src.GetMyMutableContextFromRoot(ctx)).SetFromVector(applied)
    sim.Initialize()
    run_trial(sim, station, 400)
    A = logs["arm.torque_applied"].FindLog(ctx).data().T
    M = logs["arm.torque_measured"].FindLog(ctx).data().T
    np.testing.assert_array_equal(A[0], tau_hold)
    np.testing.assert_array_equal(A[1:], np.tile(applied, (400, 1)))
    noise = M[2:] - A[2:]
    assert abs(noise.mean()) < 4 * sigma / np.sqrt(noise.size)
    assert 0.9 * sigma < noise.std() < 1.1 * sigma


def test_training_and_test_diagrams_measure_alike():
    """The same sensing model and seed give the same sensor errors in the PID collection rig
    and in a test rig: the readings minus their noise-free functions of the true state."""
    cfg = ExperimentConfig(task="ball", strategies=["pid_low_gain"], test_steps=60)
    cfg.sensing = SensingConfig(model="realistic")
    cfg = resolve(cfg)
    jt = joint_trajectory("ball", 1.0)
    seed = 11
    coll = build_collection_rig("ball", jt, CollectionConfigs(sensing=cfg.sensing))
    test = build_rig("pid_low_gain", cfg, jt, Models())
    errors = []
    for rig, start in ((coll, lambda: initialize_trial(coll, 0.03, seed)),
                       (test, lambda: reset_rig(test, cfg, 0.03, seed))):
        start()
        station = rig.station
        ctx = rig.simulator.get_mutable_context()
        sctx = station.system.GetMyContextFromRoot(ctx)
        pads = np.array([j.position_start() for j in station.scene.pad_joints])
        e = []
        for k in range(40):
            x = station.GetOutputPort("plant.state").Eval(sctx)
            s = station.GetOutputPort("tactile.s").Eval(sctx)
            e.append(s - (x[pads] - station.scene.pad_rest))
            rig.simulator.AdvanceTo((k + 1) * 1e-3)
        errors.append(np.array(e))
    assert np.std(errors[0]) > 1e-6  # realistic pads: noise and drift
    np.testing.assert_allclose(errors[0], errors[1], atol=1e-15)


def test_push_on_the_ball_moves_the_pads_as_their_springs_predict():
    """Arm locked, a constant world force F on the ball: the readings shift by
    E (E^T E)^-1 F_G / kappa (the pads' springs balance F as they balance the weight)."""
    cfg = SceneConfig(task="ball")
    q = joint_trajectory("ball", 1.0).q0()
    F = np.array([0.0, 0.2, -0.3])
    res = push_response(cfg, q, F, mass=0.03)
    predicted = predicted_sensor_slope_of_force(cfg, q, F)
    np.testing.assert_allclose(res["ds"], predicted, rtol=0.03, atol=2e-6)
    assert res["max_offset_m"] < 0.005


def predicted_sensor_slope_of_force(cfg, q, F):
    from drake_tactile.scene import build_scene

    scene = build_scene(DiagramBuilder(), cfg)
    ctx = scene.plant.CreateDefaultContext()
    for j, qj in zip(scene.arm_joints, q):
        j.set_angle(ctx, qj)
    # predicted_sensor_slope(gravity_W = F) is ds per unit mass under 'gravity' F, i.e. ds for force F.
    return predicted_sensor_slope(scene, ctx, gravity_W=F)


@pytest.mark.parametrize("task", ["ball", "dumbbell"])
def test_model_based_strategies_build_and_log_their_own_signals(task):
    """The strategies that need no learned maps build on the station and advance a few
    steps; `inertial` logs its 10 parameters, the others nothing beyond the rig's own."""
    cfg = resolve(ExperimentConfig(task=task, strategies=["inertial", "tactile_physics"], test_steps=5))
    jt = joint_trajectory(task, cfg.test_trajectories[0], cfg.trajectory)
    for name, extra in (("inertial", {"pi_hat"}), ("tactile_physics", set())):
        rig = build_rig(name, cfg, jt, Models())
        assert set(rig.parts.logs) == extra
        reset_rig(rig, cfg, 0.02, seed=1)
        run_trial(rig.simulator, rig.station, 5, lambda k, t: 0.02)
        for log_name in extra:
            data = rig.loggers[log_name].FindLog(rig.simulator.get_context()).data()
            assert data.shape == (10, 6) and np.all(np.isfinite(data))


def test_a_hinge_offset_starts_the_bar_off_hanging_at_rest_and_a_moving_weight_where_it_is_set():
    from drake_tactile.scene import settled_state

    builder = DiagramBuilder()
    station = make_station(builder, SceneConfig(task="dumbbell"))
    diagram = builder.Build()
    ctx = diagram.CreateDefaultContext()
    q0 = joint_trajectory("dumbbell", 0.55).q0()
    station.reset(ctx, q0, 0.03, 0, hinge_offset=np.radians(30.0))
    plant_ctx = station.plant_context(ctx)
    settled = settled_state(SceneConfig(task="dumbbell"), q0, 0.03)
    plant = station.plant
    hinge = station.scene.hinge
    assert hinge.get_angle(plant_ctx) == pytest.approx(settled[hinge.position_start()] + np.radians(30.0), abs=1e-12)
    # the rest of the state (rates included) is the settled one
    assert hinge.get_angular_rate(plant_ctx) == settled[plant.num_positions() + hinge.velocity_start()]
    with pytest.raises(ValueError, match="needs an object with a hinge"):
        builder = DiagramBuilder()
        ball = make_station(builder, SceneConfig(task="ball"))
        ball.reset(builder.Build().CreateDefaultContext(), joint_trajectory("ball", 1.0).q0(), 0.03, 0,
                   hinge_offset=0.1)
    # the moving weight's shift is the station's ground truth, and the held body's centre of mass
    builder = DiagramBuilder()
    sw = make_station(builder, SceneConfig(task="sliding_weight"))
    ctx = builder.Build().CreateDefaultContext()
    sw.reset(ctx, joint_trajectory("sliding_weight", 1.0).q0(), 0.06, 0, shift=0.5)
    assert sw.GetOutputPort("object.shift").Eval(sw.system.GetMyContextFromRoot(ctx))[0] == 0.5
    body = sw.scene.object_bodies[0]
    np.testing.assert_allclose(body.CalcCenterOfMassInBodyFrame(sw.plant_context(ctx)), [0.03, 0.0, 0.0], atol=1e-15)
