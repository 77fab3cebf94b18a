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
LWPR the prediction is one compiled call into preallocated arrays on the model's
prediction pack, the numbers of ``predict_one`` bit for bit: ``predict_one_near_into``,
which scans only the receptive fields that can be active within ``near_radius`` of where
it last looked (the control loop's queries move ~0.005 a step in normalised units; the
set is rebuilt when the query leaves that ball). The set is a memo kept on the system,
like the last prediction: it never changes a value, only which RFs are tested (the
bound is exact, see ``lwpr._kernels._candidate_q_near``), so any context gets the same
numbers. ``near_radius`` = 0 scans every RF each call (``predict_one_packed_into``); the
default radius's cost against the full scan is measured in docs/speed.md.
"""

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from drake_tactile.lwpr import LWPR
from drake_tactile.lwpr._kernels import near_bounds, predict_one_near_into, predict_one_packed_into


class DirectMap(LeafSystem):
    """``regressor`` maps the concatenated [x, s] to tau; it must offer
    ``predict_one(z) -> (y, conf)`` (the project's LWPR) or ``predict(Z, return_conf=True)``."""

    def __init__(self, regressor, n_x: int = 9, n_s: int = 5, near_radius: float = 0.05):
        super().__init__()
        if not (np.isfinite(near_radius) and near_radius >= 0):
            raise ValueError(f"near_radius must be finite and >= 0, got {near_radius}")
        self._near_radius = float(near_radius)
        self._near = None  # (pack, sdmax, anchor, cand, ncand) of predict_one_near_into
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
        self._fused = isinstance(regressor, LWPR) and regressor._packed_args() is not None
        if self._fused:
            cap = regressor._V.shape[1]
            self._work = (np.zeros(n_z), np.zeros(n_z), np.zeros(cap), np.zeros(cap, dtype=np.int64))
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
        if self._fused:
            pargs = self._reg._packed_args()
            xn, tmp, qbuf, cbuf = self._work
            if qbuf.shape[0] < pargs[0].shape[1]:
                cap = pargs[0].shape[1]
                self._work = xn, tmp, qbuf, cbuf = (xn, tmp, np.zeros(cap), np.zeros(cap, dtype=np.int64))
            if z.shape[0] == pargs[3].shape[0] and self._y.shape[0] == pargs[2].shape[0]:
                if self._near_radius > 0:
                    near = self._near_arrays(pargs)
                    ok = predict_one_near_into(*pargs, z, self._y, self._c, xn, tmp, qbuf, cbuf, near[1],
                                               self._near_radius, near[2], near[3], near[4])
                else:
                    ok = predict_one_packed_into(*pargs, z, self._y, self._c, xn, tmp, qbuf, cbuf)
                if ok:
                    self._last_z = key
                    return self._y, self._c
        y, c = self._predict(z)   # the general path (and its errors, e.g. a non-finite z)
        self._y[:], self._c[:] = y, c
        self._last_z = key
        return self._y, self._c

    def _near_arrays(self, pargs):
        """The near-set memo for the model's current pack (rebuilt, empty, after training)."""
        P, A, nrf = pargs[0], pargs[1], pargs[2]
        if self._near is None or self._near[0] is not P:
            sdmax = np.zeros(P.shape[:2])
            near_bounds(A, nrf, sdmax)
            self._near = (P, sdmax, np.zeros(A.shape[2] + 1), np.zeros(P.shape[:2], dtype=np.int64),
                          np.zeros(P.shape[0], dtype=np.int64))
        return self._near

    def _calc_tau(self, context, output):
        output.SetFromVector(self._prediction(context)[0])

    def _calc_conf(self, context, output):
        output.SetFromVector(self._prediction(context)[1])
