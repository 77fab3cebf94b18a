"""LWPR.predictor(): single-sample prediction into caller-owned arrays, equal to predict_one
bit for bit (the reference here), following the model through further training."""
import numpy as np
import pytest

from drake_tactile.lwpr import LWPR, Predictor


def _data(rng, n):
    X = rng.uniform(-1.0, 1.0, size=(n, 3))
    Y = np.column_stack([np.sin(3 * X[:, 0]) * X[:, 1], np.cos(2 * X[:, 2]) + X[:, 0] ** 2])
    return X, Y


@pytest.mark.parametrize("radius", [0.0, 0.02, 0.3])
def test_predict_into_is_predict_one_bit_for_bit_and_follows_training(radius):
    rng = np.random.default_rng(3)
    X, Y = _data(rng, 3000)
    reg = LWPR(init_D=40.0, n_epochs=1, random_state=1).fit(X[:1500], Y[:1500])
    p = reg.predictor(near_radius=radius)
    assert isinstance(p, Predictor) and p.available
    y, c = np.zeros(2), np.zeros(2)
    z = np.cumsum(rng.normal(scale=0.01, size=(400, 3)), axis=0)  # a control loop's walk
    z[200:] += 0.7                                               # a jump: the near set rebuilt
    for k, x in enumerate(z):
        if k == 250:
            reg.partial_fit(X[1500:], Y[1500:] + 0.1)  # a new pack: the predictor must read it
        assert p.predict_into(x, y, c)
        y_ref, c_ref = reg.predict_one(x)
        assert np.array_equal(y, y_ref) and np.array_equal(c, c_ref), k


def test_predict_into_declines_what_it_cannot_take():
    rng = np.random.default_rng(4)
    X, Y = _data(rng, 800)
    y, c = np.zeros(2), np.zeros(2)
    assert not LWPR().predictor().available  # not fitted: no pack
    assert not LWPR().predictor().predict_into(np.zeros(3), y, c)
    full = LWPR(init_D=20.0, diag_only=False, n_epochs=1).fit(X, Y)
    assert not full.predictor().available and not full.predictor().predict_into(X[0], y, c)
    reg = LWPR(init_D=20.0, n_epochs=1).fit(X, Y)
    p = reg.predictor(0.05)
    assert not p.predict_into(np.array([0.1, np.nan, 0.0]), y, c)   # non-finite input
    assert not p.predict_into(np.zeros(4), y, c)                    # wrong input size
    assert not p.predict_into(X[0], np.zeros(3), np.zeros(3))        # wrong output size
    assert p.predict_into(X[0], y, c) and np.array_equal(y, reg.predict_one(X[0])[0])
    for bad in (-0.1, np.nan, np.inf):
        with pytest.raises(ValueError, match="near_radius"):
            reg.predictor(bad)
