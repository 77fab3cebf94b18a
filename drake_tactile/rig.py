"""The test rig: one strategy's closed-loop diagram around the station (the skeleton in
drake_tactile/strategies.py's docstring), built by :func:`build_rig` and started for each
trial by :func:`reset_rig`. Data collection uses the same rig (the low-gain PID,
drake_tactile/data.py), so training and test trials see one robot built one way.

A batch (:func:`build_batch_rig`, started by :func:`reset_batch`): K trials of one strategy
in one diagram and one ``Simulator``, around one station whose plant holds K copies of the
robot (drake_tactile/station.py's :func:`~drake_tactile.station.make_stations`). Each trial
is a *lane*: its own trajectory source, controller, strategy systems and loggers (named
``trial<k>/...``) on its copy's ports, so any mix of trajectories, seeds, mass schedules and
pushes runs together, and the per-step costs of the simulator and the plant are paid once
for all K. A batch of one is :func:`build_rig`'s diagram itself."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import Demultiplexer, LogVectorOutput, TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from drake_tactile.config import ExperimentConfig, dump_config
from drake_tactile.pid import set_pid_integral
from drake_tactile.station import Station, lane_names, make_stations
from drake_tactile.strategies import BuildContext, Models, StrategyParts, check_strategy
from drake_tactile.systems.composite import add_composite_controller
from drake_tactile.trajectories import JointTrajectory


@dataclass
class Rig:
    """A built test diagram with the handles a trial needs; one rig serves every trial of
    its (strategy, trajectory): :func:`reset_rig` starts each."""

    strategy: str
    diagram: object
    simulator: Simulator
    """The diagram and simulator (a batch's lanes share them)."""
    station: Station
    jt: JointTrajectory
    loggers: dict
    """VectorLogSinks, each sampled at t_k, k = 0 .. n: ``state`` (plant, ground truth), ``tau``
    (the station's ``arm.torque_applied``: at t_{k+1} the torque applied in step k), ``s`` (pads),
    ``mass_estimate`` (rows m_hat, Q) for the estimating strategies, and the station ports
    asked for by name (:func:`build_rig`'s ``log_ports``)."""
    composite: object
    parts: StrategyParts
    x_desired: np.ndarray = field(repr=False, default=None)

    @property
    def scene(self):
        return self.station.scene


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


def disturbance_trajectory(config: ExperimentConfig) -> PiecewisePolynomial:
    """The external push as a zero-order hold: ``force_N`` on [start, start + duration)."""
    d = config.disturbance
    f = np.asarray(d.force_N, dtype=float).reshape(3, 1)
    t0, t1 = float(d.start_s), float(d.start_s + d.duration_s)
    breaks = [0.0, t0, t1, t1 + 1.0] if t0 > 0 else [0.0, t1, t1 + 1.0]
    values = [np.zeros((3, 1)), f, np.zeros((3, 1)), np.zeros((3, 1))] if t0 > 0 else [f, np.zeros((3, 1)),
                                                                                      np.zeros((3, 1))]
    return PiecewisePolynomial.ZeroOrderHold(breaks, np.hstack(values))


@dataclass
class BatchRig:
    """K lanes (one :class:`Rig` each: its station view, trajectory, loggers, controller and
    strategy parts) sharing one diagram and simulator (module docstring)."""

    strategy: str
    diagram: object
    simulator: Simulator
    lanes: list


def build_rig(strategy_name: str, config: ExperimentConfig, jt: JointTrajectory, models: Models,
              log_ports=()) -> Rig:
    """The closed-loop test diagram of ``strategy_name`` on trajectory ``jt`` (module
    docstring); ``config`` is the resolved experiment config. ``log_ports``: further station
    output ports to log every step, each under its port name in ``loggers``."""
    return build_batch_rig(strategy_name, [config], [jt], models, log_ports).lanes[0]


def build_batch_rig(strategy_name: str, configs: list, jts: list, models: Models, log_ports=()) -> BatchRig:
    """K = len(jts) lanes of ``strategy_name`` in one diagram (module docstring): lane k
    runs trajectory ``jts[k]`` under ``configs[k]`` (resolved configs that may differ in what
    a trial is, e.g. the mass schedule or a push, but not in the robot: their ``scene`` and
    ``sensing`` must be equal, as must their control settings, one strategy's systems)."""
    configs, jts = list(configs), list(jts)
    if not jts or len(configs) != len(jts):
        raise ValueError(f"a batch needs one config per trajectory and at least one lane "
                         f"({len(configs)} configs, {len(jts)} trajectories)")
    shared = [(dump_config(c.scene), dump_config(c.sensing), dump_config(c.control), dump_config(c.pid), c.task)
              for c in configs]
    if any(k != shared[0] for k in shared[1:]):
        raise ValueError("the lanes of a batch must share the task, scene, sensing, control and PID settings")
    config = configs[0]
    spec = check_strategy(strategy_name, config.task)
    missing = [m for m in spec.needs if getattr(models, m) is None]
    if missing:
        raise ValueError(f"strategy {strategy_name!r} needs trained models: {', '.join(missing)}")
    builder = DiagramBuilder()
    stations = make_stations(builder, config.scene, config.sensing, len(jts))
    batched = len(jts) > 1
    lanes = []
    for station, cfg, jt in zip(stations, configs, jts):
        with lane_names(builder, station.prefix if batched else ""):
            lanes.append(_add_plan_and_feedback(builder, station, spec, cfg, jt, models))
    ctxs = [lane.ctx for lane in lanes]
    parts = spec.add_batch(builder, stations, ctxs) if batched and spec.add_batch is not None else None
    if parts is None:  # the strategy's systems lane by lane
        parts = []
        for station, ctx in zip(stations, ctxs):
            with lane_names(builder, station.prefix if batched else ""):
                parts.append(spec.add(builder, station, ctx))
    rigs = []
    for lane, part in zip(lanes, parts):
        with lane_names(builder, lane.station.prefix if batched else ""):
            rigs.append(_finish_lane(builder, lane, part, strategy_name, log_ports))
    diagram = builder.Build()
    diagram.set_name(f"{config.task}_{strategy_name}" + ("" if len(jts) == 1 else f"_x{len(jts)}"))
    simulator = Simulator(diagram)
    for rig in rigs:
        rig.diagram, rig.simulator = diagram, simulator
    return BatchRig(strategy_name, diagram, simulator, rigs)


@dataclass
class _Lane:
    station: Station
    jt: JointTrajectory
    composite: object
    ctx: BuildContext


def _add_plan_and_feedback(builder, station, spec, config, jt, models) -> _Lane:
    """One trial's plan and feedback controller around ``station`` (a station view)."""
    dt = config.scene.time_step
    n = station.n_joints
    desired = builder.AddNamedSystem("desired", TrajectorySource(jt.traj, output_derivative_order=2))
    desired_qv = builder.AddNamedSystem("desired_state", Demultiplexer([2 * n, n]))
    builder.Connect(desired.get_output_port(), desired_qv.get_input_port())
    fraction = config.control.feedback_fraction
    kp, kd = fraction * np.asarray(config.pid.kp), fraction * np.asarray(config.pid.kd)
    ki = fraction * np.asarray(config.pid.ki) if spec.integral else None
    composite = add_composite_controller(builder, kp=kp, kd=kd, ki=ki, name="feedback", n=n)
    builder.Connect(station.GetOutputPort("arm.state_measured"), composite.estimated_state)
    builder.Connect(desired_qv.get_output_port(0), composite.desired_state)
    builder.Connect(composite.output, station.GetInputPort("arm.actuation"))
    if config.disturbance.active():
        push = builder.AddNamedSystem("push", TrajectorySource(disturbance_trajectory(config)))
        builder.Connect(push.get_output_port(), station.GetInputPort("object.external_force"))
    x_desired = desired_samples(desired, dt, jt.n_steps + 10)
    return _Lane(station, jt, composite, BuildContext(config, models, jt, desired.get_output_port(), x_desired))


def _finish_lane(builder, lane: _Lane, parts: StrategyParts, strategy_name, log_ports) -> Rig:
    """The strategy's feed-forward into the lane's controller, and the lane's loggers."""
    station, dt = lane.station, lane.ctx.config.scene.time_step
    builder.Connect(parts.feedforward, lane.composite.feedforward)
    # Every logged signal is a state or a ground-truth latch: the loggers' publish at t_{k+1}
    # evaluates no controller output (the torque of step k+1 is computed once, at its update).
    loggers = {
        "state": LogVectorOutput(station.GetOutputPort("plant.state"), builder, dt),
        "tau": LogVectorOutput(station.GetOutputPort("arm.torque_applied"), builder, dt),
        "s": LogVectorOutput(station.GetOutputPort("tactile.s"), builder, dt),
    }
    if parts.mass_estimate is not None:
        loggers["mass_estimate"] = LogVectorOutput(parts.mass_estimate, builder, dt)
    for name in log_ports:
        loggers[name] = LogVectorOutput(station.GetOutputPort(name), builder, dt)
    for name, port in parts.logs.items():
        if name in loggers:
            raise ValueError(f"strategy {strategy_name!r} logs {name!r}, a name the rig uses itself")
        loggers[name] = LogVectorOutput(port, builder, dt)
    for name, logger in loggers.items():
        logger.set_name("log_" + name.replace(".", "_"))
    return Rig(strategy_name, None, None, station, lane.jt, loggers, lane.composite, parts, lane.ctx.x_desired)


def reset_rig(rig: Rig, config: ExperimentConfig, mass: float, seed: int, shift: float = 0.0,
              hinge_offset: float = 0.0) -> np.ndarray:
    """Starts a trial on ``rig``: everything to its defaults at t = 0, the station reset
    (object at ``mass``, a moving weight at ``shift``, settled in the hand of the still arm at the trajectory's start,
    sensors latched and seeded from ``seed``), a low-gain PID's integral holding the arm,
    the strategy's own reset (e.g. the Kalman prior), the logs cleared. Returns the
    holding torque."""
    if rig.station.copies != 1:
        raise ValueError("reset_rig starts a single rig; a batch's lanes start together (reset_batch)")
    return reset_batch(BatchRig(rig.strategy, rig.diagram, rig.simulator, [rig]), [config], [mass], [seed],
                       [shift], [hinge_offset])[0]


def reset_batch(batch: BatchRig, configs: list, masses, seeds, shifts=None, hinge_offsets=None) -> list:
    """:func:`reset_rig` for every lane of ``batch`` (lane k at ``masses[k]``, seeded
    ``seeds[k]``, its weight at ``shifts[k]``, its hinge ``hinge_offsets[k]`` off): the
    shared context to its defaults once, then each lane's station copy, controller, strategy
    and logs, and one ``Simulator.Initialize``. Returns each lane's holding torque."""
    k = len(batch.lanes)
    shifts = [0.0] * k if shifts is None else list(shifts)
    hinge_offsets = [0.0] * k if hinge_offsets is None else list(hinge_offsets)
    if not (len(configs) == len(masses) == len(seeds) == len(shifts) == len(hinge_offsets) == k):
        raise ValueError(f"reset_batch needs one config, mass, seed, shift and hinge offset per lane ({k})")
    context = batch.simulator.get_mutable_context()
    context.SetTime(0.0)
    batch.diagram.SetDefaultContext(context)
    holds = []
    for rig, config, mass, seed, shift, offset in zip(batch.lanes, configs, masses, seeds, shifts, hinge_offsets):
        tau_hold = rig.station.reset(context, rig.jt.q0(), mass, seed, shift, offset, defaults=False)
        if rig.composite.pid is not None:
            set_pid_integral(rig.composite.pid, rig.composite.pid.GetMyMutableContextFromRoot(context), tau_hold)
        if rig.parts.reset is not None:
            rig.parts.reset(context, config)
        for logger in rig.loggers.values():
            logger.FindMutableLog(context).Clear()
        holds.append(tau_hold)
    batch.simulator.Initialize()
    return holds
