"""numba kernels of LWPR: training update, RF creation/pruning and prediction.

All receptive-field (RF) state lives in a handful of packed arrays, indexed by
``[output m, rf k, field, ...]`` (see ``model.py`` for the allocation):

* ``A``  float64 (M, 2, N, K): centre and diagonal of D, RF index last, so the
  activation scan over all RFs is a SIMD loop over contiguous memory.
* ``V``  float64 (M, K, NV, N): per-RF vectors of length N (diagonal M, alpha,
  b, h, mean_x, var_x).
* ``PR`` float64 (M, K, Rcap, NPR): per-projection scalars (beta, SSs2, ...).
* ``Q``  float64 (M, K, Rcap, NQ, N): per-projection vectors (U, P, SXresYres,
  SSXres); Rcap (<= N) grows with the largest number of projections in use, so
  an RF's state stays small and contiguous (cache-friendly).
* ``G``  float64 (M, K, NG, N, N) for a full distance metric (M, D, alpha, b, h);
  shape (M, K, NG, 0, 0) when ``diag_only`` (the diagonal versions live in V, so a
  diagonal model touches N, not N*N, numbers per metric array).
* ``S``  float64 (M, K, NS): per-RF scalars (beta0, sum_e2, SSp).
* ``I``  int64   (M, K, NI): nReg and the trustworthy flag.
* ``nrf`` int64 (M,): RFs in use per output.

The algorithm follows LWPR_SPEC.md sections 2-5 (the reference library's order of
operations).  Comments name the spec step.
"""
import math

import numpy as np
from numba import njit

# ---- field indices (compile-time constants for numba) ----------------------
# V fields
MD = 0       # diagonal of M (diag_only)
ALD = 1      # alpha (diag_only)
BD = 2       # log alpha (diag_only, meta)
HD = 3       # IDBD memory trace (diag_only, meta)
MEANX = 4
VARX = 5
NV = 6
# PR fields (per-projection scalars)
BETA = 0
SSY = 1      # SSYres
SSS2 = 2
SUMW = 3
SUMECV2 = 4
NDATA = 5
LAM = 6
HH = 7       # H_r  (metric memory trace)
RR = 8       # r_r
NPR = 9
# A fields (centre and diagonal metric, contiguous per RF for the activation scan)
AC = 0       # centre
ADD = 1      # diagonal of D (kept in sync for the full metric too)
NA = 2
# Q fields
QU = 0
QP = 1
QSXY = 2     # SXresYres
QSSX = 3     # SSXres
NQ = 4
# G fields (full metric)
GM = 0
GD = 1
GA = 2
GB = 3
GH = 4
NG = 5
# S fields
BETA0 = 0
SUME2 = 1
SSP = 2
NS = 3
# I fields
NREG = 0
TRUST = 1
NI = 2

# prm (float parameter vector) indices
P_WGEN = 0
P_WPRUNE = 1
P_PEN = 2        # penalty / N
P_METARATE = 3
P_INITLAM = 4
P_FINALLAM = 5
P_TAULAM = 6
P_INITS2 = 7
P_ADDTHR = 8
P_QSKIP = 9
NPRM = 10
# flg (int parameter vector) indices
F_DIAG = 0
F_UPDD = 1
F_META = 2
F_KERNEL = 3     # 0 gaussian, 1 bisquare
NFLG = 4


@njit(cache=True)
def _init_rf(V, PR, A, Q, G, S, I, m, k, tmpl, xn, y, prm, flg, initV, initG):
    """Spec 4.4: create RF k of output m centred at xn (template RF ``tmpl`` or -1)."""
    N = xn.shape[0]
    full = flg[F_DIAG] == 0
    V[m, k, :, :] = 0.0
    PR[m, k, :, :] = 0.0
    A[m, :, :, k] = 0.0
    Q[m, k, :, :, :] = 0.0
    if full:
        G[m, k, :, :, :] = 0.0
    S[m, k, :] = 0.0
    if tmpl >= 0:
        R = I[m, tmpl, NREG]
        for i in range(N):
            A[m, ADD, i, k] = A[m, ADD, i, tmpl]
            V[m, k, MD, i] = V[m, tmpl, MD, i]
            V[m, k, ALD, i] = V[m, tmpl, ALD, i]
        if full:
            for f in range(GB):  # M, D, alpha
                for a in range(N):
                    for b in range(N):
                        G[m, k, f, a, b] = G[m, tmpl, f, a, b]
        S[m, k, BETA0] = S[m, tmpl, BETA0]
    else:
        R = 2 if N > 1 else 1
        for i in range(N):
            A[m, ADD, i, k] = initV[0, i]
            V[m, k, MD, i] = initV[1, i]
            V[m, k, ALD, i] = initV[2, i]
        if full:
            for f in range(GB):
                for a in range(N):
                    for b in range(N):
                        G[m, k, f, a, b] = initG[f, a, b]
        S[m, k, BETA0] = y
    for i in range(N):
        A[m, AC, i, k] = xn[i]
        V[m, k, BD, i] = math.log(V[m, k, ALD, i] + 1e-10)
    if full:
        for a in range(N):
            for b in range(a, N):
                G[m, k, GB, a, b] = math.log(G[m, k, GA, a, b] + 1e-10)
    for j in range(R):
        PR[m, k, j, SSS2] = prm[P_INITS2]
        Q[m, k, j, QU, j] = 1.0
        Q[m, k, j, QP, j] = 1.0
        PR[m, k, j, SUMW] = 1e-10
        PR[m, k, j, NDATA] = 1e-10
        PR[m, k, j, LAM] = prm[P_INITLAM]
    I[m, k, NREG] = R
    I[m, k, TRUST] = 0


@njit(cache=True)
def _copy_rf(V, PR, A, Q, G, S, I, m, dst, src):
    V[m, dst] = V[m, src]
    PR[m, dst] = PR[m, src]
    A[m, :, :, dst] = A[m, :, :, src]
    Q[m, dst] = Q[m, src]
    G[m, dst] = G[m, src]
    S[m, dst] = S[m, src]
    I[m, dst] = I[m, src]


@njit(cache=True)
def _all_q(A, G, m, nk, xn, diag, qbuf):
    """qbuf[k] = (xn-c_k)' D_k (xn-c_k) for all RFs k < nk of output m.

    Diagonal metric: a loop over RFs innermost (contiguous, vectorised by LLVM
    without reassociation, so each q is summed over i in order 0..N-1)."""
    N = xn.shape[0]
    if diag:
        for k in range(nk):
            qbuf[k] = 0.0
        for i in range(N):
            x = xn[i]
            for k in range(nk):
                d = x - A[m, AC, i, k]
                qbuf[k] += d * d * A[m, ADD, i, k]
    else:
        for k in range(nk):
            q = 0.0
            for a in range(N):
                t = 0.0
                for i in range(a, N):
                    t += G[m, k, GM, a, i] * (xn[i] - A[m, AC, i, k])
                q += t * t
            qbuf[k] = q


@njit(cache=True, fastmath={"reassoc", "contract"})
def train_output(V, PR, A, Q, G, S, I, nrf, m, Xn, yn, start, prm, flg, initV, initG,
                 ypout):
    """Train output m on samples start..n-1 (spec section 4).

    Returns the index of the first sample not processed: processing stops early
    when the RF store of this output is full or an RF filled the projection store
    (Rcap < N), so the caller can grow the arrays and call again.  ``ypout[t]``
    receives the update's prediction (spec 4.3; normalised units).
    """
    n, N = Xn.shape
    K = V.shape[1]
    diag = flg[F_DIAG] != 0
    kern = flg[F_KERNEL]
    qskip = prm[P_QSKIP]
    wgen = prm[P_WGEN]
    wprune = prm[P_WPRUNE]
    xz = np.empty(N)
    xres = np.empty((N, N))
    s = np.empty(N)
    ecv = np.empty(N)
    ytar = np.empty(N)
    tmp = np.empty(N)
    Ps = np.empty(N)
    Pse = np.empty(N)
    A1 = np.zeros((N, N))
    A2 = np.zeros((N, N))
    A3 = np.zeros((N, N))
    A4 = np.zeros((N, N))
    qbuf = np.empty(K)
    rcap = Q.shape[2]
    for t in range(start, n):
        if nrf[m] >= K:
            return t
        full_r = False
        xn = Xn[t]
        y = yn[t]
        nk = nrf[m]
        wmax = 0.0
        wsec = 0.0
        imax = -1
        isec = -1
        yp_sum = 0.0
        yp_w = 0.0
        _all_q(A, G, m, nk, xn, diag, qbuf)
        for k in range(nk):
            q = qbuf[k]
            if q > qskip:
                continue
            if kern == 0:
                w = math.exp(-0.5 * q)
                dwdq = -0.5 * w
                ddwdqdq = 0.25 * w
            else:
                u = 1.0 - 0.25 * q
                if u < 0.0:
                    continue
                w = u * u
                dwdq = -0.5 * u
                ddwdqdq = 0.125
            if w > wsec:
                if w > wmax:
                    isec = imax
                    wsec = wmax
                    imax = k
                    wmax = w
                else:
                    isec = k
                    wsec = w
            if w > 0.001:
                # ---- spec 4.2: update RF k (inlined: no per-RF call overhead) ----
                R = I[m, k, NREG]
                lam0 = PR[m, k, 0, LAM]
                # a. means with forgetting
                swl = PR[m, k, 0, SUMW] * lam0
                inv = 1.0 / (swl + w)
                for i in range(N):
                    mx = (swl * V[m, k, MEANX, i] + w * xn[i]) * inv
                    V[m, k, MEANX, i] = mx
                    d = xn[i] - mx
                    xz[i] = d
                    V[m, k, VARX, i] = (swl * V[m, k, VARX, i] + w * d * d) * inv
                b0 = (swl * S[m, k, BETA0] + w * y) * inv
                S[m, k, BETA0] = b0
                yz = y - b0
                # b. incremental PLS: project with the old U, P
                for i in range(N):
                    xres[0, i] = xz[i]
                for j in range(R):
                    sj = 0.0
                    for i in range(N):
                        sj += Q[m, k, j, QU, i] * xres[j, i]
                    s[j] = sj
                    if j < R - 1:
                        for i in range(N):
                            xres[j + 1, i] = xres[j, i] - Q[m, k, j, QP, i] * sj
                cum = 0.0
                for j in range(R):
                    cum += PR[m, k, j, BETA] * s[j]
                    PR[m, k, j, SUMW] = PR[m, k, j, SUMW] * PR[m, k, j, LAM] + w
                    ecv[j] = yz - cum
                ytar[0] = yz
                for j in range(1, R):
                    ytar[j] = ecv[j - 1]
                ws2 = 0.0
                for j in range(R):
                    lam = PR[m, k, j, LAM]
                    lslow = 0.9 + 0.1 * lam
                    wyt = w * ytar[j]
                    un = 0.0
                    for i in range(N):
                        hh = Q[m, k, j, QSXY, i] * lslow + wyt * xres[j, i]
                        Q[m, k, j, QSXY, i] = hh
                        un += hh * hh
                    if un > 1e-24:
                        un = 1.0 / math.sqrt(un)
                        for i in range(N):
                            Q[m, k, j, QU, i] = un * Q[m, k, j, QSXY, i]
                    wsj = w * s[j]
                    PR[m, k, j, SSS2] = lam * PR[m, k, j, SSS2] + s[j] * wsj
                    PR[m, k, j, SSY] = lam * PR[m, k, j, SSY] + ytar[j] * wsj
                    invs = 1.0 / PR[m, k, j, SSS2]
                    PR[m, k, j, BETA] = PR[m, k, j, SSY] * invs
                    for i in range(N):
                        tt = lam * Q[m, k, j, QSSX, i] + wsj * xres[j, i]
                        Q[m, k, j, QSSX, i] = tt
                        Q[m, k, j, QP, i] = tt * invs
                    ws2 += wsj * wsj * invs
                S[m, k, SSP] = PR[m, k, R - 1, LAM] * S[m, k, SSP] + ws2
                # re-project with the new U, P
                for i in range(N):
                    tmp[i] = xz[i]
                for j in range(R):
                    sj = 0.0
                    for i in range(N):
                        sj += Q[m, k, j, QU, i] * tmp[i]
                    s[j] = sj
                    if j < R - 1:
                        for i in range(N):
                            tmp[i] -= Q[m, k, j, QP, i] * sj
                if PR[m, k, R - 1, NDATA] > 2.0 * N:
                    nR = R
                    ecvR = ecv[R - 1]
                else:
                    nR = R - 1
                    ecvR = ecv[R - 2] if R >= 2 else yz
                ypred = 0.0
                for j in range(nR):
                    ypred += PR[m, k, j, BETA] * s[j]
                e = yz - ypred
                if PR[m, k, 0, NDATA] * (1.0 - lam0) > 0.1:
                    S[m, k, SUME2] = S[m, k, SUME2] * PR[m, k, R - 1, LAM] + w * e * e
                    for j in range(R):
                        PR[m, k, j, SUMECV2] = PR[m, k, j, SUMECV2] * PR[m, k, j, LAM] + w * ecv[j] * ecv[j]
                if PR[m, k, 0, NDATA] > 2.0 * N:
                    I[m, k, TRUST] = 1
                if I[m, k, TRUST] != 0:  # spec 4.3: prediction of the update
                    yp_sum += w * (ypred + b0)
                    yp_w += w
                # c. distance metric
                if flg[F_UPDD] != 0:
                    R = I[m, k, NREG]
                    lam0 = PR[m, k, 0, LAM]
                    if PR[m, k, 0, NDATA] * (1.0 - lam0) > 0.1:
                        meta = flg[F_META] != 0
                        e2 = e * e
                        ecv2 = ecvR * ecvR
                        h = 0.0
                        for j in range(R):
                            if PR[m, k, j, NDATA] * (1.0 - lam0) > 0.1:
                                h += s[j] * s[j] / PR[m, k, j, SSS2]
                        h *= w
                        W = PR[m, k, 0, SUMW]
                        if R == 1:
                            E = PR[m, k, 0, SUMECV2]
                        elif PR[m, k, R - 1, NDATA] > 2.0 * N:
                            E = PR[m, k, R - 1, SUMECV2]
                        else:
                            E = PR[m, k, R - 2, SUMECV2]
                        tm = S[m, k, SUME2] / (E + 1e-10)
                        tm *= tm
                        tm *= tm
                        if tm > 1.0:
                            tm = 1.0
                        dJ1dw = -E / W + ecv2
                        for j in range(R):
                            if PR[m, k, j, NDATA] * (1.0 - lam0) > 0.1:
                                Ps[j] = s[j] / PR[m, k, j, SSS2]
                                Pse[j] = e * Ps[j]
                                dJ1dw -= 2.0 * Pse[j] * PR[m, k, j, HH] + 2.0 * Ps[j] * Ps[j] * PR[m, k, j, RR]
                            else:
                                Ps[j] = 0.0
                                Pse[j] = 0.0
                        dJ1dw /= W
                        wW = w / W
                        pen2 = 2.0 * prm[P_PEN]
                        ddJ1dwdw = 0.0
                        if meta:
                            sPse = 0.0
                            for j in range(R):
                                sPse += s[j] * Pse[j]
                            ddJ1dwdw = 2.0 * (e2 * h / w - ecv2 / W) + E / (W * W)
                            for j in range(R):
                                ddJ1dwdw += 4.0 * (Pse[j] / W + Ps[j] * sPse) * PR[m, k, j, HH]
                            ddJ1dwdw /= W
                        metarate = prm[P_METARATE]

                        if flg[F_DIAG] != 0:
                            maxM = 0.0
                            for i in range(N):
                                a = abs(V[m, k, MD, i])
                                if a > maxM:
                                    maxM = a
                            for i in range(N):
                                dx = xn[i] - A[m, AC, i, k]
                                aux = 2.0 * V[m, k, MD, i]
                                dqdM = dx * dx * aux
                                dwdM = dqdM * dwdq
                                dJdM = wW * (pen2 * A[m, ADD, i, k] * aux) + dwdM * dJ1dw
                                if meta:
                                    ddwdMdM = ddwdqdq * dqdM * dqdM + 2.0 * dwdq * dx * dx
                                    ddJ2dMdM = pen2 * (2.0 * A[m, ADD, i, k] + aux * aux)
                                    ddJdMdM = wW * ddJ2dMdM + ddwdMdM * dJ1dw + dwdM * dwdM * ddJ1dwdw
                                    st = metarate * tm * dJdM * V[m, k, HD, i]
                                    if st > 0.1:
                                        st = 0.1
                                    elif st < -0.1:
                                        st = -0.1
                                    b = V[m, k, BD, i] - st
                                    if b > 10.0:
                                        b = 10.0
                                    elif b < -10.0:
                                        b = -10.0
                                    V[m, k, BD, i] = b
                                    al = math.exp(b)
                                    V[m, k, ALD, i] = al
                                    st = 1.0 - al * ddJdMdM * tm
                                    if st < 0.0:
                                        st = 0.0
                                    V[m, k, HD, i] = V[m, k, HD, i] * st - al * tm * dJdM
                                delta = V[m, k, ALD, i] * tm * dJdM
                                if delta > 0.1 * maxM:
                                    V[m, k, ALD, i] *= 0.5
                                else:
                                    V[m, k, MD, i] -= delta
                            for i in range(N):
                                A[m, ADD, i, k] = V[m, k, MD, i] * V[m, k, MD, i]
                        else:
                            maxM = 0.0
                            for a in range(N):
                                for b in range(a, N):
                                    tt = abs(G[m, k, GM, a, b])
                                    if tt > maxM:
                                        maxM = tt
                            # A1 = dwdM, A2 = dJdM, A3 = ddwdMdM, A4 = ddJ2dMdM (upper triangles)
                            for nn in range(N):
                                for mm in range(nn, N):
                                    dq = 0.0
                                    sa = 0.0
                                    sa1 = 0.0
                                    for i in range(nn, N):
                                        Mni = G[m, k, GM, nn, i]
                                        dq += (xn[i] - A[m, AC, i, k]) * Mni
                                        sa += G[m, k, GD, i, mm] * Mni
                                        if i == mm:
                                            sa1 += 2.0 * Mni * Mni
                                        else:
                                            sa1 += Mni * Mni
                                    dxm = xn[mm] - A[m, AC, mm, k]
                                    dq *= 2.0 * dxm
                                    A1[nn, mm] = dq * dwdq
                                    A2[nn, mm] = wW * (2.0 * pen2 * sa) + A1[nn, mm] * dJ1dw
                                    if meta:
                                        A3[nn, mm] = ddwdqdq * dq * dq + 2.0 * dwdq * dxm * dxm
                                        A4[nn, mm] = 2.0 * pen2 * (G[m, k, GD, mm, mm] + sa1)
                            if meta:
                                for a in range(N):
                                    for b in range(a, N):
                                        ddJdMdM = wW * A4[a, b] + A3[a, b] * dJ1dw + A1[a, b] * A1[a, b] * ddJ1dwdw
                                        st = metarate * tm * A2[a, b] * G[m, k, GH, a, b]
                                        if st > 0.1:
                                            st = 0.1
                                        elif st < -0.1:
                                            st = -0.1
                                        bb = G[m, k, GB, a, b] - st
                                        if bb > 10.0:
                                            bb = 10.0
                                        elif bb < -10.0:
                                            bb = -10.0
                                        G[m, k, GB, a, b] = bb
                                        al = math.exp(bb)
                                        G[m, k, GA, a, b] = al
                                        st = 1.0 - al * ddJdMdM * tm
                                        if st < 0.0:
                                            st = 0.0
                                        G[m, k, GH, a, b] = G[m, k, GH, a, b] * st - al * tm * A2[a, b]
                            for a in range(N):
                                for b in range(a, N):
                                    delta = G[m, k, GA, a, b] * tm * A2[a, b]
                                    if delta > 0.1 * maxM:
                                        G[m, k, GA, a, b] *= 0.5
                                    else:
                                        G[m, k, GM, a, b] -= delta
                            # D = M^T M
                            for a in range(N):
                                for b in range(a, N):
                                    tt = 0.0
                                    for c in range(a + 1):
                                        tt += G[m, k, GM, c, a] * G[m, k, GM, c, b]
                                    G[m, k, GD, a, b] = tt
                                    G[m, k, GD, b, a] = tt
                                A[m, ADD, a, k] = G[m, k, GD, a, a]
                        # memory traces (after the step)
                        omh = 1.0 - h
                        for j in range(R):
                            if PR[m, k, j, NDATA] * (1.0 - lam0) > 0.1:
                                PR[m, k, j, HH] = PR[m, k, j, LAM] * PR[m, k, j, HH] + (w / omh) * s[j] * ecvR * tm
                                PR[m, k, j, RR] = PR[m, k, j, LAM] * PR[m, k, j, RR] + (w * w * ecv2 / omh) * s[j] * s[j] * tm
                # d. add a projection
                if R < N:
                    mseR = PR[m, k, R - 1, SUMECV2] / PR[m, k, R - 1, SUMW] + 1e-10
                    mseR1 = PR[m, k, R - 2, SUMECV2] / PR[m, k, R - 2, SUMW] + 1e-10
                    if (mseR < prm[P_ADDTHR] * mseR1 and PR[m, k, R - 1, NDATA] > 0.99 * PR[m, k, 0, NDATA]
                            and PR[m, k, R - 1, NDATA] * (1.0 - PR[m, k, R - 1, LAM]) > 0.5):
                        PR[m, k, R, BETA] = 0.0
                        PR[m, k, R, SSY] = 0.0
                        PR[m, k, R, SUMECV2] = 0.0
                        PR[m, k, R, NDATA] = 0.0
                        PR[m, k, R, HH] = 0.0
                        PR[m, k, R, RR] = 0.0
                        PR[m, k, R, SSS2] = prm[P_INITS2]
                        PR[m, k, R, SUMW] = 1e-10
                        PR[m, k, R, LAM] = prm[P_INITLAM]
                        for i in range(N):
                            Q[m, k, R, QU, i] = 0.0
                            Q[m, k, R, QP, i] = 0.0
                            Q[m, k, R, QSXY, i] = 0.0
                            Q[m, k, R, QSSX, i] = 0.0
                        Q[m, k, R, QU, R] = 1.0
                        Q[m, k, R, QP, R] = 1.0
                        S[m, k, SSP] = 0.0
                        R += 1
                        I[m, k, NREG] = R
                # e. bookkeeping
                tau = prm[P_TAULAM]
                fl = prm[P_FINALLAM] * (1.0 - tau)
                for j in range(R):
                    PR[m, k, j, NDATA] = PR[m, k, j, NDATA] * PR[m, k, j, LAM] + 1.0
                    PR[m, k, j, LAM] = tau * PR[m, k, j, LAM] + fl
                if R >= rcap and rcap < N:
                    full_r = True
        ypout[t] = yp_sum / yp_w if yp_w > 0.0 else 0.0
        # 4.4 creation / 4.5 pruning
        if wmax <= wgen:
            tmpl = -1
            if wmax > 0.1 * wgen and imax >= 0 and I[m, imax, TRUST] != 0:
                tmpl = imax
            _init_rf(V, PR, A, Q, G, S, I, m, nk, tmpl, xn, y, prm, flg, initV, initG)
            nrf[m] = nk + 1
        elif wsec > wprune and isec >= 0:
            trmax = 0.0
            trsec = 0.0
            for i in range(N):
                trmax += A[m, ADD, i, imax]
                trsec += A[m, ADD, i, isec]
            p = imax if trmax < trsec else isec
            if p < nk - 1:
                _copy_rf(V, PR, A, Q, G, S, I, m, p, nk - 1)
            nrf[m] = nk - 1
        if full_r:
            return t + 1  # caller must give the projection store more room
    return n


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
        if kern == 0:
            w = math.exp(-0.5 * q)
        else:
            u = 1.0 - 0.25 * q
            w = u * u if u > 0.0 else 0.0
        if not (w > cutoff):
            continue
        R = I[m, k, NREG]
        nR = R
        if PR[m, k, R - 1, NDATA] <= 2.0 * N:
            nR = R - 1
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
def update_input_stats(stats_mean, stats_var, n_data, X):
    """Running mean/variance of raw inputs (information only, spec 1)."""
    n, N = X.shape
    nd = n_data
    for t in range(n):
        nn = float(nd)
        nd += 1
        inv = 1.0 / nd
        for i in range(N):
            mx = (stats_mean[i] * nn + X[t, i]) * inv
            stats_mean[i] = mx
            a = X[t, i] - mx
            stats_var[i] = (stats_var[i] * nn + a * a) * inv
    return nd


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
                R = I[m, k, NREG]
                nR = R
                if PR[m, k, R - 1, NDATA] <= 2.0 * N:
                    nR = R - 1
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
            R = I[m, k, NREG]
            nR = R
            if PR[m, k, R - 1, NDATA] <= 2.0 * N:
                nR = R - 1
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


@njit(cache=True)
def _candidate_q_packed(P, A, m, nk, xn, qcut, qbuf, cbuf):
    """``_candidate_q`` with the same result (the same candidates, ascending, the same q bit
    for bit): the first dimension scanned over all RFs in ``A`` (contiguous), then each
    survivor's remaining dimensions read from its pack row, in order 0..N-1, until its
    partial sum exceeds qcut."""
    N = xn.shape[0]
    _first_dimension_q(A, m, nk, xn[0], qbuf)
    nc = 0
    for k in range(nk):
        q = qbuf[k]
        if not q <= qcut:
            continue
        q, keep = _q_rest(P, m, k, xn, q, qcut)
        if keep:
            qbuf[k] = q
            cbuf[nc] = k
            nc += 1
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
        if kern == 0:
            w = math.exp(-0.5 * q)
        else:
            u = 1.0 - 0.25 * q
            w = u * u if u > 0.0 else 0.0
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
    N = xn.shape[0]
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
        q, keep = _q_rest(P, m, k, xn, q, qcut)
        if keep:
            qbuf[k] = q
            cbuf[nc] = k
            nc += 1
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
    (``LWPR._packed_args()``: P, A, nrf, norm_in, norm_out, qcut, cutoff, kern): the same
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
    samples X (n, N) from the prediction pack (``LWPR._packed_args()``): for every sample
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
                        if kern == 0:
                            w = math.exp(-0.5 * ql)
                        else:
                            u = 1.0 - 0.25 * ql
                            w = u * u if u > 0.0 else 0.0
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
