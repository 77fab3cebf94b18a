"""Expected tactile sensor values, paper eq. 14: s = s0(x) + m phi(x).

Here g = s0 and h = phi, from the two learned sensor maps s1, s2 at m1, m2.

Ports (see ``LinearInMassMap``):
    inputs:   x (9 for 3 joints: q, v, vdot), mass (1)
    outputs:  s (one per sensor pad, the pad reading's units), g (= s0),
              h (= phi), variance (Sigma diagonal for the tactile pathway of
              the Kalman mass estimator, eqs. 10-11)
"""

from drake_tactile.systems.linear_in_mass_map import LinearInMassMap


class SensorMap(LinearInMassMap):
    """LinearInMassMap whose main output is ``s`` (eq. 14)."""

    def __init__(self, model):
        super().__init__(model, output_name="s")
        self.s_port = self.y_port
