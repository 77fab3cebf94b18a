"""numba kernels of LWPR's prediction on the prediction pack: one contiguous row per
receptive field holding exactly the numbers a prediction reads (diagonal metric). The same
numbers as ``_predict.py``'s kernels bit for bit, from about half the memory."""
import math

import numpy as np
from numba import njit

from ._layout import (
    MEANX, BETA, SSS2, SUMW, SUMECV2, AC, ADD, QU, QP, BETA0, SSP, TRUST,
)
from ._predict import _candidate_q, _first_dimension_q, _normalised_into, _projections_used, _rf_weight


# ---- the prediction pack ---------------------------------------------------------------
# Per (output m, rf k) one contiguous row of P (float64 (M, K, pack_width(N, Rcap))) with
# exactly the numbers a prediction reads of that RF, in the order it reads them:
PK_SCAN = 0    # (centre_i, D_ii) for i = 0 .. N-1, interleaved (2N numbers): the activation scan
# then, from 2N:
PK_BETA0 = 0
PK_NR = 1      # the number of projections the prediction uses (nReg, or nReg - 1 while
               # the last one has seen <= 2N samples)
PK_TRUST = 2
PK_SIG = 3     # SUMECV2 / (SUMW - SSp) of the last projection used (the confidence's scale)
PK_MEANX = 4   # mean_x (N); then each projection j < nR: U (N), P (N), beta, SSs2 (2N + 2 numbers)


def pack_width(N, Rcap):
    return 2 * N + PK_MEANX + N + Rcap * (2 * N + 2)


@njit(cache=True)
def pack_prediction(V, PR, A, Q, S, I, nrf, P):
    """Fills P (M, K, pack_width(N, Rcap)) from the RF arrays for the RFs in use: what
    ``_predict_point`` reads of an RF, copied, plus two of its derived numbers computed by
    the same operations (the projections used, the confidence's scale)."""
    M = nrf.shape[0]
    N = V.shape[3]
    b = 2 * N
    for m in range(M):
        for k in range(nrf[m]):
            for i in range(N):
                P[m, k, PK_SCAN + 2 * i] = A[m, AC, i, k]
                P[m, k, PK_SCAN + 2 * i + 1] = A[m, ADD, i, k]
            nR = _projections_used(I, PR, m, k, N)
            P[m, k, b + PK_BETA0] = S[m, k, BETA0]
            P[m, k, b + PK_NR] = nR
            P[m, k, b + PK_TRUST] = I[m, k, TRUST]
            r = nR - 1
            P[m, k, b + PK_SIG] = PR[m, k, r, SUMECV2] / (PR[m, k, r, SUMW] - S[m, k, SSP])
            for i in range(N):
                P[m, k, b + PK_MEANX + i] = V[m, k, MEANX, i]
            o = b + PK_MEANX + N
            for j in range(nR):
                for i in range(N):
                    P[m, k, o + i] = Q[m, k, j, QU, i]
                    P[m, k, o + N + i] = Q[m, k, j, QP, i]
                P[m, k, o + 2 * N] = PR[m, k, j, BETA]
                P[m, k, o + 2 * N + 1] = PR[m, k, j, SSS2]
                o += 2 * N + 2


@njit(cache=True, inline="always")
def _q_rest(P, m, k, xn, q, limit):
    """q plus RF k's terms of dimensions 1..N-1 from its pack row, in that order, stopping as
    soon as the partial sum exceeds ``limit``: (q, True) if it never did."""
    for i in range(1, xn.shape[0]):
        d = xn[i] - P[m, k, PK_SCAN + 2 * i]
        q += d * d * P[m, k, PK_SCAN + 2 * i + 1]
        if not q <= limit:
            return q, False
    return q, True



@njit(cache=True, inline="always")
def _keep_if_near(P, m, k, xn, q, qcut, qbuf, cbuf, nc):
    """Completes RF k's partial distance q (its first dimension) from its pack row; if it
    stays <= qcut, records q in qbuf[k] and k as candidate nc. Returns the new count."""
    q, keep = _q_rest(P, m, k, xn, q, qcut)
    if keep:
        qbuf[k] = q
        cbuf[nc] = k
        nc += 1
    return nc

@njit(cache=True)
def _candidate_q_packed(P, A, m, nk, xn, qcut, qbuf, cbuf):
    """``_candidate_q`` with the same result (the same candidates, ascending, the same q bit
    for bit): the first dimension scanned over all RFs in ``A`` (contiguous), then each
    survivor's remaining dimensions read from its pack row, in order 0..N-1, until its
    partial sum exceeds qcut."""
    _first_dimension_q(A, m, nk, xn[0], qbuf)
    nc = 0
    for k in range(nk):
        q = qbuf[k]
        if not q <= qcut:
            continue
        nc = _keep_if_near(P, m, k, xn, q, qcut, qbuf, cbuf, nc)
    return nc


@njit(cache=True, inline="always")
def _packed_sum(P, m, xn, qcut, cutoff, kern, tmp, qbuf, cbuf, nc):
    """The prediction and confidence of output m from its candidates cbuf[:nc] (ascending,
    their q in qbuf): ``_predict_point``'s sums (diagonal metric, with confidence) on the
    pack, the same operations in the same order on the same numbers."""
    N = xn.shape[0]
    b = 2 * N
    sum_w = 0.0
    sum_wy = 0.0
    sum_wyy = 0.0
    sum_conf = 0.0
    for jc in range(nc):
        k = cbuf[jc]
        q = qbuf[k]
        if q > qcut or P[m, k, b + PK_TRUST] == 0.0:
            continue
        w = _rf_weight(q, kern)
        if not (w > cutoff):
            continue
        nR = int(P[m, k, b + PK_NR])
        for i in range(N):
            tmp[i] = xn[i] - P[m, k, b + PK_MEANX + i]
        yp = P[m, k, b + PK_BETA0]
        sig = 0.0
        o = b + PK_MEANX + N
        for j in range(nR):
            sj = 0.0
            for i in range(N):
                sj += P[m, k, o + i] * tmp[i]
            if j < nR - 1:
                for i in range(N):
                    tmp[i] -= P[m, k, o + N + i] * sj
            yp += sj * P[m, k, o + 2 * N]
            sig += sj * sj / P[m, k, o + 2 * N + 1]
            o += 2 * N + 2
        sig = P[m, k, b + PK_SIG] * (1.0 + w * sig)
        sum_wyy += w * yp * yp
        sum_conf += w * sig
        sum_wy += w * yp
        sum_w += w
    if sum_w > 0.0:
        yv = sum_wy / sum_w
        conf = math.sqrt(abs(sum_conf + sum_wyy - sum_wy * yv)) / sum_w
    else:
        yv = 0.0
        conf = 1e20
    return yv, conf




@njit(cache=True)
def _predict_point_packed(P, A, nrf, m, xn, qcut, cutoff, kern, tmp, qbuf, cbuf):
    """``_predict_point`` (diagonal metric, with confidence) reading the pack: the same
    result bit for bit, from one contiguous row per candidate RF instead of five arrays."""
    nc = _candidate_q_packed(P, A, m, nrf[m], xn, qcut, qbuf, cbuf)
    return _packed_sum(P, m, xn, qcut, cutoff, kern, tmp, qbuf, cbuf, nc)


@njit(cache=True)
def near_bounds(A, nrf, out):
    """out[m, k] = sqrt(max_i D_ii) of RF k of output m: ||z - z'||_D <= out ||z - z'||_2."""
    for m in range(nrf.shape[0]):
        for k in range(nrf[m]):
            dmax = 0.0
            for i in range(A.shape[2]):
                dmax = max(dmax, A[m, ADD, i, k])
            out[m, k] = math.sqrt(dmax)


@njit(cache=True)
def _candidate_q_near(P, A, m, nk, xn, qcut, qbuf, cbuf, sdmax, radius, cand, ncand, refresh):
    """``_candidate_q_packed``'s result (the same candidates, ascending, the same q bit for
    bit) from the RFs in cand[m, :ncand[m]], which holds every RF that can pass the qcut
    test anywhere within ``radius`` (Euclidean, normalised units) of the point it was built
    at. With ``refresh`` it is rebuilt at xn first: by the triangle inequality of the
    metric's norm, sqrt(q_k(z)) >= sqrt(q_k(xn)) - sdmax[m, k] |z - xn|, so an RF whose
    q at xn exceeds (sqrt(qcut) + sdmax radius)^2 (with a relative margin of 1e-9 for
    rounding) has q > qcut within the radius. The q sums run as in ``_candidate_q_packed``
    (first dimension, then 1..N-1, the partial sums never decreasing), so the candidates'
    q are the same numbers."""
    nc = 0
    if refresh:
        root = math.sqrt(qcut)
        _first_dimension_q(A, m, nk, xn[0], qbuf)
        n_near = 0
        for k in range(nk):
            edge = (root + sdmax[m, k] * radius) * (1.0 + 1e-9)
            bound = edge * edge
            q = qbuf[k]
            if not q <= bound:
                continue
            q, keep = _q_rest(P, m, k, xn, q, bound)
            if keep:
                cand[m, n_near] = k
                n_near += 1
                if q <= qcut:
                    qbuf[k] = q
                    cbuf[nc] = k
                    nc += 1
        ncand[m] = n_near
        return nc
    for j in range(ncand[m]):
        k = cand[m, j]
        d = xn[0] - A[m, AC, 0, k]
        q = 0.0
        q += d * d * A[m, ADD, 0, k]
        if not q <= qcut:
            continue
        nc = _keep_if_near(P, m, k, xn, q, qcut, qbuf, cbuf, nc)
    return nc


@njit(cache=True)
def predict_one_near_into(P, A, nrf, norm_in, norm_out, qcut, cutoff, kern, x, y, cf, xn, tmp, qbuf, cbuf,
                          sdmax, radius, anchor, cand, ncand):
    """``predict_one_packed_into`` for a sequence of nearby queries (a control loop's): the
    same numbers bit for bit, each output's activation scan over only the RFs that can be
    active within ``radius`` (normalised units) of ``anchor[:N]``, the query at which that
    set was last built (``_candidate_q_near``; rebuilt when the query is farther, or when
    anchor[N] is not 1: set it to 0 to start afresh). ``sdmax``: ``near_bounds`` of the
    model; cand (M, capacity) int64 and ncand (M,) int64 hold the sets. Returns False,
    leaving y and cf unspecified, if x holds NaN or infinity."""
    N = x.shape[0]
    M = nrf.shape[0]
    if not _normalised_into(x, norm_in, xn):
        return False
    dist2 = 0.0
    for i in range(N):
        d = xn[i] - anchor[i]
        dist2 += d * d
    refresh = not (anchor[N] == 1.0 and dist2 <= radius * radius)
    if refresh:
        for i in range(N):
            anchor[i] = xn[i]
        anchor[N] = 1.0
    for m in range(M):
        nc = _candidate_q_near(P, A, m, nrf[m], xn, qcut, qbuf, cbuf, sdmax, radius, cand, ncand, refresh)
        yv, cv = _packed_sum(P, m, xn, qcut, cutoff, kern, tmp, qbuf, cbuf, nc)
        y[m] = yv * norm_out[m]
        cf[m] = cv * norm_out[m]
    return True


@njit(cache=True)
def predict_one_packed_into(P, A, nrf, norm_in, norm_out, qcut, cutoff, kern, x, y, cf, xn, tmp, qbuf,
                            cbuf):
    """``predict_one_into`` for a diagonal-metric model from its prediction pack
    (``LWPR.prediction_pack()``: P, A, nrf, norm_in, norm_out, qcut, cutoff, kern): the same
    numbers bit for bit, no allocation. Returns False, leaving y and cf unspecified, if x
    holds NaN or infinity."""
    M = nrf.shape[0]
    if not _normalised_into(x, norm_in, xn):
        return False
    for m in range(M):
        yv, cv = _predict_point_packed(P, A, nrf, m, xn, qcut, cutoff, kern, tmp, qbuf, cbuf)
        y[m] = yv * norm_out[m]
        cf[m] = cv * norm_out[m]
    return True


# ---- batch prediction from the pack -----------------------------------------------------
TILE = 64
"""Samples predicted together by ``predict_batch_packed`` (the lanes of its loops)."""
TILE_MIN = 8
"""Fewer samples than this (a short batch, the end of a long one) are predicted one by one:
visiting every RF once per tile costs more than scanning for each sample's candidates."""


@njit(cache=True)
def first_nonfinite(X):
    """The flat index of the first NaN or infinity in X (n, N), or -1 if there is none."""
    n, N = X.shape
    for t in range(n):
        for i in range(N):
            if not math.isfinite(X[t, i]):
                return t * N + i
    return -1


@njit(cache=True)
def predict_batch_packed(P, A, nrf, norm_in, norm_out, qcut, cutoff, kern, X, want_conf, Y, Cf):
    """Predictions Y and (if ``want_conf``) confidences Cf (n, M) in output units of the raw
    samples X (n, N) from the prediction pack (``LWPR.prediction_pack()``): for every sample
    the numbers of ``predict_one_packed_into`` bit for bit (Cf is left unspecified without
    ``want_conf``).

    Returns -1, or the flat index of the first NaN or infinity in X (then nothing is
    predicted): the batch is validated once, up front.

    The samples are taken TILE at a time and each output's RFs visited in ascending order
    once per tile, each RF's numbers applied to all the tile's samples in one loop (SIMD
    across samples): per sample the same operations in the same order as the single-sample
    path, so the same results. An RF's q is summed over dimensions 0..N-1 for every sample
    of the tile and dropped for the tile as soon as no sample's partial sum is <= qcut
    (the terms are >= 0, see ``_candidate_q``); the samples it activates above the cutoff
    are then gathered so that its local model runs over those alone. A tile of fewer than
    TILE_MIN samples is predicted sample by sample instead (``_candidate_q`` on ``A``, then
    ``_packed_sum`` on the pack)."""
    bad = first_nonfinite(X)
    if bad >= 0:
        return bad
    n, N = X.shape
    M = nrf.shape[0]
    b = 2 * N
    xt = np.empty((N, TILE))   # the tile's normalised samples, dimension-major
    q = np.empty(TILE)
    lane = np.empty(TILE, dtype=np.int64)
    wl = np.empty(TILE)
    tmp = np.empty((N, TILE))
    s = np.empty(TILE)
    yp = np.empty(TILE)
    sg = np.empty(TILE)
    sum_w = np.empty(TILE)
    sum_wy = np.empty(TILE)
    sum_wyy = np.empty(TILE)
    sum_conf = np.empty(TILE)
    xn = np.empty(N)
    xtmp = np.empty(N)
    qbuf = np.empty(P.shape[1])
    cbuf = np.empty(P.shape[1], dtype=np.int64)
    for t0 in range(0, n, TILE):
        nt = min(TILE, n - t0)
        if nt < TILE_MIN:
            for t in range(t0, t0 + nt):
                for i in range(N):
                    xn[i] = X[t, i] / norm_in[i]
                for m in range(M):
                    nc = _candidate_q(A, m, nrf[m], xn, qcut, qbuf, cbuf)
                    yv, cv = _packed_sum(P, m, xn, qcut, cutoff, kern, xtmp, qbuf, cbuf, nc)
                    Y[t, m] = yv * norm_out[m]
                    if want_conf:
                        Cf[t, m] = cv * norm_out[m]
            continue
        for i in range(N):
            for l in range(nt):
                xt[i, l] = X[t0 + l, i] / norm_in[i]
        for m in range(M):
            for l in range(nt):
                sum_w[l] = 0.0
                sum_wy[l] = 0.0
                sum_wyy[l] = 0.0
                sum_conf[l] = 0.0
            for k in range(nrf[m]):
                if P[m, k, b + PK_TRUST] == 0.0:
                    continue
                # the activation scan: dimension 0 for all samples, then 1..N-1 while any
                # sample's partial sum stays <= qcut
                c = P[m, k, PK_SCAN]
                dd = P[m, k, PK_SCAN + 1]
                alive = 0
                for l in range(nt):
                    d = xt[0, l] - c
                    ql = 0.0 + d * d * dd
                    q[l] = ql
                    alive += ql <= qcut
                i = 1
                while alive > 0 and i < N:
                    c = P[m, k, PK_SCAN + 2 * i]
                    dd = P[m, k, PK_SCAN + 2 * i + 1]
                    alive = 0
                    for l in range(nt):
                        d = xt[i, l] - c
                        ql = q[l] + d * d * dd
                        q[l] = ql
                        alive += ql <= qcut
                    i += 1
                if alive == 0:
                    continue
                # the samples this RF contributes to (ascending), their activations
                nl = 0
                for l in range(nt):
                    ql = q[l]
                    if ql <= qcut:
                        w = _rf_weight(ql, kern)
                        if w > cutoff:
                            lane[nl] = l
                            wl[nl] = w
                            nl += 1
                if nl == 0:
                    continue
                # the local model for those samples (``_packed_sum``'s operations)
                nR = int(P[m, k, b + PK_NR])
                for i in range(N):
                    mx = P[m, k, b + PK_MEANX + i]
                    for j in range(nl):
                        tmp[i, j] = xt[i, lane[j]] - mx
                beta0 = P[m, k, b + PK_BETA0]
                for j in range(nl):
                    yp[j] = beta0
                    sg[j] = 0.0
                o = b + PK_MEANX + N
                for r in range(nR):
                    for j in range(nl):
                        s[j] = 0.0
                    for i in range(N):
                        u = P[m, k, o + i]
                        for j in range(nl):
                            s[j] += u * tmp[i, j]
                    if r < nR - 1:
                        for i in range(N):
                            p = P[m, k, o + N + i]
                            for j in range(nl):
                                tmp[i, j] -= p * s[j]
                    beta = P[m, k, o + 2 * N]
                    for j in range(nl):
                        yp[j] += s[j] * beta
                    if want_conf:
                        ss2 = P[m, k, o + 2 * N + 1]
                        for j in range(nl):
                            sg[j] += s[j] * s[j] / ss2
                    o += 2 * N + 2
                sig0 = P[m, k, b + PK_SIG]
                for j in range(nl):
                    l = lane[j]
                    w = wl[j]
                    if want_conf:
                        sig = sig0 * (1.0 + w * sg[j])
                        sum_wyy[l] += w * yp[j] * yp[j]
                        sum_conf[l] += w * sig
                    sum_wy[l] += w * yp[j]
                    sum_w[l] += w
            for l in range(nt):
                sw = sum_w[l]
                if sw > 0.0:
                    yv = sum_wy[l] / sw
                    conf = math.sqrt(abs(sum_conf[l] + sum_wyy[l] - sum_wy[l] * yv)) / sw
                else:
                    yv = 0.0
                    conf = 1e20
                Y[t0 + l, m] = yv * norm_out[m]
                if want_conf:
                    Cf[t0 + l, m] = conf * norm_out[m]
    return -1
