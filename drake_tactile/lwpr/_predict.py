"""numba kernels of LWPR's prediction on the RF store itself (any distance metric, and the
Jacobians dY/dX); the diagonal metric's fast paths on the prediction pack are in
``_packed.py``."""
import math

import numpy as np
from numba import njit

from ._layout import (
    MEANX, BETA, SSS2, SUMW, SUMECV2, NDATA, AC, ADD, QU, QP, GD, BETA0, SSP, NREG, TRUST,
)
from ._train import _all_q


@njit(cache=True, inline="always")
def _rf_weight(q, kern):
    """A receptive field's activation at squared distance q: the Gaussian exp(-q/2)
    (``kern`` 0) or the bisquare (1 - q/4)^2 inside q < 4 (``kern`` 1)."""
    if kern == 0:
        return math.exp(-0.5 * q)
    u = 1.0 - 0.25 * q
    return u * u if u > 0.0 else 0.0


@njit(cache=True, inline="always")
def _projections_used(I, PR, m, k, N):
    """The projections a prediction of RF (m, k) uses: all nReg, or nReg - 1 while the last
    one has seen <= 2N samples (LWPR_SPEC.md, prediction)."""
    R = I[m, k, NREG]
    if PR[m, k, R - 1, NDATA] <= 2.0 * N:
        return R - 1
    return R


@njit(cache=True, inline="always")
def _normalised_into(x, norm_in, xn):
    """xn = x / norm_in elementwise; False (xn unspecified) if x holds NaN or infinity."""
    for i in range(x.shape[0]):
        if not math.isfinite(x[i]):
            return False
        xn[i] = x[i] / norm_in[i]
    return True


@njit(cache=True)
def _first_dimension_q(A, m, nk, x, qbuf):
    """qbuf[k] = the first dimension's term of q, (x - c_0)^2 D_00, for the RFs k < nk of
    output m (0.0 + the term, as the sums over dimensions start), scanning ``A`` contiguously."""
    for k in range(nk):
        qbuf[k] = 0.0
    for k in range(nk):
        d = x - A[m, AC, 0, k]
        qbuf[k] += d * d * A[m, ADD, 0, k]


@njit(cache=True)
def _candidate_q(A, m, nk, xn, qcut, qbuf, cbuf):
    """Diagonal metric: the RFs k < nk of output m that can have q <= qcut, their indices
    ascending in cbuf[:nc] (nc returned) and their q = (xn-c)' D (xn-c) in qbuf[k].

    Each q is summed over i in order 0..N-1 exactly as in ``_all_q``; an RF is dropped
    as soon as its partial sum exceeds qcut: the terms d*d*D_ii are >= 0 and adding a
    number >= 0 never lowers a rounded sum, so its full q would exceed qcut too (and a NaN
    q is dropped, as the prediction skips it). The first dimension runs over all RFs
    (contiguous); later ones only over the survivors."""
    N = xn.shape[0]
    _first_dimension_q(A, m, nk, xn[0], qbuf)
    nc = 0
    for k in range(nk):
        if qbuf[k] <= qcut:
            cbuf[nc] = k
            nc += 1
    for i in range(1, N):
        x = xn[i]
        for j in range(nc):
            k = cbuf[j]
            d = x - A[m, AC, i, k]
            qbuf[k] += d * d * A[m, ADD, i, k]
        n_keep = 0
        for j in range(nc):
            k = cbuf[j]
            if qbuf[k] <= qcut:
                cbuf[n_keep] = k
                n_keep += 1
        nc = n_keep
    return nc


@njit(cache=True)
def _predict_point(V, PR, A, Q, G, S, I, nrf, m, xn, qcut, cutoff, diag, kern, want_conf, tmp,
                   qbuf, cbuf):
    """Spec section 5: prediction and confidence of output m (normalised units).

    ``cbuf`` (int64, >= the RF capacity) is work space: with a diagonal metric only the
    RFs that can pass the qcut test are visited (``_candidate_q``), in the same ascending
    order as the full scan, so the sums and the result are the same bit for bit."""
    N = xn.shape[0]
    sum_w = 0.0
    sum_wy = 0.0
    sum_wyy = 0.0
    sum_conf = 0.0
    nk = nrf[m]
    if diag:
        nc = _candidate_q(A, m, nk, xn, qcut, qbuf, cbuf)
    else:
        _all_q(A, G, m, nk, xn, diag, qbuf)
        nc = nk
    for jc in range(nc):
        k = cbuf[jc] if diag else jc
        q = qbuf[k]
        if q > qcut or I[m, k, TRUST] == 0:
            continue
        w = _rf_weight(q, kern)
        if not (w > cutoff):
            continue
        nR = _projections_used(I, PR, m, k, N)
        for i in range(N):
            tmp[i] = xn[i] - V[m, k, MEANX, i]
        yp = S[m, k, BETA0]
        sig = 0.0
        for j in range(nR):
            sj = 0.0
            for i in range(N):
                sj += Q[m, k, j, QU, i] * tmp[i]
            if j < nR - 1:
                for i in range(N):
                    tmp[i] -= Q[m, k, j, QP, i] * sj
            yp += sj * PR[m, k, j, BETA]
            if want_conf:
                sig += sj * sj / PR[m, k, j, SSS2]
        if want_conf:
            r = nR - 1
            sig = PR[m, k, r, SUMECV2] / (PR[m, k, r, SUMW] - S[m, k, SSP]) * (1.0 + w * sig)
            sum_wyy += w * yp * yp
            sum_conf += w * sig
        sum_wy += w * yp
        sum_w += w
    if sum_w > 0.0:
        yv = sum_wy / sum_w
        if want_conf:
            conf = math.sqrt(abs(sum_conf + sum_wyy - sum_wy * yv)) / sum_w
        else:
            conf = 0.0
    else:
        yv = 0.0
        conf = 1e20
    return yv, conf


@njit(cache=True)
def predict_batch(V, PR, A, Q, G, S, I, nrf, X, norm_in, norm_out, qcut, cutoff, diag, kern,
                  want_conf, Y, Cf):
    """Predict raw X (n, N) into Y, Cf (n, M) in output units."""
    n, N = X.shape
    M = nrf.shape[0]
    xn = np.empty(N)
    tmp = np.empty(N)
    qbuf = np.empty(V.shape[1])
    cbuf = np.empty(V.shape[1], dtype=np.int64)
    for t in range(n):
        for i in range(N):
            xn[i] = X[t, i] / norm_in[i]
        for m in range(M):
            yv, cv = _predict_point(V, PR, A, Q, G, S, I, nrf, m, xn, qcut, cutoff, diag, kern,
                                    want_conf, tmp, qbuf, cbuf)
            Y[t, m] = yv * norm_out[m]
            Cf[t, m] = cv * norm_out[m]


@njit(cache=True)
def predict_one(V, PR, A, Q, G, S, I, nrf, norm_in, norm_out, qcut, cutoff, diag, kern, x):
    """Single raw sample x (N,) -> (y (M,), conf (M,)) in output units.

    Raises ValueError if x holds NaN or infinity."""
    N = x.shape[0]
    M = nrf.shape[0]
    xn = np.empty(N)
    tmp = np.empty(N)
    qbuf = np.empty(V.shape[1])
    cbuf = np.empty(V.shape[1], dtype=np.int64)
    if not _normalised_into(x, norm_in, xn):
        raise ValueError("Input x contains NaN or infinity.")
    y = np.empty(M)
    cf = np.empty(M)
    for m in range(M):
        yv, cv = _predict_point(V, PR, A, Q, G, S, I, nrf, m, xn, qcut, cutoff, diag, kern,
                                True, tmp, qbuf, cbuf)
        y[m] = yv * norm_out[m]
        cf[m] = cv * norm_out[m]
    return y, cf


@njit(cache=True)
def predict_jacobian(V, PR, A, Q, G, S, I, nrf, X, norm_in, norm_out, qcut, cutoff, diag,
                     kern, Y, J):
    """Predictions Y (n, M) and Jacobians J (n, M, N) = dY/dX for raw X (spec 5)."""
    n, N = X.shape
    M = nrf.shape[0]
    xn = np.empty(N)
    xz = np.empty(N)
    a = np.empty(N)
    slope = np.empty(N)
    Dx = np.empty(N)
    dw_sum = np.empty(N)
    g_sum = np.empty(N)
    Jres = np.empty((N, N))
    qbuf = np.empty(V.shape[1])
    for t in range(n):
        for i in range(N):
            xn[i] = X[t, i] / norm_in[i]
        for m in range(M):
            nk = nrf[m]
            _all_q(A, G, m, nk, xn, diag, qbuf)
            sw = 0.0
            swy = 0.0
            for i in range(N):
                dw_sum[i] = 0.0
                g_sum[i] = 0.0
            for k in range(nk):
                q = qbuf[k]
                if q > qcut or I[m, k, TRUST] == 0:
                    continue
                if kern == 0:
                    w = math.exp(-0.5 * q)
                    dwdq = -0.5 * w
                else:
                    u = 1.0 - 0.25 * q
                    w = u * u if u > 0.0 else 0.0
                    dwdq = -0.5 * u if u > 0.0 else 0.0
                if not (w > cutoff):
                    continue
                nR = _projections_used(I, PR, m, k, N)
                # D (xn - c)
                if diag:
                    for i in range(N):
                        Dx[i] = A[m, ADD, i, k] * (xn[i] - A[m, AC, i, k])
                else:
                    for i in range(N):
                        tt = 0.0
                        for j in range(N):
                            tt += G[m, k, GD, i, j] * (xn[j] - A[m, AC, j, k])
                        Dx[i] = tt
                # local model and its slope: s_r = a_r . xz with a_r = Jres^T U_r
                for i in range(N):
                    xz[i] = xn[i] - V[m, k, MEANX, i]
                    slope[i] = 0.0
                    for j in range(N):
                        Jres[i, j] = 1.0 if i == j else 0.0
                yk = S[m, k, BETA0]
                for r in range(nR):
                    sr = 0.0
                    for j in range(N):
                        aj = 0.0
                        for i in range(N):
                            aj += Q[m, k, r, QU, i] * Jres[i, j]
                        a[j] = aj
                        sr += aj * xz[j]
                    b = PR[m, k, r, BETA]
                    yk += b * sr
                    for j in range(N):
                        slope[j] += b * a[j]
                    for i in range(N):
                        pi = Q[m, k, r, QP, i]
                        for j in range(N):
                            Jres[i, j] -= pi * a[j]
                sw += w
                swy += w * yk
                for i in range(N):
                    dwdx = 2.0 * dwdq * Dx[i]
                    dw_sum[i] += dwdx
                    g_sum[i] += yk * dwdx + w * slope[i]
            if sw > 0.0:
                yv = swy / sw
                for i in range(N):
                    J[t, m, i] = (g_sum[i] - yv * dw_sum[i]) / sw * norm_out[m] / norm_in[i]
            else:
                yv = 0.0
                for i in range(N):
                    J[t, m, i] = 0.0
            Y[t, m] = yv * norm_out[m]


@njit(cache=True)
def predict_one_into(V, PR, A, Q, G, S, I, nrf, norm_in, norm_out, qcut, cutoff, diag, kern, x,
                     y, cf, xn, tmp, qbuf, cbuf):
    """``predict_one`` writing into caller-owned arrays: y, cf (M,) receive the prediction
    and confidence in output units; xn, tmp (N,), qbuf (float64) and cbuf (int64, both >=
    the RF capacity) are work space. The same operations as ``predict_one`` (bit-identical results), no allocation.
    Returns False, leaving y and cf unspecified, if x holds NaN or infinity."""
    M = nrf.shape[0]
    if not _normalised_into(x, norm_in, xn):
        return False
    for m in range(M):
        yv, cv = _predict_point(V, PR, A, Q, G, S, I, nrf, m, xn, qcut, cutoff, diag, kern,
                                True, tmp, qbuf, cbuf)
        y[m] = yv * norm_out[m]
        cf[m] = cv * norm_out[m]
    return True
