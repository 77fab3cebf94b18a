"""The test diagram of each control strategy (paper secs. 3-5, 6.4), as a registry.

Every test diagram has the same skeleton around the station (drake_tactile/station.py)::

    desired (TrajectorySource: q_d, v_d, a_d) --+--> [strategy] --> feed-forward --+
                                                 +--> composite (ff + low-gain PD) -+--> station arm.actuation
    station arm.state_measured -------------------> composite
    station (arm.sample, arm.torque_measured, tactile.s, ground truth) --> [strategy], loggers

and each strategy is one registered function ``add_<name>(builder, station, ctx) ->
StrategyParts`` that adds its own systems and returns the feed-forward port (and, for the
estimating ones, the [m_hat, Q] port to log). :data:`REGISTRY` is the one table of which
strategy applies to which task, what it needs trained, and how figures draw it.

=============  ==================================================================
pid_low_gain   none: the low-gain PD plus the training integral term (a "low-gain PID")
fixed_mass     the torque map at x_d with the wrong, fixed mass (ControlConfig.fixed_mass)
dynamics       the torque map at x_d with m_hat; m_hat from a KalmanMassEstimator fed the
               measured torque and the torque model at the measured sample (eqs. 9-11)
tactile        the torque map at x_d with m_hat; m_hat from a KalmanMassEstimator fed the
               pad readings and the sensor model at the measured sample (eqs. 14, 10-11)
fused          the torque map at x_d with m_hat; m_hat from one KalmanMassEstimator fed the
               measured torque and the pad readings stacked, the two maps' models stacked
               (StackedInMassModel; beyond the paper)
direct         DirectMap (x_d, s) -> tau, no inference (sec. 5)
direct_struc.  mu_0(x_d) + T(q_d) s: a learned arm part and the pads' spring forces through
               the hand's Jacobian (beyond the paper; structured_direct.py), no inference
oracle         OracleFeedforward: Drake's inverse dynamics with the true object
inertial       Drake's inverse dynamics of the arm with a payload pi_hat at x_d; pi_hat (10
               inertial parameters, log-Cholesky, always physically consistent) from an
               EKF on the measured torque with Drake's exact payload regressor (no learning)
tactile_phys.  Drake's inverse dynamics with a ball of mass m_hat at the grasp centre; m_hat
               from the pads' physics (springs, preload, directions; eqs. 12-13) and the
               hand's acceleration from the measured sample, Kalman-filtered (no learning)
=============  ==================================================================

The Kalman filter's observation of step k (torque tau_k, or the pad reading at its end)
is paired with the measured sample x_k of that step (``arm.sample``), or, with
``control.observation_filter_hz`` > 0 (the realistic default), both pass through the matched
filter first (systems/matched_observation.py); its estimate feeds the feed-forward from the
next step on.

Speed (benchmarks/step_cost.py): the station, the PD without integral term, and the
the torque map at x_d (g(x_d), h(x_d) computed per step before the run and g + m h formed from
Drake primitives) run without Python per step. Python left in the loop: the Kalman update
(dynamics, tactile; ``control.estimator=linearized`` moves it to C++), the DirectMap
(direct), the OracleFeedforward (oracle), the EKF update (inertial) and the pads' force
balance with its update (tactile_physics); their feed-forward is a TrajectoryAffineSystem of
Drake's payload inverse dynamics along the plan (C++).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
from pydrake.systems.framework import OutputPort
from pydrake.systems.primitives import ConstantVectorSource, Multiplexer

from drake_tactile.config import ExperimentConfig
from drake_tactile.station import lane_names
from drake_tactile.tasks import TaskSpec, task_spec
from drake_tactile.inertial import sphere_pi, theta_from_pi
from drake_tactile.payload_regressor import PayloadRegressor
from drake_tactile.linear_in_mass import LinearInMassModel, StackedInMassModel
from drake_tactile.systems.batched_kalman import BatchedKalmanMassEstimator
from drake_tactile.systems.direct_map import DirectMap
from drake_tactile.systems.inertial_estimator import (DEFAULT_THETA_STD, InertialParameterEstimator, InertialPrior,
                                                     make_planned_inertial_feedforward)
from drake_tactile.systems.kalman import KalmanMassEstimator, MassPrior
from drake_tactile.systems.linearized_kalman import make_linearized_kalman
from drake_tactile.systems.matched_observation import make_matched_observation, set_matched_state
from drake_tactile.systems.oracle import OracleFeedforward
from drake_tactile.systems.sample_buffer import check_grid, make_sample_buffer
from drake_tactile.systems.structured_direct_map import make_planned_structured_direct, reset_rate_filter
from drake_tactile.systems.tactile_mass import TactilePhysicsMassEstimator
from drake_tactile.systems.torque_map import make_planned_torque_map
from drake_tactile.tactile_physics import TactilePhysics
from drake_tactile.trajectories import JointTrajectory


@dataclass
class Models:
    """The learned maps a strategy may need (None where not trained)."""

    torque: LinearInMassModel | None = None
    """tau(x) at m1, m2 -> g, h (dynamics, tactile, fixed_mass)."""
    sensor: LinearInMassModel | None = None
    """s(x) at m1, m2 -> s0, phi (tactile)."""
    direct: object | None = None
    """LWPR (x, s) -> tau (direct)."""
    direct_structured: object | None = None
    """StructuredDirectModel mu_0(x) + T(q) s (direct_structured)."""


@dataclass
class BuildContext:
    """What an ``add_<strategy>`` function gets besides the builder and the station."""

    config: ExperimentConfig
    """The resolved experiment config."""
    models: Models
    jt: JointTrajectory
    desired: OutputPort
    """[q_d, v_d, a_d] (9) of the trajectory source."""
    x_desired: np.ndarray
    """The desired (q, v, a) at t_k = k dt, rows k = 0 .. n_steps + 9 (the source's own values)."""


@dataclass
class StrategyParts:
    """What an ``add_<strategy>`` function returns."""

    feedforward: OutputPort
    """tau_ff (3) into the composite controller."""
    mass_estimate: OutputPort | None = None
    """[m_hat, Q] (2) to log, for the estimating strategies."""
    reset: Callable | None = None
    """reset(root_context, config) at the start of a trial (e.g. the filter's prior)."""
    logs: dict = field(default_factory=dict)
    """Further signals to log every step and save in the trial's traces, by trace name."""


@dataclass(frozen=True)
class StrategySpec:
    name: str
    add: Callable
    applies: Callable[[TaskSpec], bool]
    """Whether it applies to a task (by the task's spec)."""
    needs: tuple
    """Fields of :class:`Models` it needs trained."""
    estimates_mass: bool
    integral: bool
    """The composite controller has the training integral term (a low-gain PID)."""
    label: str
    color: str
    linestyle: str
    cost_hint: float = 1.0
    """Roughly its test trial's time a step [ms] (``benchmarks/step_cost.py``, plant
    included); only orders the trials, longest first (:func:`drake_tactile.experiment.combos`)."""
    add_batch: Callable | None = None
    """For a batched rig (drake_tactile/rig.py): ``add_batch(builder, stations, ctxs)`` -> one
    :class:`StrategyParts` per lane, with systems shared by the lanes (e.g. one filter for all
    K), or None where it does not apply (then ``add`` runs lane by lane). Registered by
    :func:`batched`."""
    sensitivity: Callable | None = None
    """For a feed-forward that reads the pads: ``sensitivity(models)`` -> ``f(k, x_d, s)`` ->
    (its d tau_ff / d s (n_joints x n_pads) at step k, the learned map's support there: the
    largest receptive-field activation per output, or None) (drake_tactile/loop_gain.py)."""


REGISTRY: dict[str, StrategySpec] = {}


def _always(spec: TaskSpec) -> bool:
    return True


def strategy(name: str, *, applies=_always, needs=(), estimates_mass=False, integral=False, label=None,
             color="k", linestyle="-", cost_hint=1.0, sensitivity=None):
    """Registers ``add_<name>(builder, station, ctx) -> StrategyParts`` under ``name``."""

    def register(add):
        REGISTRY[name] = StrategySpec(name, add, applies, tuple(needs), estimates_mass, integral,
                                      label or name, color, linestyle, float(cost_hint), sensitivity=sensitivity)
        return add

    return register


def batched(name: str):
    """Registers ``add_batch(builder, stations, ctxs)`` (:attr:`StrategySpec.add_batch`) for the
    registered strategy ``name``."""

    def register(add_batch):
        REGISTRY[name] = dataclasses.replace(REGISTRY[name], add_batch=add_batch)
        return add_batch

    return register


def check_strategy(name: str, task: str | None = None) -> StrategySpec:
    """The spec of ``name``; unknown names, and strategies that do not apply to ``task``,
    are a ``ValueError`` saying why."""
    if name not in REGISTRY:
        raise ValueError(f"unknown strategy {name!r}; valid strategies: {', '.join(REGISTRY)}")
    spec = REGISTRY[name]
    if task is not None and not spec.applies(task_spec(task)):
        raise ValueError(f"strategy {name!r} does not apply to task {task!r}")
    return spec


def strategies_for(task: str) -> list[str]:
    """The registered strategies that apply to ``task``, in registration order."""
    t = task_spec(task)
    return [name for name, spec in REGISTRY.items() if spec.applies(t)]


# ----------------------------------------------------------------------------- strategies


@strategy("pid_low_gain", integral=True, label="low-gain PID", color="tab:gray", linestyle=":", cost_hint=0.15)
def add_pid_low_gain(builder, station, ctx):
    ff = builder.AddNamedSystem("no_feedforward", ConstantVectorSource(np.zeros(station.n_joints)))
    return StrategyParts(ff.get_output_port())


def _planned_torque_map(builder, ctx):
    """The torque map at the desired x: x_d is a known function of time, so g(x_d), h(x_d)
    are computed per step before the run and tau = g + m h formed in Drake primitives."""
    tmap = builder.AddSystem(make_planned_torque_map(ctx.models.torque, ctx.x_desired, ctx.config.scene.time_step))
    tmap.set_name("torque_map")
    return tmap


@strategy("fixed_mass", applies=lambda task: task.fixed_mass, needs=("torque",), label="fixed mass", color="tab:orange", linestyle="-.",
          cost_hint=0.14)
def add_fixed_mass(builder, station, ctx):
    tmap = _planned_torque_map(builder, ctx)
    m_fixed = builder.AddNamedSystem("fixed_mass", ConstantVectorSource([ctx.config.control.fixed_mass]))
    builder.Connect(m_fixed.get_output_port(), tmap.GetInputPort("mass"))
    return StrategyParts(tmap.GetOutputPort("tau"))


def _connect_samples(builder, estimator, sources: dict, ctx) -> None:
    """Wires ``sources`` ({part name: output port}) into ``estimator``: straight to its
    inputs of those names when it updates every step, else through a
    :func:`make_sample_buffer` of its ``layout`` into its ``samples`` input."""
    layout = estimator.layout
    if layout.n_samples == 1:
        for name, port in sources.items():
            builder.Connect(port, estimator.GetInputPort(name))
        return
    check_grid(layout.n_samples, ctx.config.scene.time_step, len(ctx.x_desired))
    buffer = builder.AddNamedSystem(f"{estimator.get_name()}_samples",
                                    make_sample_buffer(layout, ctx.config.scene.time_step))
    for name, port in sources.items():
        builder.Connect(port, buffer.GetInputPort(name))
    builder.Connect(buffer.GetOutputPort("samples"), estimator.GetInputPort("samples"))


def _matched_observation(builder, station, ctx, observation: OutputPort, name: str):
    """The sample and ``observation`` the Kalman filter reads: with ``control.observation_filter_hz``
    f > 0, both through the matched filter (systems/matched_observation.py: the positions and
    the observation through the same two low-passes at f); 0, the station's sample and the
    observation as they are. Returns (x port, observation port, reset or None, logs: with the
    filter, what it reads and gives, saved in the trial's traces: ``position_measured``,
    ``sample`` (the station's causal one), ``observed_x``, ``observed_y``)."""
    hz = ctx.config.control.observation_filter_hz
    if hz < 0:
        raise ValueError("control.observation_filter_hz is still -1 (filled in by resolve)")
    if hz == 0:
        return station.GetOutputPort("arm.sample"), observation, None, {}
    position = station.GetOutputPort("arm.position_measured")
    matched = builder.AddNamedSystem(f"{name}_matched", make_matched_observation(
        station.n_joints, observation.size(), hz, hz, ctx.config.scene.time_step))
    builder.Connect(position, matched.GetInputPort("position"))
    builder.Connect(observation, matched.GetInputPort("observation"))

    def reset(root_context):
        set_matched_state(matched, root_context, position, observation)

    logs = {"position_measured": position, "sample": station.GetOutputPort("arm.sample"),
            "observed_x": matched.GetOutputPort("x"), "observed_y": matched.GetOutputPort("observation")}
    return matched.GetOutputPort("x"), matched.GetOutputPort("observation"), reset, logs


def _add_kalman_pathway(builder, station, ctx, obs_model, observation: OutputPort):
    """the torque map at x_d with the mass estimate of a Kalman filter on ``observation`` whose
    model ``obs_model`` is evaluated at the measured sample (inside the filter's update); the
    sample and the observation lag-matched (:func:`_matched_observation`)."""
    dt = ctx.config.scene.time_step
    control = ctx.config.control
    k = control.kalman
    tmap = _planned_torque_map(builder, ctx)
    x_port, observation, matched_reset, logs = _matched_observation(builder, station, ctx, observation, "kalman")
    if control.estimator == "exact":
        kalman = builder.AddNamedSystem("kalman", KalmanMassEstimator(
            obs_model.n_out, time_step=dt, m0=k.m0, Q0=k.Q0, Omega=k.Omega, observation_model=obs_model,
            period_steps=control.estimator_period_steps))
        _connect_samples(builder, kalman, {"x": x_port, "observation": observation}, ctx)
    elif control.estimator == "linearized":
        kalman = builder.AddNamedSystem("kalman", make_linearized_kalman(obs_model, ctx.x_desired, dt, k.Omega))
        builder.Connect(observation, kalman.GetInputPort("observation"))
        builder.Connect(x_port, kalman.GetInputPort("x"))
    else:
        raise ValueError(f"unknown control.estimator {control.estimator!r}; valid: exact, linearized")
    builder.Connect(kalman.GetOutputPort("mass"), tmap.GetInputPort("mass"))
    estimate = _mass_estimate(builder, kalman.GetOutputPort("mass"), kalman.GetOutputPort("mass_variance"))

    def reset(root_context, config):
        kalman.set_initial(kalman.GetMyMutableContextFromRoot(root_context), MassPrior.of(config.control.kalman))
        if matched_reset is not None:
            matched_reset(root_context)

    return StrategyParts(tmap.GetOutputPort("tau"), estimate, reset, logs)


def _add_kalman_pathways(builder, stations, ctxs, obs_model, observations):
    """:func:`_add_kalman_pathway` for the K lanes of a batched rig with one
    :class:`~drake_tactile.systems.batched_kalman.BatchedKalmanMassEstimator` for all K
    (``observations``: each lane's observation port); each lane's torque map, matched filter
    and estimate log its own. None (lane by lane instead) for the linearized filter or a
    multi-rate one."""
    control = ctxs[0].config.control
    if control.estimator != "exact" or control.estimator_period_steps != 1:
        return None
    dt, k = ctxs[0].config.scene.time_step, control.kalman
    kalman = builder.AddNamedSystem("kalman", BatchedKalmanMassEstimator(
        len(stations), obs_model, time_step=dt, m0=k.m0, Q0=k.Q0, Omega=k.Omega))
    parts = []
    for lane, (station, ctx, observation) in enumerate(zip(stations, ctxs, observations)):
        with lane_names(builder, station.prefix):
            tmap = _planned_torque_map(builder, ctx)
            x_port, obs, matched_reset, logs = _matched_observation(builder, station, ctx, observation, "kalman")
            builder.Connect(x_port, kalman.x_ports[lane])
            builder.Connect(obs, kalman.observation_ports[lane])
            builder.Connect(kalman.mass_ports[lane], tmap.GetInputPort("mass"))
            estimate = _mass_estimate(builder, kalman.mass_ports[lane], kalman.mass_variance_ports[lane])

        def reset(root_context, config, lane=lane, matched_reset=matched_reset):
            kalman.set_initial(kalman.GetMyMutableContextFromRoot(root_context), lane,
                               MassPrior.of(config.control.kalman))
            if matched_reset is not None:
                matched_reset(root_context)

        parts.append(StrategyParts(tmap.GetOutputPort("tau"), estimate, reset, logs))
    return parts


@strategy("dynamics", needs=("torque",), estimates_mass=True, label="dynamics", color="tab:blue", cost_hint=0.26)
def add_dynamics(builder, station, ctx):
    return _add_kalman_pathway(builder, station, ctx, ctx.models.torque, station.GetOutputPort("arm.torque_measured"))


@batched("dynamics")
def add_dynamics_batch(builder, stations, ctxs):
    return _add_kalman_pathways(builder, stations, ctxs, ctxs[0].models.torque,
                                [st.GetOutputPort("arm.torque_measured") for st in stations])


@strategy("tactile", needs=("torque", "sensor"), estimates_mass=True, label="tactile", color="tab:green",
          linestyle="--", cost_hint=0.29)
def add_tactile(builder, station, ctx):
    return _add_kalman_pathway(builder, station, ctx, ctx.models.sensor, station.GetOutputPort("tactile.s"))


@batched("tactile")
def add_tactile_batch(builder, stations, ctxs):
    return _add_kalman_pathways(builder, stations, ctxs, ctxs[0].models.sensor,
                                [st.GetOutputPort("tactile.s") for st in stations])


@strategy("fused", needs=("torque", "sensor"), estimates_mass=True, label="fused (torque + pads)", color="tab:cyan",
          linestyle="-", cost_hint=0.4)
def add_fused(builder, station, ctx):
    """The torque map at x_d with m_hat from one Kalman filter whose observation stacks the
    measured torque and the pad readings, [tau; s] = [g_tau; s0] + m [h_tau; phi], each output
    weighed by its own Sigma (the map's confidence and the sensing model's noise; beyond the
    paper)."""
    model = StackedInMassModel([ctx.models.torque, ctx.models.sensor])
    return _add_kalman_pathway(builder, station, ctx, model, _torque_and_pads(builder, station))


def _torque_and_pads(builder, station):
    n = station.n_joints
    stacked = builder.AddNamedSystem("torque_and_pads", Multiplexer([n, len(station.scene.pad_joints)]))
    builder.Connect(station.GetOutputPort("arm.torque_measured"), stacked.get_input_port(0))
    builder.Connect(station.GetOutputPort("tactile.s"), stacked.get_input_port(1))
    return stacked.get_output_port(0)


@batched("fused")
def add_fused_batch(builder, stations, ctxs):
    observations = []
    for station in stations:
        with lane_names(builder, station.prefix):
            observations.append(_torque_and_pads(builder, station))
    return _add_kalman_pathways(builder, stations, ctxs, StackedInMassModel([ctxs[0].models.torque,
                                                                             ctxs[0].models.sensor]), observations)


def _direct_sensitivity(models):
    n_x = 9

    def sensitivity(k, x_d, s):
        z = np.concatenate([x_d, s])
        return models.direct.predict_J(z)[1][:, n_x:], models.direct.activation(z)

    return sensitivity


@strategy("direct", needs=("direct",), label="direct", color="tab:purple", cost_hint=0.25,
          sensitivity=_direct_sensitivity)
def add_direct(builder, station, ctx):
    dmap = builder.AddNamedSystem("direct_map", DirectMap(ctx.models.direct, n_x=3 * station.n_joints,
                                                          n_s=len(station.scene.pad_joints)))
    builder.Connect(ctx.desired, dmap.x_port)
    builder.Connect(station.GetOutputPort("tactile.s"), dmap.s_port)
    return StrategyParts(dmap.tau_port)


def _structured_sensitivity(models):
    model = models.direct_structured

    def sensitivity(k, x_d, s):
        # d tau / d s_k through both terms: s_k and the backward difference (s_k - s_{k-1}) / dt
        dt, a = model.scene_config.time_step, model.rate_pole
        return model.tactile_matrix(x_d[:3]) * (1.0 + model.rate_weight * (1 - a) / dt), model.arm.activation(x_d)

    return sensitivity


@strategy("direct_structured", needs=("direct_structured",), label="direct, structured", color="tab:pink",
          linestyle="--", cost_hint=0.12, sensitivity=_structured_sensitivity)
def add_direct_structured(builder, station, ctx):
    """mu_0(x_d) + T(q_d) s: the learned arm part and the pads' force through J_G^T, along the
    plan in C++ (drake_tactile/structured_direct.py)."""
    ff = builder.AddNamedSystem("structured_direct_map", make_planned_structured_direct(
        ctx.models.direct_structured, ctx.x_desired, ctx.config.scene.time_step))
    s_port = station.GetOutputPort("tactile.s")
    builder.Connect(s_port, ff.GetInputPort("s"))

    def reset(root_context, config):
        reset_rate_filter(ff, root_context, s_port.Eval(station.system.GetMyContextFromRoot(root_context)))

    return StrategyParts(ff.GetOutputPort("tau"), reset=reset)


@strategy("oracle", label="oracle (exact ID)", color="tab:red", linestyle=":", cost_hint=0.21)
def add_oracle(builder, station, ctx):
    oracle = builder.AddNamedSystem("oracle", OracleFeedforward(ctx.config.scene))
    builder.Connect(ctx.desired, oracle.GetInputPort("x_desired"))
    builder.Connect(station.GetOutputPort("plant.state"), oracle.GetInputPort("plant_state"))
    builder.Connect(station.GetOutputPort("object.mass"), oracle.GetInputPort("mass"))
    if oracle.HasInputPort("shift"):
        builder.Connect(station.GetOutputPort("object.shift"), oracle.GetInputPort("shift"))
    return StrategyParts(oracle.GetOutputPort("tau"))


def _mass_estimate(builder, mass: OutputPort, variance: OutputPort) -> OutputPort:
    estimate = builder.AddNamedSystem("mass_estimate", Multiplexer([1, 1]))
    builder.Connect(mass, estimate.get_input_port(0))
    builder.Connect(variance, estimate.get_input_port(1))
    return estimate.get_output_port(0)


@strategy("inertial", estimates_mass=True, label="inertial (EKF, 10 params)", color="tab:brown", linestyle="-",
          cost_hint=0.36)
def add_inertial(builder, station, ctx):
    c, dt = ctx.config.control, ctx.config.scene.time_step
    mb, sensing = c.model_based, station.sensing
    reg = PayloadRegressor(ctx.config.scene)
    tau_var = sensing.torque_noise_std**2 + sensing.torque_bias_std**2 + mb.tau_model_std**2
    if not tau_var > 0:
        raise ValueError("inertial needs torque noise or control.model_based.tau_model_std > 0")
    omega = np.array([mb.omega_mass] + [mb.omega_shape] * 9)
    est = builder.AddNamedSystem("inertial_ekf", InertialParameterEstimator(
        reg, time_step=dt, tau_var=tau_var, Omega=omega, iterations=mb.iterations,
        outlier_nis=mb.outlier_nis if mb.outlier_nis > 0 else None, prefilter_hz=mb.prefilter_hz,
        period_steps=c.estimator_period_steps))
    _connect_samples(builder, est, {"x": station.GetOutputPort("arm.sample"),
                                    "tau": station.GetOutputPort("arm.torque_measured")}, ctx)
    ff = builder.AddNamedSystem("inertial_feedforward", make_planned_inertial_feedforward(reg, ctx.x_desired, dt))
    builder.Connect(est.pi_port, ff.GetInputPort("pi"))

    def reset(root_context, config):
        # The prior: a solid ball of the Kalman prior's mass at the grasp centre.
        pi0 = sphere_pi(config.control.kalman.m0)
        est.set_initial(est.GetMyMutableContextFromRoot(root_context),
                        InertialPrior(theta_from_pi(pi0), DEFAULT_THETA_STD**2, pi0))

    return StrategyParts(ff.GetOutputPort("tau"), _mass_estimate(builder, est.mass_port, est.mass_variance_port),
                         reset, logs={"pi_hat": est.pi_port})


@strategy("tactile_physics", estimates_mass=True, label="tactile physics", color="tab:olive", linestyle="--",
          cost_hint=0.34)
def add_tactile_physics(builder, station, ctx):
    c, dt = ctx.config.control, ctx.config.scene.time_step
    if not (station.sensing.tactile_noise_std > 0 or c.model_based.force_model_std > 0):
        raise ValueError("tactile_physics needs pad noise or control.model_based.force_model_std > 0")
    physics = TactilePhysics(ctx.config.scene, sensor_noise_std=station.sensing.tactile_noise_std,
                             force_model_std=c.model_based.force_model_std)
    k = c.kalman
    est = builder.AddNamedSystem("tactile_physics_kalman", TactilePhysicsMassEstimator(
        physics, time_step=dt, m0=k.m0, Q0=k.Q0, Omega=k.Omega, prefilter_hz=c.model_based.prefilter_hz,
        period_steps=c.estimator_period_steps))
    _connect_samples(builder, est, {"x": station.GetOutputPort("arm.sample"), "s": station.GetOutputPort("tactile.s")},
                     ctx)
    # Feed-forward: Drake's inverse dynamics with a ball of mass m_hat at the grasp centre.
    ff = builder.AddNamedSystem("ball_feedforward", make_planned_inertial_feedforward(
        PayloadRegressor(ctx.config.scene), ctx.x_desired, dt, unit_payload=sphere_pi(1.0)))
    builder.Connect(est.mass_port, ff.GetInputPort("mass"))

    def reset(root_context, config):
        est.set_initial(est.GetMyMutableContextFromRoot(root_context), MassPrior.of(config.control.kalman))

    return StrategyParts(ff.GetOutputPort("tau"), _mass_estimate(builder, est.mass_port, est.mass_variance_port),
                         reset)
