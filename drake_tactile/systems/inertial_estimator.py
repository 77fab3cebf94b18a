"""Online estimate of the held object's 10 inertial parameters, and its feed-forward.

:class:`InertialParameterEstimator`: a discrete (extended) Kalman filter over the
log-Cholesky parameters theta (:mod:`drake_tactile.inertial`; every theta is a physically
consistent payload), the paper's eqs. 6-8 and 10-11 with a vector state. Measurement
model of the completed step's sample x = (q, v, vdot) and applied torque tau:

    tau = Y(x) pi(theta) + tau_arm(x) + noise,   noise ~ N(0, R),  R = diag(r),     (1)

transition theta_{k+1} = theta_k + eps, eps ~ N(0, Omega) (random walk). One update with
P^- = P + Omega, H = Y(x) d pi / d theta at the linearisation point th_i,

    S = H P^- H^T + R,   K = P^- H^T S^-1,
    theta^+ = theta + K (tau - Y pi(th_i) - tau_arm - H (theta - th_i)),           (2)
    P^+ = (1 - K H) P^- (1 - K H)^T + K R K^T   (Joseph form),

with th_0 = theta (``iterations`` = 1: the extended Kalman filter) and, for more
iterations, th_{i+1} = theta^+ of the previous pass (the iterated EKF, Gauss-Newton on
the posterior mode; it removes the linearisation error of a large innovation, e.g. the
first steps from a far prior).

Prefilter (``prefilter_hz`` > 0): tau, Y(x) and tau_arm(x) are all passed through the same
first-order low-pass y_k = a y_{k-1} + (1 - a) u_k, a = exp(-2 pi f dt) (started at the
first sample; the updates begin after 3 time constants 3 / (2 pi f) of samples, before which
the filtered values still carry the first, noisy ones) before the update. Eq. (1) is linear in pi, so the filtered signals obey it
exactly for a constant pi, while the noise of a measured acceleration (which enters Y
linearly) is averaged: a regression on a noisy regressor is biased towards zero
(errors in variables), and a realistic joint acceleration, a filtered double difference of
quantised encoders, is noisy. R is left at the per-sample value (the filtered residuals are
correlated over ~1/(2 pi f): the information of the raw samples, roughly).

Multi-rate (``period_steps`` N > 1): the update runs every N dt on the N samples since the
last one, read from one ``samples`` input (N 12, newest first, each [x, tau];
systems/sample_buffer.py keeps them in C++) instead of ``x`` and ``tau``: the per-step
filter's updates on the samples since the last update in turn, in one callback (the
regressor's Drake kinematics per sample, the compiled EKF update per sample, the Context
read and written once), so at every update the state is the per-step filter's, and it holds
between updates. The prefilter's warm-up and the max(N, 50) steps after it update one by one
(:class:`~drake_tactile.systems.sample_buffer.MultiRateUpdates`).

Ports:
    inputs:   x     (9)   measured q, v, vdot of the arm's completed step (the step
                          measurement's ``x``)
              tau   (3)   the torque measured during that step [N m]
              (samples (N 12) instead of both, with ``period_steps`` N > 1)
    outputs:  pi    (10)  pi(theta), from state (``drake_tactile.inertial.PI_NAMES``)
              mass  (1)   pi[0], from state
              theta (10)  from state
              covariance (100) P, row-major, from state
              mass_variance (1)  (dm/dalpha)^2 P[alpha, alpha] = (2 m)^2 P_00, the
                          linearised variance of the mass, from state

Discrete state: five groups, [theta], [P] (flattened), [pi], [mass], [mass variance],
updated every
``time_step`` by a periodic event at offset 0 (the plant's grid); with ``skip_first`` the
update at t = 0 is a no-op (no completed step yet), as in
:class:`~drake_tactile.systems.kalman.KalmanMassEstimator`. The outputs are state output
ports (no direct feedthrough): the estimate updated at t_k feeds the feed-forward from
t_k on.

:class:`InertialFeedforward`: tau_ff = Y(x_d) pi + tau_arm(x_d), Drake's inverse dynamics
of the arm with the payload pi at the desired state; inputs ``x_desired`` (9), ``pi`` (10),
output ``tau`` (3). Along a known desired path, :func:`make_planned_inertial_feedforward`
gives the same torque with no Python in the loop: Y(x_d[k]) and tau_arm(x_d[k]) computed
before the run and played back by a ``TrajectoryAffineSystem`` (tau = tau_arm_k + Y_k pi),
or, for a payload of a fixed shape scaled by a mass input, tau = tau_arm_k + m Y_k pi_1.
"""

from __future__ import annotations

import math

from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import BasicVector, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import TrajectoryAffineSystem
from pydrake.trajectories import PiecewisePolynomial

from drake_tactile import _grasp_kernels as _kernels
from drake_tactile.config import SceneConfig
from drake_tactile.inertial import pi_from_theta, sphere_pi, theta_from_pi
from drake_tactile.payload_regressor import PayloadRegressor
from drake_tactile.systems.sample_buffer import MultiRateUpdates, SampleLayout, period_steps_of

DEFAULT_THETA_STD = np.array([1.0, 0.5, 0.5, 0.5, 0.005, 0.005, 0.005, 0.01, 0.01, 0.01])
"""Prior std of theta: alpha and d_i (dimensionless: a factor e^(2 std) on the mass, e^std
on the size), s_ij [m] (skew of the shape) and t_i [m] (the centre of mass): an object the
size of the gripper (a few cm) held near its centre."""
DEFAULT_OMEGA = np.array([1e-6] + [1e-10] * 9)
"""Random-walk variance of theta per step: the mass may drift (alpha std 1e-3 a step,
0.2 % of the mass), the shape and centre of mass barely (1e-5 a step)."""


def ekf_update(theta, P, tau, Y, tau_arm, r, Omega, iterations: int = 1, linearization_tol: float = 0.1,
               outlier_nis: float | None = None):
    """One (iterated) EKF update, eq. (2) of the module docstring; returns (theta, P).

    theta (10), P (10, 10), tau and tau_arm (3), Y (3, 10), r (3) the measurement
    variance diagonal, Omega (10) or (10, 10) the random-walk covariance.
    ``iterations``: at most this many linearisation passes; after each pass but the
    last, the measurement's linearisation error at the new estimate,
    Y (pi(th+) - pi(th) - dpi/dtheta (th+ - th)), is compared with the noise: when every
    joint's is below ``linearization_tol`` sqrt(r) the update stops (the common case
    once converged: one pass and one pi evaluation).
    ``outlier_nis``: if given, a sample whose normalised innovation squared
    e^T S^-1 e (chi^2 with 3 degrees of freedom for a consistent filter) exceeds it is
    down-weighted: its R is scaled by NIS / outlier_nis (a Huber-like robust update,
    against the unmodelled grip transients a rigid payload model cannot explain).
    Compiled: :func:`drake_tactile._grasp_kernels.ekf_update_into`."""
    theta_out, P_out, pi_out = np.empty(10), np.empty((10, 10)), np.empty(10)
    omega = np.diag(Omega) if np.ndim(Omega) == 1 else Omega
    _kernels.ekf_update_into(*(np.ascontiguousarray(a, dtype=float) for a in (theta, P, tau, Y, tau_arm, r, omega)),
                             int(iterations), float(linearization_tol),
                             -1.0 if outlier_nis is None else float(outlier_nis), theta_out, P_out, pi_out)
    return theta_out, P_out


def default_prior(mass: float = 0.0175, radius: float = 0.03):
    """(theta0, P0): a solid sphere of ``mass`` centred at the grasp frame, with
    :data:`DEFAULT_THETA_STD`."""
    return theta_from_pi(sphere_pi(mass, radius)), np.diag(DEFAULT_THETA_STD**2)


def _as_cov(value, n, name):
    value = np.asarray(value, dtype=float)
    if value.ndim == 1:
        if value.shape != (n,):
            raise ValueError(f"{name} must have {n} entries or be ({n}, {n}), got {value.shape}")
        value = np.diag(value)
    if value.shape != (n, n) or not np.all(np.isfinite(value)):
        raise ValueError(f"{name} must be a finite ({n}, {n}) matrix, got shape {value.shape}")
    if np.linalg.eigvalsh(0.5 * (value + value.T))[0] < 0:
        raise ValueError(f"{name} must be positive semi-definite")
    return 0.5 * (value + value.T)


@dataclass(frozen=True)
class InertialPrior:
    """The prior of :class:`InertialParameterEstimator`: theta0 (10, log-Cholesky), its
    covariance P0 (a variance, a diagonal or a 10 x 10 matrix), and optionally pi0, the
    prior's pi exactly as given (reported until the first update; it must agree with
    pi(theta0) to 1e-9 relative)."""

    theta0: object
    P0: object
    pi0: object = None


class InertialParameterEstimator(LeafSystem):
    """The EKF over theta (module docstring).

    Args:
        regressor: a :class:`~drake_tactile.payload_regressor.PayloadRegressor` (default: one for
            ``scene_config``).
        time_step: update period [s].
        theta0, P0: prior mean (10) and covariance ((10, 10), or its diagonal);
            default :func:`default_prior`.
        Omega: random-walk covariance per step ((10,) diagonal or (10, 10));
            default :data:`DEFAULT_OMEGA`.
        tau_var: measurement variance per joint [N^2 m^2] (scalar or 3), > 0.
        skip_first: no update at t = 0.
        iterations: at most this many linearisation passes per update (1: the EKF);
            see :func:`ekf_update` (default 5: a large innovation, e.g. the first
            samples after the prior or a jump in mass, is followed to the posterior
            mode instead of overshooting through e^(2 alpha)).
        linearization_tol: :func:`ekf_update`'s stopping test.
        outlier_nis: :func:`ekf_update`'s robust down-weighting threshold (None: off).
        prefilter_hz: cutoff [Hz] of the low-pass on tau, Y and tau_arm (module docstring;
            0: off).
    """

    def __init__(self, regressor: PayloadRegressor | None = None, *, scene_config: SceneConfig | None = None,
                 time_step: float = 1e-3, theta0=None, P0=None, Omega=None, tau_var=1e-8,
                 skip_first: bool = True, iterations: int = 5,
                 linearization_tol: float = 0.1, outlier_nis: float | None = None,
                 prefilter_hz: float = 0.0, period_steps: int = 1):
        super().__init__()
        self.period_steps = period_steps_of(period_steps)
        self.layout = SampleLayout((("x", 9), ("tau", 3)), self.period_steps)
        if not (np.isfinite(time_step) and time_step > 0):
            raise ValueError(f"time_step must be > 0, got {time_step}")
        if int(iterations) < 1:
            raise ValueError(f"iterations must be >= 1, got {iterations}")
        r = np.broadcast_to(np.asarray(tau_var, dtype=float), (3,)).copy()
        if not (np.all(np.isfinite(r)) and np.all(r > 0)):
            raise ValueError(f"tau_var must be finite and > 0, got {tau_var!r}")
        self.regressor = regressor if regressor is not None else PayloadRegressor(scene_config)
        t0, p0 = default_prior()
        theta0 = t0 if theta0 is None else np.asarray(theta0, dtype=float)
        if theta0.shape != (10,) or not np.all(np.isfinite(theta0)):
            raise ValueError(f"theta0 must be 10 finite numbers, got {theta0!r}")
        # The default prior's pi exactly (pi(theta0) equals it to rounding).
        pi_prior = sphere_pi(0.0175) if np.array_equal(theta0, t0) else pi_from_theta(theta0)
        P0 = p0 if P0 is None else _as_cov(P0, 10, "P0")
        self._Omega = _as_cov(DEFAULT_OMEGA if Omega is None else Omega, 10, "Omega")
        self._r = r
        self._iterations = int(iterations)
        self._lin_tol = float(linearization_tol)
        self._outlier_nis = None if outlier_nis is None else float(outlier_nis)
        if not (np.isfinite(prefilter_hz) and prefilter_hz >= 0):
            raise ValueError(f"prefilter_hz must be finite and >= 0, got {prefilter_hz}")
        self._pf_a = float(np.exp(-2 * np.pi * prefilter_hz * time_step)) if prefilter_hz > 0 else None
        # Updates start once the filter has seen 3 time constants of samples.
        self._pf_warmup = int(np.ceil(3.0 / (2 * np.pi * prefilter_hz * time_step))) if prefilter_hz > 0 else 0
        if self._outlier_nis is not None and not self._outlier_nis > 0:
            raise ValueError(f"outlier_nis must be > 0 or None, got {outlier_nis}")
        self._skip_first = bool(skip_first)
        self.time_step = float(time_step)

        self.x_port = self.tau_port = self.samples_port = None
        if self.period_steps > 1:
            self.samples_port = self.DeclareVectorInputPort("samples", self.layout.size)
        else:
            self.x_port = self.DeclareVectorInputPort("x", 9)
            self.tau_port = self.DeclareVectorInputPort("tau", 3)
        pi0 = pi_prior
        self._theta_index = self.DeclareDiscreteState(theta0)
        self._P_index = self.DeclareDiscreteState(P0.ravel())
        self._pi_index = self.DeclareDiscreteState(pi0)
        self._mass_index = self.DeclareDiscreteState(pi0[:1])
        self._mass_var_index = self.DeclareDiscreteState(np.array([(2.0 * pi0[0]) ** 2 * P0[0, 0]]))
        # Prefilter memory: [Y (30), tau_arm (3), tau (3), samples seen (1)].
        self._pf_index = self.DeclareDiscreteState(np.zeros(37)) if self._pf_a is not None else None
        self._rate = MultiRateUpdates(self, self.time_step, self.period_steps, self._pf_warmup,
                                      self._update, skip_first=self._skip_first)
        self.pi_port = self.DeclareStateOutputPort("pi", self._pi_index)
        self.mass_port = self.DeclareStateOutputPort("mass", self._mass_index)
        self.theta_port = self.DeclareStateOutputPort("theta", self._theta_index)
        self.covariance_port = self.DeclareStateOutputPort("covariance", self._P_index)
        self.mass_variance_port = self.DeclareStateOutputPort("mass_variance", self._mass_var_index)

    def set_initial(self, context, prior: InertialPrior) -> None:
        """Overwrite the filter's state in ``context`` (this system's context) with
        ``prior``; its pi0 (pi(theta0) where not given) is reported on ``pi`` and ``mass``
        until the first update (pi(theta0) equals a given pi0 to rounding only: m = e^(2 alpha))."""
        theta0, P0, pi0 = prior.theta0, prior.P0, prior.pi0
        theta0 = np.asarray(theta0, dtype=float)
        if theta0.shape != (10,) or not np.all(np.isfinite(theta0)):
            raise ValueError(f"theta0 must be 10 finite numbers, got {theta0!r}")
        P0 = _as_cov(P0, 10, "P0")
        from_theta = pi_from_theta(theta0)
        if pi0 is None:
            pi0 = from_theta
        else:
            pi0 = np.asarray(pi0, dtype=float)
            if pi0.shape != (10,) or np.abs(pi0 - from_theta).max() > 1e-9 * np.abs(from_theta).max():
                raise ValueError(f"pi0 {pi0!r} is not pi(theta0) {from_theta!r}")
        context.get_mutable_discrete_state(self._theta_index).SetFromVector(theta0)
        context.get_mutable_discrete_state(self._P_index).SetFromVector(P0.ravel())
        context.get_mutable_discrete_state(self._pi_index).SetFromVector(pi0)
        context.get_mutable_discrete_state(self._mass_index).SetFromVector(pi0[:1])
        context.get_mutable_discrete_state(self._mass_var_index).SetAtIndex(0, (2.0 * pi0[0]) ** 2 * P0[0, 0])
        if self._pf_index is not None:
            context.get_mutable_discrete_state(self._pf_index).SetFromVector(np.zeros(37))
        self._rate.reset(context)

    def _update(self, context, discrete_state):
        if self._skip_first and context.get_time() < 0.5 * self.time_step:
            return
        parts = self._rate.take(context, discrete_state, self.layout, self.samples_port,
                                {"x": self.x_port, "tau": self.tau_port})
        X, TAU = parts["x"], parts["tau"]
        theta = context.get_discrete_state(self._theta_index).get_value()
        P = context.get_discrete_state(self._P_index).get_value().reshape(10, 10)
        memory = None if self._pf_a is None else context.get_discrete_state(self._pf_index).get_value()
        pi = P_new = None
        n = X.shape[0]
        for i in range(n):
            x, tau = X[i], TAU[i]
            if not math.isfinite(x.sum() + tau.sum()):
                raise RuntimeError(f"InertialParameterEstimator at t={self._time(context, i, n)}: non-finite input "
                                   f"x={x}, tau={tau}")
            Y, tau_arm = self.regressor.regressor(x)
            if memory is not None:
                u = np.concatenate([Y.ravel(), tau_arm, tau])
                f = u if memory[36] == 0.0 else self._pf_a * memory[:36] + (1.0 - self._pf_a) * u
                memory = np.append(f, memory[36] + 1.0)
                if memory[36] < self._pf_warmup:
                    continue  # the filter still remembers its first samples: no update yet
                Y, tau_arm, tau = f[:30].reshape(3, 10), f[30:33], f[33:36]
            theta_new, P_new, pi = np.empty(10), np.empty((10, 10)), np.empty(10)
            _kernels.ekf_update_into(theta, P, tau, Y, tau_arm, self._r, self._Omega, self._iterations,
                                     self._lin_tol, -1.0 if self._outlier_nis is None else self._outlier_nis,
                                     theta_new, P_new, pi)
            if not math.isfinite(theta_new.sum() + P_new.sum()):
                raise RuntimeError(f"InertialParameterEstimator at t={self._time(context, i, n)}: update not "
                                   f"finite (theta={theta}, x={x}, tau={tau})")
            theta, P = theta_new, P_new
        if memory is not None:
            discrete_state.get_mutable_vector(self._pf_index).SetFromVector(memory)
        if pi is None:
            return  # no sample past the prefilter's warm-up: the estimate stays
        discrete_state.get_mutable_vector(self._theta_index).SetFromVector(theta)
        discrete_state.get_mutable_vector(self._P_index).SetFromVector(P.ravel())
        discrete_state.get_mutable_vector(self._pi_index).SetFromVector(pi)
        discrete_state.get_mutable_vector(self._mass_index).SetAtIndex(0, pi[0])
        discrete_state.get_mutable_vector(self._mass_var_index).SetAtIndex(0, (2.0 * pi[0]) ** 2 * P[0, 0])

    def _time(self, context, i, n):
        """The time of sample i of the n this update takes."""
        return self._rate.sample_time(context, i, n)


class InertialFeedforward(LeafSystem):
    """tau = Y(x_d) pi + tau_arm(x_d) (module docstring); inputs ``x_desired`` (9), ``pi``
    (10), output ``tau`` (3) [N m]. ``regressor`` default: one for ``scene_config``."""

    def __init__(self, regressor: PayloadRegressor | None = None, *, scene_config: SceneConfig | None = None):
        super().__init__()
        self.regressor = regressor if regressor is not None else PayloadRegressor(scene_config)
        self.x_port = self.DeclareVectorInputPort("x_desired", 9)
        self.pi_port = self.DeclareVectorInputPort("pi", 10)
        self.tau_port = self.DeclareVectorOutputPort(
            "tau", BasicVector(3), self._calc,
            prerequisites_of_calc={self.x_port.ticket(), self.pi_port.ticket()})

    def _calc(self, context, output):
        output.SetFromVector(self.regressor.torque(self.x_port.Eval(context), self.pi_port.Eval(context)))


def make_planned_inertial_feedforward(regressor: PayloadRegressor, x_samples, time_step: float, unit_payload=None):
    """:class:`InertialFeedforward` along a known desired path, in C++ (module docstring).

    ``x_samples`` (n, 9): the desired (q, v, vdot) at t_k = k ``time_step`` (row
    round(t / dt) is used during step k; the last row holds after). Returns a ``Diagram``
    with output ``tau`` (3) and input ``pi`` (10), or, with ``unit_payload`` (the pi of the
    payload at unit mass, e.g. ``sphere_pi(1.0)``), input ``mass`` (1):
    tau = tau_arm(x_d) + m Y(x_d) unit_payload.
    """
    X = np.atleast_2d(np.asarray(x_samples, dtype=float))
    if X.ndim != 2 or X.shape[1] != 9 or X.shape[0] < 1:
        raise ValueError(f"x_samples must have shape (n, 9), got {X.shape}")
    if not time_step > 0:
        raise ValueError("time_step must be > 0")
    Y, tau_arm = regressor.regressor_batch(X)
    if unit_payload is not None:
        p1 = np.asarray(unit_payload, dtype=float)
        if p1.shape != (10,):
            raise ValueError("unit_payload must be 10 numbers (pi at unit mass)")
        Y = Y @ p1[:, None]
    n_u = Y.shape[2]
    breaks = (np.arange(X.shape[0] + 1) - 0.5) * float(time_step)
    # ZeroOrderHold samples: matrices stacked along the last axis.
    D = PiecewisePolynomial.ZeroOrderHold(breaks, [m for m in np.concatenate([Y, Y[-1:]])])
    y0 = PiecewisePolynomial.ZeroOrderHold(breaks, np.vstack([tau_arm, tau_arm[-1:]]).T)

    def empty(rows, cols):
        return PiecewisePolynomial(np.zeros((rows, cols)))

    affine = TrajectoryAffineSystem(empty(0, 0), empty(0, n_u), empty(0, 1), empty(3, 0), D, y0, 0.0)
    builder = DiagramBuilder()
    builder.AddNamedSystem("tau_arm_plus_Y_pi", affine)
    builder.ExportInput(affine.get_input_port(), "pi" if unit_payload is None else "mass")
    builder.ExportOutput(affine.get_output_port(), "tau")
    diagram = builder.Build()
    diagram.set_name("planned_inertial_feedforward")
    return diagram
