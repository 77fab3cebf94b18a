"""The held object's inertial parameters pi and a physically consistent parametrisation
(log-Cholesky). Drake's exact payload regressor, which makes the joint torques affine in
pi, and identifiability: drake_tactile/payload_regressor.py.

Physically consistent parametrisation: log-Cholesky
---------------------------------------------------
Chosen: the log-Cholesky parametrisation (Rucker and Wensing 2022). The pseudo-inertia

    J(pi) = [[Sigma, h], [h^T, m]],    Sigma = tr(I)/2 1 - I  (the second moment of mass)

is positive definite exactly when pi is physically consistent (m > 0, I positive definite
and satisfying the triangle inequalities, the centre of mass inside the mass's
support; Wensing, Kim and Slotine 2017). Writing J = U U^T with

    U = e^alpha [[e^d1, s12, s13, t1],
                 [0,    e^d2, s23, t2],
                 [0,    0,    e^d3, t3],
                 [0,    0,    0,    1 ]],

    theta = (alpha, d1, d2, d3, s12, s23, s13, t1, t2, t3)    (:data:`THETA_NAMES`)

maps R^10 one-to-one onto the consistent parameters: every theta gives a consistent pi,
so a filter over theta can never leave the set (no projection, no constraint). The
components read physically: m = e^(2 alpha), t = c (the centre of mass in G [m]),
e^d_i and s_ij [m] the Cholesky factor of the second moment about the centre of mass
per unit mass (the shape). For the ball only alpha changes with its mass; for the
dumbbell the swing moves t and the shape. The price is a nonlinear measurement
(tau is quadratic in U), handled by an (iterated) extended Kalman filter
(:mod:`drake_tactile.systems.inertial_estimator`). The alternative, a linear filter on
pi with a projection onto the consistent set, needs a semidefinite projection per
step and a covariance that ignores the constraint.
"""

from __future__ import annotations


import numpy as np
from pydrake.multibody.tree import SpatialInertia, UnitInertia

from drake_tactile import _grasp_kernels as _kernels
from drake_tactile.scene import Scene

PI_NAMES = ("m", "hx", "hy", "hz", "Ixx", "Iyy", "Izz", "Ixy", "Ixz", "Iyz")
"""The inertial parameters pi, in order (module docstring)."""
THETA_NAMES = ("alpha", "d1", "d2", "d3", "s12", "s23", "s13", "t1", "t2", "t3")
"""The log-Cholesky parameters theta, in order (module docstring)."""

BALL_RADIUS = 0.03
"""The ball's radius [m] (models/sdf/ball.sdf): the reference length of the scaling."""

_I_INDEX = ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))


# --------------------------------------------------------------------------- pi <-> inertia


def check_pi(pi) -> np.ndarray:
    """``pi`` as a float array, checked: 10 finite numbers (:data:`PI_NAMES`)."""
    pi = np.asarray(pi, dtype=float)
    if pi.shape != (10,) or not np.all(np.isfinite(pi)):
        raise ValueError(f"pi must be 10 finite numbers {PI_NAMES}, got {pi!r}")
    return pi


def rotational_inertia_matrix(pi) -> np.ndarray:
    """The symmetric 3 x 3 rotational inertia about G's origin [kg m^2] of ``pi``."""
    pi = check_pi(pi)
    Ixx, Iyy, Izz, Ixy, Ixz, Iyz = pi[4:]
    return np.array([[Ixx, Ixy, Ixz], [Ixy, Iyy, Iyz], [Ixz, Iyz, Izz]])


def pi_from_spatial_inertia(M: SpatialInertia) -> np.ndarray:
    """pi of a Drake ``SpatialInertia`` M_SGo_G (about G's origin, expressed in G)."""
    m = M.get_mass()
    I = M.CalcRotationalInertia().CopyToFullMatrix3()
    return np.concatenate([[m], m * M.get_com(), [I[i, j] for i, j in _I_INDEX]])


def spatial_inertia_from_pi(pi, skip_validity_check: bool = False) -> SpatialInertia:
    """The Drake ``SpatialInertia`` about G's origin of ``pi`` (needs m != 0; a
    non-physical pi needs ``skip_validity_check``)."""
    pi = check_pi(pi)
    m = pi[0]
    if m == 0.0:
        raise ValueError("a SpatialInertia with zero mass cannot carry a first moment; m must be != 0")
    G = UnitInertia(*(pi[4:] / m))
    return SpatialInertia(m, pi[1:4] / m, G, skip_validity_check)


def sphere_pi(mass: float, radius: float = BALL_RADIUS, center=(0.0, 0.0, 0.0)) -> np.ndarray:
    """pi of a solid sphere of ``mass`` centred at ``center`` in G (parallel-axis shift)."""
    c = np.asarray(center, dtype=float)
    I = (0.4 * mass * radius**2) * np.eye(3) + mass * (c @ c * np.eye(3) - np.outer(c, c))
    return np.concatenate([[mass], mass * c, [I[i, j] for i, j in _I_INDEX]])


def object_pi(scene: Scene, plant_context) -> np.ndarray:
    """The held object's pi in ``plant_context``: the composite spatial inertia of
    ``scene.object_bodies`` about G's origin in G, as if welded in their current
    configuration (for the dumbbell: at its current hinge angle and displacement)."""
    M = scene.plant.CalcSpatialInertia(plant_context, scene.grasp_frame, [b.index() for b in scene.object_bodies])
    return pi_from_spatial_inertia(M)


# --------------------------------------------------------------------------- log-Cholesky


def pseudo_inertia(pi) -> np.ndarray:
    """The 4 x 4 pseudo-inertia J = [[Sigma, h], [h^T, m]], Sigma = tr(I)/2 1 - I."""
    pi = check_pi(pi)
    I = rotational_inertia_matrix(pi)
    J = np.empty((4, 4))
    J[:3, :3] = 0.5 * np.trace(I) * np.eye(3) - I
    J[:3, 3] = J[3, :3] = pi[1:4]
    J[3, 3] = pi[0]
    return J


def pi_from_pseudo_inertia(J) -> np.ndarray:
    """Inverse of :func:`pseudo_inertia`: I = tr(Sigma) 1 - Sigma."""
    J = np.asarray(J, dtype=float)
    S = 0.5 * (J[:3, :3] + J[:3, :3].T)
    I = np.trace(S) * np.eye(3) - S
    return np.concatenate([[J[3, 3]], 0.5 * (J[:3, 3] + J[3, :3]), [I[i, j] for i, j in _I_INDEX]])


def is_physically_consistent(pi, tol: float = 0.0) -> bool:
    """True if the pseudo-inertia of ``pi`` is positive definite (smallest eigenvalue
    > ``tol`` times its largest): positive mass, positive-definite inertia obeying the
    triangle inequalities (Wensing, Kim and Slotine 2017)."""
    w = np.linalg.eigvalsh(pseudo_inertia(pi))
    return bool(w[0] > tol * max(w[-1], 0.0) and w[0] > 0.0)


def _check_theta(theta) -> np.ndarray:
    theta = np.asarray(theta, dtype=float)
    if theta.shape != (10,) or not np.all(np.isfinite(theta)):
        raise ValueError(f"theta must be 10 finite numbers {THETA_NAMES}, got {theta!r}")
    return theta


def cholesky_factor(theta) -> np.ndarray:
    """U (4 x 4, upper triangular, positive diagonal) of ``theta`` (module docstring)."""
    a, d1, d2, d3, s12, s23, s13, t1, t2, t3 = _check_theta(theta)
    return np.exp(a) * np.array(
        [[np.exp(d1), s12, s13, t1], [0.0, np.exp(d2), s23, t2], [0.0, 0.0, np.exp(d3), t3], [0.0, 0.0, 0.0, 1.0]]
    )


def pi_from_theta(theta) -> np.ndarray:
    """pi of J = U U^T (always physically consistent)."""
    U = cholesky_factor(theta)
    return pi_from_pseudo_inertia(U @ U.T)


def pi_theta_jacobian(theta) -> tuple[np.ndarray, np.ndarray]:
    """(pi, d pi / d theta (10 x 10)) at ``theta``, analytically: with dU_k = dU/dtheta_k,
    dJ_k = dU_k U^T + U dU_k^T, and pi linear in J. dU/dalpha = U; dU/dd_i has the single
    entry U[i, i] at (i, i); dU/ds_ij, dU/dt_i the single entry e^alpha at their place
    (compiled: :func:`drake_tactile._grasp_kernels.pi_theta_jacobian_into`)."""
    theta = _check_theta(theta)
    pi, jac = np.empty(10), np.empty((10, 10))
    _kernels.pi_theta_jacobian_into(theta, pi, jac)
    return pi, jac


def theta_from_pi(pi) -> np.ndarray:
    """Inverse of :func:`pi_from_theta` for a physically consistent ``pi`` (pseudo-inertia
    positive definite; else ``ValueError``): U = P L P with L the Cholesky factor of
    P J P and P the exchange matrix."""
    J = pseudo_inertia(pi)
    P = np.eye(4)[::-1]
    try:
        L = np.linalg.cholesky(P @ J @ P)
    except np.linalg.LinAlgError:
        raise ValueError(f"pi is not physically consistent (pseudo-inertia not positive definite): {pi!r}") from None
    U = P @ L @ P
    a = np.log(U[3, 3])
    s = np.exp(-a)
    return np.array(
        [a, np.log(U[0, 0] * s), np.log(U[1, 1] * s), np.log(U[2, 2] * s),
         U[0, 1] * s, U[1, 2] * s, U[0, 2] * s, U[0, 3] * s, U[1, 3] * s, U[2, 3] * s]
    )


