"""Tests of drake_tactile.lwpr.  Runs in well under a minute."""
import math

import numpy as np
import pytest

from drake_tactile.lwpr import LWPR, NotFittedError
from drake_tactile.lwpr.datasets import cross2d, cross2d_fn


cross2d_data = cross2d  # (X, y, X_test, y_test)


EXAMPLE = dict(init_D=50.0, init_alpha=250.0, w_gen=0.2)


@pytest.fixture(scope="module")
def cross2d_model():
    X, y, Xt, yt = cross2d_data()
    m = LWPR(**EXAMPLE, n_epochs=1, random_state=0).fit(X, y)
    return m, X, y, Xt, yt


def state(m):
    return [a.copy() for a in (m._V, m._PR, m._A, m._Q, m._G, m._S, m._I, m._nrf)]


def same_state(s1, s2):
    return all(a.shape == b.shape and np.array_equal(a, b) for a, b in zip(s1, s2))


# ----------------------------------------------------------------------------- accuracy
def test_cross2d_example_settings(cross2d_model):
    m, X, y, Xt, yt = cross2d_model
    p = m.predict(Xt)
    assert p.shape == yt.shape
    nmse = np.mean((p - yt) ** 2) / np.var(yt)
    assert nmse <= 0.03, nmse
    assert m.n_receptive_fields_[0] < 80
    assert m.n_receptive_fields_.shape == (1,)


def test_confidence_bounds_cover_and_grow(cross2d_model):
    m, X, y, Xt, yt = cross2d_model
    p, c = m.predict(Xt, return_conf=True)
    assert c.shape == p.shape and np.all(c > 0)
    assert np.mean(np.abs(p - yt) <= 1.96 * c) >= 0.95
    # away from the data (|x| <= 1) the bound grows
    ang = np.linspace(0, 2 * np.pi, 24, endpoint=False)
    rings = []
    for r in (0.5, 1.2, 1.4, 1.6):
        Xr = r * np.c_[np.cos(ang), np.sin(ang)]
        rings.append(np.median(m.predict(Xr, return_conf=True)[1]))
    assert rings[0] < rings[1] < rings[2] < rings[3], rings
    # no active RF at all -> 1e20
    _, cfar = m.predict(np.array([[50.0, 50.0]]), return_conf=True)
    assert cfar[0] == 1e20


def test_confidence_1d_grows_with_distance():
    rng = np.random.default_rng(1)
    X = rng.uniform(0, 1, (3000, 1))
    y = np.sin(6 * X[:, 0]) + 0.05 * rng.normal(size=3000)
    m = LWPR(init_D=20.0, random_state=0).fit(X, y)
    xs = np.array([[0.5], [1.1], [1.25], [1.4]])
    _, c = m.predict(xs, return_conf=True)
    assert np.all(np.diff(c) > 0), c


# ----------------------------------------------------------------------------- incremental
def test_partial_fit_chunks_equal_one_call():
    X, y, Xt, _ = cross2d_data(4000, seed=3)
    Y = np.c_[y, 2 * y - X[:, 0]]
    m1 = LWPR(**EXAMPLE).partial_fit(X, Y)
    m2 = LWPR(**EXAMPLE)
    edges = [0, 1, 2, 7, 100, 101, 1500, 2999, 4000]
    for a, b in zip(edges[:-1], edges[1:]):
        m2.partial_fit(X[a:b], Y[a:b])
    p1, c1 = m1.predict(Xt, return_conf=True)
    p2, c2 = m2.predict(Xt, return_conf=True)
    assert np.array_equal(p1, p2) and np.array_equal(c1, c2)
    assert np.array_equal(m1.n_receptive_fields_, m2.n_receptive_fields_)
    assert m1.n_data_ == m2.n_data_ == 4000
    np.testing.assert_array_equal(m1.mean_x_, m2.mean_x_)


def test_update_returns_predictions_and_equals_partial_fit():
    X, y, Xt, _ = cross2d_data(3000, seed=18)
    a = LWPR(**EXAMPLE).partial_fit(X, y)
    b = LWPR(**EXAMPLE)
    yp = b.update(X, y)
    assert yp.shape == y.shape and yp[0] == 0.0  # no RF before the first sample
    assert np.array_equal(a.predict(Xt), b.predict(Xt))
    # late in training the update's prediction tracks the (noisy) target
    assert np.mean((yp[-500:] - cross2d_fn(X[-500:])) ** 2) < 0.01
    Y2 = b.update(X[:5], y[:5])
    assert Y2.shape == (5,)
    assert LWPR().update(X[:4], np.c_[y[:4], y[:4]]).shape == (4, 2)


def test_fit_is_fresh_start_and_epochs():
    X, y, Xt, _ = cross2d_data(3000, seed=4)
    m = LWPR(**EXAMPLE, n_epochs=2, random_state=5)
    p1 = m.fit(X, y).predict(Xt)
    p2 = m.fit(X, y).predict(Xt)
    assert np.array_equal(p1, p2)
    assert m.n_data_ == 6000
    # no shuffle + 1 epoch == partial_fit from scratch
    a = LWPR(**EXAMPLE, shuffle=False).fit(X, y).predict(Xt)
    b = LWPR(**EXAMPLE).partial_fit(X, y).predict(Xt)
    assert np.array_equal(a, b)


def test_multi_output_equals_separate_models():
    X, y, Xt, _ = cross2d_data(3000, seed=6)
    Y = np.c_[y, np.sin(3 * X[:, 1])]
    mm = LWPR(**EXAMPLE).partial_fit(X, Y)
    pm, cm = mm.predict(Xt, return_conf=True)
    for j in range(2):
        ms = LWPR(**EXAMPLE).partial_fit(X, Y[:, j])
        ps, cs = ms.predict(Xt, return_conf=True)
        assert np.array_equal(pm[:, j], ps) and np.array_equal(cm[:, j], cs)
        assert mm.n_receptive_fields_[j] == ms.n_receptive_fields_[0]


# ----------------------------------------------------------------------------- predict API
def test_predict_one_and_single_rows(cross2d_model):
    m, X, y, Xt, yt = cross2d_model
    P, Cf = m.predict(Xt[:50], return_conf=True)
    for i in range(50):
        y1, c1 = m.predict_one(Xt[i])
        assert y1.shape == (1,) and c1.shape == (1,)
        assert y1[0] == P[i] and c1[0] == Cf[i]
        yr, cr = m.predict(Xt[i], return_conf=True)  # 1-D single sample
        assert np.ndim(yr) == 0 and yr == P[i] and cr == Cf[i]
        yr2 = m.predict(Xt[i:i + 1])
        assert yr2.shape == (1,) and yr2[0] == P[i]
    y1, _ = m.predict_one(list(Xt[3]))
    assert y1[0] == P[3]
    with pytest.raises(ValueError):
        m.predict_one(np.zeros(3))


def test_predict_one_multi_output_shape():
    X, y, _, _ = cross2d_data(500, seed=7)
    m = LWPR(**EXAMPLE).partial_fit(X, np.c_[y, y, y])
    yv, cv = m.predict_one(np.array([0.1, 0.2]))
    assert yv.shape == (3,) and cv.shape == (3,)
    assert m.predict(np.array([0.1, 0.2])).shape == (3,)
    assert m.predict(X[:4]).shape == (4, 3)


@pytest.mark.parametrize("kw", [dict(), dict(diag_only=False, init_D=[[60.0, 10.0], [10.0, 40.0]]),
                                dict(kernel="bisquare")])
def test_jacobian_matches_finite_differences(kw):
    X, y, Xt, _ = cross2d_data(4000, seed=19)
    Y = np.c_[y, X[:, 0] * y]
    # Seeded: the prediction skips receptive fields with w < cutoff, a jump of ~cutoff x the
    # local model's value; with an unseeded shuffle about 1 fit in 300 put a query point
    # within the 1e-6 step of such a jump and the central difference saw it (measured).
    m = LWPR(**dict(EXAMPLE, **kw), norm_in=[2.0, 0.5], norm_out=[1.0, 4.0], random_state=3).fit(X, Y)
    Xq = np.random.default_rng(0).uniform(-0.8, 0.8, (20, 2))
    Yq, J = m.predict_J(Xq)
    assert J.shape == (20, 2, 2)
    np.testing.assert_allclose(Yq, m.predict(Xq), rtol=1e-12, atol=1e-14)
    h = 1e-6
    for i in range(2):
        e = np.zeros(2)
        e[i] = h
        fd = (m.predict(Xq + e) - m.predict(Xq - e)) / (2 * h)
        np.testing.assert_allclose(J[:, :, i], fd, rtol=1e-4, atol=1e-5)
    y1, j1 = LWPR(**EXAMPLE).fit(X, y).predict_J(Xq[0])
    assert np.ndim(y1) == 0 and j1.shape == (2,)


def test_unfitted_raises():
    with pytest.raises(NotFittedError):
        LWPR().predict(np.zeros((2, 2)))
    with pytest.raises(ValueError):
        LWPR().predict(np.zeros((2, 2)))
    with pytest.raises(NotFittedError):
        LWPR().predict_one(np.zeros(2))
    with pytest.raises(NotFittedError):
        LWPR().n_receptive_fields_


# ----------------------------------------------------------------------------- persistence
def test_save_load_bit_exact(tmp_path, cross2d_model):
    m, X, y, Xt, yt = cross2d_model
    path = tmp_path / "model.lwpr"
    m.save(path)
    assert path.exists()
    with np.load(path, allow_pickle=False) as z:  # portable npz, no pickle
        assert "V" in z.files
    m2 = LWPR.load(path)
    p1, c1 = m.predict(Xt, return_conf=True)
    p2, c2 = m2.predict(Xt, return_conf=True)
    assert np.array_equal(p1, p2) and np.array_equal(c1, c2)
    assert m2.get_params() == m.get_params()
    assert np.array_equal(m2.n_receptive_fields_, m.n_receptive_fields_)
    # training continues identically after load
    ma = LWPR.load(path).partial_fit(X[:2000], y[:2000])
    mb = LWPR.load(path).partial_fit(X[:1000], y[:1000]).partial_fit(X[1000:2000],
                                                                     y[1000:2000])
    assert np.array_equal(ma.predict(Xt), mb.predict(Xt))


def test_load_rejects_foreign_or_old_files(tmp_path, cross2d_model):
    m = cross2d_model[0]
    m.save(tmp_path / "ok.npz")
    with np.load(tmp_path / "ok.npz") as z:
        arrays = {k: z[k] for k in z.files}
    old = dict(arrays)
    del old["PR"]  # an older layout
    np.savez(tmp_path / "old.npz", **old)
    np.savez(tmp_path / "foreign.npz", x=np.zeros(3))
    for name in ("old.npz", "foreign.npz"):
        with pytest.raises(ValueError):
            LWPR.load(tmp_path / name)


def test_save_load_full_metric_multi_output(tmp_path):
    X, y, Xt, _ = cross2d_data(1500, seed=8)
    m = LWPR(init_D=[[40.0, 5.0], [5.0, 30.0]], diag_only=False, meta=True,
             norm_out=[2.0, 0.5]).partial_fit(X, np.c_[y, -y])
    m.save(tmp_path / "m.npz")
    m2 = LWPR.load(tmp_path / "m.npz")
    a, b = m.predict(Xt, return_conf=True), m2.predict(Xt, return_conf=True)
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])


# ----------------------------------------------------------------------------- validation
def test_bad_input_raises_and_leaves_model_unchanged():
    X, y, Xt, _ = cross2d_data(800, seed=9)
    m = LWPR(**EXAMPLE).partial_fit(X, y)
    s0, nd0, p0 = state(m), m.n_data_, m.predict(Xt)
    Xn = X[:10].copy()
    Xn[3, 1] = np.nan
    Xi = X[:10].copy()
    Xi[5, 0] = np.inf
    yn = y[:10].copy()
    yn[2] = np.nan
    yi = y[:10].copy()
    yi[4] = -np.inf
    bad_fits = [(Xn, y[:10]), (Xi, y[:10]), (X[:10], yn), (X[:10], yi),
                (X[:10, :1], y[:10]), (np.c_[X[:10], X[:10]], y[:10]),
                (X[:10], np.c_[y[:10], y[:10]]), (X[:10], y[:9]), (X[0], y[:1]),
                (X[:10, :, None], y[:10]), (np.zeros((0, 2)), np.zeros(0)),
                (X[:10], None)]
    for Xb, yb in bad_fits:
        with pytest.raises(ValueError):
            m.partial_fit(Xb, yb)
        assert same_state(state(m), s0) and m.n_data_ == nd0
    for Xb in (Xn, Xi, X[:10, :1], np.zeros((3, 3)), np.zeros(5), X[:2, :, None]):
        with pytest.raises(ValueError):
            m.predict(Xb)
        with pytest.raises(ValueError):
            m.predict(Xb, return_conf=True)
    assert same_state(state(m), s0)
    assert np.array_equal(m.predict(Xt), p0)
    # a failed fit() of a fitted model (bad data) also leaves it as it was
    with pytest.raises(ValueError):
        m.fit(Xn, y[:10])
    assert same_state(state(m), s0)
    # bad parameters are reported at fit time, not in __init__
    for bad in (dict(kernel="box"), dict(init_D=-1.0), dict(norm_in=[1.0, 0.0]),
                dict(n_epochs=0), dict(init_D=np.ones((3, 3)))):
        with pytest.raises(ValueError):
            LWPR(**bad).fit(X, y)


# ----------------------------------------------------------------------------- features
def test_normalisation_is_exact_scaling():
    X, y, Xt, _ = cross2d_data(2000, seed=10)
    s_in, s_out = np.array([1024.0, 0.125]), 2.0 ** -10
    a = LWPR(**EXAMPLE).partial_fit(X, y)
    b = LWPR(**EXAMPLE, norm_in=s_in, norm_out=s_out).partial_fit(X * s_in, y * s_out)
    pa, ca = a.predict(Xt, return_conf=True)
    pb, cb = b.predict(Xt * s_in, return_conf=True)
    assert np.array_equal(pa * s_out, pb) and np.array_equal(ca * s_out, cb)


def test_full_metric_matches_diagonal_without_metric_update():
    X, y, Xt, _ = cross2d_data(2000, seed=11)
    kw = dict(EXAMPLE, update_D=False)
    a = LWPR(**kw).partial_fit(X, y)
    b = LWPR(**kw, diag_only=False).partial_fit(X, y)
    assert np.array_equal(a.n_receptive_fields_, b.n_receptive_fields_)
    np.testing.assert_allclose(a.predict(Xt), b.predict(Xt), rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("kw", [dict(diag_only=False), dict(meta=True),
                                dict(diag_only=False, meta=True),
                                dict(kernel="bisquare"), dict(init_D=[50.0, 30.0])])
def test_variants_learn(kw):
    X, y, Xt, yt = cross2d_data(6000, seed=12)
    m = LWPR(**dict(EXAMPLE, **kw), random_state=0).fit(X, y)
    p, c = m.predict(Xt, return_conf=True)
    assert np.isfinite(p).all() and np.isfinite(c).all()
    nmse = np.mean((p - yt) ** 2) / np.var(yt)
    assert nmse < 0.08, (kw, nmse)
    for k in range(m.n_receptive_fields_[0]):
        rf = m.get_rf(0, k)
        assert np.allclose(rf["D"], rf["M"].T @ rf["M"])
        assert np.allclose(rf["M"], np.triu(rf["M"]))
        assert np.all(np.linalg.eigvalsh(rf["D"]) > 0)


def test_metric_adapts():
    X, y, Xt, yt = cross2d_data(6000, seed=13)
    m = LWPR(**EXAMPLE, random_state=0).fit(X, y)
    Ds = np.array([np.diag(m.get_rf(0, k)["D"]) for k in range(m.n_receptive_fields_[0])])
    assert np.abs(Ds - 50.0).max() > 0.5  # D was learned
    m0 = LWPR(**EXAMPLE, update_D=False, random_state=0).fit(X, y)
    D0 = np.array([np.diag(m0.get_rf(0, k)["D"]) for k in range(m0.n_receptive_fields_[0])])
    assert np.all(D0 == 50.0)


@pytest.mark.parametrize("diag_only", [True, False])
def test_meta_learning_adapts_rates(diag_only):
    X, y, _, _ = cross2d_data(6000, seed=13)
    m = LWPR(**EXAMPLE, meta=True, diag_only=diag_only, random_state=0).fit(X, y)
    al = np.array([np.diag(m.get_rf(0, k)["alpha"])
                   for k in range(m.n_receptive_fields_[0])])
    assert np.mean(al != 250.0) > 0.5  # IDBD moved the learning rates
    b = np.array([np.diag(m.get_rf(0, k)["b"]) for k in range(m.n_receptive_fields_[0])])
    # alpha = exp(b) (except right after a 'halve alpha' safety step) ...
    assert np.mean(np.isclose(np.exp(b), al, rtol=1e-12)) > 0.9
    assert np.all(np.abs(b) <= 10)  # ... with b clipped to [-10, 10]


def test_projections_are_added():
    rng = np.random.default_rng(14)
    X = rng.uniform(-1, 1, (6000, 4))
    y = X @ np.array([1.0, -2.0, 0.5, 3.0]) + 0.3 * X[:, 0] * X[:, 1]
    m = LWPR(init_D=2.0, random_state=0).fit(X, y)
    regs = [m.get_rf(0, k)["nReg"] for k in range(m.n_receptive_fields_[0])]
    assert max(regs) > 2


def test_partial_fit_chunks_with_projection_growth():
    """Chunked == one call also when projections are added (store grows)."""
    rng = np.random.default_rng(14)
    X = rng.uniform(-1, 1, (4000, 4))
    y = X @ np.array([1.0, -2.0, 0.5, 3.0]) + 0.3 * X[:, 0] * X[:, 1]
    a = LWPR(init_D=2.0).partial_fit(X, y)
    b = LWPR(init_D=2.0)
    for i in range(0, 4000, 333):
        b.partial_fit(X[i:i + 333], y[i:i + 333])
    assert max(a.get_rf(0, k)["nReg"] for k in range(a.n_receptive_fields_[0])) >= 3
    Xt = rng.uniform(-1, 1, (300, 4))
    pa, ca = a.predict(Xt, return_conf=True)
    pb, cb = b.predict(Xt, return_conf=True)
    assert np.array_equal(pa, pb) and np.array_equal(ca, cb)


def test_pruning_removes_rfs():
    X, y, Xt, yt = cross2d_data(4000, seed=15)
    # large w_gen so RFs overlap strongly; pruning when the 2nd activation > 0.6
    a = LWPR(**dict(EXAMPLE, w_gen=0.5), random_state=0).fit(X, y)
    b = LWPR(**dict(EXAMPLE, w_gen=0.5, w_prune=0.6), random_state=0).fit(X, y)
    assert b.n_receptive_fields_[0] < a.n_receptive_fields_[0]
    assert np.isfinite(b.predict(Xt)).all()


def test_params_clone_repr():
    m = LWPR(init_D=10.0, norm_in=[1.0, 2.0])
    assert m.get_params()["init_D"] == 10.0
    m.set_params(w_gen=0.3)
    assert m.w_gen == 0.3
    with pytest.raises(ValueError):
        m.set_params(bogus=1)
    sk = pytest.importorskip("sklearn.base")
    c = sk.clone(m)
    assert c.get_params()["w_gen"] == 0.3 and c is not m
    assert "init_D=10.0" in repr(m)


# ----------------------------------------------------------------------------- by hand
def _hand_lwpr_one_rf(xs, ys, init_D, lam0=0.999, tau=0.9999, lamf=0.99999, S2=1e-10):
    """Direct transcription of the paper/spec formulas for ONE RF with R = 2
    projections (no metric update/projection addition can trigger this early)."""
    c = xs[0].copy()
    D = np.diag(init_D)
    N = len(c)
    beta0 = ys[0]
    mean_x = np.zeros(N)
    var_x = np.zeros(N)
    U = np.eye(2, N)
    P = np.eye(2, N)
    SXY = np.zeros((2, N))
    SSX = np.zeros((2, N))
    SSY = np.zeros(2)
    SSs2 = np.full(2, S2)
    beta = np.zeros(2)
    sum_w = np.full(2, 1e-10)
    n_data = np.full(2, 1e-10)
    lam = np.full(2, lam0)
    SSp = 0.0
    for x, y in zip(xs[1:], ys[1:]):
        d = x - c
        w = math.exp(-0.5 * d @ D @ d)
        sw = lam[0] * sum_w[0]
        mean_x = (sw * mean_x + w * x) / (sw + w)
        var_x = (sw * var_x + w * (x - mean_x) ** 2) / (sw + w)
        beta0 = (sw * beta0 + w * y) / (sw + w)
        xz, yz = x - mean_x, y - beta0
        # PLS with the old U, P
        s0 = U[0] @ xz
        xr1 = xz - P[0] * s0
        s1 = U[1] @ xr1
        s = np.array([s0, s1])
        xres = [xz, xr1]
        e_cv0 = yz - beta[0] * s0
        target = [yz, e_cv0]
        sum_w = lam * sum_w + w
        for r in range(2):
            SXY[r] = (0.9 + 0.1 * lam[r]) * SXY[r] + w * target[r] * xres[r]
            if SXY[r] @ SXY[r] > 1e-24:  # spec: skip tiny (first-sample) directions
                U[r] = SXY[r] / np.linalg.norm(SXY[r])
            SSs2[r] = lam[r] * SSs2[r] + w * s[r] ** 2
            SSY[r] = lam[r] * SSY[r] + w * s[r] * target[r]
            SSX[r] = lam[r] * SSX[r] + w * s[r] * xres[r]
            beta[r] = SSY[r] / SSs2[r]
            P[r] = SSX[r] / SSs2[r]
        SSp = lam[1] * SSp + np.sum(w ** 2 * s ** 2 / SSs2)
        n_data = lam * n_data + 1
        lam = tau * lam + lamf * (1 - tau)
    return dict(c=c, mean_x=mean_x, var_x=var_x, beta0=beta0, U=U, P=P, SXresYres=SXY,
                SSXres=SSX, SSYres=SSY, SSs2=SSs2, beta=beta, sum_w=sum_w,
                n_data=n_data, **{"lambda": lam}, SSp=SSp)


def test_single_rf_statistics_by_hand():
    xs = np.array([[0.10, -0.20], [0.15, -0.10], [0.02, -0.25], [0.20, -0.12]])
    ys = np.array([0.3, 0.5, 0.1, 0.45])
    init_D = np.array([25.0, 16.0])
    m = LWPR(init_D=init_D, w_gen=0.1)
    m.partial_fit(xs, ys)
    assert m.n_receptive_fields_[0] == 1
    rf = m.get_rf(0, 0)
    ref = _hand_lwpr_one_rf(xs, ys, init_D)
    for key, val in ref.items():
        np.testing.assert_allclose(rf[key], val, rtol=1e-10, atol=1e-14, err_msg=key)
    assert rf["nReg"] == 2 and not rf["trustworthy"]
    np.testing.assert_array_equal(rf["D"], np.diag(init_D))  # too few data to adapt
    # model-level input statistics (information only; the reference's running
    # recursion var <- (n var + (x - mean_new)^2) / (n + 1))
    mx, vx = np.zeros(2), np.zeros(2)
    for n, x in enumerate(xs):
        mx = (n * mx + x) / (n + 1)
        vx = (n * vx + (x - mx) ** 2) / (n + 1)
    np.testing.assert_allclose(m.mean_x_, xs.mean(0), rtol=1e-12)
    np.testing.assert_allclose(m.var_x_, vx, rtol=1e-12)
    assert m.n_data_ == 4


def test_prediction_and_confidence_by_hand():
    rng = np.random.default_rng(16)
    xs = np.r_[[[0.0, 0.0]], 0.1 * rng.normal(size=(8, 2))]
    ys = 1.0 + xs @ np.array([0.7, -0.4]) + 0.05 * rng.normal(size=9)
    init_D = np.array([20.0, 20.0])
    m = LWPR(init_D=init_D, cutoff=0.0).partial_fit(xs, ys)
    assert m.n_receptive_fields_[0] == 1
    rf = m.get_rf(0, 0)
    assert rf["trustworthy"] and rf["n_data"][1] > 4  # both projections used
    ref = _hand_lwpr_one_rf(xs, ys, init_D)
    xq = np.array([0.05, -0.03])
    # by hand from the RF statistics of the independent transcription
    w = math.exp(-0.5 * (xq - ref["c"]) @ np.diag(init_D) @ (xq - ref["c"]))
    xz = xq - ref["mean_x"]
    s0 = ref["U"][0] @ xz
    s1 = ref["U"][1] @ (xz - ref["P"][0] * s0)
    yhat = ref["beta0"] + ref["beta"][0] * s0 + ref["beta"][1] * s1
    yp, conf = m.predict(xq, return_conf=True)
    np.testing.assert_allclose(yp, yhat, rtol=1e-10)
    # sum_e_cv2 is only accumulated after n_data*(1-lambda) > 0.1, i.e. still 0
    # here; the bound then reduces to sqrt(w * 0 + 0)/w = 0 for a single RF.
    assert rf["sum_e_cv2"][1] == 0.0 and conf == 0.0
    sig2 = rf["sum_e_cv2"][1] / (rf["sum_w"][1] - rf["SSp"]) * (
        1 + w * (s0 ** 2 / ref["SSs2"][0] + s1 ** 2 / ref["SSs2"][1]))
    assert conf == pytest.approx(math.sqrt(abs(w * sig2)) / w, abs=1e-12)


def test_confidence_formula_two_rfs():
    """Bound of a trained model recomputed from get_rf() statistics."""
    X, y, Xt, _ = cross2d_data(3000, seed=17)
    m = LWPR(**EXAMPLE, cutoff=0.001).partial_fit(X, y)
    xq = np.array([0.31, -0.22])
    sw = swy = swyy = swc = 0.0
    for k in range(m.n_receptive_fields_[0]):
        rf = m.get_rf(0, k)
        d = xq - rf["c"]
        w = math.exp(-0.5 * d @ rf["D"] @ d)
        if not (rf["trustworthy"] and w > 0.001):
            continue
        R = rf["nReg"] - (1 if rf["n_data"][-1] <= 4 else 0)
        xr = xq - rf["mean_x"]
        yk, ss = rf["beta0"], 0.0
        for r in range(R):
            s = rf["U"][r] @ xr
            xr = xr - rf["P"][r] * s
            yk += rf["beta"][r] * s
            ss += s * s / rf["SSs2"][r]
        sig2 = rf["sum_e_cv2"][R - 1] / (rf["sum_w"][R - 1] - rf["SSp"]) * (1 + w * ss)
        sw, swy, swyy, swc = sw + w, swy + w * yk, swyy + w * yk * yk, swc + w * sig2
    assert sw > 0
    yhat = swy / sw
    conf = math.sqrt(abs(swc + swyy - swy * yhat)) / sw
    yp, cp = m.predict(xq, return_conf=True)
    assert yp == pytest.approx(yhat, rel=1e-10) and cp == pytest.approx(conf, rel=1e-8)


def _greedy_cover(Xn, D, w_gen):
    """Independent statement of spec 4.4 with a fixed metric: a sample creates an
    RF at itself iff no existing RF has activation exp(-q/2) > w_gen."""
    C = []
    for x in Xn:
        wmax = max((math.exp(-0.5 * float(((x - c) ** 2 * D).sum())) for c in C),
                   default=0.0)
        if wmax <= w_gen:
            C.append(x.copy())
    return np.array(C)


@pytest.mark.parametrize("w_gen", [0.1, 0.3])
def test_rf_creation_is_the_greedy_w_gen_cover_in_normalised_space(w_gen):
    # Spec 1 + 4.4 (+ 4.2: the D update is off, pruning off by the default w_prune=1):
    # the RF count and centres are a pure function of the normalised inputs,
    # init_D and w_gen -- this is why the RF count at init_D >= 30 (where D hardly
    # moves) measures the data's coverage, not the update rules.
    rng = np.random.default_rng(3)
    norm_in = np.array([2.0, 0.5, 10.0])
    X = rng.uniform(-1, 1, (400, 3)) * norm_in
    y = np.sin(X[:, 0]) + X[:, 1]
    D = np.array([9.0, 16.0, 4.0])
    m = LWPR(init_D=D, w_gen=w_gen, norm_in=norm_in, update_D=False).partial_fit(X, y)
    C = _greedy_cover(X / norm_in, D, w_gen)
    assert m.n_receptive_fields_[0] == len(C)
    got = np.array([m.get_rf(0, k)["c"] for k in range(len(C))])
    np.testing.assert_array_equal(got, C)
    # with the metric update on, the activation test uses the adapted D; at a
    # small learning rate the cover is (nearly) unchanged
    m2 = LWPR(init_D=D, w_gen=w_gen, norm_in=norm_in, init_alpha=1e-3).partial_fit(X, y)
    assert abs(int(m2.n_receptive_fields_[0]) - len(C)) <= 1


def test_outputs_fitted_apart_and_joined_equal_the_joint_fit():
    # Three outputs of different difficulty (their RF counts and projections differ), so the
    # parts grow their storage differently; the joined model must be the joint fit's bytes.
    rng = np.random.default_rng(21)
    X = rng.uniform(-1, 1, size=(1500, 4))
    Y = np.column_stack([np.sin(3 * X[:, 0]) + X[:, 1], X[:, 2] * X[:, 3], np.cos(2 * X[:, 1] + X[:, 3])])
    Y += 0.01 * rng.normal(size=Y.shape)
    full = LWPR(init_D=np.full(4, 8.0), norm_in=np.full(4, 2.0), norm_out=np.array([2.0, 1.0, 1.5]),
                n_epochs=2, random_state=3)
    joint = LWPR(**full.get_params()).fit(X, Y)
    parts = [([0, 2], full.output_model([0, 2]).fit(X, Y[:, [0, 2]])), ([1], full.output_model([1]).fit(X, Y[:, [1]]))]
    assert [m.n_outputs_ for _, m in parts] == [2, 1]
    assert list(parts[0][1].get_params()["norm_out"]) == [2.0, 1.5]
    joined = LWPR(**full.get_params()).join_outputs(parts)
    assert joined.to_bytes() == joint.to_bytes()
    Xt = rng.uniform(-1, 1, size=(200, 4))
    assert np.array_equal(joined.predict(Xt), joint.predict(Xt))
    # A bad split or parts of another model are refused.
    with pytest.raises(ValueError, match="exactly one part"):
        LWPR(**full.get_params()).join_outputs(parts[:1])
    other = LWPR(**dict(full.get_params(), w_gen=0.2)).output_model([1]).fit(X, Y[:, [1]])
    with pytest.raises(ValueError, match="parameters"):
        LWPR(**full.get_params()).join_outputs([parts[0], ([1], other)])


# ----------------------------------------------------------------------------- support
@pytest.mark.parametrize("diag_only", [True, False])
def test_activation_is_the_largest_trustworthy_field_weight(diag_only):
    """activation(X) against each field's Gaussian weight exp(-1/2 (x/n - c)' D (x/n - c))
    from get_rf, and the prediction's fall-back where no field is above the cutoff."""
    rng = np.random.default_rng(4)
    X = rng.uniform(-1, 1, size=(400, 2))
    y = np.sin(2 * X[:, 0]) * X[:, 1]
    m = LWPR(init_D=25.0, diag_only=diag_only, norm_in=[2.0, 2.0], n_epochs=2, random_state=0).fit(X, y)
    Q = np.vstack([rng.uniform(-1, 1, size=(20, 2)), [[9.0, 9.0]]])
    w = m.activation(Q)
    assert w.shape == (21, 1)
    for q, wq in zip(Q, w[:, 0]):
        by_hand = 0.0
        for k in range(m.n_receptive_fields_[0]):
            rf = m.get_rf(0, k)
            if rf["trustworthy"]:
                d = q / 2.0 - rf["c"]
                by_hand = max(by_hand, math.exp(-0.5 * d @ rf["D"] @ d))
        assert wq == pytest.approx(by_hand, rel=1e-12, abs=1e-300)
    assert w[-1, 0] < m.cutoff  # far outside: no field supports it ...
    _, conf = m.predict(Q[-1], return_conf=True)
    assert np.atleast_1d(conf)[0] >= 1e19  # ... and the prediction says so
    assert m.activation(Q[0]).shape == (1,)


# ----------------------------------------------------------------------------- batch prediction
def _path(t):
    return np.c_[np.sin(t), np.cos(0.7 * t), np.sin(1.3 * t + 1), np.cos(0.4 * t), np.sin(0.9 * t)]


@pytest.fixture(scope="module")
def many_rf_data():
    """A 5-D input along a path and around it, 3 outputs, and queries: along the path
    (tiles of neighbours), shuffled, around it and far from the data."""
    rng = np.random.default_rng(21)
    path = _path(np.linspace(0.0, 60.0, 5000))
    X = np.vstack([path + 0.05 * rng.normal(size=path.shape), rng.uniform(-1, 1, (1500, 5))])
    Y = np.c_[np.sin(2 * X[:, 0]) * X[:, 1], X[:, 2] ** 2 - X[:, 3], np.cos(X[:, 4] + X[:, 0])]
    near = _path(np.linspace(3.0, 50.0, 700))
    Q = np.vstack([near, rng.permutation(near)[:300], rng.uniform(-1.2, 1.2, (300, 5)),
                   rng.uniform(-30, 30, (7, 5))])
    return X, Y, Q


def _assert_batch_is_predict_one(m, Q):
    """predict(Q) with and without confidence against predict_one row by row, bit for bit;
    returns the confidences."""
    Y, C = m.predict(Q, return_conf=True)
    assert m.predict(Q).tobytes() == Y.tobytes()
    for i, x in enumerate(Q):
        y1, c1 = m.predict_one(x)
        assert y1.tobytes() == Y[i].tobytes() and c1.tobytes() == C[i].tobytes(), i
    return C


@pytest.mark.parametrize("kernel", ["gaussian", "bisquare"])
def test_batch_predict_equals_predict_one_bit_for_bit(many_rf_data, kernel):
    """predict (the batch kernel: tiles of samples, each RF applied across a tile) gives
    predict_one's numbers (one sample at a time: another scan over other arrays) element by
    element, bit for bit, with and without confidence, on a model with hundreds of RFs per
    output (trusted and not, some predicting without their last projection, 2 to 4
    projections with the Gaussian kernel); also for batches that end in a partial tile,
    and at another cutoff."""
    from drake_tactile.lwpr import _layout as L
    from drake_tactile.lwpr import _packed as K
    X, Y, Q = many_rf_data
    m = LWPR(init_D=10.0, kernel=kernel, n_epochs=3, random_state=2).fit(X, Y)
    nrf = m._nrf
    assert nrf.min() > 200
    used = np.arange(m._I.shape[1])[None, :] < nrf[:, None]
    R = m._I[..., L.NREG][used]
    immature = np.take_along_axis(m._PR[..., L.NDATA], m._I[..., L.NREG, None] - 1, 2)[..., 0][used] <= 2.0 * 5
    trusted = m._I[..., L.TRUST][used] != 0
    assert immature.any() and not immature.all() and trusted.any() and not trusted.all()
    if kernel == "gaussian":
        assert R.min() == 2 and R.max() >= 3
    C = _assert_batch_is_predict_one(m, Q)
    active = C < 1e19
    assert active[:700].all() and 0.5 < active.mean() < 1.0
    for n in (2 * K.TILE + 3, K.TILE, 1):
        _assert_batch_is_predict_one(m, Q[-n:])
    m.cutoff = 0.2
    C2 = _assert_batch_is_predict_one(m, Q[:400])
    assert not np.array_equal(C2, C[:400])


def test_batch_predict_validates_the_whole_batch_first(many_rf_data):
    """A NaN or an infinity anywhere in X (here in the last sample of a multi-tile batch)
    raises numpy's message before anything is predicted; the kernel reports the first one."""
    from drake_tactile.lwpr import _packed as K
    X, Y, Q = many_rf_data
    m = LWPR(init_D=10.0, n_epochs=1, random_state=2).fit(X[:2000], Y[:2000])
    before = state(m)
    for bad, what in ((np.nan, "NaN"), (np.inf, "infinity"), (-np.inf, "infinity")):
        Xb = Q[:3 * K.TILE + 1].copy()
        Xb[-1, 4] = bad
        for conf in (False, True):
            with pytest.raises(ValueError, match=f"Input X contains {what}"):
                m.predict(Xb, return_conf=conf)
        assert K.first_nonfinite(Xb) == Xb.size - 1
        Xb[2, 1] = np.nan
        assert K.first_nonfinite(Xb) == 2 * 5 + 1
    assert K.first_nonfinite(Q) == -1
    assert same_state(state(m), before)


def test_changed_parameters_take_effect_between_partial_fits(many_rf_data):
    """The parameters partial_fit turns into kernel inputs are read again when they change,
    also an init_D array changed in place: the fit equals one given the new value anew."""
    X, Y, _ = many_rf_data
    D = np.full(5, 40.0)
    a = LWPR(init_D=D, w_gen=0.2).partial_fit(X[:1500], Y[:1500])
    b = LWPR(init_D=D.copy(), w_gen=0.2).partial_fit(X[:1500], Y[:1500])
    D[:] = 10.0
    a.w_gen = 0.3
    a.partial_fit(X[1500:3000], Y[1500:3000])
    b.set_params(init_D=np.full(5, 10.0), w_gen=0.3)
    b.partial_fit(X[1500:3000], Y[1500:3000])
    assert a.to_bytes() == b.to_bytes()
    c = LWPR(init_D=np.full(5, 40.0), w_gen=0.2).partial_fit(X[:1500], Y[:1500])
    c.partial_fit(X[1500:3000], Y[1500:3000])
    assert not np.array_equal(c.n_receptive_fields_, a.n_receptive_fields_)
    a.w_gen = -1.0
    with pytest.raises(ValueError, match="w_gen"):
        a.partial_fit(X[:10], Y[:10])
