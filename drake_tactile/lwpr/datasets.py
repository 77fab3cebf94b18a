"""The reference LWPR example's 'cross' target (LWPR_SPEC section 7), for tests and benchmarks.

    y = max(exp(-10 x1^2), exp(-50 x2^2), 1.25 exp(-5 (x1^2 + x2^2)))  on [-1, 1]^2,

training inputs uniform with N(0, 0.1^2) noise on y; the test set is the noise-free
target on a 41 x 41 grid.
"""

import numpy as np


def cross2d_fn(X):
    """The noise-free cross target at the rows of X (n, 2)."""
    x1, x2 = X[:, 0], X[:, 1]
    return np.maximum.reduce([np.exp(-10 * x1 ** 2), np.exp(-50 * x2 ** 2),
                              1.25 * np.exp(-5 * (x1 ** 2 + x2 ** 2))])


def cross2d(n=20000, seed=0):
    """(X (n, 2), y (n,), X_test (1681, 2), y_test (1681,)): noisy training samples and the
    noise-free grid."""
    rng = np.random.default_rng(seed)
    X = rng.uniform(-1, 1, (n, 2))
    y = cross2d_fn(X) + rng.normal(0, 0.1, n)
    g = np.linspace(-1, 1, 41)
    Xt = np.array(np.meshgrid(g, g)).reshape(2, -1).T
    return X, y, Xt, cross2d_fn(Xt)
