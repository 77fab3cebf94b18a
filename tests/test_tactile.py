"""TactileSensor alone: s = q_pad - rest (+ reproducible seeded noise)."""

import numpy as np
import pytest

from drake_tactile.systems.tactile import TactileSensor, make_tactile_readout

REST = np.array([4e-3, 2e-3, 2e-3, 2e-3, 2e-3])


def _eval(sensor, state, t=0.0):
    ctx = sensor.CreateDefaultContext()
    ctx.SetTime(t)
    sensor.get_input_port().FixValue(ctx, state)
    return sensor.get_output_port().Eval(ctx).copy()


IMPLEMENTATIONS = pytest.mark.parametrize("make", [TactileSensor, make_tactile_readout],
                                          ids=["leaf_system", "drake_primitives"])


@IMPLEMENTATIONS
def test_reading_is_position_minus_rest(make):
    q = np.array([3.9e-3, 2.1e-3, 1.5e-3, 2e-3, 0.0])
    v = np.array([1.0, -2.0, 3.0, 0.0, 5.0])  # velocities must not leak into s
    s = _eval(make(REST), np.concatenate([q, v]))
    np.testing.assert_allclose(s, [-0.1e-3, 0.1e-3, -0.5e-3, 0.0, -2e-3], atol=1e-15)


@IMPLEMENTATIONS
def test_custom_position_indices(make):
    state = np.arange(10.0)
    s = _eval(make(np.zeros(5), pad_position_indices=[5, 6, 7, 8, 9]), state)
    np.testing.assert_array_equal(s, [5, 6, 7, 8, 9])


@IMPLEMENTATIONS
def test_noise_is_seeded_reproducible_and_has_the_stated_std(make):
    state = np.concatenate([REST, np.zeros(5)])
    a = make(REST, noise_std=1e-5, seed=3)
    b = make(REST, noise_std=1e-5, seed=3)
    c = make(REST, noise_std=1e-5, seed=4)
    s_a = np.array([_eval(a, state, t=k * 1e-3) for k in range(2000)])
    s_b = np.array([_eval(b, state, t=k * 1e-3) for k in range(2000)])
    assert np.array_equal(s_a, s_b)
    assert not np.array_equal(s_a[0], _eval(c, state))
    assert np.array_equal(_eval(a, state, t=5e-3), _eval(a, state, t=5e-3))  # same step, same value
    assert np.std(s_a) == pytest.approx(1e-5, rel=0.05)
    assert abs(np.mean(s_a)) < 1e-5 * 4 / np.sqrt(s_a.size)


@IMPLEMENTATIONS
@pytest.mark.parametrize("kwargs", [dict(noise_std=-1.0), dict(noise_std=float("nan")), dict(pad_position_indices=[0, 1])])
def test_bad_arguments(make, kwargs):
    with pytest.raises(ValueError):
        make(REST, **kwargs)


def test_drake_primitives_readout_is_bit_for_bit_the_leaf_system():
    # Random pad states, at step times k dt and one ulp either side (events computed as
    # offset + k period can land there); the primitives version must equal the LeafSystem.
    rng = np.random.default_rng(5)
    rest = rng.uniform(1e-3, 5e-3, 5)
    idx = [1, 3, 5, 7, 9]
    kw = dict(pad_position_indices=idx, noise_std=1e-6, seed=11, time_step=1e-3, noise_steps=300)
    leaf, prim = TactileSensor(rest, **kw), make_tactile_readout(rest, **kw)
    for k in range(300):
        t0 = k * 1e-3
        for t in (t0, np.nextafter(t0, -1.0), np.nextafter(t0, 1.0), t0 + 0.4e-3):
            state = rng.uniform(-1e-2, 1e-2, 10)
            np.testing.assert_array_equal(_eval(leaf, state, t), _eval(prim, state, t))
