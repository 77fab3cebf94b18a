"""Direct map (paper sec. 5): tau_ff = mu(theta, theta_dot, theta_ddot, s) by one LWPR.

No context is inferred: the tactile values s carry the object's effect on the hand (its
mass, its mass distribution, a swinging dumbbell's pull), so the map is trained on data
from many unlabelled mass contexts and used with the *desired* state and acceleration and
the *measured* sensor values.

Ports: inputs ``x`` (3n: q_d, v_d, a_d) and ``s`` (the sensor values, 5); outputs ``tau``
(n) and ``conf`` (n, the regressor's confidence bound, same units).

Each output computes the prediction in its own callback (no Drake cache entry: in the
control loop only ``tau`` is read, and a cache entry would cost a second Python callback
and an AbstractValue copy every step). Evaluating both outputs at the same (x, s) still
runs one prediction: the last input z = [x, s] and its prediction are kept, and reused when
the new z is the same bytes (the regressor is a pure function of z). With the project's
LWPR the prediction is one compiled call into preallocated arrays
(:meth:`drake_tactile.lwpr.LWPR.predictor`), the numbers of ``predict_one`` bit for bit,
which tests only the receptive fields that can be active within ``near_radius`` of where
it last looked (the control loop's queries move ~0.005 a step in normalised units). The
predictor's near-set is a memo that never changes a value, only which RFs are tested, so
any context gets the same numbers. ``near_radius`` = 0 scans every RF each call; the
default radius's cost against the full scan is measured in docs/speed.md.
"""

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from drake_tactile.lwpr import LWPR


class DirectMap(LeafSystem):
    """``regressor`` maps the concatenated [x, s] to tau; it must offer
    ``predict_one(z) -> (y, conf)`` (the project's LWPR) or ``predict(Z, return_conf=True)``."""

    def __init__(self, regressor, n_x: int = 9, n_s: int = 5, near_radius: float = 0.05):
        super().__init__()
        if not (np.isfinite(near_radius) and near_radius >= 0):
            raise ValueError(f"near_radius must be finite and >= 0, got {near_radius}")
        self._near_radius = float(near_radius)
        self._reg = regressor
        self._n_x, self._n_s = int(n_x), int(n_s)
        self._predict_one = getattr(regressor, "predict_one", None)
        y, _ = self._predict(np.zeros(self._n_x + self._n_s))
        n_out = y.size
        self._x_port = self.DeclareVectorInputPort("x", self._n_x)
        self._s_port = self.DeclareVectorInputPort("s", self._n_s)
        n_z = self._n_x + self._n_s
        self._z = np.zeros(n_z)
        self._last_z = None   # bytes of the last z predicted at
        self._y, self._c = np.zeros(n_out), np.zeros(n_out)
        self._predictor = regressor.predictor(self._near_radius) if isinstance(regressor, LWPR) else None
        prereq = {self._x_port.ticket(), self._s_port.ticket()}
        self.x_port, self.s_port = self._x_port, self._s_port
        self.tau_port = self.DeclareVectorOutputPort("tau", BasicVector(n_out), self._calc_tau, prerequisites_of_calc=prereq)
        self.conf_port = self.DeclareVectorOutputPort("conf", BasicVector(n_out), self._calc_conf, prerequisites_of_calc=prereq)

    def _predict(self, z):
        if self._predict_one is not None:
            y, c = self._predict_one(z)
        else:
            y, c = self._reg.predict(z[None, :], return_conf=True)
        return np.asarray(y, dtype=float).ravel(), np.asarray(c, dtype=float).ravel()

    def _prediction(self, context):
        """(y, conf) at the context's z, in this system's arrays (copied out by the callers)."""
        z = self._z
        z[:self._n_x] = self._x_port.Eval(context)
        z[self._n_x:] = self._s_port.Eval(context)
        key = z.tobytes()
        if key == self._last_z:
            return self._y, self._c
        self._last_z = None
        if self._predictor is not None and self._predictor.predict_into(z, self._y, self._c):
            self._last_z = key
            return self._y, self._c
        y, c = self._predict(z)   # the general path (and its errors, e.g. a non-finite z)
        self._y[:], self._c[:] = y, c
        self._last_z = key
        return self._y, self._c

    def _calc_tau(self, context, output):
        output.SetFromVector(self._prediction(context)[0])

    def _calc_conf(self, context, output):
        output.SetFromVector(self._prediction(context)[1])
