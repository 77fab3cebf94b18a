"""The Kalman mass estimator (eqs. 10-11) linearised about the planned path, in C++.

The exact filter (:class:`~drake_tactile.systems.kalman.KalmanMassEstimator` with an
``observation_model``) evaluates the learned map y = g(x) + m h(x) at the *measured*
sample x_k of every step: one Python callback a step, which dominates the test loop's cost
(benchmarks/step_cost.py). Here the map is expanded to first order about the *desired*
sample x_d[k], known before the run:

    g(x_k) ~ g_k + G_k dx,   h(x_k) ~ h_k + H_k dx,   dx = x_k - x_d[k],

with g_k, h_k, G_k = dg/dx, H_k = dh/dx and the two confidence bounds c1_k, c2_k computed
once along the plan (LWPR's analytic Jacobians, ``LinearInMassModel.jacobians``). The
update itself is unchanged: Sigma_j(m) = (1 - l)^2 c1_j^2 + l^2 c2_j^2 + noise_var_j,
l = (m - m1)/(m2 - m1) at the current estimate, then eqs. 10-11. The error is second
order in the tracking error dx (the residual of the expansion), which is small in closed
loop; tests/test_linearized_kalman.py checks one update against the exact filter at a
measured x near the plan, and docs/defaults.md compares whole trials
(``control.estimator``).

Built from Drake's own systems (no Python per step): a zero-order-hold ``TrajectorySource``
of the per-step coefficients, a ``Multiplexer`` and a discrete ``SymbolicVectorSystem``
with state [m, Q]. The update at t_{k+1} uses sample k (the station's arm.sample convention) and
coefficients of x_d[k]; the update at t = 0 leaves the state alone (no completed step).

Ports: inputs ``observation`` (n_obs), ``x`` (n_in, the measured sample); outputs
``mass`` and ``mass_variance`` (1 each, from state, no direct feedthrough).
"""

import hashlib

import numpy as np
from pydrake.symbolic import MakeVectorVariable, Variable
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import Demultiplexer, Multiplexer, SymbolicVectorSystem, TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from drake_tactile.systems.kalman import MassPrior


_PLAN_CACHE: dict = {}


def plan_coefficients(model, x_plan):
    """Per-step coefficient rows along ``x_plan`` (n_steps, n_in): for row k, the
    concatenation [x_d, g, G (row-major), h, H (row-major), c1^2, c2^2] at x_plan[k].

    Memoised per (model object, plan) in the process (~0.3-0.8 s to compute; a test run's
    trials of one trajectory share it)."""
    X = np.atleast_2d(np.asarray(x_plan, dtype=float))
    if X.shape[1] != model.n_in:
        raise ValueError(f"x_plan must have shape (n, {model.n_in}), got {X.shape}")
    key = (id(model), X.shape, hashlib.sha1(X.tobytes()).hexdigest())
    cached = _PLAN_CACHE.get(key)
    if cached is not None and cached[0] is model:
        return cached[1]
    if len(_PLAN_CACHE) >= 16:
        _PLAN_CACHE.clear()
    table = _plan_coefficients(model, X)
    _PLAN_CACHE[key] = (model, table)
    return table


def _plan_coefficients(model, X):
    g, h, c1, c2 = model.components_batch(X)
    G, H = model.jacobians_batch(X)
    n = len(X)
    return np.hstack([X, g, G.reshape(n, -1), h, H.reshape(n, -1), c1 * c1, c2 * c2])


def _update_expressions(n_in, n_out, m1, m2, noise_var, Omega):
    """The symbolic state, input and next-state expressions of the filter."""
    m, Q = Variable("m"), Variable("Q")
    n_coef = n_in + n_out * (2 + 2 * n_in + 2) + 1
    u = MakeVectorVariable(n_out + n_in + n_coef, "u")
    y, x = u[:n_out], u[n_out:n_out + n_in]
    c = u[n_out + n_in:]
    i = 0

    def take(k):
        nonlocal i
        out = c[i:i + k]
        i += k
        return out

    x_d, g, G = take(n_in), take(n_out), take(n_out * n_in).reshape(n_out, n_in)
    h, H = take(n_out), take(n_out * n_in).reshape(n_out, n_in)
    c1sq, c2sq, active = take(n_out), take(n_out), take(1)[0]
    # Plain Python sums over the symbolic entries (numpy's object-array arithmetic on
    # pydrake Variables raises spurious floating-point warnings).
    dx = [x[i] - x_d[i] for i in range(n_in)]

    def dot(row):
        return sum((row[i] * dx[i] for i in range(1, n_in)), row[0] * dx[0])

    lam = (m - m1) / (m2 - m1)
    P = Q + Omega
    info, b = 1.0 / P, m / P
    for j in range(n_out):
        hj = h[j] + dot(H[j])
        rj = y[j] - g[j] - dot(G[j])
        var = (1.0 - lam) ** 2 * c1sq[j] + lam ** 2 * c2sq[j] + float(noise_var[j])
        info = info + hj * hj / var
        b = b + hj * rj / var
    m_next = active * (b / info) + (1.0 - active) * m
    Q_next = active * (1.0 / info) + (1.0 - active) * Q
    return [m, Q], u, [m_next, Q_next], n_coef


class LinearizedKalman(Diagram):
    """The linearised filter's diagram (:func:`make_linearized_kalman`), with the mass
    estimators' ``set_initial(context, prior)``."""

    def set_initial(self, context, prior: MassPrior) -> None:
        """Sets [m, Q] in ``context`` (this diagram's own) to ``prior``. Required before a
        run: a SymbolicVectorSystem's default state is 0."""
        kf = self.GetSubsystemByName("update")
        self.GetMutableSubsystemContext(kf, context).SetDiscreteState(np.array([prior.m0, prior.Q0]))


def make_linearized_kalman(model, x_plan, time_step, Omega) -> LinearizedKalman:
    """The linearised filter (module docstring) as a Diagram; ``x_plan[k]`` is the desired
    sample of step k (k = 0 .. n - 1; after the last row the last coefficients hold). Set
    the prior with its ``set_initial``."""
    if not (np.isfinite(Omega) and Omega >= 0):
        raise ValueError(f"Omega must be finite and >= 0, got {Omega}")
    dt = float(time_step)
    n_in, n_out = int(model.n_in), int(model.n_out)
    coef = plan_coefficients(model, x_plan)
    # Update at t_{k+1} (row k + 1 of the source) uses the coefficients of x_plan[k];
    # row 0 (t = 0) is inactive.
    rows = np.vstack([np.zeros((1, coef.shape[1])), coef])
    active = np.r_[0.0, np.ones(coef.shape[0])]
    table = np.hstack([rows, active[:, None]])
    breaks = (np.arange(table.shape[0] + 1) - 0.5) * dt
    state, u, dynamics, n_coef = _update_expressions(n_in, n_out, model.m1, model.m2, model.noise_var, float(Omega))
    assert n_coef == table.shape[1]
    builder = DiagramBuilder()
    source = builder.AddNamedSystem("plan_coefficients", TrajectorySource(
        PiecewisePolynomial.ZeroOrderHold(breaks, np.vstack([table, table[-1:]]).T)))
    mux = builder.AddNamedSystem("inputs", Multiplexer([n_out, n_in, n_coef]))
    kf = builder.AddNamedSystem("update", SymbolicVectorSystem(
        state=state, input=u, dynamics=dynamics, output=state, time_period=dt))
    split = builder.AddNamedSystem("outputs", Demultiplexer([1, 1]))
    builder.Connect(source.get_output_port(), mux.get_input_port(2))
    builder.Connect(mux.get_output_port(), kf.get_input_port())
    builder.Connect(kf.get_output_port(), split.get_input_port())
    builder.ExportInput(mux.get_input_port(0), "observation")
    builder.ExportInput(mux.get_input_port(1), "x")
    builder.ExportOutput(split.get_output_port(0), "mass")
    builder.ExportOutput(split.get_output_port(1), "mass_variance")
    diagram = LinearizedKalman()
    builder.BuildInto(diagram)
    diagram.set_name("kalman_linearized")
    return diagram
