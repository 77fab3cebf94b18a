"""Builds the test diagram of each named control strategy (paper secs. 3-5, 6.4).

Every diagram has the same skeleton::

    desired (TrajectorySource: q_d, v_d, a_d) --+--> feed-forward --> composite (ff + low-gain PD) --> plant
    plant --> tactile readout (s)
    plant --> step measurement (sample of the last step: x_meas, tau_meas; estimating strategies)

and the strategy decides the feed-forward:

=============  ==================================================================
pid_low_gain   none: the low-gain PD plus the training integral term (a "low-gain PID")
fixed_mass     TorqueMap at x_d with the wrong, fixed mass (ControlConfig.fixed_mass)
dynamics       TorqueMap at x_d with m_hat; m_hat from a KalmanMassEstimator fed the
               applied torque and the torque model at the measured x (eqs. 9-11)
tactile        TorqueMap at x_d with m_hat; m_hat from a KalmanMassEstimator fed the
               sensor values and the sensor model at the measured x (eqs. 14, 10-11)
direct         DirectMap (x_d, s) -> tau, no inference (sec. 5)
oracle         OracleFeedforward: Drake's inverse dynamics with the true object
=============  ==================================================================

The Kalman filter's observation of step k (applied torque tau_k, or the sensor reading
at its end) is paired with the measured sample x_k of that step (the step measurement);
its estimate feeds the feed-forward from the next step on.

Speed (benchmarks/step_cost.py; each Python callback in the 1 ms loop costs ~10 us plus
several times its own memory traffic, benchmarks/python_floor.py): everything that needs
no Python per step is built from Drake primitives, with the same arithmetic as the
LeafSystems (bit for bit; tests/ compare them):

* the PD without integral term (``add_composite_controller(ki=None)``): stateless, so
  the simulator does no continuous integration;
* the tactile readout (``make_tactile_readout``) and the step measurement
  (``make_step_measurement``) instead of the TactileSensor / StepMeasurement LeafSystems
  (which data collection uses);
* the TorqueMap at x_d: x_d is known in advance, so g(x_d), h(x_d) are computed per step
  before the run and g + m h played back (``make_planned_torque_map``);
* the measured-x map of the estimating strategies is evaluated inside the Kalman update
  (``KalmanMassEstimator(observation_model=...)``): one callback a step for the filter.

Python left in the loop: the Kalman update (dynamics, tactile), the DirectMap (direct),
the OracleFeedforward (oracle).
"""

from dataclasses import dataclass

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, Demultiplexer, LogVectorOutput, Multiplexer, TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from drake_tactile.config import ControlConfig, PidConfig, SceneConfig
from drake_tactile.linear_in_mass import LinearInMassModel
from drake_tactile.scene import Scene, build_scene
from drake_tactile.simulation import reset_to_rest
from drake_tactile.systems.composite import add_composite_controller
from drake_tactile.systems.direct_map import DirectMap
from drake_tactile.systems.kalman import KalmanMassEstimator
from drake_tactile.systems.linearized_kalman import make_linearized_kalman, set_initial_linearized
from drake_tactile.systems.oracle import OracleFeedforward
from drake_tactile.systems.step_measurement import initialize_step_measurement, make_step_measurement
from drake_tactile.systems.tactile import make_tactile_readout
from drake_tactile.systems.torque_map import make_planned_torque_map
from drake_tactile.trajectories import JointTrajectory

STRATEGIES = ("pid_low_gain", "fixed_mass", "dynamics", "tactile", "direct", "oracle")
ESTIMATING = ("dynamics", "tactile")


def check_strategy(name: str) -> str:
    if name not in STRATEGIES:
        raise ValueError(f"unknown strategy {name!r}; valid strategies: {', '.join(STRATEGIES)}")
    return name


@dataclass
class Models:
    """The learned maps a strategy may need (None where not trained)."""

    torque: LinearInMassModel | None = None
    """tau(x) at m1, m2 -> g, h (dynamics, tactile, fixed_mass)."""
    sensor: LinearInMassModel | None = None
    """s(x) at m1, m2 -> s0, phi (tactile)."""
    direct: object | None = None
    """LWPR (x, s) -> tau (direct)."""


def needs(strategy: str) -> tuple[str, ...]:
    """Which of :class:`Models`' fields ``strategy`` needs."""
    return {
        "pid_low_gain": (),
        "fixed_mass": ("torque",),
        "dynamics": ("torque",),
        "tactile": ("torque", "sensor"),
        "direct": ("direct",),
        "oracle": (),
    }[check_strategy(strategy)]


@dataclass
class TestRig:
    """A built test diagram with the handles a trial needs."""

    strategy: str
    diagram: object
    simulator: Simulator
    scene: Scene
    jt: JointTrajectory
    loggers: dict
    """VectorLogSinks: ``state`` (plant), ``tau`` (applied), ``s``, and
    ``mass_estimate`` (rows m_hat, Q) for the estimating strategies."""
    composite: object
    measurement: object | None
    """The step measurement (a ``make_step_measurement`` diagram; estimating strategies
    only: nothing else reads it)."""
    kalman: object | None = None
    """The mass estimator: a KalmanMassEstimator, or the linearised filter's Diagram."""
    x_desired: np.ndarray | None = None
    """The desired (q, v, a) the loop reads at t_k = k dt, rows k = 0 .. n_steps + 9."""


def desired_samples(desired: TrajectorySource, time_step: float, n: int) -> np.ndarray:
    """The ``desired`` source's output at t_k = k time_step, k = 0 .. n-1, shape (n, size):
    evaluated through the system itself, so these are the very values it feeds the loop."""
    ctx = desired.CreateDefaultContext()
    port = desired.get_output_port()
    out = np.empty((n, port.size()))
    for k in range(n):
        ctx.SetTime(k * time_step)
        out[k] = port.Eval(ctx)
    return out


def mass_trajectory(masses: np.ndarray, time_step: float) -> PiecewisePolynomial:
    """The per-step true masses as a zero-order-hold trajectory (for the oracle)."""
    masses = np.asarray(masses, dtype=float)
    t = np.arange(masses.size + 1) * time_step
    return PiecewisePolynomial.ZeroOrderHold(t, np.append(masses, masses[-1])[None, :])


def build_test_rig(
    strategy: str,
    scene_config: SceneConfig,
    jt: JointTrajectory,
    models: Models,
    control: ControlConfig,
    pid: PidConfig,
    *,
    true_masses: np.ndarray | None = None,
    seed: int = 0,
) -> TestRig:
    """The closed-loop test diagram of ``strategy`` on trajectory ``jt`` (module docstring).

    ``true_masses`` (per step) drives the oracle's knowledge of the object; the plant's own
    mass is set between steps by :func:`drake_tactile.simulation.run_trial`.
    ``seed`` seeds the torque and sensor measurement noise (``control`` gives their std).
    """
    check_strategy(strategy)
    missing = [m for m in needs(strategy) if getattr(models, m) is None]
    if missing:
        raise ValueError(f"strategy {strategy!r} needs trained models: {', '.join(missing)}")
    dt = scene_config.time_step
    n_steps = jt.n_steps
    builder = DiagramBuilder()
    scene = build_scene(builder, scene_config)
    plant = scene.plant
    n = len(scene.arm_joints)

    desired = builder.AddNamedSystem("desired", TrajectorySource(jt.traj, output_derivative_order=2))
    # [q_d, v_d] for the PD: the first 2n entries of the same source (one spline evaluation
    # a step instead of two; the same numbers as a second, first-order TrajectorySource).
    desired_qv = builder.AddNamedSystem("desired_state", Demultiplexer([2 * n, n]))
    builder.Connect(desired.get_output_port(), desired_qv.get_input_port())
    fraction = control.feedback_fraction_for(scene_config.task)
    kp, kd = fraction * np.asarray(pid.kp), fraction * np.asarray(pid.kd)
    ki = fraction * np.asarray(pid.ki) if strategy == "pid_low_gain" else None
    composite = add_composite_controller(builder, kp=kp, kd=kd, ki=ki, name="feedback", n=n)
    builder.Connect(plant.get_state_output_port(scene.arm), composite.estimated_state)
    builder.Connect(desired_qv.get_output_port(0), composite.desired_state)
    builder.Connect(composite.output, plant.get_actuation_input_port(scene.arm))

    meas = None
    if strategy in ESTIMATING:
        meas = builder.AddSystem(
            make_step_measurement(n_joints=n, time_step=dt, tau_noise_std=control.tau_noise_std, seed=seed,
                                  n_steps_max=n_steps + 10))
        builder.Connect(plant.get_state_output_port(scene.arm), meas.GetInputPort("state"))
        builder.Connect(plant.get_generalized_acceleration_output_port(scene.arm), meas.GetInputPort("acceleration"))
        builder.Connect(composite.output, meas.GetInputPort("tau"))
    tactile = builder.AddNamedSystem(
        "tactile",
        make_tactile_readout(scene.pad_rest, scene.pad_state_indices(), noise_std=control.sensor_noise_std,
                             seed=seed + 7919, time_step=dt, noise_steps=n_steps + 10),
    )
    builder.Connect(plant.get_state_output_port(scene.gripper), tactile.get_input_port())

    kalman = None
    loggers = {}
    # The desired (q, v, a) at every step: for the planned torque map and, instead of a
    # logger, for the metrics (the very values the source gives at t_k).
    x_desired = desired_samples(desired, dt, n_steps + 10)
    if strategy == "pid_low_gain":
        ff = builder.AddNamedSystem("no_feedforward", ConstantVectorSource(np.zeros(n)))
        builder.Connect(ff.get_output_port(), composite.feedforward)
    elif strategy in ("fixed_mass",) + ESTIMATING:
        # The TorqueMap at the desired x: x_d is a known function of time, so g(x_d), h(x_d)
        # are computed per step before the run and tau = g + m h formed in Drake primitives.
        tmap = builder.AddSystem(make_planned_torque_map(models.torque, x_desired, dt))
        tmap.set_name("torque_map")
        builder.Connect(tmap.GetOutputPort("tau"), composite.feedforward)
        tmap_mass = tmap.GetInputPort("mass")
        if strategy == "fixed_mass":
            m_fixed = builder.AddNamedSystem("fixed_mass", ConstantVectorSource([control.fixed_mass]))
            builder.Connect(m_fixed.get_output_port(), tmap_mass)
        else:
            # The observation map at the measured x (a second TorqueMap, or a SensorMap) is
            # evaluated inside the filter's update (KalmanMassEstimator observation_model):
            # the same numbers as wiring the map's g, h, variance ports, one callback a step.
            if strategy == "dynamics":
                obs_model, observation = models.torque, meas.GetOutputPort("tau")
            else:
                obs_model, observation = models.sensor, tactile.get_output_port()
            k = control.kalman
            if control.estimator == "exact":
                kalman = KalmanMassEstimator(obs_model.n_out, time_step=dt, m0=k.m0, Q0=k.Q0, Omega=k.Omega,
                                             observation_model=obs_model)
            elif control.estimator == "linearized":
                kalman = make_linearized_kalman(obs_model, x_desired, dt, k.Omega)
            else:
                raise ValueError(f"unknown control.estimator {control.estimator!r}; valid: exact, linearized")
            kalman = builder.AddNamedSystem("kalman", kalman)
            builder.Connect(observation, kalman.GetInputPort("observation"))
            builder.Connect(meas.GetOutputPort("x"), kalman.GetInputPort("x"))
            builder.Connect(kalman.GetOutputPort("mass"), tmap_mass)
            # One logger for [m_hat, Q] (rows 0, 1).
            estimate = builder.AddNamedSystem("mass_estimate", Multiplexer([1, 1]))
            builder.Connect(kalman.GetOutputPort("mass"), estimate.get_input_port(0))
            builder.Connect(kalman.GetOutputPort("mass_variance"), estimate.get_input_port(1))
            loggers["mass_estimate"] = LogVectorOutput(estimate.get_output_port(0), builder, dt)
    elif strategy == "direct":
        dmap = builder.AddNamedSystem("direct_map", DirectMap(models.direct, n_x=3 * n, n_s=len(scene.pad_joints)))
        builder.Connect(desired.get_output_port(), dmap.x_port)
        builder.Connect(tactile.get_output_port(), dmap.s_port)
        builder.Connect(dmap.tau_port, composite.feedforward)
    elif strategy == "oracle":
        oracle = builder.AddNamedSystem("oracle", OracleFeedforward(scene_config))
        masses = np.full(n_steps, scene_config.initial_mass) if true_masses is None else true_masses
        mass_src = builder.AddNamedSystem("true_mass", TrajectorySource(mass_trajectory(masses, dt)))
        builder.Connect(desired.get_output_port(), oracle.GetInputPort("x_desired"))
        builder.Connect(plant.get_state_output_port(), oracle.GetInputPort("plant_state"))
        builder.Connect(mass_src.get_output_port(), oracle.GetInputPort("mass"))
        builder.Connect(oracle.GetOutputPort("tau"), composite.feedforward)

    loggers["state"] = LogVectorOutput(plant.get_state_output_port(), builder, dt)
    loggers["tau"] = LogVectorOutput(composite.output, builder, dt)
    loggers["s"] = LogVectorOutput(tactile.get_output_port(), builder, dt)
    for name, logger in loggers.items():
        logger.set_name(f"log_{name}")
    diagram = builder.Build()
    diagram.set_name(f"{scene_config.task}_{strategy}")
    return TestRig(strategy, diagram, Simulator(diagram), scene, jt, loggers, composite, meas, kalman, x_desired)


def initialize_rig(rig: TestRig, mass: float, control: ControlConfig) -> None:
    """Resets ``rig`` to the start of a trial: the object at ``mass`` settled in the hand,
    the arm at rest at the trajectory's start pose, the step measurement latched there,
    the Kalman prior from ``control.kalman``, a low-gain PID's integral holding the arm."""
    q0 = rig.jt.q0()
    context, _, tau_hold = reset_to_rest(rig.simulator, rig.scene, q0, mass, rig.loggers.values())
    if rig.strategy == "pid_low_gain":
        ki = rig.composite.pid.get_Ki_vector()
        rig.composite.set_integral(context, tau_hold / ki)
    if rig.measurement is not None:
        initialize_step_measurement(rig.measurement, rig.measurement.GetMyMutableContextFromRoot(context), q0,
                                    np.zeros(len(q0)), tau_hold)
    if rig.kalman is not None:
        kalman_context = rig.kalman.GetMyMutableContextFromRoot(context)
        if isinstance(rig.kalman, KalmanMassEstimator):
            rig.kalman.set_initial(kalman_context, control.kalman.m0, control.kalman.Q0)
        else:
            set_initial_linearized(rig.kalman, kalman_context, control.kalman.m0, control.kalman.Q0)
    rig.simulator.Initialize()
