"""drake_tactile.loop_gain against a hand-derived case: a point mass on one spring.

The plant is a mass m on a spring kappa, stepped by symplectic Euler with step dt
(v+ = v + dt (u - kappa x) / m, x+ = x + dt v+), as a discrete Drake ``LinearSystem``
whose output is the spring's deflection y = x; a controller u = L y closes the loop. By
hand: A = [[1 - dt^2 kappa/m, dt], [-dt kappa/m, 1]], B = [dt^2/m, dt/m], C = [1, 0], and
the closed loop A + B L C has determinant 1 and trace 2 - dt^2 (kappa - L)/m, so its
eigenvalues are (tr +- sqrt(tr^2 - 4)) / 2: on the unit circle while |tr| <= 2, and one
real eigenvalue below -1 (period-2 chatter) once kappa - L > 4 m / dt^2. The open loop's
impulse response is h_n = C A^(n-1) B, and its gain at the Nyquist frequency
L H(-1) = L C (-I - A)^-1 B.
"""

import numpy as np
import pytest
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LinearSystem, MatrixGain

from drake_tactile.loop_gain import impulse_response, modes, nyquist_gain, one_step_jacobian, sample_rate_radius

M, KAPPA, DT = 0.03, 1000.0, 1e-3


def _plant():
    A = np.array([[1 - DT**2 * KAPPA / M, DT], [-DT * KAPPA / M, 1.0]])
    B = np.array([[DT**2 / M], [DT / M]])
    C = np.array([[1.0, 0.0]])
    return A, B, C, LinearSystem(A, B, C, np.zeros((1, 1)), time_period=DT)


def _closed_loop(L):
    builder = DiagramBuilder()
    *_, plant = _plant()
    plant = builder.AddSystem(plant)
    gain = builder.AddSystem(MatrixGain(np.array([[L]])))
    builder.Connect(plant.get_output_port(), gain.get_input_port())
    builder.Connect(gain.get_output_port(), plant.get_input_port())
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    context.SetDiscreteState(0, [1e-3, 0.02])
    return diagram, context


@pytest.mark.parametrize("L", [0.0, 500.0, -2000.0, -200.0 - 4 * M / DT**2])
def test_closed_loop_modes_equal_the_hand_derived_eigenvalues(L):
    diagram, context = _closed_loop(L)
    J = one_step_jacobian(diagram, context)
    tr = 2 - DT**2 * (KAPPA - L) / M
    root = np.sqrt(complex(tr**2 - 4))
    expected = sorted([(tr + root) / 2, (tr - root) / 2], key=lambda z: -abs(z))
    np.testing.assert_allclose(modes(J), expected, rtol=1e-6, atol=1e-9)
    chatters = KAPPA - L > 4 * M / DT**2
    assert (sample_rate_radius(modes(J)) > 1 + 1e-9) == chatters
    np.testing.assert_allclose(np.linalg.det(J), 1.0, rtol=1e-6)  # symplectic (to the differences' rounding)


def test_impulse_response_and_nyquist_gain_equal_the_transfer_function():
    A, B, C, plant = _plant()
    context = plant.CreateDefaultContext()
    context.SetDiscreteState([2e-3, -0.01])
    plant.get_input_port().FixValue(context, [0.3])
    n = 400
    h = impulse_response(plant, context, plant.get_input_port(), plant.get_output_port(), n, eps=1e-3)
    # The output after n updates is y_{k+n} = C x_{k+n}: the pulse reaches it through A^(n-1) B.
    expected = np.array([C @ np.linalg.matrix_power(A, i) @ B for i in range(n)])
    np.testing.assert_allclose(h, expected, rtol=1e-7, atol=1e-15)
    L = np.array([[250.0]])
    # Undamped, the sum does not converge: compare with the same truncated sum by hand.
    truncated = sum((-1.0) ** (i + 1) * (L @ C @ np.linalg.matrix_power(A, i) @ B) for i in range(n))
    np.testing.assert_allclose(nyquist_gain(L, h), truncated, rtol=1e-9)
    # With damping the series converges to L C (-I - A)^-1 B, the transfer function at z = -1.
    Ad = A * 0.98
    hd = np.array([C @ np.linalg.matrix_power(Ad, i) @ B for i in range(2000)])
    np.testing.assert_allclose(nyquist_gain(L, hd), L @ C @ np.linalg.solve(-np.eye(2) - Ad, B), rtol=1e-9)
