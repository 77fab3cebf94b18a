"""numba kernels of LWPR's training: the update of every RF by one sample, RF creation and
pruning, the input statistics (LWPR_SPEC.md sections 2-5, in the reference library's order
of operations; comments name the spec step). The store's layout: ``_layout.py``."""
import math

import numpy as np
from numba import njit

from ._layout import (
    MD, ALD, BD, HD, MEANX, VARX, BETA, SSY, SSS2, SUMW, SUMECV2, NDATA, LAM, HH, RR, AC,
    ADD, QU, QP, QSXY, QSSX, GM, GD, GA, GB, GH, BETA0, SUME2, SSP, NREG, TRUST, P_WGEN,
    P_WPRUNE, P_PEN, P_METARATE, P_INITLAM, P_FINALLAM, P_TAULAM, P_INITS2, P_ADDTHR,
    P_QSKIP, F_DIAG, F_UPDD, F_META, F_KERNEL,
)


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
