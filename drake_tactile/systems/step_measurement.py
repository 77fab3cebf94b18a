"""The measured sample of one control step, used alike for data and at test.

Sample k (control step k, t_k = k dt) is

    x_k   = [q_k, v_k, a_k],  a_k = (v_{k+1} - v_k) / dt   (rad, rad/s, rad/s^2)
    tau_k = the torque applied during step k                (N m)

Drake's discrete plant steps x_{k+1} = f(x_k, tau_k) (SAP:
v_{k+1} = v_k + dt M(q_k)^-1 (...)), so pairing (q_k, v_k, a_k) with tau_k is
exact for the discrete dynamics.

Implementation: discrete state [q, v, tau] (3 n) latches the inputs every dt
(periodic update at t_k, so during (t_k, t_{k+1}] it holds step k's values).
At time t_{k+1} the outputs therefore describe sample k:

Ports (n = n_joints):
    inputs:   state  (2n)  measured arm state, q then v (e.g. a plant's
                           per-model-instance state output)
              tau    (n)   the torque applied to the arm
    outputs:  x      (3n)  [q_prev, v_prev, (v - v_prev)/dt]; direct
                           feedthrough from ``state`` (for v)
              tau    (n)   tau_prev + noise_i, i = round(t/dt); noise is a
                           pre-drawn, seeded N(0, tau_noise_std^2) sequence,
                           so repeated evaluations agree; std 0 -> exact
              valid  (1)   0.0 for t < dt (no completed step yet), else 1.0

Initial latched state: zeros, or ``initialize(context, q0, v0, tau0)`` with
the plant's initial state (then x at t = 0 has zero acceleration).

Two implementations (the test loop uses the second; data collection the first):

* :class:`StepMeasurement`, the LeafSystem above (Python at every latch and
  output evaluation);
* :func:`make_step_measurement`, the same sample from Drake primitives (no Python
  per step): ``ZeroOrderHold``s latch [q, v], tau and the plant's generalized
  acceleration at t_k; a discrete plant's acceleration output at x_k is its
  (v_{k+1} - v_k) / dt, bit for bit the LeafSystem's (v - v_prev) / dt (checked
  in tests/test_step_measurement.py against a plant), so at t_{k+1} x is the
  same [q_k, v_k, a_k]; tau = latched tau + the same pre-drawn noise row
  round(t / dt) (a zero-order-hold ``TrajectorySource`` with breaks at
  (i - 1/2) dt, summed by an ``Adder``); valid from a step ``TrajectorySource``.
  Its extra input ``acceleration`` takes the plant's arm acceleration port;
  past ``n_steps_max`` the noise holds its last row instead of raising.
"""

import numpy as np

from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import Adder, Multiplexer, TrajectorySource, ZeroOrderHold
from pydrake.trajectories import PiecewisePolynomial


def _check(n_joints, time_step, tau_noise_std):
    n = int(n_joints)
    if n < 1:
        raise ValueError(f"n_joints must be >= 1, got {n_joints}")
    if not (np.isfinite(time_step) and time_step > 0):
        raise ValueError(f"time_step must be > 0, got {time_step}")
    std = np.broadcast_to(np.asarray(tau_noise_std, dtype=float), (n,))
    if not np.all(np.isfinite(std)) or np.any(std < 0):
        raise ValueError(f"tau_noise_std must be >= 0, got {tau_noise_std}")
    return n, std


def _noise(std, seed, n_steps_max, n):
    """The pre-drawn torque noise, (n_steps_max + 1, n), or None for std 0."""
    if np.any(std > 0):
        return np.random.default_rng(seed).standard_normal((int(n_steps_max) + 1, n)) * std
    return None


class StepMeasurement(LeafSystem):
    """Latches [q, v, tau] each step; outputs the completed step's sample.

    Args:
        n_joints: number of arm joints n.
        time_step: control step dt [s] (the plant's time step).
        tau_noise_std: std of the Gaussian noise added to ``tau`` [N m]
            (scalar or per joint).
        seed: seed of the noise sequence.
        n_steps_max: length of the pre-drawn noise sequence; evaluating
            ``tau`` at a step index beyond it raises RuntimeError.
    """

    def __init__(self, n_joints=3, time_step=1e-3, tau_noise_std=0.0,
                 seed=0, n_steps_max=100_000):
        super().__init__()
        n, std = _check(n_joints, time_step, tau_noise_std)
        self._n = n
        self._dt = float(time_step)
        self._n_steps_max = int(n_steps_max)
        self._noise = _noise(std, seed, self._n_steps_max, n)

        self.state_port = self.DeclareVectorInputPort("state", 2 * n)
        self.tau_in_port = self.DeclareVectorInputPort("tau", n)
        self._xd = self.DeclareDiscreteState(3 * n)
        self.DeclarePeriodicDiscreteUpdateEvent(
            period_sec=self._dt, offset_sec=0.0, update=self._latch)

        self.x_port = self.DeclareVectorOutputPort(
            "x", 3 * n, self._calc_x,
            prerequisites_of_calc={self.xd_ticket(),
                                   self.state_port.ticket()})
        self.tau_port = self.DeclareVectorOutputPort(
            "tau", n, self._calc_tau,
            prerequisites_of_calc={self.xd_ticket(), self.time_ticket()})
        self.valid_port = self.DeclareVectorOutputPort(
            "valid", 1, self._calc_valid,
            prerequisites_of_calc={self.time_ticket()})

    @property
    def time_step(self):
        return self._dt

    def initialize(self, context, q0, v0, tau0=None):
        """Set the latched [q, v, tau] in this system's context."""
        n = self._n
        q0 = np.asarray(q0, dtype=float).ravel()
        v0 = np.asarray(v0, dtype=float).ravel()
        tau0 = np.zeros(n) if tau0 is None else np.asarray(
            tau0, dtype=float).ravel()
        if not (q0.size == v0.size == tau0.size == n):
            raise ValueError(f"q0, v0, tau0 must each have {n} entries")
        context.get_mutable_discrete_state(self._xd).SetFromVector(
            np.concatenate([q0, v0, tau0]))

    def _step_index(self, context):
        return int(round(context.get_time() / self._dt))

    def _latch(self, context, discrete_state):
        discrete_state.get_mutable_vector(self._xd).SetFromVector(
            np.concatenate([self.state_port.Eval(context),
                            self.tau_in_port.Eval(context)]))

    def _calc_x(self, context, output):
        n = self._n
        latched = context.get_discrete_state(self._xd).value()
        v = self.state_port.Eval(context)[n:]
        q_prev, v_prev = latched[:n], latched[n:2 * n]
        output.SetFromVector(
            np.concatenate([q_prev, v_prev, (v - v_prev) / self._dt]))

    def _calc_tau(self, context, output):
        tau = context.get_discrete_state(self._xd).value()[2 * self._n:]
        if self._noise is not None:
            i = self._step_index(context)
            if not 0 <= i <= self._n_steps_max:
                raise RuntimeError(
                    f"StepMeasurement: step {i} beyond n_steps_max="
                    f"{self._n_steps_max}; raise n_steps_max")
            tau = tau + self._noise[i]
        output.SetFromVector(tau)

    def _calc_valid(self, context, output):
        # t >= dt, with a relative tolerance for accumulated event times.
        done = context.get_time() >= self._dt * (1.0 - 1e-9)
        output.SetAtIndex(0, 1.0 if done else 0.0)


_LATCHES = ("latched_state", "latched_acceleration", "latched_tau")


def make_step_measurement(n_joints=3, time_step=1e-3, tau_noise_std=0.0,
                          seed=0, n_steps_max=100_000):
    """:class:`StepMeasurement`'s sample from Drake primitives (module docstring).

    A ``Diagram`` named "step_measurement": inputs ``state`` (2n), ``acceleration`` (n,
    connect the plant's arm generalized-acceleration port), ``tau`` (n); outputs ``x`` (3n),
    ``tau`` (n), ``valid`` (1), equal to the LeafSystem's for the same arguments. Set its
    latched values with :func:`initialize_step_measurement`."""
    n, std = _check(n_joints, time_step, tau_noise_std)
    dt = float(time_step)
    builder = DiagramBuilder()
    state = builder.AddNamedSystem(_LATCHES[0], ZeroOrderHold(dt, 2 * n))
    accel = builder.AddNamedSystem(_LATCHES[1], ZeroOrderHold(dt, n))
    tau = builder.AddNamedSystem(_LATCHES[2], ZeroOrderHold(dt, n))
    x = builder.AddNamedSystem("x", Multiplexer([2 * n, n]))
    builder.Connect(state.get_output_port(), x.get_input_port(0))
    builder.Connect(accel.get_output_port(), x.get_input_port(1))
    noise = _noise(std, seed, n_steps_max, n)
    if noise is None:
        tau_out = tau.get_output_port()
    else:
        breaks = (np.arange(noise.shape[0] + 1) - 0.5) * dt
        src = builder.AddNamedSystem("tau_noise", TrajectorySource(
            PiecewisePolynomial.ZeroOrderHold(breaks, np.vstack([noise, noise[-1:]]).T)))
        noisy = builder.AddNamedSystem("tau_measured", Adder(2, n))
        builder.Connect(tau.get_output_port(), noisy.get_input_port(0))
        builder.Connect(src.get_output_port(), noisy.get_input_port(1))
        tau_out = noisy.get_output_port()
    # valid = 1 from t >= dt (1 - 1e-9), as StepMeasurement._calc_valid.
    valid = builder.AddNamedSystem("valid", TrajectorySource(PiecewisePolynomial.ZeroOrderHold(
        [0.0, dt * (1.0 - 1e-9), 2.0 * dt], np.array([[0.0, 1.0, 1.0]]))))
    builder.ExportInput(state.get_input_port(), "state")
    builder.ExportInput(accel.get_input_port(), "acceleration")
    builder.ExportInput(tau.get_input_port(), "tau")
    builder.ExportOutput(x.get_output_port(0), "x")
    builder.ExportOutput(tau_out, "tau")
    builder.ExportOutput(valid.get_output_port(), "valid")
    diagram = builder.Build()
    diagram.set_name("step_measurement")
    return diagram


def initialize_step_measurement(measurement, context, q0, v0, tau0=None):
    """Sets the latched [q, v, tau] (and a zero acceleration) of a StepMeasurement or of a
    :func:`make_step_measurement` diagram in ``context`` (that system's own context)."""
    if isinstance(measurement, StepMeasurement):
        measurement.initialize(context, q0, v0, tau0)
        return
    q0 = np.asarray(q0, dtype=float).ravel()
    v0 = np.asarray(v0, dtype=float).ravel()
    n = q0.size
    tau0 = np.zeros(n) if tau0 is None else np.asarray(tau0, dtype=float).ravel()
    if not (v0.size == tau0.size == n) or measurement.GetInputPort("tau").size() != n:
        raise ValueError(f"q0, v0, tau0 must each have {measurement.GetInputPort('tau').size()} entries")
    for name, value in zip(_LATCHES, (np.concatenate([q0, v0]), np.zeros(n), tau0)):
        zoh = measurement.GetSubsystemByName(name)
        measurement.GetMutableSubsystemContext(zoh, context).get_mutable_discrete_state(0).SetFromVector(value)
