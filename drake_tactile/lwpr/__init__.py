"""LWPR: locally weighted projection regression (Vijayakumar, D'Souza & Schaal 2005).

A faithful re-implementation of the reference LWPR library's algorithm (see
``/work/shared/LWPR_SPEC.md``): per-output sub-models; input/output
normalisation; receptive fields with incremental PLS and added projections; the
leave-one-out distance-metric gradient (diagonal or full M, optional IDBD meta
learning); RF creation and pruning; the forgetting schedule; the confidence bound.
Pure numerics (numpy + numba): nothing here imports Drake.

Why numba: LWPR is a long chain of small, data-dependent loops (per sample, per
RF, per projection, with early exits), which numpy cannot vectorise without
paying Python/dispatch overhead per RF (~µs each, i.e. 10-100x slower than the C
library).  numba compiles those loops to machine code over packed arrays of RF
state, which makes training and prediction faster than the reference C library
and a single-sample predict a few µs, with no C extension to build.  Kernels are
compiled with ``cache=True`` (numba falls back to a user cache directory when the
install is read-only), so only the very first import on a machine pays the
compile time.

API::

    from drake_tactile.lwpr import LWPR
    m = LWPR(init_D=25.0, ...)           # reference names and defaults
    m.fit(X, Y); m.partial_fit(X, Y)
    Y = m.predict(X); Y, conf = m.predict(X, return_conf=True)
    y, conf = m.predict_one(x)           # fast path, 1-D in / 1-D out
    p = m.predictor(near_radius=0.05)    # control loops: p.predict_into(x, y, conf) -> bool
    Yp = m.update(X, Y)                  # partial_fit + per-sample update predictions
    Y, J = m.predict_J(X)                # Jacobians dY/dX, shape (n, M, N)
    m.n_receptive_fields_; m.get_rf(output, k); m.model_nbytes()
    m.save(path); LWPR.load(path)        # npz (no pickle), bit-identical
"""
from .model import LWPR, NotFittedError
from .predictor import Predictor

__all__ = ["LWPR", "NotFittedError", "Predictor"]
