"""TactileSensor alone: s = q_pad - rest (+ reproducible seeded noise)."""

import numpy as np
import pytest

from drake_tactile.systems.tactile import TactileSensor

REST = np.array([4e-3, 2e-3, 2e-3, 2e-3, 2e-3])


def _eval(sensor, state, t=0.0):
    ctx = sensor.CreateDefaultContext()
    ctx.SetTime(t)
    sensor.get_input_port().FixValue(ctx, state)
    return sensor.get_output_port().Eval(ctx).copy()


def test_reading_is_position_minus_rest():
    q = np.array([3.9e-3, 2.1e-3, 1.5e-3, 2e-3, 0.0])
    v = np.array([1.0, -2.0, 3.0, 0.0, 5.0])  # velocities must not leak into s
    s = _eval(TactileSensor(REST), np.concatenate([q, v]))
    np.testing.assert_allclose(s, [-0.1e-3, 0.1e-3, -0.5e-3, 0.0, -2e-3], atol=1e-15)


def test_custom_position_indices():
    state = np.arange(10.0)
    s = _eval(TactileSensor(np.zeros(5), pad_position_indices=[5, 6, 7, 8, 9]), state)
    np.testing.assert_array_equal(s, [5, 6, 7, 8, 9])


def test_noise_is_seeded_reproducible_and_has_the_stated_std():
    state = np.concatenate([REST, np.zeros(5)])
    a = TactileSensor(REST, noise_std=1e-5, seed=3)
    b = TactileSensor(REST, noise_std=1e-5, seed=3)
    c = TactileSensor(REST, noise_std=1e-5, seed=4)
    s_a = np.array([_eval(a, state, t=k * 1e-3) for k in range(2000)])
    s_b = np.array([_eval(b, state, t=k * 1e-3) for k in range(2000)])
    assert np.array_equal(s_a, s_b)
    assert not np.array_equal(s_a[0], _eval(c, state))
    assert np.array_equal(_eval(a, state, t=5e-3), _eval(a, state, t=5e-3))  # same step, same value
    assert np.std(s_a) == pytest.approx(1e-5, rel=0.05)
    assert abs(np.mean(s_a)) < 1e-5 * 4 / np.sqrt(s_a.size)


@pytest.mark.parametrize("kwargs", [dict(noise_std=-1.0), dict(noise_std=float("nan")), dict(pad_position_indices=[0, 1])])
def test_bad_arguments(kwargs):
    with pytest.raises(ValueError):
        TactileSensor(REST, **kwargs)
