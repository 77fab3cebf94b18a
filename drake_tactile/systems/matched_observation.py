"""A Kalman observation whose sides lag alike: the sample and the observation through one filter.

Under the realistic sensing model the station's sample of step k-1, reported at t_k, is

    q^_{k-1}  (the encoder, no filter),
    v^_{k-1} = F_v[D q^]_{k-1}          (a first-order low-pass at f_v of the backward difference),
    a^_{k-1} = F_a F_v [D^2 q^]_k       (the same at f_a on the velocity's backward difference),

with D q_k = (q_k - q_{k-1}) / dt. The discrete plant steps semi-implicitly (q_k = q_{k-1} +
dt v_k), so D q_k = v_k and D^2 q_k = (v_k - v_{k-1}) / dt is the step acceleration a_{k-1}
exactly: the three parts of the sample pass through three different filters (none, F_v and
F = F_a F_v) and lag by 0, about 1/(2 pi f_v) and about 1/(2 pi f_v) + 1/(2 pi f_a) (3 and 11
ms at the realistic 50 and 20 Hz), while the torque sensor's tau^_{k-1} and the pads' reading
at t_k do not lag at all. A Kalman filter that compares the torque with a model evaluated at
that sample compares signals of different instants.

:func:`make_matched_observation` gives the filter a sample and an observation that all pass
through the same linear filter F, two first-order low-passes at f_1 and f_2 (the strategies
use one cutoff, ``control.observation_filter_hz``, for both; with the station's own f_v and f_a
the acceleration would be the station's a^ itself). With q^f = F[q^] (the measured positions
filtered),

    x_k^m = [q^f_{k-1}, D q^f_{k-1}, D^2 q^f_k] = F applied to (q, v, a) of step k-1,
    y_k^m = F[y]_k                               (the torque of step k-1, or the pads at t_k),

so the model's side g(x^m) + m h(x^m) and the observed side F[y] carry the same lag and the
same gain at every frequency: because F is linear and time-invariant it commutes with the
differences, and F[g(x) + m h(x)] = g(F x) + m h(F x) up to the curvature of g and h over
the filter's memory (a few tens of ms of a trajectory that takes seconds). Both sides are
what the relation between state and torque says about the same, slightly earlier instant,
which is exactly what a map fitted to lag-free data predicts.

It is one discrete ``LinearSystem`` (period dt, C++, no Python per step) with inputs
``position`` (the station's ``arm.position_measured`` q^_k at t_k) and ``observation`` (n_obs)
and outputs ``x`` (3 n) and ``observation`` (n_obs). Its state is [z1, z2, w]: the two
low-pass stages' outputs at k-1 for the stacked u = [q^, y], and q^f_{k-2}:

    z1_k = a1 z1_{k-1} + (1 - a1) u_k,    z2_k = a2 z2_{k-1} + (1 - a2) z1_k,

a1 = exp(-2 pi f_v dt), a2 = exp(-2 pi f_a dt) (:func:`drake_tactile.sensing.lowpass_coefficient`);
q^f_k is the position part of z2_k. :func:`set_matched_state` starts it at rest on the first
readings (every stage holds u_0, as after a long still stretch).
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import Demultiplexer, LinearSystem, Multiplexer

from drake_tactile.sensing import lowpass_coefficient


def matched_filter_matrices(n_q: int, n_obs: int, velocity_cutoff_hz: float, acceleration_cutoff_hz: float,
                            time_step: float):
    """(A, B, C, D) of the matched filter (module docstring); state [z1 (n_u), z2 (n_u), w (n_q)]
    with n_u = n_q + n_obs, input u = [q^, y], output [q^m, v^m, a^m, y^m]."""
    n_q, n_obs, dt = int(n_q), int(n_obs), float(time_step)
    if n_q < 1 or n_obs < 1:
        raise ValueError(f"need n_q, n_obs >= 1, got {n_q}, {n_obs}")
    if not (velocity_cutoff_hz > 0 and acceleration_cutoff_hz > 0 and dt > 0):
        raise ValueError("the matched filter needs both cutoffs > 0 and time_step > 0, got "
                         f"{velocity_cutoff_hz}, {acceleration_cutoff_hz}, {time_step}")
    a1, a2 = lowpass_coefficient(velocity_cutoff_hz, dt), lowpass_coefficient(acceleration_cutoff_hz, dt)
    n_u = n_q + n_obs
    I_u, Z_uu = np.eye(n_u), np.zeros((n_u, n_u))
    Pq = np.hstack([np.eye(n_q), np.zeros((n_q, n_obs))])     # picks the positions out of u
    Py = np.hstack([np.zeros((n_obs, n_q)), np.eye(n_obs)])   # picks the observation out of u
    # z1_k, z2_k as functions of the state [z1_{k-1}, z2_{k-1}, w] and u_k
    Z1x = np.hstack([a1 * I_u, Z_uu, np.zeros((n_u, n_q))])
    Z1u = (1 - a1) * I_u
    Z2x = np.hstack([(1 - a2) * a1 * I_u, a2 * I_u, np.zeros((n_u, n_q))])
    Z2u = (1 - a2) * (1 - a1) * I_u
    prev_qf = np.hstack([np.zeros((n_q, n_u)), Pq, np.zeros((n_q, n_q))])   # q^f_{k-1} = Pq z2_{k-1}
    w = np.hstack([np.zeros((n_q, 2 * n_u)), np.eye(n_q)])                  # q^f_{k-2}
    A = np.vstack([Z1x, Z2x, prev_qf])
    B = np.vstack([Z1u, Z2u, np.zeros((n_q, n_u))])
    C = np.vstack([prev_qf,
                   (prev_qf - w) / dt,
                   (Pq @ Z2x - 2 * prev_qf + w) / dt ** 2,
                   Py @ Z2x])
    D = np.vstack([np.zeros((n_q, n_u)),
                   np.zeros((n_q, n_u)),
                   Pq @ Z2u / dt ** 2,
                   Py @ Z2u])
    return A, B, C, D


def make_matched_observation(n_q: int, n_obs: int, velocity_cutoff_hz: float, acceleration_cutoff_hz: float,
                             time_step: float):
    """The matched filter as a ``Diagram`` with inputs ``position`` (n_q), ``observation``
    (n_obs) and outputs ``x`` (3 n_q) and ``observation`` (n_obs) (module docstring)."""
    A, B, C, D = matched_filter_matrices(n_q, n_obs, velocity_cutoff_hz, acceleration_cutoff_hz, time_step)
    builder = DiagramBuilder()
    stack = builder.AddNamedSystem("stack", Multiplexer([int(n_q), int(n_obs)]))
    filt = builder.AddNamedSystem("filter", LinearSystem(A, B, C, D, float(time_step)))
    split = builder.AddNamedSystem("split", Demultiplexer([3 * int(n_q), int(n_obs)]))
    builder.Connect(stack.get_output_port(0), filt.get_input_port())
    builder.Connect(filt.get_output_port(), split.get_input_port(0))
    builder.ExportInput(stack.get_input_port(0), "position")
    builder.ExportInput(stack.get_input_port(1), "observation")
    builder.ExportOutput(split.get_output_port(0), "x")
    builder.ExportOutput(split.get_output_port(1), "observation")
    diagram = builder.Build()
    diagram.set_name("matched_observation")
    return diagram


def rest_state(q0, y0) -> np.ndarray:
    """The filter's state at rest on the readings q0, y0: both stages hold u_0 = [q0, y0] and
    q^f_{k-2} = q0 (so x^m = [q0, 0, 0] and y^m = y0 while they stay)."""
    q0, y0 = np.asarray(q0, dtype=float).ravel(), np.asarray(y0, dtype=float).ravel()
    u0 = np.concatenate([q0, y0])
    return np.concatenate([u0, u0, q0])


def set_matched_state(matched, root_context, position_port, observation_port) -> None:
    """Starts ``matched`` (a :func:`make_matched_observation` diagram in the root diagram) at rest
    on the current readings of the two output ports that feed it (the station's, after its
    reset: a real filter is initialised on its first reading)."""
    q0 = position_port.Eval(position_port.get_system().GetMyContextFromRoot(root_context))
    y0 = observation_port.Eval(observation_port.get_system().GetMyContextFromRoot(root_context))
    filt = matched.GetSubsystemByName("filter")
    context = filt.GetMyMutableContextFromRoot(root_context)
    context.get_mutable_discrete_state(0).SetFromVector(rest_state(q0, y0))


__all__ = ["matched_filter_matrices", "make_matched_observation", "rest_state", "set_matched_state"]
