"""Composite controller (paper 6.4, Fig. 6): feed-forward + low-gain PD(+I).

    tau = tau_ff + Kp (q_d - q) + Kd (v_d - v) [+ Ki int (q_d - q) dt]

Built from Drake's ``PidController`` and an ``Adder``, both added straight to
the caller's builder (so the PID's integral can be set in its context, e.g.
to hold the arm against gravity: ``set_integral``). Ports of the returned handles (n joints):

    estimated_state  (2n, or state_projection's columns)  [q, v] measured
    desired_state    (2n)  [q_d, v_d]
    feedforward      (n)   tau_ff [N m] (e.g. TorqueMap.tau)
    output           (n)   tau [N m]

Note: ``PidController`` always carries an n-dimensional continuous integral
state, even with ki = 0 (ki=None); it does not affect the output then.
"""

from dataclasses import dataclass

import numpy as np

from pydrake.systems.controllers import PidController
from pydrake.systems.framework import InputPort, OutputPort
from pydrake.systems.primitives import Adder


@dataclass
class CompositeController:
    """Handles of the systems and ports added by add_composite_controller."""
    pid: PidController
    adder: Adder
    estimated_state: InputPort
    desired_state: InputPort
    feedforward: InputPort
    output: OutputPort

    def set_integral(self, root_context, z):
        """Set the PID's integral state z (so the Ki z term is known, e.g.
        holding the arm against gravity); pydrake does not bind
        PidController::set_integral_value, but z is its whole continuous
        state."""
        self.pid.GetMyMutableContextFromRoot(root_context).SetContinuousState(
            np.asarray(z, dtype=float))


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
        name: prefix of the added systems' names (<name>_pid, <name>_sum).
        n: number of joints (inferred from the gains' lengths if omitted).
        state_projection: optional P_x (2n x n_x) selecting [q, v] from a
            larger estimated state (see PidController).

    Returns: a CompositeController with the systems and ports.
    """
    kp, kd, ki = _gains(kp, kd, 0.0 if ki is None else ki, n)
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
