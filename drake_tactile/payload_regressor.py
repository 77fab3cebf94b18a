"""Drake's exact payload regressor of the held object's inertial parameters pi
(drake_tactile/inertial.py) and their identifiability along a trajectory.

Payload regressor
-----------------
The arm's joint torques are affine in the 10 inertial parameters of a rigid payload held
at the grasp frame G,

    tau = Y(q, v, vdot) pi + tau_arm(q, v, vdot),                                  (1)

    pi = (m, hx, hy, hz, Ixx, Iyy, Izz, Ixy, Ixz, Iyz)     (:data:`PI_NAMES`)

with m the mass [kg in the project's units], h = m c the first moment [kg m] (c the
centre of mass in G) and I the rotational inertia about G's origin [kg m^2], all
expressed in G. ``tau_arm`` is the torque of the arm and gripper alone (gravity, joint
damping, the pads held at fixed positions), ``Y`` (3 x 10) the payload's contribution
per unit parameter. Both come from a private copy of the ball scene
(:func:`drake_tactile.scene.build_scene`) whose ball, carried by the translation-free
mount at zero displacement with zero relative motion (exactly a weld at G), is the
payload body; pads and mount are held still (the oracle's construction,
:mod:`drake_tactile.systems.oracle`). Three ways to compute ``Y`` are implemented
(``PayloadRegressor.regressor(x, method=...)``); all agree to rounding (tests) and the
cheapest is the default:

* ``newton_euler`` (default): Drake's spatial Jacobian J_G (6 x 3) and bias acceleration
  of G give G's angular velocity w, angular acceleration al and translational
  acceleration a (minus gravity); the payload's Newton-Euler wrench about G is linear
  in pi, [n; f] = A(w, al, a) pi (:func:`wrench_regressor`), and Y = J_G^T A.
* ``inverse_dynamics``: ``CalcInverseDynamics`` with the payload body's spatial inertia
  set to 11 parameter vectors (pi_0 and pi_0 + e_j) and differenced (exact: tau is affine).
* ``autodiff``: one ``CalcInverseDynamics`` on the ``AutoDiffXd`` plant whose payload
  inertia carries the derivatives d/d pi.

Their costs per call: ``python benchmarks/regressor_cost.py`` (docs/speed.md).

Identifiability
---------------
:func:`identifiability` stacks Y over a trajectory, scales each column by a reference
magnitude (m_ref, m_ref r_ref, m_ref r_ref^2 with r_ref the ball radius) so that the
singular values compare like with like, and reports the singular values, the
condition number, the numerical rank at a stated tolerance and the base parameters
(the identifiable linear combinations, by QR with column pivoting), and, for a torque
noise std, each singular direction's posterior std from the whole trajectory
(sigma_tau / s_i in reference units).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
import scipy.linalg
from pydrake.autodiffutils import AutoDiffXd, ExtractGradient, InitializeAutoDiff
from pydrake.multibody.tree import (
    JacobianWrtVariable,
    MultibodyForces,
    MultibodyForces_,
    SpatialInertia,
    SpatialInertia_,
    UnitInertia_,
)
from pydrake.systems.framework import DiagramBuilder

from drake_tactile import _grasp_kernels as _kernels
from drake_tactile.config import SceneConfig
from drake_tactile.inertial import BALL_RADIUS, PI_NAMES, check_pi, spatial_inertia_from_pi
from drake_tactile.scene import build_scene, place_object

METHODS = ("newton_euler", "inverse_dynamics", "autodiff")
"""Ways :class:`PayloadRegressor` computes Y (module docstring)."""

_ZERO3 = np.zeros(3)


# --------------------------------------------------------------------------- Newton-Euler


def _skew_batch(u: np.ndarray) -> np.ndarray:
    S = np.zeros(u.shape[:-1] + (3, 3))
    S[..., 0, 1], S[..., 0, 2], S[..., 1, 2] = -u[..., 2], u[..., 1], -u[..., 0]
    S[..., 1, 0], S[..., 2, 0], S[..., 2, 1] = u[..., 2], -u[..., 1], u[..., 0]
    return S


def _inertia_action_batch(u: np.ndarray) -> np.ndarray:
    """L(u) (..., 3, 6) with I u = L(u) (Ixx, Iyy, Izz, Ixy, Ixz, Iyz)."""
    L = np.zeros(u.shape[:-1] + (3, 6))
    L[..., 0, 0] = L[..., 1, 3] = L[..., 2, 4] = u[..., 0]
    L[..., 1, 1] = L[..., 0, 3] = L[..., 2, 5] = u[..., 1]
    L[..., 2, 2] = L[..., 0, 4] = L[..., 1, 5] = u[..., 2]
    return L


def wrench_regressor(w, al, a) -> np.ndarray:
    """The Newton-Euler wrench regressor of a rigid body about a point G, all in G:

        [n; f] = A(w, al, a) pi,   f = m a + (al^ + w^ w^) h,
                                   n = I al + w x (I w) + h x a,

    the spatial force [torque n about G; force f] that must act on the body for G's
    angular velocity ``w`` [rad/s], angular acceleration ``al`` [rad/s^2] and
    translational acceleration ``a`` minus gravity [m/s^2]. Arrays (..., 3) give
    (..., 6, 10)."""
    w, al, a = (np.asarray(u, dtype=float) for u in (w, al, a))
    Sw = _skew_batch(w)
    A = np.zeros(w.shape[:-1] + (6, 10))
    A[..., 3:, 0] = a
    A[..., 3:, 1:4] = _skew_batch(al) + Sw @ Sw
    A[..., :3, 1:4] = -_skew_batch(a)
    A[..., :3, 4:] = _inertia_action_batch(al) + Sw @ _inertia_action_batch(w)
    return A


# --------------------------------------------------------------------------- the regressor


def _check_x(x) -> np.ndarray:
    x = np.asarray(x, dtype=float)
    if x.shape != (9,) or not np.all(np.isfinite(x)):
        raise ValueError(f"x must be 9 finite numbers (q, v, vdot of the 3 arm joints), got {x!r}")
    return x


class PayloadRegressor:
    """Y(x) and tau_arm(x) of eq. (1) (module docstring) from a private plant.

    Args:
        scene_config: the scene (its task is ignored: the regressor's plant is always the
            ball scene, whose ball is the payload body at G). Default ``SceneConfig()``.
        pad_positions: the five pads' joint positions [m] held fixed in tau_arm (default:
            :func:`drake_tactile.scene.place_object`'s, the pads touching the object at
            their preload).

    ``x`` is always (q, v, vdot) of the three arm joints (9): rad, rad/s, rad/s^2.
    """

    def __init__(self, scene_config: SceneConfig | None = None, pad_positions=None):
        config = dataclasses.replace(scene_config or SceneConfig(), task="ball")
        self.scene = scene = build_scene(DiagramBuilder(), config)
        plant = self.plant = scene.plant
        self._payload = scene.object_bodies[0]
        base = plant.CreateDefaultContext()
        place_object(scene, base)
        if pad_positions is not None:
            pads = np.asarray(pad_positions, dtype=float)
            if pads.shape != (len(scene.pad_joints),) or not np.all(np.isfinite(pads)):
                raise ValueError(f"pad_positions must be {len(scene.pad_joints)} finite numbers, got {pad_positions!r}")
            for joint, p in zip(scene.pad_joints, pads):
                joint.set_translation(base, p)
        self.pad_positions = scene.pad_positions(base)
        self._q0 = plant.GetPositions(base).copy()
        self._nv = plant.num_velocities()
        self._arm_q = np.array([j.position_start() for j in scene.arm_joints])
        self._arm_v = np.array([j.velocity_start() for j in scene.arm_joints])
        self._arm_qv_v = plant.num_positions() + self._arm_v
        self._qv0 = np.concatenate([self._q0, np.zeros(self._nv)])
        self._damping = np.array([j.default_damping() for j in scene.arm_joints])
        self._gravity = plant.gravity_field().gravity_vector().copy()
        # The arm alone: the payload's spatial inertia zero (inverse dynamics needs no
        # mass-matrix inverse, so a massless body is fine).
        self._ctx = plant.CreateDefaultContext()
        plant.SetPositions(self._ctx, self._q0)
        self._payload.SetSpatialInertiaInBodyFrame(self._ctx, SpatialInertia.Zero())
        self._forces = MultibodyForces(plant)
        self._ctx_id = None
        self._ad = None

    # -- state handling
    def _set(self, ctx, x):
        qv = self._qv0.copy()
        qv[self._arm_q] = x[0:3]
        qv[self._arm_qv_v] = x[3:6]
        self.plant.SetPositionsAndVelocities(ctx, qv)
        vdot = np.zeros(self._nv)
        vdot[self._arm_v] = x[6:9]
        return vdot

    def tau_arm(self, x) -> np.ndarray:
        """The arm's (and gripper's) own torque at x, gravity and joint damping included [N m]."""
        x = _check_x(x)
        vdot = self._set(self._ctx, x)
        self.plant.CalcForceElementsContribution(self._ctx, self._forces)
        return self.plant.CalcInverseDynamics(self._ctx, vdot, self._forces)[self._arm_v] + self._damping * x[3:6]

    def _kinematics(self, x):
        plant, G, W = self.plant, self.scene.grasp_frame, self.plant.world_frame()
        J = plant.CalcJacobianSpatialVelocity(self._ctx, JacobianWrtVariable.kV, G, np.zeros(3), W, W)[:, self._arm_v]
        bias = plant.CalcBiasSpatialAcceleration(self._ctx, JacobianWrtVariable.kV, G, np.zeros(3), W, W)
        R_WG = G.CalcPoseInWorld(self._ctx).rotation().matrix()
        V = J @ x[3:6]
        A = J @ x[6:9]
        al_W = A[:3] + bias.rotational()
        a_W = A[3:] + bias.translational() - self._gravity
        return J, R_WG, R_WG.T @ V[:3], R_WG.T @ al_W, R_WG.T @ a_W

    def regressor(self, x, method: str = "newton_euler") -> tuple[np.ndarray, np.ndarray]:
        """(Y (3 x 10), tau_arm (3)) at x; ``method`` one of :data:`METHODS`."""
        x = _check_x(x)
        if method == "newton_euler":
            plant, G, W = self.plant, self.scene.grasp_frame, self.plant.world_frame()
            vdot = self._set(self._ctx, x)
            plant.CalcForceElementsContribution(self._ctx, self._forces)
            tau_arm = plant.CalcInverseDynamics(self._ctx, vdot, self._forces)[self._arm_v] + self._damping * x[3:6]
            J = plant.CalcJacobianSpatialVelocity(self._ctx, JacobianWrtVariable.kV, G, _ZERO3, W, W)[:, self._arm_v]
            bias = plant.CalcBiasSpatialAcceleration(self._ctx, JacobianWrtVariable.kV, G, _ZERO3, W, W)
            R_WG = G.CalcPoseInWorld(self._ctx).rotation().matrix()
            Y = np.empty((3, 10))
            # Y = J_G^T A(w, al, a): _kinematics and wrench_regressor, compiled.
            _kernels.grasp_regressor_into(J, R_WG, bias.rotational(), bias.translational(), self._gravity, x, Y)
            return Y, tau_arm
        if method == "inverse_dynamics":
            return self._regressor_id(x), self.tau_arm(x)
        if method == "autodiff":
            return self._regressor_ad(x), self.tau_arm(x)
        raise ValueError(f"unknown regressor method {method!r}; valid: {', '.join(METHODS)}")

    def torque(self, x, pi, method: str = "newton_euler") -> np.ndarray:
        """tau = Y(x) pi + tau_arm(x) [N m]."""
        Y, tau_arm = self.regressor(x, method)
        return Y @ check_pi(pi) + tau_arm

    def regressor_batch(self, X) -> tuple[np.ndarray, np.ndarray]:
        """(Y (n, 3, 10), tau_arm (n, 3)) at the rows of X (n, 9), by ``newton_euler``
        (the Drake calls per row, the Newton-Euler algebra batched)."""
        X = np.atleast_2d(np.asarray(X, dtype=float))
        if X.ndim != 2 or X.shape[1] != 9 or not np.all(np.isfinite(X)):
            raise ValueError(f"X must be (n, 9) finite, got shape {X.shape}")
        n = len(X)
        JG = np.empty((n, 6, 3))
        kin = np.empty((n, 3, 3))
        tau_arm = np.empty((n, 3))
        for k in range(n):
            vdot = self._set(self._ctx, X[k])
            self.plant.CalcForceElementsContribution(self._ctx, self._forces)
            tau_arm[k] = self.plant.CalcInverseDynamics(self._ctx, vdot, self._forces)[self._arm_v]
            J, R_WG, w, al, a = self._kinematics(X[k])
            JG[k, :3], JG[k, 3:] = R_WG.T @ J[:3], R_WG.T @ J[3:]
            kin[k] = (w, al, a)
        A = wrench_regressor(kin[:, 0], kin[:, 1], kin[:, 2])
        return np.einsum("nji,njk->nik", JG, A), tau_arm + self._damping * X[:, 3:6]

    # -- the two cross-check methods
    def _regressor_id(self, x):
        plant = self.plant
        if self._ctx_id is None:
            self._ctx_id = plant.CreateDefaultContext()
            e = np.eye(10)
            # pi_0: unit mass at G (any pi with m != 0 is representable); tau is affine in pi.
            self._id_basis = [spatial_inertia_from_pi(p, skip_validity_check=True) for p in [e[0]] + [e[0] + e[j] for j in range(10)]]
        ctx = self._ctx_id
        vdot = self._set(ctx, x)
        cols = []
        for M in self._id_basis:
            self._payload.SetSpatialInertiaInBodyFrame(ctx, M)
            plant.CalcForceElementsContribution(ctx, self._forces)
            cols.append(plant.CalcInverseDynamics(ctx, vdot, self._forces)[self._arm_v])
        cols = np.array(cols)
        return (cols[1:] - cols[0]).T

    def _regressor_ad(self, x):
        if self._ad is None:
            plant_ad = self.plant.ToAutoDiffXd()
            ctx = plant_ad.CreateDefaultContext()
            pi0 = np.zeros(10)
            pi0[0] = 1.0
            p = InitializeAutoDiff(pi0).ravel()
            m = p[0]
            M = SpatialInertia_[AutoDiffXd](m, p[1:4] / m, UnitInertia_[AutoDiffXd](*(p[4:] / m)), True)
            plant_ad.GetBodyByName(self._payload.name(), self._payload.model_instance()).SetSpatialInertiaInBodyFrame(ctx, M)
            self._ad = (plant_ad, ctx, MultibodyForces_[AutoDiffXd](plant_ad))
        plant_ad, ctx, forces = self._ad
        q = self._q0.copy()
        q[self._arm_q] = x[0:3]
        v = np.zeros(self._nv)
        v[self._arm_v] = x[3:6]
        vdot = np.zeros(self._nv)
        vdot[self._arm_v] = x[6:9]
        plant_ad.SetPositions(ctx, np.array([AutoDiffXd(s) for s in q]))
        plant_ad.SetVelocities(ctx, np.array([AutoDiffXd(s) for s in v]))
        plant_ad.CalcForceElementsContribution(ctx, forces)
        tau = plant_ad.CalcInverseDynamics(ctx, np.array([AutoDiffXd(s) for s in vdot]), forces)
        return ExtractGradient(tau[self._arm_v])


# --------------------------------------------------------------------------- identifiability


def reference_scale(mass: float = 0.03, radius: float = BALL_RADIUS) -> np.ndarray:
    """Per-parameter reference magnitudes (m, m r x3, m r^2 x6) for column scaling."""
    return np.array([mass] + [mass * radius] * 3 + [mass * radius**2] * 6)


@dataclass
class Identifiability:
    """What a stacked regressor identifies (:func:`identifiability`)."""

    n_samples: int
    scale: np.ndarray
    """Column scale D (10): the singular values are those of Y_stack D."""
    singular_values: np.ndarray
    """Of the scaled stacked regressor, descending [N m per reference unit]."""
    condition_number: float
    """s_max / s_min (inf if s_min is 0)."""
    rank_tolerance: float
    """Relative tolerance: rank = #{s_i > rank_tolerance s_max}."""
    rank: int
    base_parameters: list[str]
    """The identifiable combinations (QR with column pivoting on the scaled regressor):
    each independent parameter plus the dependent ones it absorbs, in SI units."""
    base_matrix: np.ndarray
    """(rank, 10): base parameters beta = base_matrix @ pi."""
    right_singular_vectors: np.ndarray
    """(10, 10) rows: the singular directions in scaled units (row i belongs to s_i)."""
    tau_noise_std: float | None
    direction_std: np.ndarray | None
    """sigma_tau / s_i: the posterior std of each singular direction (in reference units)
    from all samples at this torque noise; < 1 means the trajectory pins that direction
    below its reference magnitude."""
    identified_threshold: float = 0.1
    n_identified: int | None = None
    """#{direction_std < identified_threshold}: the directions this trajectory pins to
    better than that fraction of their reference magnitude at this torque noise."""
    directions: list[str] = dataclasses.field(default_factory=list)
    """Each singular direction as a combination of the scaled parameters pi_j / D_j
    (written ``m'``, ``hx'``, ...; unit coefficients' vector), in singular-value order."""

    def as_dict(self) -> dict:
        out = {}
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            out[f.name] = value.tolist() if isinstance(value, np.ndarray) else value
        return out


def _format_combination(coeffs, names, tol=1e-9) -> str:
    terms = []
    lead = np.max(np.abs(coeffs))
    for c, name in zip(coeffs, names):
        if abs(c) <= tol * lead:
            continue
        if abs(c - 1.0) < 1e-12:
            terms.append(f"+ {name}")
        elif abs(c + 1.0) < 1e-12:
            terms.append(f"- {name}")
        else:
            terms.append(f"{'+' if c > 0 else '-'} {abs(c):.4g} {name}")
    text = " ".join(terms)
    return text[2:] if text.startswith("+ ") else text


def identifiability(Y_stack, scale=None, rank_tolerance: float = 1e-8, tau_noise_std: float | None = None,
                    identified_threshold: float = 0.1) -> Identifiability:
    """Singular values, rank and base parameters of stacked regressors.

    Args:
        Y_stack: (n, 3, 10) or (3 n, 10) regressors of n samples.
        scale: column reference magnitudes (default :func:`reference_scale`).
        rank_tolerance: relative singular-value tolerance of the numerical rank.
        tau_noise_std: torque noise std [N m] for ``direction_std`` (None: not computed).
        identified_threshold: ``direction_std`` below which a direction counts as identified.
    """
    Y = np.asarray(Y_stack, dtype=float)
    n_samples = Y.shape[0] if Y.ndim == 3 else Y.shape[0] // 3
    Y = Y.reshape(-1, 10)
    if Y.shape[0] == 0 or not np.all(np.isfinite(Y)):
        raise ValueError("need a non-empty, finite stacked regressor")
    D = reference_scale() if scale is None else np.asarray(scale, dtype=float)
    if D.shape != (10,) or np.any(D <= 0):
        raise ValueError("scale must be 10 positive numbers")
    Ys = Y * D
    _, s, Vt = np.linalg.svd(Ys, full_matrices=False)
    rank = int(np.sum(s > rank_tolerance * s[0]))
    # Base parameters: QR with column pivoting; the first `rank` pivoted columns are
    # independent, the others are combinations Ys[:, dep] = Ys[:, ind] K of them, so the
    # torque sees only beta_scaled = p_ind + K p_dep (p = pi / D).
    _, R, perm = scipy.linalg.qr(Ys, mode="economic", pivoting=True)
    ind, dep = perm[:rank], perm[rank:]
    K = np.linalg.solve(R[:rank, :rank], R[:rank, rank:]) if dep.size else np.zeros((rank, 0))
    B = np.zeros((rank, 10))
    for r, i in enumerate(ind):
        B[r, i] = 1.0 / D[i]
        for c, j in enumerate(dep):
            B[r, j] = K[r, c] / D[j]
    # Express each base parameter in SI units, normalised to its leading parameter.
    names = []
    for r, i in enumerate(ind):
        names.append(_format_combination(B[r] * D[i], PI_NAMES))
    order = np.argsort(ind)
    cond = float(s[0] / s[-1]) if s[-1] > 0 else float("inf")
    std = None if tau_noise_std is None else float(tau_noise_std) / np.maximum(s, 1e-300)
    return Identifiability(
        n_samples=n_samples, scale=D, singular_values=s, condition_number=cond, rank_tolerance=rank_tolerance,
        rank=rank, base_parameters=[names[k] for k in order], base_matrix=(B * D[ind][:, None])[order],
        right_singular_vectors=Vt, tau_noise_std=tau_noise_std, direction_std=std,
        identified_threshold=float(identified_threshold),
        n_identified=None if std is None else int(np.sum(std < identified_threshold)),
        directions=[_format_combination(np.where(np.abs(v) >= 0.05, v, 0.0), [n + "'" for n in PI_NAMES], tol=0.0)
                    for v in (Vt * np.sign(Vt[np.arange(10), np.argmax(np.abs(Vt), axis=1)])[:, None])],
    )


def trajectory_samples(jt, stride: int = 1) -> np.ndarray:
    """(q, v, vdot) rows (n, 9) of a :class:`~drake_tactile.trajectories.JointTrajectory`'s
    spline at its sample times (every ``stride``-th)."""
    t = jt.path.t[::stride]
    return np.array([jt.desired(tk) for tk in t])
