"""The station's sensing model: what the robot's sensors report, built from Drake primitives.

One control step k runs from t_k = k dt to t_{k+1}. At t_k the station reports

* ``arm.position_measured`` q^_k and ``arm.velocity_measured`` v^_k: the current joint
  position and velocity as the sensors give them (what a feedback controller reads);
* for the step k-1 just completed (valid from t_1 on): ``arm.sample`` = [q^_{k-1},
  v^_{k-1}, a^_{k-1}] (the measured state at the step's start and its acceleration),
  ``arm.acceleration_measured`` a^_{k-1} and ``arm.torque_measured`` tau^_{k-1} (the
  torque applied during the step as a joint torque sensor reads it); ``tactile.s`` is
  the pads' current reading, i.e. at the end of step k-1. Estimators and training data
  pair these (sample k-1, torque k-1, reading at t_k).

The two models (``config.SensingConfig``):

ideal
    q^ = q, v^ = v exactly; a^_{k-1} = (v_k - v_{k-1}) / dt exactly (the plant's
    generalized acceleration, latched); tau^ = tau + white noise; s^ = s + white noise.
realistic
    q^ = Q(q + n_q) with Q rounding to the encoder resolution; v^ a first-order low-pass
    (cutoff f_v) of the backward difference (q^_k - q^_{k-1}) / dt; a^ the same filter
    (cutoff f_a) on (v^_k - v^_{k-1}) / dt; tau^ = tau + b + n_tau with a bias b drawn
    per trial; s^ = s + n_s + d, d a random walk (drift).

The low-pass y_k = a y_{k-1} + (1 - a) u_k with a = exp(-2 pi f_c dt) applied to the
backward difference u_k = (x_k - x_{k-1}) / dt has the transfer function
H(z) = (1 - a)/dt (1 - z^-1) / (1 - a z^-1): unit gain on a ramp, and at low frequency a lag
of dt/2 (the backward difference) plus a dt / (1 - a) (the filter), 1/(2 pi f_c) in all to
first order in f_c dt (tests/test_sensing.py checks both against a simulated sine).
It is a ``LinearSystem`` with time period dt, state [x_{k-1}, y_{k-1}].

Noise comes from ``RandomSource`` systems (Gaussian, one sample per step), seeded through
the context (:meth:`SensingBlocks.reset`), so one built diagram serves every trial and a
trial of any length works. Everything here runs in Drake's C++: the quantiser is built
from a ``WrapToSystem``, the filters and the drift are ``LinearSystem``s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pydrake.common import RandomDistribution
from pydrake.systems.framework import Diagram, DiagramBuilder, OutputPort
from pydrake.systems.primitives import (
    Adder,
    ConstantVectorSource,
    Demultiplexer,
    Gain,
    LinearSystem,
    MatrixGain,
    Multiplexer,
    RandomSource,
    WrapToSystem,
    ZeroOrderHold,
)

from drake_tactile.config import SensingConfig

MODELS = ("ideal", "realistic")

IDEAL = dict(
    encoder_resolution_rad=0.0,
    encoder_noise_std_rad=0.0,
    velocity_cutoff_hz=0.0,
    acceleration_cutoff_hz=0.0,
    torque_noise_std=1e-4,
    torque_bias_std=0.0,
    tactile_noise_std=1e-6,
    tactile_drift_std=0.0,
)
"""The ideal model: the paper's simulated measurement."""

REALISTIC = dict(
    encoder_resolution_rad=math.radians(0.01),
    encoder_noise_std_rad=math.radians(0.005),
    velocity_cutoff_hz=50.0,
    acceleration_cutoff_hz=20.0,
    torque_noise_std=3e-3,
    torque_bias_std=3e-3,
    tactile_noise_std=3e-6,
    tactile_drift_std=1e-6,
)
"""The realistic model's defaults (sources and reasoning: docs/physics.md, "Sensing")."""


@dataclass(frozen=True)
class SensingParams:
    """A resolved :class:`~drake_tactile.config.SensingConfig`: every field a number."""

    model: str
    encoder_resolution_rad: float
    encoder_noise_std_rad: float
    velocity_cutoff_hz: float
    acceleration_cutoff_hz: float
    torque_noise_std: float
    torque_bias_std: float
    tactile_noise_std: float
    tactile_drift_std: float


def with_model_defaults(config: SensingConfig) -> SensingConfig:
    """A copy of ``config`` with every field left at -1 set to its model's default (the
    noise scales kept: :func:`resolve_sensing` applies them)."""
    import dataclasses

    if config.model not in MODELS:
        raise ValueError(f"unknown sensing.model {config.model!r}; valid: {', '.join(MODELS)}")
    defaults = IDEAL if config.model == "ideal" else REALISTIC
    return dataclasses.replace(config, **{k: v for k, v in defaults.items() if getattr(config, k) == -1.0})


def canonical_sensing(config: SensingConfig) -> SensingConfig:
    """A copy of ``config`` with every field that equals its model's default written -1: one
    form for configs that measure alike, whether a default was left at -1 or written out
    (the data cache's key)."""
    import dataclasses

    defaults = IDEAL if config.model == "ideal" else REALISTIC
    return dataclasses.replace(config, **{k: -1.0 for k, v in defaults.items() if float(getattr(config, k)) == v})


def resolve_sensing(config: SensingConfig) -> SensingParams:
    """The model's defaults for fields left at -1, the noise scales applied; checks ranges."""
    if config.model not in MODELS:
        raise ValueError(f"unknown sensing.model {config.model!r}; valid: {', '.join(MODELS)}")
    defaults = IDEAL if config.model == "ideal" else REALISTIC
    values = {}
    for name, default in defaults.items():
        v = float(getattr(config, name))
        if v == -1.0:
            v = default
        if not (math.isfinite(v) and v >= 0.0):
            raise ValueError(f"sensing.{name} must be >= 0 (or -1 for the model's default), got {v!r}")
        values[name] = v
    for name in ("joint_noise_scale", "tactile_noise_scale"):
        v = float(getattr(config, name))
        if not (math.isfinite(v) and v >= 0.0):
            raise ValueError(f"sensing.{name} must be >= 0, got {v!r}")
    js, ts = config.joint_noise_scale, config.tactile_noise_scale
    for name in ("encoder_resolution_rad", "encoder_noise_std_rad", "torque_noise_std", "torque_bias_std"):
        values[name] *= js
    for name in ("tactile_noise_std", "tactile_drift_std"):
        values[name] *= ts
    return SensingParams(model=config.model, **values)


def lowpass_coefficient(cutoff_hz: float, time_step: float) -> float:
    """a = exp(-2 pi f_c dt) of the first-order discrete low-pass."""
    return math.exp(-2.0 * math.pi * cutoff_hz * time_step)


def filtered_difference(n: int, cutoff_hz: float, time_step: float) -> LinearSystem:
    """y_k = a y_{k-1} + (1 - a) (u_k - u_{k-1}) / dt as a discrete ``LinearSystem`` (period
    dt) with state [u_{k-1}, y_{k-1}] and direct feedthrough of u_k (module docstring)."""
    a = lowpass_coefficient(cutoff_hz, time_step)
    c = (1.0 - a) / time_step
    I, Z = np.eye(n), np.zeros((n, n))
    A = np.block([[Z, Z], [-c * I, a * I]])
    B = np.vstack([I, c * I])
    C = np.hstack([-c * I, a * I])
    D = c * I
    return LinearSystem(A, B, C, D, time_period=time_step)


def quantizer(n: int, step: float) -> Diagram:
    """y = step * round(u / step), from C++ primitives: with r = (u + step/2) wrapped into
    [0, step) (``WrapToSystem``), y = u + step/2 - r. A ``Diagram`` with input ``u`` and
    output ``y`` (n each)."""
    builder = DiagramBuilder()
    half = builder.AddNamedSystem("half_step", ConstantVectorSource(np.full(n, 0.5 * step)))
    shifted = builder.AddNamedSystem("shifted", Adder(2, n))
    builder.Connect(half.get_output_port(), shifted.get_input_port(1))
    wrap = builder.AddNamedSystem("remainder", WrapToSystem(n))
    for i in range(n):
        wrap.set_interval(i, 0.0, step)
    builder.Connect(shifted.get_output_port(), wrap.get_input_port())
    minus = builder.AddNamedSystem("minus_remainder", Gain(-1.0, n))
    builder.Connect(wrap.get_output_port(), minus.get_input_port())
    out = builder.AddNamedSystem("rounded", Adder(2, n))
    builder.Connect(shifted.get_output_port(), out.get_input_port(0))
    builder.Connect(minus.get_output_port(), out.get_input_port(1))
    builder.ExportInput(shifted.get_input_port(0), "u")
    builder.ExportOutput(out.get_output_port(), "y")
    diagram = builder.Build()
    diagram.set_name("quantizer")
    return diagram


def _noise(builder, name, n, std, dt, sources):
    """A Gaussian RandomSource (one sample per step) scaled to ``std``; its output port."""
    src = builder.AddNamedSystem(f"{name}_source", RandomSource(RandomDistribution.kGaussian, n, dt))
    sources.append(src)
    gain = builder.AddNamedSystem(f"{name}_std", Gain(std, n))
    builder.Connect(src.get_output_port(), gain.get_input_port())
    return gain.get_output_port()


def _sum(builder, name, ports, n) -> OutputPort:
    if len(ports) == 1:
        return ports[0]
    adder = builder.AddNamedSystem(name, Adder(len(ports), n))
    for i, p in enumerate(ports):
        builder.Connect(p, adder.get_input_port(i))
    return adder.get_output_port()


@dataclass
class SensingBlocks:
    """Handles of the sensing systems added by :func:`add_sensing`, and their ports."""

    params: SensingParams
    time_step: float
    outputs: dict
    """Output ports by station name (``arm.position_measured``, ...)."""
    random_sources: list
    state_latch: ZeroOrderHold
    """Latches [q^, v^] at t_k (sample k's state, reported at t_{k+1})."""
    torque_latch: ZeroOrderHold
    """Latches the applied torque at t_k."""
    acceleration_latch: ZeroOrderHold | None
    """Ideal: latches the plant's acceleration at t_k."""
    velocity_filter: LinearSystem | None
    acceleration_filter: LinearSystem | None
    drift: LinearSystem | None
    torque_bias: ConstantVectorSource | None

    def reset(self, root_context, system_context_of, q0, tau0, seed: int) -> None:
        """Starts the sensors of a trial at rest at ``q0`` with ``tau0`` applied: the latches
        hold (q0, 0, tau0), the filters a still arm, the drift 0; every noise source is seeded
        from ``seed`` and the torque bias drawn from it. ``system_context_of(system)`` gives a
        system's mutable context from the root (the station's ``GetMyMutableContextFromRoot``)."""
        from pydrake.common import RandomGenerator

        q0 = np.asarray(q0, dtype=float)
        n = q0.size
        generator = RandomGenerator(int(seed) % (2**32))
        for src in self.random_sources:
            src.SetRandomContext(system_context_of(src), generator)
        q0_meas = q0
        if self.params.encoder_resolution_rad > 0:
            step = self.params.encoder_resolution_rad
            q0_meas = step * np.floor(q0 / step + 0.5)
        self.state_latch_set(system_context_of(self.state_latch), np.concatenate([q0_meas, np.zeros(n)]))
        self.state_latch_set(system_context_of(self.torque_latch), np.asarray(tau0, dtype=float))
        if self.acceleration_latch is not None:
            self.state_latch_set(system_context_of(self.acceleration_latch), np.zeros(n))
        if self.velocity_filter is not None:
            self.state_latch_set(system_context_of(self.velocity_filter), np.concatenate([q0_meas, np.zeros(n)]))
        if self.acceleration_filter is not None:
            self.state_latch_set(system_context_of(self.acceleration_filter), np.zeros(2 * n))
        if self.drift is not None:
            self.state_latch_set(system_context_of(self.drift), np.zeros(self.drift.get_output_port().size()))
        if self.torque_bias is not None:
            rng = np.random.default_rng([int(seed) % (2**32), 0xB1A5])
            bias = rng.normal(0.0, self.params.torque_bias_std, size=n)
            self.torque_bias.get_mutable_source_value(system_context_of(self.torque_bias)).SetFromVector(bias)

    @staticmethod
    def state_latch_set(context, value) -> None:
        context.get_mutable_discrete_state(0).SetFromVector(value)


def add_sensing(builder: DiagramBuilder, params: SensingParams, *, time_step: float, n_joints: int,
                arm_state: OutputPort, arm_acceleration: OutputPort, applied_torque: OutputPort,
                pad_positions: OutputPort, pad_rest) -> SensingBlocks:
    """Adds the sensors to ``builder`` (the station's) on the given plant-side signals:
    the arm's true state [q, v] (2n), its generalized acceleration (n), the applied torque
    (n), and the pads' positions (5) with their springs' rest positions. Returns the blocks
    with the measured output ports (module docstring)."""
    n, dt = int(n_joints), float(time_step)
    p = params
    sources: list = []
    split = builder.AddNamedSystem("arm_state_split", Demultiplexer([n, n]))
    builder.Connect(arm_state, split.get_input_port())
    q_true, v_true = split.get_output_port(0), split.get_output_port(1)

    # Joint positions.
    q_parts = [q_true]
    if p.encoder_noise_std_rad > 0:
        q_parts.append(_noise(builder, "encoder_noise", n, p.encoder_noise_std_rad, dt, sources))
    q_meas = _sum(builder, "encoder_sum", q_parts, n)
    if p.encoder_resolution_rad > 0:
        quant = builder.AddNamedSystem("encoder_quantizer", quantizer(n, p.encoder_resolution_rad))
        builder.Connect(q_meas, quant.get_input_port())
        q_meas = quant.get_output_port()

    # Joint velocities.
    velocity_filter = None
    if p.velocity_cutoff_hz > 0:
        velocity_filter = builder.AddNamedSystem("velocity_filter", filtered_difference(n, p.velocity_cutoff_hz, dt))
        builder.Connect(q_meas, velocity_filter.get_input_port())
        v_meas = velocity_filter.get_output_port()
    else:
        v_meas = v_true
    state_meas = builder.AddNamedSystem("state_measured", Multiplexer([n, n]))
    builder.Connect(q_meas, state_meas.get_input_port(0))
    builder.Connect(v_meas, state_meas.get_input_port(1))

    # Step sample: [q^, v^] latched at t_k, and the step's acceleration at t_{k+1}.
    state_latch = builder.AddNamedSystem("latched_state", ZeroOrderHold(dt, 2 * n))
    builder.Connect(state_meas.get_output_port(0), state_latch.get_input_port())
    acceleration_latch = acceleration_filter = None
    if p.acceleration_cutoff_hz > 0:
        acceleration_filter = builder.AddNamedSystem(
            "acceleration_filter", filtered_difference(n, p.acceleration_cutoff_hz, dt))
        builder.Connect(v_meas, acceleration_filter.get_input_port())
        a_meas = acceleration_filter.get_output_port()
    else:
        acceleration_latch = builder.AddNamedSystem("latched_acceleration", ZeroOrderHold(dt, n))
        builder.Connect(arm_acceleration, acceleration_latch.get_input_port())
        a_meas = acceleration_latch.get_output_port()
    sample = builder.AddNamedSystem("sample", Multiplexer([2 * n, n]))
    builder.Connect(state_latch.get_output_port(), sample.get_input_port(0))
    builder.Connect(a_meas, sample.get_input_port(1))

    # Joint torques.
    torque_latch = builder.AddNamedSystem("latched_torque", ZeroOrderHold(dt, n))
    builder.Connect(applied_torque, torque_latch.get_input_port())
    tau_parts = [torque_latch.get_output_port()]
    torque_bias = None
    if p.torque_bias_std > 0:
        torque_bias = builder.AddNamedSystem("torque_bias", ConstantVectorSource(np.zeros(n)))
        tau_parts.append(torque_bias.get_output_port())
    if p.torque_noise_std > 0:
        tau_parts.append(_noise(builder, "torque_noise", n, p.torque_noise_std, dt, sources))
    tau_meas = _sum(builder, "torque_measured", tau_parts, n)

    # Pads: s = q_pad - rest (+ noise + drift).
    rest = np.asarray(pad_rest, dtype=float)
    m = rest.size
    minus_rest = builder.AddNamedSystem("minus_pad_rest", ConstantVectorSource(-rest))
    s_parts = [pad_positions, minus_rest.get_output_port()]
    if p.tactile_noise_std > 0:
        s_parts.append(_noise(builder, "tactile_noise", m, p.tactile_noise_std, dt, sources))
    drift = None
    if p.tactile_drift_std > 0:
        w = _noise(builder, "tactile_drift_increment", m, p.tactile_drift_std * math.sqrt(dt), dt, sources)
        I = np.eye(m)
        drift = builder.AddNamedSystem("tactile_drift", LinearSystem(I, I, I, np.zeros((m, m)), time_period=dt))
        builder.Connect(w, drift.get_input_port())
        s_parts.append(drift.get_output_port())
    s_meas = _sum(builder, "tactile_reading", s_parts, m)

    outputs = {
        "arm.position_measured": q_meas,
        "arm.velocity_measured": v_meas,
        "arm.state_measured": state_meas.get_output_port(0),
        "arm.acceleration_measured": a_meas,
        "arm.sample": sample.get_output_port(0),
        "arm.torque_measured": tau_meas,
        "tactile.s": s_meas,
    }
    return SensingBlocks(p, dt, outputs, sources, state_latch, torque_latch, acceleration_latch, velocity_filter,
                         acceleration_filter, drift, torque_bias)


def pad_selector(n_state: int, indices) -> MatrixGain:
    """A ``MatrixGain`` picking the pads' positions out of the gripper's state vector."""
    indices = np.asarray(indices, dtype=int)
    select = np.zeros((indices.size, int(n_state)))
    select[np.arange(indices.size), indices] = 1.0
    return MatrixGain(select)


def observation_noise_variances(params: SensingParams) -> tuple[float, float]:
    """(torque, tactile) white-noise variances of one sample, for the Kalman filters' Sigma."""
    return params.torque_noise_std ** 2, params.tactile_noise_std ** 2


__all__ = ["MODELS", "IDEAL", "REALISTIC", "SensingParams", "resolve_sensing", "lowpass_coefficient",
           "filtered_difference", "quantizer", "SensingBlocks", "add_sensing", "pad_selector",
           "observation_noise_variances"]
