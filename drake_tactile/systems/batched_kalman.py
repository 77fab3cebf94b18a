"""K mass filters in one system: the batched rig's Kalman filter (drake_tactile/rig.py).

K independent :class:`~drake_tactile.systems.kalman.KalmanMassEstimator` s (eqs. 10-11),
one per lane of a batched rig, sharing one observation model (the lanes' trials run one
strategy with one set of maps): one Python callback a step for all K, and one compiled call
(:func:`lwpr_kalman_update_lanes`) that predicts the K lanes' samples together (the batched
packed scan reads each receptive field's data once for all K, the memory traffic that
dominates a per-lane update) and then updates each lane's [m, Q] with the single filter's
operations. Lane k's estimate is the single filter's on the same inputs bit for bit
(tests/test_batched_kalman.py); a lane the compiled update cannot take goes through the
single filter's general path (its guards and errors).

Ports (n_in, n_obs: the model's; k = 0 .. K-1):
    inputs:   x_k (n_in), observation_k (n_obs)
    outputs:  mass_k (1), mass_variance_k (1), state output ports (lane k's [m] and [Q] are
              state groups of their own)

Every step (offset 0, the first update at t = time_step: ``skip_first``), N = 1 only: a
multi-rate filter (``control.estimator_period_steps`` > 1) keeps one system per lane.
"""

import math

import numpy as np
from numba import njit
from pydrake.systems.framework import LeafSystem

from drake_tactile.config import DEFAULT_PRIOR_MASS, KalmanConfig
from drake_tactile.lwpr._packed import predict_batch_packed
from drake_tactile.systems.kalman import KalmanMassEstimator, MassPrior, predicted_kalman_update


@njit(cache=True)
def lwpr_kalman_update_lanes(p1, p2, X, Y, m, Q, Omega, m1, m2, noise_var, m_floor, m_out, Q_out, status):
    """One update of K independent filters (lane i: sample X[i], Y[i], estimate m[i], Q[i])
    with the observation model of two LWPRs: the K samples predicted at once
    (``predict_batch_packed``, per sample the numbers of ``predict_one_packed_into`` bit for
    bit), then :func:`kalman_update_lanes`. Returns False if the prediction failed (every
    lane's status then 1)."""
    n, n_out = Y.shape
    Y1, C1 = np.empty((n, n_out)), np.empty((n, n_out))
    Y2, C2 = np.empty((n, n_out)), np.empty((n, n_out))
    if not predict_pair_into(p1, p2, X, Y1, C1, Y2, C2):
        for i in range(n):
            status[i] = 1
        return False
    kalman_update_lanes(Y1, C1, Y2, C2, Y, m, Q, Omega, m1, m2, noise_var, m_floor, m_out, Q_out, status)
    return True


@njit(cache=True)
def predict_pair_into(p1, p2, X, Y1, C1, Y2, C2) -> bool:
    """Both LWPRs' predictions and confidences at the rows of X into Y1, C1 and Y2, C2 (which
    may be views, e.g. one stacked model's part's column block of the stacked arrays). False
    if X holds a NaN or infinity (nothing predicted)."""
    n, n_out = X.shape[0], Y1.shape[1]
    a1, b1 = np.empty((n, n_out)), np.empty((n, n_out))
    a2, b2 = np.empty((n, n_out)), np.empty((n, n_out))
    if predict_batch_packed(p1[0], p1[1], p1[2], p1[3], p1[4], p1[5], p1[6], p1[7], X, True, a1, b1) >= 0 or \
            predict_batch_packed(p2[0], p2[1], p2[2], p2[3], p2[4], p2[5], p2[6], p2[7], X, True, a2, b2) >= 0:
        return False
    Y1[:, :] = a1
    C1[:, :] = b1
    Y2[:, :] = a2
    C2[:, :] = b2
    return True


@njit(cache=True)
def kalman_update_lanes(Y1, C1, Y2, C2, Y, m, Q, Omega, m1, m2, noise_var, m_floor, m_out, Q_out, status):
    """Each lane i's update from its predictions Y1[i], C1[i], Y2[i], C2[i] (the two labelled
    masses' regressors at its sample) and its observation Y[i], with
    :func:`~drake_tactile.systems.kalman.predicted_kalman_update` (the single filter's
    operations), its estimate clipped from below at ``m_floor`` (-inf: no clip), into
    ``m_out[i]``, ``Q_out[i]``. ``status[i]``: 0 taken, 1 not (a non-finite input or result,
    Sigma <= 0: the caller's general path)."""
    n, n_out = Y.shape
    work = np.empty((4, n_out))
    for i in range(n):
        ok, m_next, Q_next = predicted_kalman_update(Y1[i], C1[i], Y2[i], C2[i], Y[i], m[i], Q[i], Omega, m1, m2,
                                                     noise_var, work)
        status[i] = 0 if ok else 1
        if ok:
            m_out[i] = max(m_next, m_floor)
            Q_out[i] = Q_next


class BatchedKalmanMassEstimator(LeafSystem):
    """K mass filters on one observation model (module docstring).

    Args:
        lanes: K.
        observation_model: a ``LinearInMassModel`` (or ``StackedInMassModel``) as the single
            filter's; its LWPR pair, when it has one, is the compiled path.
        time_step, m0, Q0, Omega, m_floor, var_floor: as :class:`KalmanMassEstimator`'s.
    """

    def __init__(self, lanes, observation_model, time_step=1e-3, m0=DEFAULT_PRIOR_MASS, Q0=KalmanConfig.Q0,
                 Omega=KalmanConfig.Omega, m_floor=None, var_floor=None):
        super().__init__()
        lanes = int(lanes)
        if lanes < 1:
            raise ValueError(f"lanes must be >= 1, got {lanes}")
        # One single filter holds the checks, the general path and its errors; its own
        # ports and state are never used (it is not in any diagram).
        self._single = KalmanMassEstimator(observation_model.n_out, time_step=time_step, m0=m0, Q0=Q0, Omega=Omega,
                                           skip_first=True, m_floor=m_floor, var_floor=var_floor,
                                           observation_model=observation_model)
        self.lanes = lanes
        self.time_step = float(time_step)
        self._model = observation_model
        self._Omega = float(Omega)
        self._m_floor = -math.inf if m_floor is None else float(m_floor)
        n_in, n_obs = int(observation_model.n_in), int(observation_model.n_out)
        self.x_ports = [self.DeclareVectorInputPort(f"x_{k}", n_in) for k in range(lanes)]
        self.observation_ports = [self.DeclareVectorInputPort(f"observation_{k}", n_obs) for k in range(lanes)]
        # Lane k's m and Q are state groups of their own, so their outputs are state output
        # ports (copied in C++, no Python callback).
        self._m = [self.DeclareDiscreteState(np.array([float(m0)])) for _ in range(lanes)]
        self._Q = [self.DeclareDiscreteState(np.array([float(Q0)])) for _ in range(lanes)]
        self.DeclarePeriodicDiscreteUpdateEvent(period_sec=self.time_step, offset_sec=0.0, update=self._update)
        self.mass_ports = [self.DeclareStateOutputPort(f"mass_{k}", i) for k, i in enumerate(self._m)]
        self.mass_variance_ports = [self.DeclareStateOutputPort(f"mass_variance_{k}", i) for k, i in enumerate(self._Q)]
        self._X = np.empty((lanes, n_in))
        self._Y = np.empty((lanes, n_obs))
        self._m_out, self._Q_out = np.empty(lanes), np.empty(lanes)
        self._status = np.empty(lanes, dtype=np.int64)
        # A stacked model (fused: the torque and the pads' models) whose parts are each an LWPR
        # pair: the parts predicted in batches into column blocks of the stacked predictions.
        self._parts = None
        pairs = observation_model.lwpr_pairs() if hasattr(observation_model, "lwpr_pairs") else None
        if pairs is not None:
            self._parts = []
            start = 0
            for part in observation_model.parts:
                self._parts.append((part, slice(start, start + int(part.n_out))))
                start += int(part.n_out)
            self._P = np.empty((4, lanes, n_obs))
            self._noise_var = np.ascontiguousarray(observation_model.noise_var, dtype=float)

    def _predict_parts(self) -> bool:
        """The stacked model's predictions at the K samples into ``self._P`` (Y1, C1, Y2, C2);
        False if some part has no LWPR pair or a sample is not finite."""
        for part, cols in self._parts:
            pair = part.lwpr_pair()
            if pair is None:
                return False
            p1, p2, _, _ = pair
            if not predict_pair_into(p1, p2, self._X, *(P[:, cols] for P in self._P)):
                return False
        return True

    def set_initial(self, context, lane: int, prior: MassPrior) -> None:
        """Lane ``lane``'s [m, Q] in a context (this system's) to ``prior`` (a new trial's)."""
        context.get_mutable_discrete_state(self._m[int(lane)]).SetAtIndex(0, float(prior.m0))
        context.get_mutable_discrete_state(self._Q[int(lane)]).SetAtIndex(0, float(prior.Q0))

    def _update(self, context, discrete_state):
        if context.get_time() < 0.5 * self.time_step:
            return  # skip_first: the step measurement has no completed step at t = 0
        m = np.array([context.get_discrete_state(i).GetAtIndex(0) for i in self._m])
        Q = np.array([context.get_discrete_state(i).GetAtIndex(0) for i in self._Q])
        for k in range(self.lanes):
            self._X[k] = self.x_ports[k].Eval(context)
            self._Y[k] = self.observation_ports[k].Eval(context)
        status = self._status
        status[:] = 1
        if self._single._fused:
            p1, p2, m1, m2 = self._single._pair()
            lwpr_kalman_update_lanes(p1, p2, self._X, self._Y, m, Q, self._Omega, m1, m2, self._single._noise_var,
                                     self._m_floor, self._m_out, self._Q_out, status)
        elif self._parts is not None and self._predict_parts():
            kalman_update_lanes(self._P[0], self._P[1], self._P[2], self._P[3], self._Y, m, Q, self._Omega,
                                self._model.m1, self._model.m2, self._noise_var, self._m_floor, self._m_out,
                                self._Q_out, status)
        t = context.get_time()
        for k in range(self.lanes):
            if status[k] == 0:
                m[k], Q[k] = self._m_out[k], self._Q_out[k]
            else:
                m[k], Q[k] = self._single._general_update(context, t, self._X[k].copy(), self._Y[k].copy(), m[k], Q[k])
        for k in range(self.lanes):
            discrete_state.get_mutable_vector(self._m[k]).SetAtIndex(0, m[k])
            discrete_state.get_mutable_vector(self._Q[k]).SetAtIndex(0, Q[k])
