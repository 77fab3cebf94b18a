"""drake_tactile/nonlinearity.py against a pendulum on a fixed pivot, solved in closed form.

A point mass m on a massless rod of length l, a viscous damper b at the pivot, small angles:
m l^2 theta'' + b theta' + m g l theta = 0, released at rest from theta0. With
omega^2 = g / l and zeta = b / (2 m l^2 omega),

    theta(t) = theta0 e^(-zeta omega t) (cos(omega_d t) + zeta / sqrt(1 - zeta^2) sin(omega_d t)),

omega_d = omega sqrt(1 - zeta^2). The load on the pivot along the swing is L = m l theta''.

* Without damping theta'' = -omega^2 theta0 cos(omega t) does not depend on m: L is exactly
  m h(t), the linear-in-mass fit has no residual.
* With damping zeta omega = beta / m (beta = b / (2 l^2)): to first order in beta the solution's
  change is beta / m times a function of t, so m l theta'' changes by beta times a function of
  t, the same for every mass (affine in m); the first term that is not affine is of order
  beta^2 / m. The residual therefore grows as b^2 for small b.
"""

import numpy as np
import pytest

from drake_tactile.nonlinearity import linear_in_mass_fit, mass_nonlinearity

L, G, THETA0 = 0.12, 9.81, 0.1
T = np.linspace(0.0, 2.0, 2001)
MASSES = np.array([0.01, 0.02, 0.03, 0.045, 0.06])


def _load(m, b):
    omega = np.sqrt(G / L)
    zeta = b / (2 * m * L**2 * omega)
    wd = omega * np.sqrt(1 - zeta**2)
    e = np.exp(-zeta * omega * T)
    theta = THETA0 * e * (np.cos(wd * T) + zeta / np.sqrt(1 - zeta**2) * np.sin(wd * T))
    theta_dot = -THETA0 * omega / np.sqrt(1 - zeta**2) * e * np.sin(wd * T)
    theta_ddot = -2 * zeta * omega * theta_dot - omega**2 * theta
    return m * L * theta_ddot


def test_without_damping_the_load_is_exactly_linear_in_the_mass():
    loads = np.array([_load(m, 0.0) for m in MASSES])
    g, h, res = linear_in_mass_fit(MASSES, loads)
    np.testing.assert_allclose(h, -L * G / L * THETA0 * np.cos(np.sqrt(G / L) * T), atol=1e-12)
    np.testing.assert_allclose(g, 0.0, atol=1e-13)
    assert mass_nonlinearity(MASSES, loads)["relative_all"] < 1e-12


def test_with_damping_the_residual_grows_as_the_square_of_the_damping():
    small = [mass_nonlinearity(MASSES, np.array([_load(m, b) for m in MASSES]))["relative_all"]
             for b in (2.5e-6, 5e-6, 1e-5)]
    assert small[0] > 1e-7
    assert small[1] / small[0] == pytest.approx(4.0, rel=0.03)
    assert small[2] / small[1] == pytest.approx(4.0, rel=0.03)


def test_the_fit_is_a_straight_line_per_sample_as_polyfit_finds_it():
    loads = np.array([_load(m, 1e-3) for m in MASSES])
    g, h, res = linear_in_mass_fit(MASSES, loads)
    for k in (0, 300, 1200, 2000):
        slope, intercept = np.polyfit(MASSES, loads[:, k], 1)
        assert h[k] == pytest.approx(slope, rel=1e-9, abs=1e-12)
        assert g[k] == pytest.approx(intercept, rel=1e-9, abs=1e-12)
    r = mass_nonlinearity(MASSES, loads)
    part = (MASSES - MASSES.mean())[:, None] * h
    assert r["relative_all"] == pytest.approx(np.sqrt(np.mean(res**2)) / np.sqrt(np.mean(part**2)), rel=1e-12)
    assert r["relative"] == pytest.approx([r["relative_all"]])  # one column


def test_the_fit_refuses_what_it_cannot_measure():
    with pytest.raises(ValueError, match="at least 3 distinct masses"):
        linear_in_mass_fit([0.01, 0.02, 0.02], np.zeros((3, 5)))
    with pytest.raises(ValueError, match="must agree"):
        linear_in_mass_fit([0.01, 0.02, 0.03], np.zeros((2, 5)))
    with pytest.raises(ValueError, match="finite"):
        linear_in_mass_fit([0.01, 0.02, np.nan], np.zeros((3, 5)))
