"""Discrete Kalman filter for the held object's mass, paper eqs. 10-11.

Observation model (eq. 9 or eq. 14): y = g(x) + m h(x) + noise, noise ~
N(0, Sigma), Sigma diagonal; random-walk transition m_{t+1} = m_t + eps,
eps ~ N(0, Omega) (eqs. 6-7). With P = Q_t + Omega the update is

    m_{t+1} = (h' Sigma^-1 (y - g) + m_t / P) / (1/P + h' Sigma^-1 h)   (10)
    Q_{t+1} = (1/P + h' Sigma^-1 h)^-1                                  (11)

Ports (n = n_obs):
    inputs:   observation    (n)  the torque actually applied [N m] (dynamics
                                  pathway) or the measured sensor values
                                  (tactile pathway), for the sample at the
                                  measured x
              g, h           (n)  from a torque or sensor map at the measured x
              variance       (n)  Sigma diagonal (same map's ``variance``)
    outputs:  mass           (1)  m_t, from state
              mass_variance  (1)  Q_t, from state

With ``observation_model`` (a ``LinearInMassModel``, the one a torque or
sensor map holds) the filter evaluates that model itself: the inputs are then
``observation`` and ``x`` (model.n_in, the measured state and acceleration)
instead of g, h, variance, and the update uses

    g, h, c1, c2 = model.components(x),
    Sigma = model.variance_from_conf(c1, c2, m_t)

which is what the map's g, h, variance outputs give with the map's mass input
wired to this filter's ``mass`` output, at
one Python callback a step instead of five (the map's cache entry, g, h,
variance and this update). When both of the model's regressors are the
project's LWPR the whole update (both predictions, g, h, Sigma, eqs. 10-11)
is one compiled call, :func:`lwpr_kalman_update`, with the same numbers bit
for bit (tests/test_kalman_fused.py); anything it cannot take (a non-finite
input, Sigma <= 0, a non-finite result) goes through the general path, which
clips or raises as documented below.

Discrete state: two groups, [m] and [Q], updated every ``time_step`` seconds by
a periodic discrete update; the outputs are Drake state output ports (copied in
C++, no Python callback). The outputs depend on the state only (no direct
feedthrough), so the estimate can close a loop through the maps: the mass
updated at t_k feeds the feed-forward torque computed at t_{k+1}.
With ``skip_first`` the update at t = 0 is a no-op, so the first one to change the
state is at t = time_step (the step measurement has no completed step at t = 0). The
event itself sits on the plant's grid k dt (offset 0).

Multi-rate (``period_steps`` N > 1, with an ``observation_model``): the update runs every
N dt on the N samples since the last one, read from one ``samples`` input (N (n_in + n_obs),
newest first; each sample [x, observation]; systems/sample_buffer.py's
:func:`~drake_tactile.systems.sample_buffer.make_sample_buffer` keeps them in C++) instead
of ``x`` and ``observation``: the updates of the per-step filter on the samples since the
last update in turn, one compiled call (:func:`lwpr_kalman_update_window`), so at every
update the state is the per-step filter's; between updates it holds, up to N - 1 steps old.
The first max(N, 50) steps update one by one (:class:`~drake_tactile.systems.sample_buffer.MultiRateUpdates`).

Guards: a NaN input, an infinite observation, g or h, or a non-finite
result raises RuntimeError; a variance <= 0 raises RuntimeError unless
``var_floor`` > 0 is given, in which case Sigma is clipped from below at
var_floor. An infinite variance is allowed: that output carries no
information and is ignored. ``m_floor`` (optional) clips the mass
estimate from below after each update (Q is unaffected).
"""

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from pydrake.systems.framework import LeafSystem

from drake_tactile.linear_in_mass import pair_components_into
from drake_tactile.lwpr._packed import predict_batch_packed
from drake_tactile.lwpr.predictor import pack_capacity
from drake_tactile.systems.sample_buffer import MultiRateUpdates, SampleLayout, period_steps_of


from drake_tactile.config import DEFAULT_PRIOR_MASS, KalmanConfig  # noqa: E402  (re-exported)


def kalman_mass_update(m, Q, y, g, h, var, Omega):
    """One step of eqs. 10-11; returns (m_next, Q_next). Arrays of length n."""
    P = Q + Omega
    w = h / var                      # Sigma^-1 h (Sigma diagonal)
    info = 1.0 / P + float(w @ h)    # 1/P + h' Sigma^-1 h
    m_next = (float(w @ (y - g)) + m / P) / info
    return m_next, 1.0 / info


@njit(cache=True)
def lwpr_kalman_update(p1, p2, x, y, m, Q, Omega, m1, m2, noise_var, out, xn, tmp, qbuf, cbuf):
    """One filter update with the observation model of two LWPRs (``pair_components_into``'s
    p1, p2, m1, m2 and work space; ``out`` (7, n)): g, h, c1, c2 at x, Sigma at mass m
    (``LinearInMassModel.variance_from_conf``) into row 6, then :func:`kalman_mass_update`.
    The same floating-point operations as those Python functions (the two dot products are
    the BLAS ddot numpy's ``@`` calls). Returns (status, m_next, Q_next): status 0 ok,
    1 x not finite or a size mismatch, 2 some Sigma not > 0, 3 a non-finite result or
    input (numbers then unspecified)."""
    if not pair_components_into(p1, p2, x, m1, m2, out, xn, tmp, qbuf, cbuf):
        return 1, 0.0, 0.0
    n = out.shape[1]
    lam = (m - m1) / (m2 - m1)
    for j in range(n):
        a = (1.0 - lam) * out[2, j]
        b = lam * out[3, j]
        v = a * a + b * b + noise_var[j]
        if not v > 0.0:
            return 2, 0.0, 0.0
        out[6, j] = v
    # rows 4, 5 (the raw predictions) are free now: w = h / Sigma, r = y - g
    for j in range(n):
        out[4, j] = out[1, j] / out[6, j]
        out[5, j] = y[j] - out[0, j]
    P = Q + Omega
    info = 1.0 / P + np.dot(out[4], out[1])
    m_next = (np.dot(out[4], out[5]) + m / P) / info
    Q_next = 1.0 / info
    if not (math.isfinite(m_next) and math.isfinite(Q_next)):
        return 3, 0.0, 0.0
    for j in range(n):
        if not (math.isfinite(y[j]) and math.isfinite(out[0, j]) and math.isfinite(out[1, j])):
            return 3, 0.0, 0.0
    return 0, m_next, Q_next


@njit(cache=True)
def lwpr_kalman_update_window(p1, p2, X, Y, m, Q, Omega, m1, m2, noise_var, m_floor):
    """:func:`lwpr_kalman_update` on the samples X[i], Y[i] in turn (i = 0, 1, ...), each
    update's estimate clipped from below at ``m_floor`` (-inf: no clip) and fed to the next:
    the per-step filter's updates, one call (the multi-rate filter's update). The samples are
    predicted first, all at once, by the batched packed scan (``predict_batch_packed``: each
    RF's data read once for the window, per sample the numbers of ``predict_one_packed_into``
    bit for bit), then updated in turn with :func:`lwpr_kalman_update`'s operations. Returns
    (i, m, Q): i the first sample it could not take (X.shape[0] when all were taken), the
    estimate after the samples before it."""
    n, n_out = Y.shape
    Y1, C1 = np.empty((n, n_out)), np.empty((n, n_out))
    Y2, C2 = np.empty((n, n_out)), np.empty((n, n_out))
    if predict_batch_packed(p1[0], p1[1], p1[2], p1[3], p1[4], p1[5], p1[6], p1[7], X, True, Y1, C1) >= 0:
        return 0, m, Q
    if predict_batch_packed(p2[0], p2[1], p2[2], p2[3], p2[4], p2[5], p2[6], p2[7], X, True, Y2, C2) >= 0:
        return 0, m, Q
    work = np.empty((4, n_out))
    for i in range(n):
        ok, m_next, Q_next = predicted_kalman_update(Y1[i], C1[i], Y2[i], C2[i], Y[i], m, Q, Omega, m1, m2, noise_var,
                                                     work)
        if not ok:
            return i, m, Q
        m = max(m_next, m_floor)
        Q = Q_next
    return n, m, Q


@njit(cache=True)
def predicted_kalman_update(y1, c1, y2, c2, y, m, Q, Omega, m1, m2, noise_var, work):
    """One update of eqs. 10-11 from the two LWPRs' predictions y1, y2 and confidences c1, c2
    at the sample (trained at m1, m2) and the observation y: g, h and Sigma at m
    (``LinearInMassModel.variance_from_conf``), then :func:`kalman_mass_update`, with
    :func:`lwpr_kalman_update`'s operations. ``work`` (4, n_out). Returns (ok, m_next,
    Q_next): ok False (numbers unspecified) where some Sigma is not > 0, or the result or an
    input is not finite."""
    n_out = y.shape[0]
    g, h, w, r = work[0], work[1], work[2], work[3]
    d = m2 - m1
    lam = (m - m1) / (m2 - m1)
    for j in range(n_out):
        h[j] = (y2[j] - y1[j]) / d
        g[j] = y1[j] - m1 * h[j]
        a = (1.0 - lam) * c1[j]
        b = lam * c2[j]
        v = a * a + b * b + noise_var[j]
        if not v > 0.0:
            return False, 0.0, 0.0
        w[j] = h[j] / v
        r[j] = y[j] - g[j]
    P = Q + Omega
    info = 1.0 / P + np.dot(w, h)
    m_next = (np.dot(w, r) + m / P) / info
    Q_next = 1.0 / info
    if not (math.isfinite(m_next) and math.isfinite(Q_next)):
        return False, 0.0, 0.0
    for j in range(n_out):
        if not (math.isfinite(y[j]) and math.isfinite(g[j]) and math.isfinite(h[j])):
            return False, 0.0, 0.0
    return True, m_next, Q_next


@dataclass(frozen=True)
class MassPrior:
    """The prior of a mass estimator: mean m0 and variance Q0 (> 0). Every mass estimator's
    ``set_initial(context, prior)`` takes one (``MassPrior.of(config.control.kalman)``)."""

    m0: float
    Q0: float

    def __post_init__(self):
        if not (np.isfinite(self.m0) and np.isfinite(self.Q0) and self.Q0 > 0):
            raise ValueError(f"a mass prior needs a finite m0 and Q0 > 0, got {self.m0}, {self.Q0}")

    @classmethod
    def of(cls, config: KalmanConfig) -> "MassPrior":
        if config.m0 == -1:
            raise ValueError("control.kalman.m0 is -1 (the task's prior): resolve the config first")
        return cls(float(config.m0), float(config.Q0))


class KalmanMassEstimator(LeafSystem):
    """Mass estimate from y = g + m h (eqs. 10-11); ports in module doc.

    Args:
        n_obs: observation size (3 joint torques, or 5 sensor pads).
        time_step: update period [s] (1 ms in the paper).
        m0, Q0: initial mean and variance (Q0 > 0).
        Omega: transition-noise variance per step (>= 0).
        skip_first: no update at t = 0 (first at t = time_step).
        m_floor: optional lower clip for the estimate (None: none).
        var_floor: optional lower clip for Sigma (None: Sigma <= 0 is an
            error).
        observation_model: optional model with n_in, n_out (= n_obs),
            components(x) and variance_from_conf(c1, c2, m); replaces the
            g, h, variance inputs by an ``x`` input (module docstring).
        period_steps: N, the update every N ``time_step`` on the buffered samples
            (module docstring; needs ``observation_model``); 1: every step.
    """

    def __init__(self, n_obs, time_step=1e-3, m0=DEFAULT_PRIOR_MASS,
                 Q0=KalmanConfig.Q0, Omega=KalmanConfig.Omega,
                 skip_first=True, m_floor=None, var_floor=None,
                 observation_model=None, period_steps=1):
        super().__init__()
        n_obs = int(n_obs)
        if n_obs < 1:
            raise ValueError(f"n_obs must be >= 1, got {n_obs}")
        if not (np.isfinite(time_step) and time_step > 0):
            raise ValueError(f"time_step must be > 0, got {time_step}")
        if not (np.isfinite(m0) and np.isfinite(Q0) and Q0 > 0):
            raise ValueError(f"need finite m0 and Q0 > 0, got {m0}, {Q0}")
        if not (np.isfinite(Omega) and Omega >= 0):
            raise ValueError(f"Omega must be finite and >= 0, got {Omega}")
        if var_floor is not None and not var_floor > 0:
            raise ValueError(f"var_floor must be > 0 or None, got {var_floor}")
        period_steps = period_steps_of(period_steps)
        if period_steps > 1 and observation_model is None:
            raise ValueError("period_steps > 1 needs an observation_model (the g, h, variance inputs "
                             "are evaluated at the update's time only)")
        self.period_steps = int(period_steps)
        self._Omega = float(Omega)
        self._m_floor = None if m_floor is None else float(m_floor)
        self._var_floor = None if var_floor is None else float(var_floor)
        self.time_step = float(time_step)

        self._model = observation_model
        self._fused = observation_model is not None and hasattr(observation_model, "lwpr_pair") \
            and observation_model.lwpr_pair() is not None
        if self._fused:
            self._work = observation_model.work_buffers()
            self._noise_var = np.ascontiguousarray(observation_model.noise_var, dtype=float)
        if observation_model is not None and int(observation_model.n_out) != n_obs:
            raise ValueError(f"observation_model has {observation_model.n_out} "
                             f"outputs, n_obs is {n_obs}")

        self.layout = None if observation_model is None else SampleLayout(
            (("x", int(observation_model.n_in)), ("observation", n_obs)), self.period_steps)
        """The parts of one sample and N (None without an observation_model)."""
        self.g_port = self.h_port = self.variance_port = self.x_port = self.observation_port = None
        self.samples_port = None
        if self.period_steps > 1:
            self.samples_port = self.DeclareVectorInputPort("samples", self.layout.size)
        else:
            self.observation_port = self.DeclareVectorInputPort("observation", n_obs)
            if observation_model is None:
                self.g_port = self.DeclareVectorInputPort("g", n_obs)
                self.h_port = self.DeclareVectorInputPort("h", n_obs)
                self.variance_port = self.DeclareVectorInputPort("variance", n_obs)
            else:
                self.x_port = self.DeclareVectorInputPort("x", int(observation_model.n_in))

        self._m_index = self.DeclareDiscreteState(np.array([float(m0)]))
        self._Q_index = self.DeclareDiscreteState(np.array([float(Q0)]))
        # Offset 0 like the plant's own step (an offset of dt would put the update times
        # (k+1) dt one rounding error away from the plant's k dt grid: measured, in 402 of
        # 5000 steps the filter then ran just after the plant step and took the wrong
        # sample). skip_first makes the t = 0 update a no-op instead.
        self._skip_first = bool(skip_first)
        self._rate = MultiRateUpdates(self, self.time_step, self.period_steps, 0, self._update,
                                      skip_first=self._skip_first)

        self.mass_port = self.DeclareStateOutputPort("mass", self._m_index)
        self.mass_variance_port = self.DeclareStateOutputPort(
            "mass_variance", self._Q_index)

    def set_initial(self, context, prior: MassPrior):
        """Overwrite [m, Q] in a context (this system's) with ``prior`` (a new trial's)."""
        context.get_mutable_discrete_state(self._m_index).SetAtIndex(0, float(prior.m0))
        context.get_mutable_discrete_state(self._Q_index).SetAtIndex(0, float(prior.Q0))
        self._rate.reset(context)

    def _update(self, context, discrete_state):
        if self._skip_first and context.get_time() < 0.5 * self.time_step:
            return  # the update's output starts as a copy of the state: no change
        m = context.get_discrete_state(self._m_index).GetAtIndex(0)
        Q = context.get_discrete_state(self._Q_index).GetAtIndex(0)
        t = context.get_time()
        if self._model is None:
            m, Q = self._general_update(context, t, None, self.observation_port.Eval(context), m, Q)
        elif self.samples_port is None:
            x, y = self.x_port.Eval(context), self.observation_port.Eval(context)
            status = -1
            if self._fused:
                p1, p2, m1, m2 = self._pair()
                out, xn, tmp, qbuf, cbuf = self._work
                status, m_next, Q_next = lwpr_kalman_update(
                    p1, p2, x, y, m, Q, self._Omega, m1, m2, self._noise_var, out, xn, tmp, qbuf, cbuf)
            if status == 0:
                m, Q = (m_next if self._m_floor is None else max(m_next, self._m_floor)), Q_next
            else:
                m, Q = self._general_update(context, t, x, y, m, Q)
        else:
            parts = self._rate.take(context, discrete_state, self.layout, self.samples_port, {})
            X, Y = parts["x"], parts["observation"]
            n, i = X.shape[0], 0
            while i < n:
                if self._fused:
                    p1, p2, m1, m2 = self._pair()
                    taken, m, Q = lwpr_kalman_update_window(
                        p1, p2, X[i:], Y[i:], m, Q, self._Omega, m1, m2, self._noise_var,
                        -math.inf if self._m_floor is None else self._m_floor)
                    i += taken
                    if i == n:
                        break
                # a sample the compiled update cannot take (or no compiled update): the general path
                m, Q = self._general_update(context, self._rate.sample_time(context, i, n), X[i], Y[i], m, Q)
                i += 1
        discrete_state.get_mutable_vector(self._m_index).SetAtIndex(0, m)
        discrete_state.get_mutable_vector(self._Q_index).SetAtIndex(0, Q)

    def _pair(self):
        """The model's LWPR pair, the work space grown if a refit grew the models."""
        p1, p2, m1, m2 = self._model.lwpr_pair()
        if self._work[3].shape[0] < max(pack_capacity(p1), pack_capacity(p2)):
            self._work = self._model.work_buffers()
        return p1, p2, m1, m2

    def _general_update(self, context, t, x, y, m, Q):
        """One update of eqs. 10-11 the Python way (with the guards of the module docstring)
        on the sample (x, y) of time t; returns (m_next, Q_next)."""
        if self._model is None:
            g = self.g_port.Eval(context)
            h = self.h_port.Eval(context)
            var = self.variance_port.Eval(context)
        else:
            g, h, c1, c2 = self._model.components(x)
            var = self._model.variance_from_conf(c1, c2, m)
        # Cheap checks on the hot path (NaN fails every comparison); the
        # full diagnosis only runs when something is wrong.
        if not var.min() > 0:
            if self._var_floor is None or np.isnan(var).any():
                self._raise_bad_inputs(t, y, g, h, var)
            var = np.maximum(var, self._var_floor)
        m_next, Q_next = kalman_mass_update(m, Q, y, g, h, var, self._Omega)
        if not (math.isfinite(m_next) and math.isfinite(Q_next)):
            self._raise_bad_inputs(t, y, g, h, var)
        if self._m_floor is not None:
            m_next = max(m_next, self._m_floor)
        return m_next, Q_next

    def _raise_bad_inputs(self, t, y, g, h, var):
        where = f"KalmanMassEstimator at t={t}"
        for name, arr in (("observation", y), ("g", g), ("h", h),
                          ("variance", var)):
            if np.isnan(arr).any() or (name != "variance"
                                       and not np.isfinite(arr).all()):
                raise RuntimeError(f"{where}: non-finite {name} input {arr}")
        if not var.min() > 0:
            raise RuntimeError(f"{where}: variance must be > 0, got {var} "
                               "(set var_floor to clip)")
        raise RuntimeError(f"{where}: update not finite for inputs y={y}, "
                           f"g={g}, h={h}, variance={var}")
