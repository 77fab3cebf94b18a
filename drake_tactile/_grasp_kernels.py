"""Compiled (numba) numerics of the model-based strategies: the grasp frame's motion from
Drake's Jacobian and bias acceleration, the payload regressor, pi(theta) with its Jacobian
and one (iterated) EKF update (inertial), the pads' accelerations (tactile_physics).

Each writes into arrays the caller owns; :mod:`drake_tactile.inertial`,
:mod:`drake_tactile.payload_regressor`,
:mod:`drake_tactile.systems.inertial_estimator` and :mod:`drake_tactile.tactile_physics`
document the maths and are the API. The
kernels are plain loops over 3-, 4- and 10-vectors (no BLAS or LAPACK call: those cost more
than the arithmetic at these sizes); the 3 x 3 innovation covariance is solved by Cholesky.
"""

from __future__ import annotations

import numpy as np
from numba import njit

# theta_k (k = 1..9) moves the single entry (row, col) of U (drake_tactile.inertial).
_U_ROW = np.array([0, 1, 2, 0, 1, 0, 0, 1, 2])
_U_COL = np.array([0, 1, 2, 1, 2, 2, 3, 3, 3])


@njit(cache=True)
def _pi_of_pseudo(J, out, scale):
    """out = scale * pi(J) for a symmetric 4 x 4 pseudo-inertia J (I = tr(Sigma) 1 - Sigma)."""
    out[0] = scale * J[3, 3]
    out[1] = scale * J[0, 3]
    out[2] = scale * J[1, 3]
    out[3] = scale * J[2, 3]
    out[4] = scale * (J[1, 1] + J[2, 2])
    out[5] = scale * (J[0, 0] + J[2, 2])
    out[6] = scale * (J[0, 0] + J[1, 1])
    out[7] = -scale * J[0, 1]
    out[8] = -scale * J[0, 2]
    out[9] = -scale * J[1, 2]


@njit(cache=True)
def _cholesky_factor(theta, U):
    ea = np.exp(theta[0])
    for i in range(4):
        for j in range(4):
            U[i, j] = 0.0
    U[0, 0] = ea * np.exp(theta[1])
    U[1, 1] = ea * np.exp(theta[2])
    U[2, 2] = ea * np.exp(theta[3])
    U[3, 3] = ea
    U[0, 1] = ea * theta[4]
    U[1, 2] = ea * theta[5]
    U[0, 2] = ea * theta[6]
    U[0, 3] = ea * theta[7]
    U[1, 3] = ea * theta[8]
    U[2, 3] = ea * theta[9]


@njit(cache=True)
def _pseudo(U, J):
    """J = U U^T."""
    for i in range(4):
        for j in range(i, 4):
            s = 0.0
            for k in range(4):
                s += U[i, k] * U[j, k]
            J[i, j] = s
            J[j, i] = s


@njit(cache=True)
def pi_from_theta_into(theta, pi):
    U = np.empty((4, 4))
    J = np.empty((4, 4))
    _cholesky_factor(theta, U)
    _pseudo(U, J)
    _pi_of_pseudo(J, pi, 1.0)


@njit(cache=True)
def pi_theta_jacobian_into(theta, pi, Jp):
    """pi (10) and d pi / d theta (10 x 10, column k = d pi / d theta_k) at theta."""
    U = np.empty((4, 4))
    J = np.empty((4, 4))
    dJ = np.empty((4, 4))
    col = np.empty(10)
    _cholesky_factor(theta, U)
    _pseudo(U, J)
    _pi_of_pseudo(J, pi, 1.0)
    for r in range(10):
        Jp[r, 0] = 2.0 * pi[r]  # dU/dalpha = U: dJ = 2 J
    ea = np.exp(theta[0])
    for k in range(9):
        row, c = _U_ROW[k], _U_COL[k]
        value = U[row, c] if k < 3 else ea
        # dJ = M + M^T with M's single non-zero row `row` = value * U[:, c]^T
        for i in range(4):
            for j in range(4):
                dJ[i, j] = 0.0
        for j in range(4):
            m = value * U[j, c]
            dJ[row, j] += m
            dJ[j, row] += m
        _pi_of_pseudo(dJ, col, 1.0)
        for r in range(10):
            Jp[r, k + 1] = col[r]


@njit(cache=True)
def _grasp_motion(J, R, bias_rot, bias_trans, gravity, x, w, al, a):
    """G's angular velocity w, angular acceleration al and translational acceleration minus
    gravity a, all expressed in G, from J (6 x 3, [angular; translational] of G in world
    w.r.t. the arm's v), R = R_WG, G's bias acceleration and x = (q, v, vdot)."""
    V = np.zeros(6)
    Acc = np.zeros(6)
    for i in range(6):
        for j in range(3):
            V[i] += J[i, j] * x[3 + j]
            Acc[i] += J[i, j] * x[6 + j]
    alW = np.empty(3)
    aW = np.empty(3)
    for i in range(3):
        alW[i] = Acc[i] + bias_rot[i]
        aW[i] = Acc[3 + i] + bias_trans[i] - gravity[i]
    for i in range(3):
        w[i] = 0.0
        al[i] = 0.0
        a[i] = 0.0
        for k in range(3):
            w[i] += R[k, i] * V[k]
            al[i] += R[k, i] * alW[k]
            a[i] += R[k, i] * aW[k]


@njit(cache=True)
def pad_accelerations_into(J, R, bias_rot, bias_trans, gravity, x, N, r_pads, b, c):
    """b = a_G - g in G (3) and c_i = (a_i - g) . n_i (5) for pads moving rigidly with the
    hand, their centres of mass at ``r_pads`` (5 x 3, in G) and their axes the rows of N
    (5 x 3, in G): a_i = a_G + al x r_i + w x (w x r_i)."""
    w = np.empty(3)
    al = np.empty(3)
    _grasp_motion(J, R, bias_rot, bias_trans, gravity, x, w, al, b)
    for p in range(N.shape[0]):
        r0, r1, r2 = r_pads[p, 0], r_pads[p, 1], r_pads[p, 2]
        # w x r, then w x (w x r), al x r
        u0 = w[1] * r2 - w[2] * r1
        u1 = w[2] * r0 - w[0] * r2
        u2 = w[0] * r1 - w[1] * r0
        a0 = b[0] + al[1] * r2 - al[2] * r1 + w[1] * u2 - w[2] * u1
        a1 = b[1] + al[2] * r0 - al[0] * r2 + w[2] * u0 - w[0] * u2
        a2 = b[2] + al[0] * r1 - al[1] * r0 + w[0] * u1 - w[1] * u0
        c[p] = a0 * N[p, 0] + a1 * N[p, 1] + a2 * N[p, 2]


@njit(cache=True)
def _inertia_action(u, L):
    """L (3 x 6) with I u = L (Ixx, Iyy, Izz, Ixy, Ixz, Iyz)."""
    L[0, 0] = L[1, 3] = L[2, 4] = u[0]
    L[1, 1] = L[0, 3] = L[2, 5] = u[1]
    L[2, 2] = L[0, 4] = L[1, 5] = u[2]


@njit(cache=True)
def grasp_regressor_into(J, R, bias_rot, bias_trans, gravity, x, Y):
    """Y (3 x 10) = J_G^T A(w, al, a) (``PayloadRegressor``'s newton_euler method) from Drake's
    J (6 x 3, [angular; translational] of G in world), R = R_WG, G's bias acceleration and
    x = (q, v, vdot)."""
    w = np.empty(3)
    al = np.empty(3)
    a = np.empty(3)
    _grasp_motion(J, R, bias_rot, bias_trans, gravity, x, w, al, a)
    JG = np.zeros((6, 3))  # J expressed in G
    for i in range(3):
        for k in range(3):
            for j in range(3):
                JG[i, j] += R[k, i] * J[k, j]
                JG[3 + i, j] += R[k, i] * J[3 + k, j]
    # The wrench regressor A (6 x 10): [n; f] = A pi about G in G.
    A = np.zeros((6, 10))
    for i in range(3):
        A[3 + i, 0] = a[i]
    # f: (al^ + w^ w^) h
    Sal = np.array([[0.0, -al[2], al[1]], [al[2], 0.0, -al[0]], [-al[1], al[0], 0.0]])
    Sw = np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])
    for i in range(3):
        for j in range(3):
            s = Sal[i, j]
            for k in range(3):
                s += Sw[i, k] * Sw[k, j]
            A[3 + i, 1 + j] = s
    # n: h x a = -a^ h
    A[0, 2], A[0, 3] = a[2], -a[1]
    A[1, 1], A[1, 3] = -a[2], a[0]
    A[2, 1], A[2, 2] = a[1], -a[0]
    # n: I al + w x (I w), I u = L(u) (Ixx, Iyy, Izz, Ixy, Ixz, Iyz)
    La = np.zeros((3, 6))
    Lw = np.zeros((3, 6))
    _inertia_action(al, La)
    _inertia_action(w, Lw)
    for i in range(3):
        for j in range(6):
            s = La[i, j]
            for k in range(3):
                s += Sw[i, k] * Lw[k, j]
            A[i, 4 + j] = s
    for i in range(3):
        for j in range(10):
            s = 0.0
            for k in range(6):
                s += JG[k, i] * A[k, j]
            Y[i, j] = s


@njit(cache=True)
def _solve3_spd(S, B, X):
    """X = S^-1 B for S 3 x 3 symmetric positive definite (Cholesky), B (3, m)."""
    l00 = np.sqrt(S[0, 0])
    l10 = S[1, 0] / l00
    l20 = S[2, 0] / l00
    l11 = np.sqrt(S[1, 1] - l10 * l10)
    l21 = (S[2, 1] - l20 * l10) / l11
    l22 = np.sqrt(S[2, 2] - l20 * l20 - l21 * l21)
    for c in range(B.shape[1]):
        y0 = B[0, c] / l00
        y1 = (B[1, c] - l10 * y0) / l11
        y2 = (B[2, c] - l20 * y0 - l21 * y1) / l22
        x2 = y2 / l22
        x1 = (y1 - l21 * x2) / l11
        x0 = (y0 - l10 * x1 - l20 * x2) / l00
        X[0, c], X[1, c], X[2, c] = x0, x1, x2


@njit(cache=True)
def ekf_update_into(theta, P, tau, Y, tau_arm, r_in, Omega, iterations, lin_tol, outlier_nis, theta_out, P_out,
                    pi_out):
    """One (iterated) EKF update (``inertial_estimator.ekf_update``): theta_out, P_out and
    pi_out = pi(theta_out). ``outlier_nis`` <= 0: off. Returns the passes made."""
    n = 10
    r = r_in.copy()
    P_pred = P + Omega
    th = theta.copy()
    pi = np.empty(n)
    Jp = np.empty((n, n))
    H = np.empty((3, n))
    PHt = np.empty((n, 3))
    S = np.empty((3, 3))
    K = np.empty((n, 3))
    Kt = np.empty((3, n))
    e = np.empty(3)
    th_new = np.empty(n)
    pi_new = np.empty(n)
    passes = 0
    for it in range(iterations):
        passes += 1
        pi_theta_jacobian_into(th, pi, Jp)
        for i in range(3):
            for j in range(n):
                s = 0.0
                for k in range(n):
                    s += Y[i, k] * Jp[k, j]
                H[i, j] = s
        for i in range(3):
            s = tau[i] - tau_arm[i]
            for k in range(n):
                s -= Y[i, k] * pi[k] + H[i, k] * (theta[k] - th[k])
            e[i] = s
        for i in range(n):
            for j in range(3):
                s = 0.0
                for k in range(n):
                    s += P_pred[i, k] * H[j, k]
                PHt[i, j] = s
        for i in range(3):
            for j in range(3):
                s = 0.0
                for k in range(n):
                    s += H[i, k] * PHt[k, j]
                S[i, j] = s
            S[i, i] += r[i]
        if it == 0 and outlier_nis > 0.0:
            z = np.empty((3, 1))
            _solve3_spd(S, e.reshape(3, 1), z)
            nis = e[0] * z[0, 0] + e[1] * z[1, 0] + e[2] * z[2, 0]
            if nis > outlier_nis:
                for i in range(3):
                    extra = r[i] * (nis / outlier_nis - 1.0)
                    S[i, i] += extra
                    r[i] += extra
        _solve3_spd(S, PHt.T.copy(), Kt)  # K^T = S^-1 (P H^T)^T
        for i in range(n):
            s = theta[i]
            for j in range(3):
                K[i, j] = Kt[j, i]
                s += K[i, j] * e[j]
            th_new[i] = s
        if it + 1 < iterations:
            pi_from_theta_into(th_new, pi_new)
            done = True
            for i in range(3):
                s = 0.0
                for k in range(n):
                    lin = pi[k]
                    for j in range(n):
                        lin += Jp[k, j] * (th_new[j] - th[j])
                    s += Y[i, k] * (pi_new[k] - lin)
                if not abs(s) <= lin_tol * np.sqrt(r[i]):
                    done = False
            th[:] = th_new
            if done:
                break
        else:
            th[:] = th_new
    # Joseph form: P = (1 - K H) P_pred (1 - K H)^T + K R K^T
    A = np.empty((n, n))
    for i in range(n):
        for j in range(n):
            s = 0.0
            for k in range(3):
                s -= K[i, k] * H[k, j]
            A[i, j] = s + (1.0 if i == j else 0.0)
    AP = np.zeros((n, n))
    for i in range(n):
        for k in range(n):
            a = A[i, k]
            for j in range(n):
                AP[i, j] += a * P_pred[k, j]
    for i in range(n):
        for j in range(i, n):
            s = 0.0
            for k in range(n):
                s += AP[i, k] * A[j, k]
            for k in range(3):
                s += K[i, k] * r[k] * K[j, k]
            P_out[i, j] = s
            P_out[j, i] = s
    theta_out[:] = th
    pi_from_theta_into(th, pi_out)
    return passes
