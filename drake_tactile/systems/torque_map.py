"""Feed-forward torque map, paper eq. 9: tau_ff = g(x) + m h(x).

g, h come from the two learned torque maps tau1, tau2 at m1, m2 (DESIGN:
ball m1 = 0.005, m2 = 0.03): h = (tau2 - tau1)/(m2 - m1), g = tau1 - m1 h.

Ports (see ``LinearInMassMap``):
    inputs:   x (9 for 3 joints: q [rad], v [rad/s], vdot [rad/s^2]), mass (1)
    outputs:  tau (N m), g, h, variance (N^2 m^2, Sigma diagonal used by the
              Kalman mass estimator on the dynamics pathway, eqs. 10-11)
"""

from drake_tactile.systems.linear_in_mass_map import LinearInMassMap, make_planned_map


class TorqueMap(LinearInMassMap):
    """LinearInMassMap whose main output is ``tau`` (eq. 9)."""

    def __init__(self, model):
        super().__init__(model, output_name="tau")
        self.tau_port = self.y_port


def make_planned_torque_map(model, x_samples, time_step):
    """The TorqueMap's ``tau`` along a known x(t) (``make_planned_map``): a Diagram with
    input ``mass`` and output ``tau``, no Python in the loop."""
    return make_planned_map(model, x_samples, time_step, output_name="tau")
