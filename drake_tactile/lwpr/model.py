"""The scikit-learn-style ``LWPR`` estimator (state in packed arrays, numba kernels)."""
import inspect
import io
import json
import math
import numbers
import os
import sys
import tempfile

import numpy as np

from . import _fileformat
from . import _layout as K
from . import _packed, _predict, _train

_UMASK = os.umask(0o022)  # read once at import (os.umask only reads by setting)
os.umask(_UMASK)

__all__ = ["LWPR", "NotFittedError"]

_FORMAT = _fileformat.FORMAT


class NotFittedError(ValueError, AttributeError):
    """Raised when an unfitted LWPR is used for prediction (sklearn-compatible)."""


_NFE_CACHE = []


def _not_fitted_error_class():
    """Our NotFittedError, also a sklearn NotFittedError when sklearn is loaded."""
    if "sklearn" not in sys.modules:
        return NotFittedError
    if not _NFE_CACHE:
        from sklearn.exceptions import NotFittedError as SkNFE
        _NFE_CACHE.append(type("NotFittedError", (NotFittedError, SkNFE), {}))
    return _NFE_CACHE[0]


def _check_finite(a, name):
    if not np.isfinite(a).all():
        if np.isnan(a).any():
            raise ValueError(f"Input {name} contains NaN.")
        raise ValueError(
            f"Input {name} contains infinity or a value too large for dtype('float64').")


def _as_float_array(A, name):
    if A is None:
        raise ValueError(f"requires {name} to be passed, but the target {name} is None")
    if hasattr(A, "toarray") or hasattr(A, "tocsr"):
        raise TypeError("Sparse data is not supported by LWPR; pass a dense array.")
    a = np.asarray(A)
    if np.iscomplexobj(a):
        raise ValueError("Complex data not supported")
    if a.dtype.kind not in "fiub":
        a = a.astype(np.float64)  # object arrays: raises TypeError on non-numbers
    return np.ascontiguousarray(a, dtype=np.float64)


def _frozen(v):
    """An exact stand-in for a parameter value that is not an immutable scalar (equal only
    for the same type and the same numbers, bit for bit), or None for a value that has
    none."""
    try:
        a = np.asarray(v)
    except Exception:
        return None
    if a.dtype.kind not in "biuf":
        return None
    return (type(v), a.dtype.str, a.shape, a.tobytes())


_IMMUTABLE = (bool, int, float, str, type(None))


# the parameters ``LWPR._config`` reads
_CONFIG_PARAMS = ("kernel", "w_gen", "w_prune", "meta_rate", "penalty", "init_lambda",
                  "final_lambda", "tau_lambda", "init_S2", "add_threshold", "cutoff",
                  "diag_only", "init_D", "init_alpha", "update_D", "meta")


def _vector(value, n, name, positive=True):
    """None -> ones(n); scalar -> full(n); 1-D of length n -> itself."""
    if value is None:
        return np.ones(n)
    v = np.asarray(value, dtype=np.float64)
    if v.ndim == 0:
        v = np.full(n, float(v))
    v = np.ascontiguousarray(v.reshape(-1))
    if v.shape[0] != n:
        raise ValueError(f"{name} must be a scalar or have {n} elements, got {v.shape[0]}")
    if not np.isfinite(v).all() or (positive and (v <= 0).any()):
        raise ValueError(f"{name} must be finite and > 0")
    return v


class LWPR:
    """Locally Weighted Projection Regression (Vijayakumar, D'Souza & Schaal 2005).

    One independent set of receptive fields per output; the reference C library's
    update and prediction rules (see ``drake_tactile/lwpr/__init__.py``).

    Parameters use the reference library's names and defaults (LWPR_SPEC.md §6);
    ``init_D`` may be a scalar (spherical), a 1-D array (diagonal) or an N x N
    positive definite matrix; ``init_alpha`` a scalar, 1-D (diagonal; off-diagonal
    rates are the geometric means) or N x N.  ``norm_in``/``norm_out``: None (=1),
    a scalar or one value per input/output; inputs are divided by them (no mean
    subtraction).  ``kernel``: "gaussian" or "bisquare".  ``cutoff``: prediction
    uses RFs with activation > cutoff.  ``fit`` makes ``n_epochs`` passes, each in
    a random order if ``shuffle`` (seeded by ``random_state``); ``partial_fit``
    learns the samples in the given order.

    Fast path: ``predict_one(x) -> (y, conf)`` for one sample (1-D arrays of length
    n_outputs), with only the length and finiteness of x checked.
    """

    def __init__(self, init_D=25.0, init_alpha=50.0, w_gen=0.1, w_prune=1.0,
                 diag_only=True, update_D=True, meta=False, meta_rate=250.0,
                 penalty=1e-6, init_lambda=0.999, final_lambda=0.99999,
                 tau_lambda=0.9999, init_S2=1e-10, add_threshold=0.5,
                 kernel="gaussian", norm_in=None, norm_out=None, cutoff=0.001,
                 n_epochs=1, shuffle=True, random_state=None):
        self.init_D = init_D
        self.init_alpha = init_alpha
        self.w_gen = w_gen
        self.w_prune = w_prune
        self.diag_only = diag_only
        self.update_D = update_D
        self.meta = meta
        self.meta_rate = meta_rate
        self.penalty = penalty
        self.init_lambda = init_lambda
        self.final_lambda = final_lambda
        self.tau_lambda = tau_lambda
        self.init_S2 = init_S2
        self.add_threshold = add_threshold
        self.kernel = kernel
        self.norm_in = norm_in
        self.norm_out = norm_out
        self.cutoff = cutoff
        self.n_epochs = n_epochs
        self.shuffle = shuffle
        self.random_state = random_state

    # ------------------------------------------------------------------ params
    @classmethod
    def _get_param_names(cls):
        sig = inspect.signature(cls.__init__)
        return [p for p in sig.parameters if p != "self"]

    def get_params(self, deep=True):
        return {p: getattr(self, p) for p in self._get_param_names()}

    def set_params(self, **params):
        valid = set(self._get_param_names())
        for key, value in params.items():
            if key not in valid:
                raise ValueError(f"Invalid parameter {key!r} for estimator {self!r}. "
                                 f"Valid parameters are: {sorted(valid)!r}.")
            setattr(self, key, value)
        return self

    def __repr__(self):
        defaults = {p.name: p.default for p in
                    inspect.signature(type(self).__init__).parameters.values()}
        parts = []
        for k in self._get_param_names():
            v = getattr(self, k, None)
            d = defaults.get(k)
            try:
                same = bool(np.all(v == d)) and type(v) is type(d)
            except Exception:
                same = False
            if not same:
                parts.append(f"{k}={v!r}")
        return f"{type(self).__name__}({', '.join(parts)})"

    def __sklearn_tags__(self):
        from sklearn.utils import InputTags, RegressorTags, Tags, TargetTags
        return Tags(estimator_type="regressor",
                    target_tags=TargetTags(required=True, multi_output=True,
                                           single_output=True),
                    regressor_tags=RegressorTags(poor_score=True),
                    input_tags=InputTags())

    # ------------------------------------------------------------------ config
    def _config(self, N, M):
        """Validate the parameters and turn them into kernel inputs. The same dict again,
        without the work, while N, M and the parameters it reads are the same objects
        (immutable scalars) or hold the same numbers (arrays); the kernels do not write
        its arrays."""
        vals = [getattr(self, name) for name in _CONFIG_PARAMS]
        c = getattr(self, "_config_cache", None)
        if c is not None and c[0] == (N, M) and all(
                v is w if isinstance(v, _IMMUTABLE) else (f is not None and _frozen(v) == f)
                for v, w, f in zip(vals, c[1], c[2])):
            return c[3]
        cfg = self._make_config(N, M)
        frozen = [None if isinstance(v, _IMMUTABLE) else _frozen(v) for v in vals]
        self._config_cache = ((N, M), vals, frozen, cfg)
        return cfg

    def _make_config(self, N, M):
        kern = str(self.kernel).lower()
        if kern not in ("gaussian", "bisquare"):
            raise ValueError("kernel must be 'gaussian' or 'bisquare'")
        kid = 0 if kern == "gaussian" else 1
        for name in ("w_gen", "w_prune", "meta_rate", "penalty", "init_lambda",
                     "final_lambda", "tau_lambda", "init_S2", "add_threshold", "cutoff"):
            v = getattr(self, name)
            if not isinstance(v, numbers.Real) or not math.isfinite(v) or v < 0:
                raise ValueError(f"{name} must be a finite number >= 0, got {v!r}")
        diag = bool(self.diag_only)
        D = np.asarray(self.init_D, dtype=np.float64)
        if D.ndim == 0:
            D = float(D) * np.eye(N)
        elif D.ndim == 1 and D.shape[0] == N:
            D = np.diag(D)
        elif D.shape != (N, N):
            raise ValueError(f"init_D must be a scalar, {N} values or {N}x{N}")
        if not np.isfinite(D).all():
            raise ValueError("init_D must be finite")
        if diag:
            D = np.diag(np.diag(D))
        D = 0.5 * (D + D.T)
        try:
            Mi = np.linalg.cholesky(D).T.copy()  # upper, D = M^T M
        except np.linalg.LinAlgError:
            raise ValueError("init_D must be positive definite") from None
        A = np.asarray(self.init_alpha, dtype=np.float64)
        if A.ndim == 0:
            A = np.full((N, N), float(A))
        elif A.ndim == 1 and A.shape[0] == N:
            A = np.sqrt(np.outer(A, A))
        elif A.shape != (N, N):
            raise ValueError(f"init_alpha must be a scalar, {N} values or {N}x{N}")
        if not np.isfinite(A).all() or (A < 0).any():
            raise ValueError("init_alpha must be finite and >= 0")
        initV = np.ascontiguousarray(np.stack([np.diag(D), np.diag(Mi), np.diag(A)]))
        initG = np.zeros((K.NG, N, N))
        initG[K.GM] = Mi
        initG[K.GD] = Mi.T @ Mi if not diag else D
        initG[K.GA] = np.triu(A)
        if diag:
            initG[K.GD] = D
        wgen, wprune = float(self.w_gen), float(self.w_prune)
        wskip = min(0.001, 0.1 * wgen, wprune)
        qskip = self._q_of_w(wskip, kid, 1e300)
        prm = np.zeros(K.NPRM)
        prm[K.P_WGEN] = wgen
        prm[K.P_WPRUNE] = wprune
        prm[K.P_PEN] = float(self.penalty) / N
        prm[K.P_METARATE] = float(self.meta_rate)
        prm[K.P_INITLAM] = float(self.init_lambda)
        prm[K.P_FINALLAM] = float(self.final_lambda)
        prm[K.P_TAULAM] = float(self.tau_lambda)
        prm[K.P_INITS2] = float(self.init_S2)
        prm[K.P_ADDTHR] = float(self.add_threshold)
        prm[K.P_QSKIP] = qskip
        flg = np.zeros(K.NFLG, dtype=np.int64)
        flg[K.F_DIAG] = int(diag)
        flg[K.F_UPDD] = int(bool(self.update_D))
        flg[K.F_META] = int(bool(self.meta))
        flg[K.F_KERNEL] = kid
        return dict(prm=prm, flg=flg, initV=initV, initG=initG, diag=diag, kid=kid)

    @staticmethod
    def _q_of_w(wmin, kid, big):
        """A q beyond which the activation is surely below ``wmin`` (for early exit)."""
        if kid == 0:
            if wmin <= 0.0:
                return 1500.0  # exp(-750) == 0.0
            return -2.0 * math.log(wmin) * (1 + 1e-9) + 1e-9
        if wmin <= 0.0:
            return 4.0
        return 4.0 * (1.0 - math.sqrt(wmin)) * (1 + 1e-9) + 1e-9

    def _qcut(self, kid):
        c = float(self.cutoff)
        return self._q_of_w(c, kid, 1e300)

    # ------------------------------------------------------------------ state
    def _alloc(self, N, M, cap, diag):
        nG = 0 if diag else N
        rcap = min(N, 3)
        self._V = np.zeros((M, cap, K.NV, N))
        self._PR = np.zeros((M, cap, rcap, K.NPR))
        self._A = np.zeros((M, K.NA, N, cap))
        self._Q = np.zeros((M, cap, rcap, K.NQ, N))
        self._G = np.zeros((M, cap, K.NG, nG, nG))
        self._S = np.zeros((M, cap, K.NS))
        self._I = np.zeros((M, cap, K.NI), dtype=np.int64)
        self._nrf = np.zeros(M, dtype=np.int64)

    def _grow_r(self):
        """One more projection slot (axis 2 of PR and Q)."""
        for name in ("_PR", "_Q"):
            old = getattr(self, name)
            shp = list(old.shape)
            shp[2] += 1
            a = np.zeros(shp, dtype=old.dtype)
            a[:, :, :old.shape[2]] = old
            setattr(self, name, a)

    def _ensure_room(self, m):
        N = self.n_features_in_
        grew = False
        if self._nrf[m] >= self._V.shape[1]:
            self._grow()
            grew = True
        if self._Q.shape[2] >= N:  # room for every projection already
            return grew
        nr = self._I[m, :self._nrf[m], K.NREG]
        while nr.size and nr.max() >= self._Q.shape[2] and self._Q.shape[2] < N:
            self._grow_r()
            grew = True
        return grew

    def _grow(self):
        cap = self._V.shape[1]
        new = max(16, 2 * cap)
        for name in ("_V", "_PR", "_A", "_Q", "_G", "_S", "_I"):
            old = getattr(self, name)
            if name == "_A":  # RF index last
                a = np.zeros(old.shape[:3] + (new,), dtype=old.dtype)
                a[..., :cap] = old
            else:
                a = np.zeros((old.shape[0], new) + old.shape[2:], dtype=old.dtype)
                a[:, :cap] = old
            setattr(self, name, a)

    def _reset(self, N, M, y1d, cfg):
        self.n_features_in_ = N
        self.n_outputs_ = M
        self._y1d = bool(y1d)
        self._norm_in = _vector(self.norm_in, N, "norm_in")
        self._norm_out = _vector(self.norm_out, M, "norm_out")
        self._diag = cfg["diag"]
        self._alloc(N, M, 16, cfg["diag"])
        self.mean_x_ = np.zeros(N)
        self.var_x_ = np.zeros(N)
        self.n_data_ = 0

    def _finish(self):
        """Cache the argument tuple of the prediction kernels."""
        kid = 0 if str(self.kernel).lower() == "gaussian" else 1
        self._kid = kid
        self._pcut = float(self.cutoff)
        self._pargs = (self._V, self._PR, self._A, self._Q, self._G, self._S, self._I, self._nrf,
                       self._norm_in, self._norm_out, self._qcut(kid), float(self.cutoff),
                       bool(self._diag), kid)
        # the prediction pack, built on first use (``prediction_pack``) into this slot, so that
        # predicting leaves the estimator's attributes as they were
        self._pack = [None]

    def predictor(self, near_radius: float = 0.0):
        """A :class:`~drake_tactile.lwpr.predictor.Predictor` on this model: single-sample
        prediction into the caller's arrays, ``predict_one``'s numbers bit for bit; with
        ``near_radius`` > 0 only the receptive fields near the last query are tested."""
        from .predictor import Predictor

        return Predictor(self, near_radius)

    def prediction_pack(self):
        """The prediction pack as the argument tuple of the compiled kernels
        ``predictor.predict_one_packed_into`` and ``predict_one_near_into``: (P, A, nrf,
        norm_in, norm_out, qcut, cutoff, kern), P one contiguous row of numbers per RF
        (built on first use after each training call, then shared until the next). None for
        a full metric or an unfitted model. ``predict_one``'s numbers bit for bit from about
        half the memory."""
        if not self._is_fitted() or not self._diag:
            return None
        if self._pcut != self.cutoff:
            self._finish()
        if self._pack[0] is None:
            V, PR, A, Q, G, S, I, nrf, norm_in, norm_out, qcut, cutoff, _, kid = self._pargs
            P = np.zeros((V.shape[0], V.shape[1], _packed.pack_width(V.shape[3], Q.shape[2])))
            _packed.pack_prediction(V, PR, A, Q, S, I, nrf, P)
            self._pack[0] = (P, A, nrf, norm_in, norm_out, qcut, cutoff, kid)
        return self._pack[0]

    def _is_fitted(self):
        return hasattr(self, "_pargs")

    def _check_fitted(self):
        if not self._is_fitted():
            raise _not_fitted_error_class()(
                f"This {type(self).__name__} instance is not fitted yet. Call 'fit' or "
                "'partial_fit' with appropriate arguments before using this estimator.")

    # ------------------------------------------------------------------ input checks
    def _check_X(self, X, allow_1d=False, finite=True):
        """X as a C-contiguous float64 2-D array (and whether it was one 1-D sample); NaN
        or infinity raises unless ``finite`` is False (the caller's kernel checks it)."""
        X = _as_float_array(X, "X")
        single = False
        if X.ndim == 1 and allow_1d and self._is_fitted() \
                and X.shape[0] == self.n_features_in_:
            X = X.reshape(1, -1)
            single = True
        if X.ndim != 2:
            raise ValueError(f"Expected 2D array, got {X.ndim}D array instead. Reshape "
                             "your data using array.reshape(-1, 1) if it has a single "
                             "feature or array.reshape(1, -1) if it is a single sample.")
        if X.shape[0] < 1:
            raise ValueError(f"Found array with 0 sample(s) (shape={X.shape}) while a "
                             "minimum of 1 is required.")
        if X.shape[1] < 1:
            raise ValueError(f"Found array with 0 feature(s) (shape={X.shape}) while a "
                             "minimum of 1 is required.")
        if finite:
            _check_finite(X, "X")
        return X, single

    def _check_Xy(self, X, Y):
        if Y is None:
            raise ValueError("requires y to be passed, but the target y is None")
        X, _ = self._check_X(X)
        Y = _as_float_array(Y, "y")
        y1d = Y.ndim == 1
        if y1d:
            Y = Y.reshape(-1, 1)
        if Y.ndim != 2 or Y.shape[1] < 1:
            raise ValueError(f"y must be 1-D or 2-D with >= 1 column, got shape {Y.shape}")
        if Y.shape[0] != X.shape[0]:
            raise ValueError(f"Found input variables with inconsistent numbers of "
                             f"samples: [{X.shape[0]}, {Y.shape[0]}]")
        _check_finite(Y, "y")
        return X, np.ascontiguousarray(Y), y1d

    def _check_nfeatures(self, X):
        if X.shape[1] != self.n_features_in_:
            raise ValueError(f"X has {X.shape[1]} features, but {type(self).__name__} is "
                             f"expecting {self.n_features_in_} features as input.")

    # ------------------------------------------------------------------ training
    def _train(self, X, Y, cfg, yp=None):
        n = X.shape[0]
        if yp is None:
            yp = np.empty((Y.shape[1], n))
        Xn = np.ascontiguousarray(X / self._norm_in)
        Yn = Y / self._norm_out
        self.n_data_ = int(_train.update_input_stats(self.mean_x_, self.var_x_,
                                                self.n_data_, X))
        for m in range(Y.shape[1]):
            yn = np.ascontiguousarray(Yn[:, m])
            start = 0
            while True:
                start = _train.train_output(self._V, self._PR, self._A, self._Q, self._G,
                                       self._S, self._I, self._nrf, m, Xn, yn, start,
                                       cfg["prm"], cfg["flg"], cfg["initV"],
                                       cfg["initG"], yp[m])
                self._ensure_room(m)
                if start >= n:
                    break

    def _rng(self):
        rs = self.random_state
        if isinstance(rs, np.random.RandomState):
            return rs.permutation
        if isinstance(rs, np.random.Generator):
            return rs.permutation
        return np.random.default_rng(rs).permutation

    def fit(self, X, Y, *, on_epoch=None):
        """Start afresh and make ``n_epochs`` passes over (X, Y).

        ``on_epoch(k)``, if given, is called after pass k (1-based), e.g. for a progress
        bar; it does not change the fit."""
        X, Y, y1d = self._check_Xy(X, Y)
        n_epochs = self.n_epochs
        if not isinstance(n_epochs, numbers.Integral) or n_epochs < 1:
            raise ValueError(f"n_epochs must be an integer >= 1, got {n_epochs!r}")
        cfg = self._config(X.shape[1], Y.shape[1])
        _vector(self.norm_in, X.shape[1], "norm_in")
        _vector(self.norm_out, Y.shape[1], "norm_out")
        self._reset(X.shape[1], Y.shape[1], y1d, cfg)
        perm = self._rng() if self.shuffle else None
        for epoch in range(int(n_epochs)):
            if perm is not None:
                idx = perm(X.shape[0])
                self._train(X[idx], Y[idx], cfg)
            else:
                self._train(X, Y, cfg)
            if on_epoch is not None:
                on_epoch(epoch + 1)
        self._finish()
        return self

    def output_model(self, columns):
        """An unfitted copy of this model for the outputs ``columns`` (indices into Y's
        columns) alone: the same parameters, ``norm_out`` restricted to them. Fitted on
        the same X and ``Y[:, columns]``, its receptive fields are this model's for those
        outputs: every output trains on its own, in the same sample order
        (``random_state`` seeds the order; with None the orders differ). See
        :meth:`join_outputs`."""
        columns = [int(c) for c in np.atleast_1d(columns)]
        params = self.get_params()
        norm_out = params["norm_out"]
        if norm_out is not None and np.ndim(norm_out) == 1:
            norm_out = np.asarray(norm_out, dtype=float)
            if any(not 0 <= c < norm_out.shape[0] for c in columns):
                raise ValueError(f"columns {columns} out of range for {norm_out.shape[0]} outputs")
            params["norm_out"] = norm_out[columns]
        return type(self)(**params)

    def join_outputs(self, parts):
        """Make this (unfitted) model the fit of its outputs from ``parts``, a list of
        (columns, model) with each model :meth:`output_model` ``(columns)`` fitted on this
        model's X and those columns of Y; every output in exactly one part. The result
        predicts what ``fit`` on the whole Y would, bit for bit, when ``random_state`` is
        set (tests). Returns self."""
        parts = [([int(c) for c in np.atleast_1d(cols)], m) for cols, m in parts]
        columns = sorted(c for cols, _ in parts for c in cols)
        M = len(columns)
        if columns != list(range(M)):
            raise ValueError(f"every output must be in exactly one part, got columns {columns}")
        first = parts[0][1]
        for cols, m in parts:
            if not m._is_fitted():
                raise ValueError("join_outputs needs fitted parts")
            if m.n_outputs_ != len(cols):
                raise ValueError(f"a part for columns {cols} has {m.n_outputs_} outputs")
            same = (m.n_features_in_ == first.n_features_in_ and m.n_data_ == first.n_data_
                    and m._diag == first._diag and np.array_equal(m.mean_x_, first.mean_x_)
                    and np.array_equal(m.var_x_, first.var_x_) and np.array_equal(m._norm_in, first._norm_in))
            mine = self.output_model(cols).get_params()
            theirs = m.get_params()
            if not same or any(not np.array_equal(np.asarray(mine[k], dtype=object),
                                                  np.asarray(theirs[k], dtype=object)) for k in mine):
                raise ValueError("the parts were not fitted with this model's parameters on the same inputs")
        N = first.n_features_in_
        cfg = self._config(N, M)
        self._reset(N, M, False, cfg)
        cap = max(m._V.shape[1] for _, m in parts)
        rcap = max(m._PR.shape[2] for _, m in parts)
        while self._V.shape[1] < cap:
            self._grow()
        while self._PR.shape[2] < rcap:
            self._grow_r()
        for cols, m in parts:
            k, r = m._V.shape[1], m._PR.shape[2]
            for i, c in enumerate(cols):
                self._V[c, :k] = m._V[i]
                self._PR[c, :k, :r] = m._PR[i]
                self._A[c, ..., :k] = m._A[i]
                self._Q[c, :k, :r] = m._Q[i]
                self._G[c, :k] = m._G[i]
                self._S[c, :k] = m._S[i]
                self._I[c, :k] = m._I[i]
                self._nrf[c] = m._nrf[i]
                self._norm_out[c] = m._norm_out[i]
        self.mean_x_, self.var_x_, self.n_data_ = first.mean_x_.copy(), first.var_x_.copy(), first.n_data_
        self._finish()
        return self

    def partial_fit(self, X, Y):
        """Learn the samples of (X, Y) one by one, in order (incremental)."""
        X, Y, y1d = self._check_Xy(X, Y)
        return self._partial_fit(X, Y, y1d)

    def _partial_fit(self, X, Y, y1d=False, _yp=None):
        if self._is_fitted():
            self._check_nfeatures(X)
            if Y.shape[1] != self.n_outputs_:
                raise ValueError(f"y has {Y.shape[1]} outputs, but {type(self).__name__} "
                                 f"was trained with {self.n_outputs_} outputs.")
            if self._diag != bool(self.diag_only):
                raise ValueError("diag_only cannot change after training started")
            cfg = self._config(X.shape[1], Y.shape[1])
        else:
            cfg = self._config(X.shape[1], Y.shape[1])
            _vector(self.norm_in, X.shape[1], "norm_in")
            _vector(self.norm_out, Y.shape[1], "norm_out")
            self._reset(X.shape[1], Y.shape[1], y1d, cfg)
        self._train(X, Y, cfg, _yp)
        self._finish()
        return self

    def update(self, X, Y):
        """``partial_fit`` that also returns, per sample, the prediction the reference
        library's ``lwpr_update`` returns: the w-weighted mean of the trustworthy
        updated RFs' predictions (after their update; 0 if none), in output units.
        Shape as ``predict`` would give for X."""
        X2, Y2, y1d = self._check_Xy(X, Y)
        yp = np.empty((Y2.shape[1], X2.shape[0]))
        self._partial_fit(X2, Y2, y1d, _yp=yp)
        out = yp.T * self._norm_out
        return out[:, 0] if self._y1d else out

    # ------------------------------------------------------------------ prediction
    def predict(self, X, return_conf=False):
        """Predict Y (n, M) [or (n,) if trained on 1-D y]; a single 1-D sample of
        length n_features gives (M,) [or a scalar].  With ``return_conf`` also the
        LWPR confidence bound, same shape, in output units (1e20*norm_out where no
        RF is active)."""
        self._check_fitted()
        X, single = self._check_X(X, allow_1d=True, finite=False)
        self._check_nfeatures(X)
        if self._pcut != self.cutoff:
            self._finish()
        n = X.shape[0]
        M = self.n_outputs_
        Y = np.empty((n, M))
        packed = self.prediction_pack()
        if packed is not None:
            Cf = np.empty((n, M)) if return_conf else Y  # Cf is not written without conf
            if _packed.predict_batch_packed(*packed, X, bool(return_conf), Y, Cf) >= 0:
                _check_finite(X, "X")  # the kernel found NaN or infinity: raises
        else:
            Cf = np.empty((n, M))
            _check_finite(X, "X")
            a = self._pargs
            _predict.predict_batch(a[0], a[1], a[2], a[3], a[4], a[5], a[6], a[7], X, a[8], a[9],
                            a[10], a[11], a[12], a[13], bool(return_conf), Y, Cf)
        if single:
            Y, Cf = Y[0], Cf[0]
        if self._y1d:
            Y, Cf = Y[..., 0], Cf[..., 0]
        return (Y, Cf) if return_conf else Y

    def predict_J(self, X):
        """Predictions and Jacobians dY/dX: returns (Y, J) with J of shape
        (n, M, N) [(n, N) if trained on 1-D y; a single 1-D sample drops n]."""
        self._check_fitted()
        X, single = self._check_X(X, allow_1d=True)
        self._check_nfeatures(X)
        if self._pcut != self.cutoff:
            self._finish()
        n, M, N = X.shape[0], self.n_outputs_, self.n_features_in_
        Y = np.empty((n, M))
        J = np.empty((n, M, N))
        a = self._pargs
        _predict.predict_jacobian(a[0], a[1], a[2], a[3], a[4], a[5], a[6], a[7], X, a[8], a[9],
                           a[10], a[11], a[12], a[13], Y, J)
        if single:
            Y, J = Y[0], J[0]
        if self._y1d:
            Y, J = Y[..., 0], J[..., 0, :]
        return Y, J

    def activation(self, X):
        """The largest activation w of a trustworthy receptive field at each sample, per
        output: (n, M) [a single 1-D sample gives (M,)]; the prediction ignores fields below
        ``cutoff``, so a value below it means no field supports the query (the prediction
        falls back to 0 with confidence 1e20 norm_out). How far a query is from the training
        data, in the model's own metric."""
        self._check_fitted()
        X, single = self._check_X(X, allow_1d=True)
        self._check_nfeatures(X)
        Xn = X / self._norm_in
        out = np.zeros((X.shape[0], self.n_outputs_))
        for m in range(self.n_outputs_):
            nk = int(self._nrf[m])
            trust = self._I[m, :nk, K.TRUST] != 0
            if nk == 0 or not trust.any():
                continue
            c = self._A[m, K.AC, :, :nk][:, trust]
            d = Xn[:, :, None] - c[None]
            if self._diag:
                q = np.einsum("nik,ik->nk", d * d, self._A[m, K.ADD, :, :nk][:, trust])
            else:
                Mm = self._G[m, :nk, K.GM][trust]  # (k, N, N), upper triangular: D = M' M
                q = np.einsum("kai,nik->nka", Mm, d) ** 2
                q = q.sum(-1)
            if str(self.kernel).lower() == "gaussian":
                w = np.exp(-0.5 * q)
            else:
                u = np.maximum(1.0 - 0.25 * q, 0.0)
                w = u * u
            out[:, m] = w.max(axis=1)
        return out[0] if single else out

    def predict_one(self, x):
        """Fast path for one sample: x (N,) -> (y (M,), conf (M,)), output units.

        Minimal checking: x is converted to a contiguous float64 vector, its length
        checked, and NaN or infinity raises ``ValueError`` (tested inside the numba
        kernel, no extra numpy call).  Always 1-D outputs, even for a model trained
        on 1-D y.  This is the control loop's call (a few µs).
        """
        if type(x) is not np.ndarray or x.dtype != np.float64 or x.ndim != 1 \
                or not x.flags.c_contiguous:
            x = np.ascontiguousarray(x, dtype=np.float64).reshape(-1)
        try:
            a = self._pargs
        except AttributeError:
            self._check_fitted()
        if x.shape[0] != a[8].shape[0]:
            raise ValueError(f"x has {x.shape[0]} features, expected {a[8].shape[0]}")
        return _predict.predict_one(*a, x)

    def score(self, X, y):
        """Coefficient of determination R^2 (uniform average over outputs)."""
        yp = self.predict(X)
        y = np.asarray(y, dtype=np.float64)
        yp = np.asarray(yp).reshape(y.shape)
        y2 = y.reshape(y.shape[0], -1)
        p2 = yp.reshape(y.shape[0], -1)
        ss_res = ((y2 - p2) ** 2).sum(0)
        ss_tot = ((y2 - y2.mean(0)) ** 2).sum(0)
        r2 = np.where(ss_tot > 0, 1 - ss_res / np.where(ss_tot > 0, ss_tot, 1),
                      np.where(ss_res > 0, 0.0, 1.0))
        return float(r2.mean())

    # ------------------------------------------------------------------ inspection
    @property
    def n_receptive_fields_(self):
        """Number of receptive fields per output (int array of length n_outputs)."""
        self._check_fitted()
        return self._nrf.copy()

    def get_rf(self, output, k):
        """Copy of the state of RF k of ``output`` as a dict (names as in the spec)."""
        self._check_fitted()
        if not 0 <= k < self._nrf[output]:
            raise IndexError("no such receptive field")
        v, q, s, i = self._V[output, k], self._Q[output, k], self._S[output, k], \
            self._I[output, k]
        ac = self._A[output, :, :, k]
        pr = self._PR[output, k]
        R = int(i[K.NREG])
        N = self.n_features_in_
        if self._diag:
            Mm, D = np.diag(v[K.MD]), np.diag(ac[K.ADD])
            alpha, b, h = np.diag(v[K.ALD]), np.diag(v[K.BD]), np.diag(v[K.HD])
        else:
            g = self._G[output, k]
            Mm, D, alpha, b, h = g[K.GM], g[K.GD], g[K.GA], g[K.GB], g[K.GH]
        out = dict(c=ac[K.AC], D=D, M=Mm, alpha=alpha, b=b, h=h,
                   mean_x=v[K.MEANX], var_x=v[K.VARX], beta0=s[K.BETA0],
                   sum_e2=s[K.SUME2], SSp=s[K.SSP], nReg=R,
                   trustworthy=bool(i[K.TRUST]),
                   U=q[:R, K.QU], P=q[:R, K.QP], SXresYres=q[:R, K.QSXY],
                   SSXres=q[:R, K.QSSX])
        for name, f in (("beta", K.BETA), ("SSYres", K.SSY), ("SSs2", K.SSS2),
                        ("sum_w", K.SUMW), ("sum_e_cv2", K.SUMECV2),
                        ("n_data", K.NDATA), ("lambda", K.LAM), ("H", K.HH),
                        ("r", K.RR)):
            out[name] = pr[:R, f]
        del N
        return {k2: (np.array(val, copy=True) if isinstance(val, np.ndarray) else val)
                for k2, val in out.items()}

    def model_nbytes(self):
        """Bytes of RF state in use (what ``save`` stores, before compression)."""
        self._check_fitted()
        per_rf = sum(a[0, 0].nbytes for a in (self._V, self._PR, self._Q, self._G, self._S, self._I))
        per_rf += self._A[0, ..., 0].nbytes
        return int(per_rf * int(self._nrf.sum()))

    # ------------------------------------------------------------------ persistence
    def _params_json(self):
        p = {}
        for k, v in self.get_params().items():
            if isinstance(v, np.ndarray):
                v = v.tolist()
            elif isinstance(v, (np.generic,)):
                v = v.item()
            if k == "random_state" and not (v is None or isinstance(v, int)):
                v = None
            p[k] = v
        return json.dumps(p)

    def to_bytes(self):
        """The model file's bytes (an uncompressed .npz, no pickle; see ``save``)."""
        self._check_fitted()
        kmax = max(1, int(self._nrf.max()))
        arrays = dict(
            format=np.array(_FORMAT), params=np.array(self._params_json()),
            V=self._V[:, :kmax], PR=self._PR[:, :kmax], A=self._A[..., :kmax], Q=self._Q[:, :kmax], G=self._G[:, :kmax],
            S=self._S[:, :kmax], I=self._I[:, :kmax], nrf=self._nrf,
            norm_in=self._norm_in, norm_out=self._norm_out, mean_x=self.mean_x_,
            var_x=self.var_x_,
            meta=np.array([self.n_data_, int(self._y1d), int(self._diag)],
                          dtype=np.int64))
        buf = io.BytesIO()
        np.savez(buf, **arrays)
        return buf.getvalue()

    def save(self, path):
        """Write the model to ``path`` as an uncompressed .npz (no pickle), atomically
        (a temporary file in the same directory renamed over ``path``), with the modes of
        the user's umask.  The format
        is documented in ``drake_tactile/lwpr/_fileformat.py``."""
        data = self.to_bytes()
        path = os.fspath(path)
        fd, tmp = tempfile.mkstemp(dir=os.path.dirname(os.path.abspath(path)),
                                   prefix="." + os.path.basename(path) + ".", suffix=".tmp")
        try:
            os.fchmod(fd, 0o666 & ~_UMASK)  # mkstemp's 0600: the modes open() would give instead
            with os.fdopen(fd, "wb") as f:
                f.write(data)
            os.replace(tmp, path)
        except BaseException:
            if os.path.exists(tmp):
                os.unlink(tmp)
            raise

    @classmethod
    def load(cls, path):
        """Read a model written by ``save``; predictions are bit-identical.

        Every array is checked against the format (``_fileformat.py``: shapes against
        the numbers of inputs, outputs, RFs and projections, dtypes, finiteness, value
        ranges, the distance metric against its factor) and the parameters as ``fit``
        checks them; an invalid or unreadable file raises ``ValueError`` naming the
        file and the field.  A missing file raises ``FileNotFoundError``."""
        with open(path, "rb") as f:
            data = f.read()
        return cls.from_bytes(data, source=os.fspath(path))

    @classmethod
    def from_bytes(cls, data, source="<bytes>"):
        """``load`` from the bytes of a model file; ``source`` names it in errors."""
        try:
            z = np.load(io.BytesIO(data), allow_pickle=False)
        except _fileformat.READ_ERRORS as err:
            raise ValueError(f"{source}: not a readable LWPR model file (.npz): "
                             f"{type(err).__name__}: {err}") from None
        if not isinstance(z, np.lib.npyio.NpzFile):
            raise ValueError(f"{source}: not an LWPR model file (.npz): a single "
                             f"{type(z).__name__}")
        with z:
            st = _fileformat.read_state(z, source)
        params = st["params"]
        unknown = sorted(set(params) - set(cls._get_param_names()))
        if unknown:
            raise ValueError(f"{source}: invalid LWPR model file: field 'params': "
                             f"unknown parameters {unknown}")
        model = cls(**params)
        try:
            model._config(st["N"], st["M"])
        except (ValueError, TypeError) as err:
            raise ValueError(f"{source}: invalid LWPR model file: field 'params': "
                             f"{err}") from None
        for name in ("V", "PR", "A", "Q", "G", "S", "I"):
            setattr(model, "_" + name, st[name])
        model._nrf = st["nrf"]
        model._norm_in = st["norm_in"]
        model._norm_out = st["norm_out"]
        model.mean_x_ = st["mean_x"]
        model.var_x_ = st["var_x"]
        model.n_data_ = st["n_data"]
        model._y1d = st["y1d"]
        model._diag = st["diag"]
        model.n_features_in_ = st["N"]
        model.n_outputs_ = st["M"]
        model._finish()
        return model
