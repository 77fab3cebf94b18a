"""The structured direct map in the loop: tau_ff = mu_0(x_d) + T(q_d) (s + r s_dot) (drake_tactile/structured_direct.py).

At test both parts are functions of the desired path, known before the run: mu_0(x_d(t))
and T(q_d(t)) are evaluated at every control step beforehand, and the feed-forward is a
``TrajectoryAffineSystem`` without state, y = D(t) [s; s_dot] + y0(t) with D = [T, r T](q_d),
y0 = mu_0(x_d) held over each step (zero-order hold); s_dot is the model's rate filter on
the readings (a ``LinearSystem``: the backward difference, optionally low-passed), started
at the trial's first reading by :func:`reset_rate_filter`. No Python runs in the loop.

Ports: input ``s`` (5, the pad readings), output ``tau`` (3).
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import Multiplexer, PassThrough, TrajectoryAffineSystem
from pydrake.trajectories import PiecewisePolynomial


def make_planned_structured_direct(model, x_samples, time_step: float):
    """The feed-forward of ``model`` (a :class:`~drake_tactile.structured_direct.StructuredDirectModel`)
    along ``x_samples`` (n, 9), the desired (q, v, vdot) at t_k = k ``time_step`` (row k
    holds during step k; the last row after the end). Returns a ``Diagram`` with input ``s``
    and output ``tau``."""
    X = np.atleast_2d(np.asarray(x_samples, dtype=float))
    if X.ndim != 2 or X.shape[1] != 9 or X.shape[0] < 1:
        raise ValueError(f"x_samples must have shape (n, 9), got {X.shape}")
    if not time_step > 0:
        raise ValueError("time_step must be > 0")
    y0 = np.asarray(model.arm.predict(X)).reshape(len(X), -1)
    T = model.tactile_matrices(X[:, :3])
    n_out, n_s = T.shape[1], T.shape[2]
    TD = np.concatenate([T, model.rate_weight * T], axis=2)
    breaks = (np.arange(X.shape[0] + 1) - 0.5) * float(time_step)
    D = PiecewisePolynomial.ZeroOrderHold(breaks, [m for m in np.concatenate([TD, TD[-1:]])])
    Y0 = PiecewisePolynomial.ZeroOrderHold(breaks, np.vstack([y0, y0[-1:]]).T)

    def empty(rows, cols):
        return PiecewisePolynomial(np.zeros((rows, cols)))

    builder = DiagramBuilder()
    affine = builder.AddNamedSystem("mu0_plus_T_s", TrajectoryAffineSystem(
        empty(0, 0), empty(0, 2 * n_s), empty(0, 1), empty(n_out, 0), D, Y0, 0.0))
    rate = builder.AddNamedSystem("s_dot", model.rate_filter(n_s))
    both = builder.AddNamedSystem("s_and_s_dot", Multiplexer([n_s, n_s]))
    split = builder.AddNamedSystem("s", PassThrough(n_s))
    builder.Connect(split.get_output_port(), both.get_input_port(0))
    builder.Connect(split.get_output_port(), rate.get_input_port())
    builder.Connect(rate.get_output_port(), both.get_input_port(1))
    builder.Connect(both.get_output_port(), affine.get_input_port())
    builder.ExportInput(split.get_input_port(), "s")
    builder.ExportOutput(affine.get_output_port(), "tau")
    diagram = builder.Build()
    diagram.set_name("structured_direct_map")
    return diagram


def reset_rate_filter(diagram, root_context, s0) -> None:
    """Starts the rate filter of a :func:`make_planned_structured_direct` diagram at rest at
    the readings ``s0`` (state [s_{-1}, y_{-1}] = [s0, 0]): no spurious rate at the first step."""
    rate = diagram.GetSubsystemByName("s_dot")
    s0 = np.asarray(s0, dtype=float)
    rate.GetMyMutableContextFromRoot(root_context).SetDiscreteState(np.concatenate([s0, np.zeros_like(s0)]))
