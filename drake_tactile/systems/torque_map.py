"""Feed-forward torque map, paper eq. 9: tau_ff = g(x) + m h(x).

g, h come from the two learned torque maps tau1, tau2 at m1, m2 (DESIGN:
ball m1 = 0.005, m2 = 0.03): h = (tau2 - tau1)/(m2 - m1), g = tau1 - m1 h.

The map as a LeafSystem is ``LinearInMassMap(model, output_name="tau")``; ports:
    inputs:   x (9 for 3 joints: q [rad], v [rad/s], vdot [rad/s^2]), mass (1)
    outputs:  tau (N m), g, h, variance (N^2 m^2, Sigma diagonal used by the
              Kalman mass estimator on the dynamics pathway, eqs. 10-11)
"""

from drake_tactile.systems.linear_in_mass_map import make_planned_map


def make_planned_torque_map(model, x_samples, time_step):
    """The torque map's ``tau`` along a known x(t) (``make_planned_map``): a Diagram with
    input ``mass`` and output ``tau``, no Python in the loop."""
    return make_planned_map(model, x_samples, time_step, output_name="tau")
