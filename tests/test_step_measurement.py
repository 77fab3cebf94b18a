"""StepMeasurement alone: the sample of step k is (q_k, v_k, a_k, tau_k)."""

import numpy as np
import pytest

from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LinearSystem, MatrixGain

from drake_tactile.systems.step_measurement import StepMeasurement

DT = 1e-3


def latch(system, context):
    update = system.EvalUniquePeriodicDiscreteUpdate(context)
    context.SetDiscreteState(update.value())


def test_ports_and_feedthrough():
    system = StepMeasurement(n_joints=3)
    assert [system.get_input_port(i).get_name() for i in range(2)] == [
        "state", "tau"]
    assert [system.get_output_port(i).get_name() for i in range(3)] == [
        "x", "tau", "valid"]
    assert (system.state_port.size(), system.tau_in_port.size()) == (6, 3)
    assert (system.x_port.size(), system.tau_port.size()) == (9, 3)
    assert system.HasDirectFeedthrough(0, 0)        # state -> x
    assert not system.HasDirectFeedthrough(1, 1)    # tau in -/-> tau out
    assert not system.HasDirectFeedthrough(1, 0)
    attr = system.GetUniquePeriodicDiscreteUpdateAttribute()
    assert (attr.period_sec(), attr.offset_sec()) == (DT, 0.0)


def test_hand_sequence():
    # n = 2. Known states at t_0, t_1, t_2 and torques applied in steps 0, 1.
    system = StepMeasurement(n_joints=2, time_step=DT)
    context = system.CreateDefaultContext()
    q = [np.array([0.1, 0.2]), np.array([0.1001, 0.1998]),
         np.array([0.1003, 0.1995])]
    v = [np.array([0.1, -0.2]), np.array([0.2, -0.3]),
         np.array([0.25, -0.25])]
    tau = [np.array([1.0, 2.0]), np.array([3.0, -4.0])]
    system.initialize(context, q[0], v[0], [0.0, 0.0])
    system.state_port.FixValue(context, np.concatenate([q[0], v[0]]))
    system.tau_in_port.FixValue(context, tau[0])
    # t = 0: nothing completed; initialized -> zero acceleration.
    np.testing.assert_array_equal(system.x_port.Eval(context),
                                  [0.1, 0.2, 0.1, -0.2, 0.0, 0.0])
    assert system.valid_port.Eval(context)[0] == 0.0
    for k in (0, 1):
        latch(system, context)                  # at t_k
        context.SetTime((k + 1) * DT)           # now at t_{k+1}
        system.state_port.FixValue(context, np.concatenate([q[k + 1],
                                                            v[k + 1]]))
        if k + 1 < len(tau):
            system.tau_in_port.FixValue(context, tau[k + 1])
        x = system.x_port.Eval(context)
        np.testing.assert_array_equal(x[:4], np.concatenate([q[k], v[k]]))
        np.testing.assert_allclose(x[4:], (v[k + 1] - v[k]) / DT, rtol=1e-12)
        np.testing.assert_array_equal(system.tau_port.Eval(context), tau[k])
        assert system.valid_port.Eval(context)[0] == 1.0
    # by hand: a_0 = (0.1, -0.1)/1e-3 = (100, -100); a_1 = (50, 50)
    np.testing.assert_allclose(x[4:], [50.0, 50.0], rtol=1e-10)


def test_in_diagram_acceleration_equals_applied_torque():
    # A discrete unit-mass double integrator (semi-implicit like SAP):
    # v+ = v + dt u, q+ = q + dt v+ = q + dt v + dt^2 u; u = -K q - D v.
    # The sample of step k must then satisfy a_k = tau_k exactly, and match
    # the same recursion computed in numpy.
    n = 2
    I, Z = np.eye(n), np.zeros((n, n))
    A = np.block([[I, DT * I], [Z, I]])
    B = np.vstack([DT ** 2 * I, DT * I])
    K = np.diag([40.0, 90.0])
    D = np.diag([3.0, 5.0])
    builder = DiagramBuilder()
    plant = builder.AddSystem(LinearSystem(A, B, np.eye(2 * n),
                                           np.zeros((2 * n, n)), DT))
    control = builder.AddSystem(MatrixGain(-np.hstack([K, D])))
    meas = builder.AddSystem(StepMeasurement(n_joints=n, time_step=DT))
    builder.Connect(plant.get_output_port(), control.get_input_port())
    builder.Connect(control.get_output_port(), plant.get_input_port())
    builder.Connect(plant.get_output_port(), meas.state_port)
    builder.Connect(control.get_output_port(), meas.tau_in_port)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    x0 = np.array([0.5, -0.3, 0.2, 0.1])
    plant.GetMyMutableContextFromRoot(context).SetDiscreteState(x0)
    meas_context = meas.GetMyMutableContextFromRoot(context)
    meas.initialize(meas_context, x0[:n], x0[n:], -np.hstack([K, D]) @ x0)
    # numpy reference
    xs, taus = [x0], []
    for _ in range(6):
        u = -np.hstack([K, D]) @ xs[-1]
        taus.append(u)
        xs.append(A @ xs[-1] + B @ u)
    simulator.Initialize()
    for k in range(5):
        simulator.AdvanceTo((k + 1) * DT)
        x = meas.x_port.Eval(meas_context)
        np.testing.assert_allclose(x[:2 * n], xs[k], rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(x[2 * n:], (xs[k + 1][n:] - xs[k][n:]) / DT,
                                   rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(x[2 * n:], taus[k], rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(meas.tau_port.Eval(meas_context), taus[k],
                                   rtol=1e-12, atol=1e-15)
        assert meas.valid_port.Eval(meas_context)[0] == 1.0


def test_tau_noise_reproducible():
    std = np.array([0.1, 0.2, 0.3])
    system = StepMeasurement(n_joints=3, tau_noise_std=std, seed=7,
                             n_steps_max=4000)
    context = system.CreateDefaultContext()
    tau0 = np.array([1.0, -2.0, 3.0])
    system.initialize(context, np.zeros(3), np.zeros(3), tau0)
    samples = []
    for i in range(4001):
        context.SetTime(i * DT)
        a = system.tau_port.Eval(context).copy()
        context.SetTime(i * DT * (1 + 1e-12))   # same step index
        np.testing.assert_array_equal(system.tau_port.Eval(context), a)
        samples.append(a - tau0)
    samples = np.array(samples)
    # Statistics of N = 4001 draws: std within ~4 standard errors (2.2 %).
    np.testing.assert_allclose(samples.std(axis=0), std, rtol=0.05)
    assert np.all(np.abs(samples.mean(axis=0)) < 4 * std / np.sqrt(4001))
    # Same seed -> same sequence; other seed -> different one.
    other = StepMeasurement(3, tau_noise_std=std, seed=7, n_steps_max=4000)
    c2 = other.CreateDefaultContext()
    other.initialize(c2, np.zeros(3), np.zeros(3), tau0)
    c2.SetTime(123 * DT)
    np.testing.assert_array_equal(other.tau_port.Eval(c2) - tau0,
                                  samples[123])
    third = StepMeasurement(3, tau_noise_std=std, seed=8, n_steps_max=4000)
    c3 = third.CreateDefaultContext()
    c3.SetTime(123 * DT)
    assert not np.allclose(third.tau_port.Eval(c3), samples[123])
    context.SetTime(4001 * DT)
    with pytest.raises(RuntimeError, match="n_steps_max"):
        system.tau_port.Eval(context)


def test_zero_noise_exact_and_validation():
    system = StepMeasurement(n_joints=1, tau_noise_std=0.0)
    context = system.CreateDefaultContext()
    system.initialize(context, [0.0], [0.0], [0.25])
    context.SetTime(10.0)   # far beyond any noise table: exact, no error
    assert system.tau_port.Eval(context)[0] == 0.25
    with pytest.raises(ValueError):
        StepMeasurement(n_joints=1, tau_noise_std=-1.0)
    with pytest.raises(ValueError):
        system.initialize(context, [0.0, 1.0], [0.0], [0.0])


def test_primitives_version_hand_values():
    from drake_tactile.systems.step_measurement import initialize_step_measurement, make_step_measurement
    system = make_step_measurement(n_joints=2, time_step=DT)
    assert [system.get_input_port(i).get_name() for i in range(3)] == ["state", "acceleration", "tau"]
    assert [system.get_output_port(i).get_name() for i in range(3)] == ["x", "tau", "valid"]
    assert system.num_continuous_states() == 0
    context = system.CreateDefaultContext()
    q0, v0, tau0 = np.array([0.1, 0.2]), np.array([0.0, 0.5]), np.array([1.0, -1.0])
    initialize_step_measurement(system, context, q0, v0, tau0)
    q1, v1, a0, tau1 = np.array([0.11, 0.19]), np.array([0.3, 0.4]), np.array([300.0, -100.0]), np.array([2.0, 3.0])
    system.GetInputPort("state").FixValue(context, np.concatenate([q1, v1]))
    system.GetInputPort("acceleration").FixValue(context, a0)
    system.GetInputPort("tau").FixValue(context, tau1)
    # t = 0: the initial latch (zero acceleration), no completed step yet.
    np.testing.assert_array_equal(system.GetOutputPort("x").Eval(context), np.concatenate([q0, v0, [0.0, 0.0]]))
    np.testing.assert_array_equal(system.GetOutputPort("tau").Eval(context), tau0)
    assert system.GetOutputPort("valid").Eval(context)[0] == 0.0
    # The latch at t = 0 takes the inputs; at t = dt they are the sample.
    simulator = Simulator(system, context)
    simulator.AdvanceTo(DT)
    np.testing.assert_array_equal(system.GetOutputPort("x").Eval(context), np.concatenate([q1, v1, a0]))
    np.testing.assert_array_equal(system.GetOutputPort("tau").Eval(context), tau1)
    assert system.GetOutputPort("valid").Eval(context)[0] == 1.0


def test_primitives_version_is_bit_for_bit_the_leaf_system_on_a_plant():
    # In a discrete plant's loop (random torques, noisy tau): x and tau of both versions,
    # logged every step, must be identical (the plant's acceleration port is its
    # (v_{k+1} - v_k)/dt exactly).
    from pydrake.systems.primitives import LogVectorOutput
    from drake_tactile.config import SceneConfig
    from drake_tactile.scene import build_scene, set_object_mass
    from drake_tactile.systems.step_measurement import initialize_step_measurement, make_step_measurement
    builder = DiagramBuilder()
    scene = build_scene(builder, SceneConfig(task="ball"))
    plant = scene.plant
    kw = dict(n_joints=3, time_step=DT, tau_noise_std=1e-3, seed=4, n_steps_max=400)
    leaf = builder.AddSystem(StepMeasurement(**kw))
    prim = builder.AddSystem(make_step_measurement(**kw))
    for m in (leaf, prim):
        builder.Connect(plant.get_state_output_port(scene.arm), m.GetInputPort("state"))
    builder.Connect(plant.get_generalized_acceleration_output_port(scene.arm), prim.GetInputPort("acceleration"))
    tau_src = builder.AddSystem(_PiecewiseTorque(np.random.default_rng(1).normal(size=(301, 3)), DT))
    for m in (leaf, prim):
        builder.Connect(tau_src.get_output_port(), m.GetInputPort("tau"))
    builder.Connect(tau_src.get_output_port(), plant.get_actuation_input_port(scene.arm))
    logs = {(name, port): LogVectorOutput(m.GetOutputPort(port), builder, DT)
            for name, m in (("leaf", leaf), ("prim", prim)) for port in ("x", "tau", "valid")}
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    plant_context = plant.GetMyMutableContextFromRoot(context)
    set_object_mass(scene, plant_context, 0.02)
    q0 = np.array([0.1, -0.4, 0.8])
    plant.SetPositions(plant_context, scene.arm, q0)
    for m in (leaf, prim):
        initialize_step_measurement(m, m.GetMyMutableContextFromRoot(context), q0, np.zeros(3), np.ones(3))
    simulator.AdvanceTo(300 * DT)
    for port in ("x", "tau", "valid"):
        a = logs[("leaf", port)].FindLog(context).data()
        b = logs[("prim", port)].FindLog(context).data()
        assert a.shape == b.shape == (a.shape[0], 301)
        np.testing.assert_array_equal(a, b)
    assert np.abs(logs[("leaf", "x")].FindLog(context).data()[6:]).max() > 1.0   # it did accelerate


def _PiecewiseTorque(values, dt):
    from pydrake.systems.primitives import TrajectorySource
    from pydrake.trajectories import PiecewisePolynomial
    breaks = (np.arange(values.shape[0] + 1) - 0.5) * dt
    return TrajectorySource(PiecewisePolynomial.ZeroOrderHold(breaks, np.vstack([values, values[-1:]]).T))
