"""LeafSystem evaluating a linear-in-mass model y = g(x) + m h(x).

Base of the torque map (eq. 9) and the sensor map (eq. 14); see
``drake_tactile.linear_in_mass`` for g, h and the variance formula.

Ports (n_in = model.n_in, e.g. 9 = (q, v, vdot) of 3 joints; n_out =
model.n_out):

    inputs:   x         (n_in)   state and acceleration (rad, rad/s, rad/s^2)
              mass      (1)      object mass m (the paper's mass units)
    outputs:  <name>    (n_out)  y = g(x) + m h(x)
              g         (n_out)  y at zero mass
              h         (n_out)  dy/dm
              variance  (n_out)  Sigma diagonal at (x, m):
                                 (1-l)^2 c1^2 + l^2 c2^2 + noise_var,
                                 l = (m - m1)/(m2 - m1)

All outputs are direct feedthrough (no state). The regressors are evaluated
once per change of ``x``: (g, h, c1, c2) live in a cache entry whose only
prerequisite is the ``x`` input, so the four outputs share one prediction
and a change of ``mass`` alone costs no regression.

Along a known path: :func:`make_planned_map` is the main output y = g + m h for
an x that is a known function of time (the desired trajectory), with g(x_k),
h(x_k) computed before the run for every control step k and played back as
the zero-order-hold D(t) = h, y0(t) = g of a stateless Drake
``TrajectoryAffineSystem`` (y = y0(t) + D(t) u with u = m: g + h m, the same
floating-point operations as :meth:`LinearInMassMap._calc_y`), so the loop
runs no Python and no regression for it.
"""

import numpy as np

from pydrake.common.value import AbstractValue
from pydrake.systems.framework import DiagramBuilder, LeafSystem, ValueProducer
from pydrake.systems.primitives import TrajectoryAffineSystem
from pydrake.trajectories import PiecewisePolynomial


class LinearInMassMap(LeafSystem):
    """y = g(x) + m h(x) with its observation variance; ports in module doc.

    Args:
        model: a ``LinearInMassModel`` (or anything with n_in, n_out,
            components(x) -> (g, h, c1, c2), variance_from_conf(c1, c2, m)).
        output_name: name of the main output port ("tau", "s", ...).
    """

    def __init__(self, model, output_name="y"):
        super().__init__()
        if output_name in ("g", "h", "variance"):
            raise ValueError(f"output_name {output_name!r} clashes with a "
                             "fixed output port name")
        self._model = model
        n_in, n_out = int(model.n_in), int(model.n_out)
        self._n_out = n_out
        self.x_port = self.DeclareVectorInputPort("x", n_in)
        self.mass_port = self.DeclareVectorInputPort("mass", 1)
        self._terms = self.DeclareCacheEntry(
            "g, h, c1, c2 at x",
            ValueProducer(
                allocate=AbstractValue.Make((np.zeros(n_out),) * 4).Clone,
                calc=self._calc_terms),
            {self.x_port.ticket()})
        terms_and_mass = {self._terms.ticket(), self.mass_port.ticket()}
        self.y_port = self.DeclareVectorOutputPort(
            output_name, n_out, self._calc_y,
            prerequisites_of_calc=terms_and_mass)
        self.g_port = self.DeclareVectorOutputPort(
            "g", n_out, self._calc_g,
            prerequisites_of_calc={self._terms.ticket()})
        self.h_port = self.DeclareVectorOutputPort(
            "h", n_out, self._calc_h,
            prerequisites_of_calc={self._terms.ticket()})
        self.variance_port = self.DeclareVectorOutputPort(
            "variance", n_out, self._calc_variance,
            prerequisites_of_calc=terms_and_mass)

    @property
    def model(self):
        return self._model

    def _calc_terms(self, context, value):
        x = self.x_port.Eval(context)
        value.set_value(self._model.components(x))   # (g, h, c1, c2)

    def _eval_terms(self, context):
        return self._terms.Eval(context)

    def _mass(self, context):
        return float(self.mass_port.Eval(context)[0])

    def _calc_y(self, context, output):
        g, h = self._eval_terms(context)[:2]
        output.SetFromVector(g + self._mass(context) * h)

    def _calc_g(self, context, output):
        output.SetFromVector(self._eval_terms(context)[0])

    def _calc_h(self, context, output):
        output.SetFromVector(self._eval_terms(context)[1])

    def _calc_variance(self, context, output):
        c1, c2 = self._eval_terms(context)[2:]
        output.SetFromVector(
            self._model.variance_from_conf(c1, c2, self._mass(context)))


def make_planned_map(model, x_samples, time_step, output_name="y"):
    """The main output of a :class:`LinearInMassMap` at x = x_samples[k] during control step
    k (t in [(k - 1/2) dt, (k + 1/2) dt), so row round(t / dt); the last row holds after).

    Returns a ``Diagram`` with input ``mass`` (1) and output ``output_name`` (model.n_out),
    equal bit for bit to a LinearInMassMap whose ``x`` input reads x_samples[k] at t_k
    (tests/test_torque_map.py). ``x_samples``: (n_steps, model.n_in), e.g. the desired
    (q_d, v_d, a_d) sampled at t_k = k dt from the same TrajectorySource the map would read.
    """
    X = np.atleast_2d(np.asarray(x_samples, dtype=float))
    if X.shape[1] != int(model.n_in) or X.shape[0] < 1:
        raise ValueError(f"x_samples must have shape (n, {model.n_in}), got {X.shape}")
    if not time_step > 0:
        raise ValueError("time_step must be > 0")
    n_out = int(model.n_out)
    G = np.empty((X.shape[0], n_out))
    H = np.empty((X.shape[0], n_out))
    for k, x in enumerate(X):   # the very call LinearInMassMap makes (no batch shortcut)
        G[k], H[k] = model.components(x)[:2]
    breaks = (np.arange(X.shape[0] + 1) - 0.5) * float(time_step)

    def zoh(values):
        return PiecewisePolynomial.ZeroOrderHold(breaks, np.vstack([values, values[-1:]]).T)

    def empty(rows, cols):
        return PiecewisePolynomial(np.zeros((rows, cols)))

    # No state (A, B, f0, C empty): y = y0(t) + D(t) u = g_k + h_k m.
    affine = TrajectoryAffineSystem(empty(0, 0), empty(0, 1), empty(0, 1), empty(n_out, 0), zoh(H), zoh(G), 0.0)
    builder = DiagramBuilder()
    builder.AddNamedSystem("g_plus_h_m", affine)
    builder.ExportInput(affine.get_input_port(), "mass")
    builder.ExportOutput(affine.get_output_port(), output_name)
    diagram = builder.Build()
    diagram.set_name(f"planned_{output_name}_map")
    return diagram
