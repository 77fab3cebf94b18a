"""Linear-in-mass models from two regressors learned at labelled masses.

Pure numerics (no Drake). Paper (Hoffmann et al. 2007) eq. 9 and eq. 14:
a quantity y (joint torques, or tactile sensor values) is affine in the held
object's mass m,

    y(x, m) = g(x) + m h(x),                                        (9), (14)

where x = (q, v, vdot). Two regressors y1(x), y2(x) trained at the labelled
masses m1 < m2 give

    h = (y2 - y1) / (m2 - m1),     g = y1 - m1 h.

Observation variance (the Kalman filter's diagonal Sigma, eqs. 10-11)
---------------------------------------------------------------------
Each regressor also returns a per-output confidence bound c (std-like, as
LWPR's ``predict(X, return_conf=True)``). Treat y1 ~ N(mu1, c1^2) and
y2 ~ N(mu2, c2^2) as independent. With lambda = (m - m1) / (m2 - m1) the model
is the linear inter-/extrapolation

    y(m) = g + m h = (1 - lambda) y1 + lambda y2,

so, per output j,

    Sigma_jj(x, m) = (1 - lambda)^2 c1_j^2 + lambda^2 c2_j^2 + noise_var_j,

where noise_var is the variance of the measurement noise on the observation
itself (scalar, or one value per output). At m = m1 this is c1^2 + noise_var,
at m = m2 it is c2^2 + noise_var; between the masses it is smaller than
either bound alone (averaging), outside it grows quadratically
(extrapolation). The covariance between outputs is ignored (Sigma diagonal).

Fast path: when both regressors are the project's LWPR,
:func:`pair_components_into` (numba, no allocation) gives the same (g, h, c1, c2)
as :meth:`LinearInMassModel.components` bit for bit, from one compiled call;
:meth:`LinearInMassModel.lwpr_pair` hands out its arguments.
"""

import numpy as np
from numba import njit

from drake_tactile.lwpr import LWPR
from drake_tactile.lwpr.predictor import pack_capacity, predict_one_packed_into


@njit(cache=True)
def _sizes_ok(p, x, out, xn, tmp, qbuf, cbuf):
    n_in = x.shape[0]
    return (p[3].shape[0] == n_in and p[2].shape[0] == out.shape[1] and qbuf.shape[0] >= p[0].shape[1]
            and cbuf.shape[0] >= p[0].shape[1] and xn.shape[0] == n_in and tmp.shape[0] == n_in
            and out.shape[0] >= 6)


@njit(cache=True)
def pair_components_into(p1, p2, x, m1, m2, out, xn, tmp, qbuf, cbuf):
    """(g, h, c1, c2) at x into rows 0-3 of ``out`` ((6, n_out); rows 4, 5 receive the two
    predictions y1, y2) from two LWPRs' prediction packs ``p1``, ``p2``
    (``LWPR.prediction_pack()``, trained at m1 and m2): the operations of
    :meth:`LinearInMassModel.components`, so the same numbers bit for bit. xn, tmp (n_in),
    qbuf (float64) and cbuf (int64, both >= either model's RF capacity) are work space. Returns False (``out``
    unspecified) if x holds NaN or infinity, or if a size does not match (x against the
    models' inputs, ``out`` against their outputs, the work space against their RFs)."""
    if not (_sizes_ok(p1, x, out, xn, tmp, qbuf, cbuf) and _sizes_ok(p2, x, out, xn, tmp, qbuf, cbuf)):
        return False
    if not predict_one_packed_into(p1[0], p1[1], p1[2], p1[3], p1[4], p1[5], p1[6], p1[7], x, out[4], out[2],
                                   xn, tmp, qbuf, cbuf):
        return False
    if not predict_one_packed_into(p2[0], p2[1], p2[2], p2[3], p2[4], p2[5], p2[6], p2[7], x, out[5], out[3],
                                   xn, tmp, qbuf, cbuf):
        return False
    d = m2 - m1
    for j in range(out.shape[1]):
        h = (out[5, j] - out[4, j]) / d
        out[1, j] = h
        out[0, j] = out[4, j] - m1 * h
    return True


def _predict_one(reg, x):
    """(y, conf) for one sample x (1-D), using ``predict_one`` if present."""
    if hasattr(reg, "predict_one"):
        y, c = reg.predict_one(x)
        return np.asarray(y, dtype=float).ravel(), np.asarray(
            c, dtype=float).ravel()
    y, c = reg.predict(x[None, :], return_conf=True)
    return np.asarray(y, dtype=float)[0], np.asarray(c, dtype=float)[0]


def _input_dim(reg):
    for name in ("n_in", "n_features_in_"):
        value = getattr(reg, name, None)
        if value is not None:
            return int(value)
    return None


class _LinearInMass:
    """What every linear-in-mass observation model derives from its ``components(x)`` -> (g, h,
    c1, c2) and its ``m1``, ``m2``, ``noise_var``: Sigma at a mass, (g, h), y at a mass."""

    def variance_from_conf(self, c1, c2, m):
        """Sigma diagonal at mass m from the two confidence bounds (module doc)."""
        lam = (float(m) - self.m1) / (self.m2 - self.m1)
        a, b = (1.0 - lam) * c1, lam * c2
        return a * a + b * b + self.noise_var

    def evaluate(self, x):
        """(g, h) at x, each of length n_out."""
        g, h, _, _ = self.components(x)
        return g, h

    def variance(self, x, m):
        """Sigma diagonal (length n_out) at x and mass m."""
        _, _, c1, c2 = self.components(x)
        return self.variance_from_conf(c1, c2, m)

    def predict(self, x, m):
        """y = g(x) + m h(x) at one point x."""
        g, h = self.evaluate(x)
        return g + float(m) * h


class LinearInMassModel(_LinearInMass):
    """y(x, m) = g(x) + m h(x) from regressors ``reg1`` at m1 and ``reg2`` at m2.

    Args:
        reg1, reg2: regressors with ``predict(X, return_conf=True) -> (Y, C)``,
            X of shape (n, n_in), Y and C of shape (n, n_out), C a std-like
            confidence bound per output; ``predict_one(x) -> (y, c)`` is used
            when available (faster for single samples).
        m1, m2: the labelled training masses, finite, m1 < m2 (kg in the
            project's units).
        noise_var: variance of the measurement noise on the observed y
            (scalar or length n_out), added to Sigma; >= 0.
        n_in: input dimension; taken from ``reg.n_in`` or
            ``reg.n_features_in_`` if omitted.

    Attributes: ``n_in``, ``n_out``, ``m1``, ``m2``, ``noise_var`` (array).
    """

    def __init__(self, reg1, reg2, m1, m2, noise_var=0.0, n_in=None):
        m1, m2 = float(m1), float(m2)
        if not (np.isfinite(m1) and np.isfinite(m2)):
            raise ValueError(f"m1, m2 must be finite, got {m1}, {m2}")
        if not m1 < m2:
            raise ValueError(f"need m1 < m2, got m1={m1}, m2={m2}")
        for name, reg in (("reg1", reg1), ("reg2", reg2)):
            if not hasattr(reg, "predict"):
                raise ValueError(f"{name} has no predict(X, return_conf=True)")
        if n_in is None:
            d1, d2 = _input_dim(reg1), _input_dim(reg2)
            if d1 is None and d2 is None:
                raise ValueError(
                    "cannot infer the input dimension: pass n_in, or give the "
                    "regressors an n_in / n_features_in_ attribute")
            if d1 is not None and d2 is not None and d1 != d2:
                raise ValueError(f"regressor input dims differ: {d1} vs {d2}")
            n_in = d1 if d1 is not None else d2
        self.n_in = int(n_in)
        if self.n_in < 1:
            raise ValueError(f"n_in must be >= 1, got {n_in}")
        self.reg1, self.reg2, self.m1, self.m2 = reg1, reg2, m1, m2
        # Probe the output dimension once at x = 0.
        y1, c1, y2, c2 = self._raw(np.zeros(self.n_in))
        self.n_out = y1.size
        noise_var = np.asarray(noise_var, dtype=float)
        if noise_var.ndim == 0:
            noise_var = np.full(self.n_out, float(noise_var))
        if noise_var.shape != (self.n_out,):
            raise ValueError(
                f"noise_var must be a scalar or length {self.n_out}, got "
                f"shape {noise_var.shape}")
        if not np.all(np.isfinite(noise_var)) or np.any(noise_var < 0):
            raise ValueError(f"noise_var must be finite and >= 0: {noise_var}")
        self.noise_var = noise_var

    def _raw(self, x):
        x = np.asarray(x, dtype=float).ravel()
        if x.size != self.n_in:
            raise ValueError(f"x must have {self.n_in} entries, got {x.size}")
        y1, c1 = _predict_one(self.reg1, x)
        y2, c2 = _predict_one(self.reg2, x)
        if not (y1.shape == c1.shape == y2.shape == c2.shape):
            raise ValueError(
                "regressors disagree on output shape: "
                f"{y1.shape}, {c1.shape}, {y2.shape}, {c2.shape}")
        return y1, c1, y2, c2

    def lwpr_pair(self):
        """The arguments of :func:`pair_components_into` for this model, (p1, p2, m1, m2),
        when both regressors are fitted project LWPRs with a diagonal metric, else None.
        Read again after any further training (the packs are rebuilt then)."""
        if not (isinstance(self.reg1, LWPR) and isinstance(self.reg2, LWPR)):
            return None
        p1, p2 = self.reg1.prediction_pack(), self.reg2.prediction_pack()
        if p1 is None or p2 is None:
            return None
        return p1, p2, self.m1, self.m2

    def work_buffers(self):
        """Fresh work space for :func:`pair_components_into`: (out (7, n_out) (rows 0-5 as
        that function fills them, row 6 free for the caller), xn, tmp (n_in), qbuf, cbuf)."""
        packs = [p for p in (self.reg1.prediction_pack(), self.reg2.prediction_pack()) if p is not None] \
            if isinstance(self.reg1, LWPR) and isinstance(self.reg2, LWPR) else []
        cap = max([pack_capacity(p) for p in packs], default=0)
        return (np.zeros((7, self.n_out)), np.zeros(self.n_in), np.zeros(self.n_in), np.zeros(cap),
                np.zeros(cap, dtype=np.int64))

    def components(self, x):
        """(g, h, c1, c2) at x: one prediction per regressor."""
        y1, c1, y2, c2 = self._raw(x)
        h = (y2 - y1) / (self.m2 - self.m1)
        g = y1 - self.m1 * h
        return g, h, c1, c2

    def jacobians(self, x):
        """(dg/dx, dh/dx) at x, each (n_out, n_in), from the regressors' analytic
        Jacobians (``predict_J``, as LWPR's): dh = (dy2 - dy1)/(m2 - m1), dg = dy1 - m1 dh."""
        x = np.asarray(x, dtype=float).ravel()
        if x.size != self.n_in:
            raise ValueError(f"x must have {self.n_in} entries, got {x.size}")
        J = []
        for reg in (self.reg1, self.reg2):
            if not hasattr(reg, "predict_J"):
                raise ValueError("jacobians() needs regressors with predict_J(x) -> (y, J)")
            J.append(np.asarray(reg.predict_J(x)[1], dtype=float).reshape(self.n_out, self.n_in))
        Jh = (J[1] - J[0]) / (self.m2 - self.m1)
        return J[0] - self.m1 * Jh, Jh

    def components_batch(self, X):
        """(g, h, c1, c2) at the rows of X (n, n_in), each (n, n_out): one batched
        prediction per regressor (equal to :meth:`components` row by row up to rounding)."""
        X = np.atleast_2d(np.asarray(X, dtype=float))
        (y1, c1), (y2, c2) = (tuple(np.asarray(a, dtype=float).reshape(len(X), self.n_out)
                                    for a in reg.predict(X, return_conf=True)) for reg in (self.reg1, self.reg2))
        h = (y2 - y1) / (self.m2 - self.m1)
        return y1 - self.m1 * h, h, c1, c2

    def jacobians_batch(self, X):
        """(dg/dx, dh/dx) at the rows of X, each (n, n_out, n_in) (batched ``predict_J``)."""
        X = np.atleast_2d(np.asarray(X, dtype=float))
        J1, J2 = (np.asarray(reg.predict_J(X)[1], dtype=float).reshape(len(X), self.n_out, self.n_in)
                  for reg in (self.reg1, self.reg2))
        Jh = (J2 - J1) / (self.m2 - self.m1)
        return J1 - self.m1 * Jh, Jh


class StackedInMassModel(_LinearInMass):
    """Several linear-in-mass models of one input x stacked into one observation,
    y = [y_a; y_b; ...] = [g_a; g_b; ...] + m [h_a; h_b; ...] (the torque and the pads' model
    in one Kalman update: strategy ``fused``). Every part keeps its own confidence and
    measurement noise in the diagonal Sigma, so the filter weighs each output by its own
    variance; the parts must share x and the labelled masses m1, m2 (the mass interpolation
    of Sigma is then one formula for all).

    Attributes as :class:`LinearInMassModel`'s: ``n_in``, ``n_out`` (the parts' sum), ``m1``,
    ``m2``, ``noise_var`` (the parts' concatenated), ``parts``.
    """

    def __init__(self, parts):
        parts = list(parts)
        if len(parts) < 2:
            raise ValueError(f"a stacked model needs at least 2 parts, got {len(parts)}")
        first = parts[0]
        for p in parts[1:]:
            if int(p.n_in) != int(first.n_in):
                raise ValueError(f"the parts' inputs differ: {first.n_in} vs {p.n_in}")
            if (float(p.m1), float(p.m2)) != (float(first.m1), float(first.m2)):
                raise ValueError(f"the parts' labelled masses differ: ({first.m1}, {first.m2}) vs ({p.m1}, {p.m2})")
        self.parts = parts
        self.n_in, self.m1, self.m2 = int(first.n_in), float(first.m1), float(first.m2)
        self.n_out = sum(int(p.n_out) for p in parts)
        self.noise_var = np.concatenate([np.asarray(p.noise_var, dtype=float) for p in parts])

    def lwpr_pair(self):
        """None: the Kalman filter takes the general path (one model's compiled update does not apply)."""
        return None

    def lwpr_pairs(self):
        """Each part's :meth:`LinearInMassModel.lwpr_pair`, or None unless every part has one
        (the batched filter's compiled path, systems/batched_kalman.py)."""
        pairs = [p.lwpr_pair() if hasattr(p, "lwpr_pair") else None for p in self.parts]
        return None if any(p is None for p in pairs) else pairs

    def components(self, x):
        """(g, h, c1, c2) at x, each the parts' concatenated."""
        return tuple(np.concatenate(a) for a in zip(*(p.components(x) for p in self.parts)))

    def components_batch(self, X):
        return tuple(np.hstack(a) for a in zip(*(p.components_batch(X) for p in self.parts)))

    def jacobians(self, x):
        return tuple(np.vstack(a) for a in zip(*(p.jacobians(x) for p in self.parts)))

    def jacobians_batch(self, X):
        return tuple(np.concatenate(a, axis=1) for a in zip(*(p.jacobians_batch(X) for p in self.parts)))
