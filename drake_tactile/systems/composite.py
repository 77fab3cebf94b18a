"""Composite controller (paper 6.4, Fig. 6): feed-forward + low-gain PD(+I).

    tau = tau_ff + Kp (q_d - q) + Kd (v_d - v) [+ Ki int (q_d - q) dt]

Built from Drake primitives added straight to the caller's builder, no Python
per step. With an integral term (``ki`` given): a ``PidController`` and an
``Adder`` (the PID's integral can be set in its context, e.g. to hold the arm
against gravity with ``drake_tactile.pid.set_pid_integral``). Without (``ki=None``): a stateless PD,
``Gain(-1)`` -> ``Adder`` (e = x_d - x) -> ``MatrixGain`` [diag(kp) diag(kd)]
-> ``Adder`` with the feed-forward. That is bit-for-bit the output of a
``PidController`` with ki = 0 (checked in tests/test_composite.py) but has no
continuous state, so the simulator does no integration between the discrete
plant steps (the RK3 integrator's 3 derivative evaluations a step). Ports of the
returned handles (n joints):

    estimated_state  (2n, or state_projection's columns)  [q, v] measured
    desired_state    (2n)  [q_d, v_d]
    feedforward      (n)   tau_ff [N m] (e.g. the torque map's tau)
    output           (n)   tau [N m]

Note: ``PidController`` always carries an n-dimensional continuous integral
state, even with ki = 0; that is why ki=None builds the stateless PD instead.
"""

from dataclasses import dataclass

import numpy as np

from pydrake.systems.controllers import PidController
from pydrake.systems.framework import InputPort, OutputPort
from pydrake.systems.primitives import Adder, Gain, MatrixGain


@dataclass
class CompositeController:
    """Handles of the systems and ports added by add_composite_controller."""
    pid: PidController | None
    """The PidController (with an integral term), None for the stateless PD."""
    adder: Adder
    estimated_state: InputPort
    desired_state: InputPort
    feedforward: InputPort
    output: OutputPort


def _gains(kp, kd, ki, n):
    arrays = [np.atleast_1d(np.asarray(k, dtype=float)) for k in (kp, kd, ki)]
    if n is None:
        n = max(a.size for a in arrays)
    out = []
    for name, a in zip(("kp", "kd", "ki"), arrays):
        if a.ndim != 1 or a.size not in (1, n):
            raise ValueError(f"{name} must be a scalar or length {n}, got "
                             f"shape {a.shape}")
        if not np.all(np.isfinite(a)):
            raise ValueError(f"{name} must be finite: {a}")
        out.append(np.broadcast_to(a, (n,)).copy())
    return out


def add_composite_controller(builder, kp, kd, ki=None, name="composite",
                             n=None, state_projection=None):
    """Add tau = tau_ff + PD(+I) feedback to ``builder``.

    Args:
        builder: a DiagramBuilder.
        kp, kd, ki: gains (scalars or length n; ki=None means no integral
            action). For the paper's test: 1 % (ball) or 4 % (dumbbell) of
            the training PID gains.
        name: prefix of the added systems' names (<name>_pid, <name>_sum;
            the stateless PD: <name>_negate, <name>_error, <name>_pd, <name>_sum).
        n: number of joints (inferred from the gains' lengths if omitted).
        state_projection: optional P_x (2n x n_x) selecting [q, v] from a
            larger estimated state (see PidController).

    Returns: a CompositeController with the systems and ports.
    """
    integral = ki is not None
    kp, kd, ki = _gains(kp, kd, 0.0 if ki is None else ki, n)
    if not integral:
        return _add_pd(builder, kp, kd, name, state_projection)
    if state_projection is None:
        pid = PidController(kp=kp, ki=ki, kd=kd)
    else:
        pid = PidController(state_projection=np.asarray(state_projection,
                                                        dtype=float),
                            kp=kp, ki=ki, kd=kd)
    pid.set_name(f"{name}_pid")
    builder.AddSystem(pid)
    adder = builder.AddNamedSystem(f"{name}_sum", Adder(2, kp.size))
    builder.Connect(pid.get_output_port_control(), adder.get_input_port(1))
    return CompositeController(
        pid=pid, adder=adder,
        estimated_state=pid.get_input_port_estimated_state(),
        desired_state=pid.get_input_port_desired_state(),
        feedforward=adder.get_input_port(0),
        output=adder.get_output_port(0))


def _add_pd(builder, kp, kd, name, state_projection):
    """tau = tau_ff + [diag(kp) diag(kd)] (x_d + (-P x)): the PidController's
    arithmetic with ki = 0 (x_d - P x, then kp e_q + kd e_v), without its state."""
    n = kp.size
    if state_projection is None:
        negate = Gain(-1.0, 2 * n)
    else:
        P = np.asarray(state_projection, dtype=float)
        if P.ndim != 2 or P.shape[0] != 2 * n:
            raise ValueError(f"state_projection must have {2 * n} rows, got shape {P.shape}")
        negate = MatrixGain(-P)
    builder.AddNamedSystem(f"{name}_negate", negate)
    error = builder.AddNamedSystem(f"{name}_error", Adder(2, 2 * n))
    builder.Connect(negate.get_output_port(), error.get_input_port(1))
    pd = builder.AddNamedSystem(f"{name}_pd", MatrixGain(np.hstack([np.diag(kp), np.diag(kd)])))
    builder.Connect(error.get_output_port(), pd.get_input_port())
    adder = builder.AddNamedSystem(f"{name}_sum", Adder(2, n))
    builder.Connect(pd.get_output_port(), adder.get_input_port(1))
    return CompositeController(
        pid=None, adder=adder,
        estimated_state=negate.get_input_port(),
        desired_state=error.get_input_port(0),
        feedforward=adder.get_input_port(0),
        output=adder.get_output_port(0))
