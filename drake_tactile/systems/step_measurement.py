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
"""

import numpy as np

from pydrake.systems.framework import LeafSystem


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
        n = int(n_joints)
        if n < 1:
            raise ValueError(f"n_joints must be >= 1, got {n_joints}")
        if not (np.isfinite(time_step) and time_step > 0):
            raise ValueError(f"time_step must be > 0, got {time_step}")
        std = np.broadcast_to(np.asarray(tau_noise_std, dtype=float), (n,))
        if not np.all(np.isfinite(std)) or np.any(std < 0):
            raise ValueError(f"tau_noise_std must be >= 0, got {tau_noise_std}")
        self._n = n
        self._dt = float(time_step)
        self._n_steps_max = int(n_steps_max)
        if np.any(std > 0):
            rng = np.random.default_rng(seed)
            self._noise = rng.standard_normal((self._n_steps_max + 1, n)) * std
        else:
            self._noise = None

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
