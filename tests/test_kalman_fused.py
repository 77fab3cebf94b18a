"""The compiled paths of the control loop against the Python paths they replace, bit for bit:
``predict_one_into`` = ``predict_one_packed_into`` (the prediction pack) = ``LWPR.predict_one``
= a plain-Python scan of every RF; ``pair_components_into`` =
``LinearInMassModel.components``; ``lwpr_kalman_update`` = ``variance_from_conf`` +
``kalman_mass_update``; the KalmanMassEstimator (fused) = the same filter fed by the
Python path; the DirectMap's fused prediction = ``predict_one`` of the concatenated input."""

import math

import numpy as np
import pytest

from drake_tactile.linear_in_mass import LinearInMassModel, pair_components_into
from drake_tactile.lwpr import LWPR
from drake_tactile.lwpr._layout import NDATA, NREG
from drake_tactile.lwpr._predict import predict_one_into
from drake_tactile.lwpr.predictor import predict_one_packed_into
from drake_tactile.systems.direct_map import DirectMap
from drake_tactile.systems.kalman import KalmanMassEstimator, kalman_mass_update, lwpr_kalman_update

M1, M2 = 0.005, 0.03


def _fit(n_in, n_out, offset, seed):
    rng = np.random.default_rng(seed)
    X = rng.uniform(-1.0, 1.0, size=(1500, n_in))
    W = rng.normal(size=(n_in, n_out))
    Y = np.sin(X @ W) + offset + 0.01 * rng.normal(size=(1500, n_out))
    return LWPR(init_D=2.0, n_epochs=2, random_state=seed).fit(X, Y)


@pytest.fixture(scope="module")
def model():
    n_in, n_out = 4, 3
    return LinearInMassModel(_fit(n_in, n_out, 0.0, 1), _fit(n_in, n_out, 0.5, 2), M1, M2,
                             noise_var=np.array([1e-4, 2e-4, 3e-4]))


def _points(n_in, n, seed):
    rng = np.random.default_rng(seed)
    # inside the data (many active RFs) and far outside it (no RF: conf 1e20)
    return np.vstack([rng.uniform(-1.0, 1.0, size=(n, n_in)), rng.uniform(-30.0, 30.0, size=(5, n_in))])


def test_predict_one_into_equals_predict_one(model):
    reg = model.reg1
    y, cf = np.empty(3), np.empty(3)
    xn, tmp, qbuf = np.empty(4), np.empty(4), np.empty(reg._V.shape[1])
    cbuf = np.empty(reg._V.shape[1], dtype=np.int64)
    for x in _points(4, 200, 3):
        assert predict_one_into(*reg._pargs, x, y, cf, xn, tmp, qbuf, cbuf)
        y_ref, c_ref = reg.predict_one(x)
        assert np.array_equal(y, y_ref) and np.array_equal(cf, c_ref)
    assert not predict_one_into(*reg._pargs, np.array([0.0, np.nan, 0.0, 0.0]), y, cf, xn, tmp, qbuf, cbuf)


def _packed(reg, x):
    P = reg.prediction_pack()
    M, N = P[2].size, x.size
    y, cf = np.empty(M), np.empty(M)
    ok = predict_one_packed_into(*P, x, y, cf, np.empty(N), np.empty(N), np.empty(P[0].shape[1]),
                                 np.empty(P[0].shape[1], dtype=np.int64))
    return ok, y, cf


def test_packed_prediction_equals_predict_one_and_the_plain_scan():
    """The pack's prediction is ``predict_one``'s and the plain-Python reference's, bit for
    bit: with RFs whose last projection is still skipped (<= 2N samples), after further
    training (the pack is rebuilt, a stale one would differ) and after a change of cutoff."""
    rng = np.random.default_rng(5)
    X = rng.uniform(-1.0, 1.0, size=(600, 3))
    Y = np.column_stack([np.sin(3 * X[:, 0]) * X[:, 1], np.cos(2 * X[:, 2])])
    reg = LWPR(init_D=30.0, n_epochs=1, random_state=4).fit(X[:300], Y[:300])
    V, PR, A, Q, G, S, I, nrf = reg._pargs[:8]
    R = I[0, :nrf[0], NREG]
    skipped = PR[0, np.arange(nrf[0]), R - 1, NDATA] <= 2.0 * X.shape[1]
    assert R.max() >= 2 and skipped.any() and not skipped.all()
    points = np.vstack([rng.uniform(-1.0, 1.0, size=(80, 3)), rng.uniform(-20, 20, size=(3, 3))])

    def check():
        n_active = 0
        for x in points:
            ok, y, c = _packed(reg, x)
            y_ref, c_ref = reg.predict_one(x)
            assert ok and np.array_equal(y, y_ref) and np.array_equal(c, c_ref)
            y_py, c_py = _reference_predict(reg, x)
            assert np.array_equal(y, y_py) and np.array_equal(c, c_py)
            n_active += int(np.all(c < 1e19))
        assert n_active >= 70
        return np.array([_packed(reg, x)[1] for x in points])

    before = check()
    reg.partial_fit(X[300:], Y[300:] + 0.3)
    assert not np.array_equal(check(), before)
    reg.cutoff = 10 * reg.cutoff
    check()
    assert not _packed(reg, np.array([0.0, np.inf, 0.0]))[0]


def test_pair_components_equal_components(model):
    out, xn, tmp, qbuf, cbuf = model.work_buffers()
    p1, p2, m1, m2 = model.lwpr_pair()
    for x in _points(4, 200, 4):
        assert pair_components_into(p1, p2, x, m1, m2, out, xn, tmp, qbuf, cbuf)
        for row, ref in zip(out[:4], model.components(x)):
            assert np.array_equal(row, ref)
    # a size mismatch is refused instead of read out of bounds
    assert not pair_components_into(p1, p2, np.zeros(5), m1, m2, out, xn, tmp, qbuf, cbuf)
    assert not pair_components_into(p1, p2, np.zeros(4), m1, m2, out, xn, tmp, qbuf[:3], cbuf)


def test_fused_update_equals_python_update(model):
    rng = np.random.default_rng(5)
    out, xn, tmp, qbuf, cbuf = model.work_buffers()
    p1, p2, m1, m2 = model.lwpr_pair()
    n_checked = 0
    for x in _points(4, 300, 6):
        m, Q, Omega = rng.uniform(-0.02, 0.06), 10 ** rng.uniform(-8, -1), 10 ** rng.uniform(-12, -6)
        g, h, c1, c2 = model.components(x)
        y = g + rng.uniform(0.0, 0.04) * h + 1e-3 * rng.normal(size=3)
        status, m_next, Q_next = lwpr_kalman_update(p1, p2, x, y, m, Q, Omega, m1, m2, model.noise_var,
                                                    out, xn, tmp, qbuf, cbuf)
        var = model.variance_from_conf(c1, c2, m)
        m_ref, Q_ref = kalman_mass_update(m, Q, y, g, h, var, Omega)
        assert status == 0
        assert m_next == m_ref and Q_next == Q_ref
        n_checked += 1
    assert n_checked == 305
    bad_y = np.array([np.inf, 0.0, 0.0])
    assert lwpr_kalman_update(p1, p2, np.zeros(4), bad_y, 0.0, 1e-2, 1e-9, m1, m2, model.noise_var,
                              out, xn, tmp, qbuf, cbuf)[0] == 3
    assert lwpr_kalman_update(p1, p2, np.full(4, np.nan), np.zeros(3), 0.0, 1e-2, 1e-9, m1, m2,
                              model.noise_var, out, xn, tmp, qbuf, cbuf)[0] == 1
    # Sigma <= 0 (a model refuses a negative noise_var, the kernel is handed one)
    status = lwpr_kalman_update(p1, p2, np.zeros(4), np.zeros(3), M1, 1e-2, 1e-9, m1, m2,
                                np.full(3, -1e300), out, xn, tmp, qbuf, cbuf)[0]
    assert status == 2


class _PythonPathModel:
    """The model without ``lwpr_pair``: the filter takes its general (Python) path."""

    def __init__(self, model):
        self._m = model
        self.n_in, self.n_out, self.noise_var = model.n_in, model.n_out, model.noise_var

    def components(self, x):
        return self._m.components(x)

    def variance_from_conf(self, c1, c2, m):
        return self._m.variance_from_conf(c1, c2, m)


def _run_filter(kalman, xs, ys):
    context = kalman.CreateDefaultContext()
    out = []
    for k, (x, y) in enumerate(zip(xs, ys)):
        kalman.observation_port.FixValue(context, y)
        kalman.x_port.FixValue(context, x)
        context.SetTime((k + 1) * kalman.time_step)
        update = kalman.EvalUniquePeriodicDiscreteUpdate(context)
        for i in range(update.num_groups()):
            context.SetDiscreteState(i, update.get_vector(i).value())
        out.append((kalman.mass_port.Eval(context)[0], kalman.mass_variance_port.Eval(context)[0]))
    return np.array(out)


def test_estimator_fused_equals_general_path(model):
    rng = np.random.default_rng(7)
    xs = rng.uniform(-1.0, 1.0, size=(400, 4))
    ys = np.array([model.predict(x, 0.02) for x in xs]) + 1e-2 * rng.normal(size=(400, 3))
    fused = KalmanMassEstimator(3, observation_model=model, m0=0.01, Q0=1e-2, Omega=1e-9)
    general = KalmanMassEstimator(3, observation_model=_PythonPathModel(model), m0=0.01, Q0=1e-2, Omega=1e-9)
    assert fused._fused and not general._fused
    a, b = _run_filter(fused, xs, ys), _run_filter(general, xs, ys)
    assert np.array_equal(a, b)
    assert abs(a[-1, 0] - 0.02) < 0.01  # and it estimates the mass the data were made with


def test_estimator_fused_raises_like_general_path(model):
    kalman = KalmanMassEstimator(3, observation_model=model)
    context = kalman.CreateDefaultContext()
    kalman.observation_port.FixValue(context, np.array([np.nan, 0.0, 0.0]))
    kalman.x_port.FixValue(context, np.zeros(4))
    context.SetTime(kalman.time_step)
    with pytest.raises(RuntimeError, match="non-finite observation"):
        kalman.EvalUniquePeriodicDiscreteUpdate(context)


def test_direct_map_fused_equals_predict_one():
    reg = _fit(6, 2, 0.0, 8)
    dmap = DirectMap(reg, n_x=4, n_s=2)
    context = dmap.CreateDefaultContext()
    for z in _points(6, 100, 10):
        dmap.x_port.FixValue(context, z[:4])
        dmap.s_port.FixValue(context, z[4:])
        y_ref, c_ref = reg.predict_one(z)
        assert np.array_equal(dmap.tau_port.Eval(context), y_ref)
        assert np.array_equal(dmap.conf_port.Eval(context), c_ref)


def _reference_predict(reg, x):
    """The prediction of LWPR_SPEC section 5 in plain Python floats, scanning every RF
    (the same IEEE operations in the same order as the compiled kernel)."""
    V, PR, A, Q, G, S, I, nrf, norm_in, norm_out, qcut, cutoff, diag, kern = reg._pargs
    from drake_tactile.lwpr import _layout as K
    N = x.size
    xn = [float(x[i]) / float(norm_in[i]) for i in range(N)]
    ys, cs = [], []
    for m in range(nrf.size):
        sum_w = sum_wy = sum_wyy = sum_conf = 0.0
        for k in range(int(nrf[m])):
            q = 0.0
            if diag:
                for i in range(N):
                    d = xn[i] - float(A[m, K.AC, i, k])
                    q += d * d * float(A[m, K.ADD, i, k])
            else:
                for a in range(N):
                    t = 0.0
                    for i in range(a, N):
                        t += float(G[m, k, K.GM, a, i]) * (xn[i] - float(A[m, K.AC, i, k]))
                    q += t * t
            if q > qcut or I[m, k, K.TRUST] == 0:
                continue
            w = math.exp(-0.5 * q)
            if not w > cutoff:
                continue
            R = int(I[m, k, K.NREG])
            nR = R - 1 if PR[m, k, R - 1, K.NDATA] <= 2.0 * N else R
            tmp = [xn[i] - float(V[m, k, K.MEANX, i]) for i in range(N)]
            yp, sig = float(S[m, k, K.BETA0]), 0.0
            for j in range(nR):
                sj = 0.0
                for i in range(N):
                    sj += float(Q[m, k, j, K.QU, i]) * tmp[i]
                if j < nR - 1:
                    for i in range(N):
                        tmp[i] -= float(Q[m, k, j, K.QP, i]) * sj
                yp += sj * float(PR[m, k, j, K.BETA])
                sig += sj * sj / float(PR[m, k, j, K.SSS2])
            r = nR - 1
            sig = float(PR[m, k, r, K.SUMECV2]) / (float(PR[m, k, r, K.SUMW]) - float(S[m, k, K.SSP])) * (1.0 + w * sig)
            sum_wyy += w * yp * yp
            sum_conf += w * sig
            sum_wy += w * yp
            sum_w += w
        if sum_w > 0.0:
            yv = sum_wy / sum_w
            conf = math.sqrt(abs(sum_conf + sum_wyy - sum_wy * yv)) / sum_w
        else:
            yv, conf = 0.0, 1e20
        ys.append(yv * float(norm_out[m]))
        cs.append(conf * float(norm_out[m]))
    return np.array(ys), np.array(cs)


def test_candidate_scan_equals_full_scan():
    # With a diagonal metric (the project's models) the kernel visits only the RFs whose
    # partial q stays <= qcut; a plain full scan of every RF gives the same numbers bit for bit
    # (inside the data, at its edge, far outside). The full-metric path scans every RF as before.
    rng = np.random.default_rng(11)
    X = rng.uniform(-1.0, 1.0, size=(800, 3))
    Y = np.column_stack([np.sin(3 * X[:, 0]) * X[:, 1], np.cos(2 * X[:, 2])])
    reg = LWPR(init_D=8.0, n_epochs=2, random_state=3).fit(X, Y)
    assert reg.n_receptive_fields_.min() > 10
    n_active = 0
    for x in np.vstack([rng.uniform(-1.0, 1.0, size=(60, 3)), rng.uniform(-1.6, 1.6, size=(20, 3)),
                        rng.uniform(-20, 20, size=(5, 3))]):
        y, c = reg.predict_one(x)
        y_ref, c_ref = _reference_predict(reg, x)
        assert np.array_equal(y, y_ref) and np.array_equal(c, c_ref)
        n_active += int(np.all(c < 1e19))
    assert n_active >= 60
