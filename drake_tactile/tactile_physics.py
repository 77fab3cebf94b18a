"""The held object's mass (and an external force on it) from the pads' physics, no learning.

The paper's eqs. 12-13: the object is held only by the five spring-loaded pads, so the sum
of the pads' contact forces is the force that accelerates it. Here every quantity comes
from the scene's known physics (:mod:`drake_tactile.scene`), none is learned:

* Pad i (unit pushing direction n_i in the grasp frame G, ``Scene.pad_axes_G``, towards
  the object) is a slider whose spring is a PD actuator of stiffness kappa
  (``SceneConfig.pad_stiffness``) about its rest position; the reading is
  s_i = q_i - rest_i [m] (< 0: pushed back). Along its axis the pad obeys

      m_p (a_i . n_i + qddot_i) = -kappa s_i - d qdot_i - f_i + m_p g . n_i,

  a_i the acceleration of the pad's centre of mass moving with the hand, f_i >= 0 the
  contact force the pad exerts on the object (frictionless: along n_i, the face normal).
  With the pad's own motion relative to the hand neglected (qdot_i, qddot_i: the pads
  move by ~1e-5 m at the ~1 kHz of the grip's own modes),

      f_i = -kappa s_i - m_p (a_i - g) . n_i.                                      (1)

  The pad-mass term matters: 5 pads of 0.002 against a 0.03 ball; at rest it biases the
  mass by m_p |b|^2 / (b^T (N^T N)^-1 b) (= 2 m_p = 0.004 with G's z vertical) if left out.
* The object (mount: translation-free, so it carries no force) obeys

      F = sum_i f_i n_i = N^T f = m b + F_ext,    b = a_G - g,                      (2)

  N the (5, 3) matrix of the n_i, a_G the acceleration of the grasp centre computed from
  the measured joint state (a = J vdot + Jdot v), everything in G.
* The preload: the springs' rest positions push every pad into the object (4 N palm, 2 N
  each finger), and these forces cancel in (2): with m -> 0 at rest, F -> 0 although every
  f_i is several newtons. The mass is a small difference of large forces, which is why
  n_i come from the plant itself: a direction error of e rad on a 4 N preload is an
  error of 4 e N in F, i.e. 0.4 e in mass at 1 g. The contact compliance (point contact
  stiffness k_c) needs no modelling: (1) uses the spring's own force, and a sphere
  touching a flat pad is pushed along the face normal wherever it sits.

Mass from one sample: the generalised least squares m = b^T W F / b^T W b with W the
inverse covariance of F. Sensor noise sigma_s on each s_i gives cov F = kappa^2 sigma_s^2
N^T N; a model-error floor sigma_F [N] per axis adds sigma_F^2 I. The filter
(:mod:`drake_tactile.systems.tactile_mass`) whitens (2) with the Cholesky factor L of that
covariance, y = L^-1 F = m L^-1 b + noise(I), and runs the paper's scalar eqs. 10-11
(:func:`drake_tactile.systems.kalman.kalman_mass_update`).

External force: from one sample, (2) has 3 equations and 4 unknowns. The part of F_ext
perpendicular to b is identified by any sample (given m: F_ext = F - m b); the part along
b is confounded with m b. Over a window in which m and F_ext (in world) are constant, the
stacked [b_W,k, I] has rank 4 exactly when b_W varies (the hand accelerates): then both are
identifiable. At rest b_W = -g for every sample, so a vertical push cannot be told from
mass (:func:`external_force_identifiable`). :func:`mass_force_update` is the joint linear
Kalman update of (m, F_ext_W).
"""

from __future__ import annotations

import dataclasses

import numpy as np
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.framework import DiagramBuilder

from drake_tactile import _grasp_kernels
from drake_tactile.config import SceneConfig
from drake_tactile.scene import build_scene, place_object


_ZERO3 = np.zeros(3)


class TactilePhysics:
    """Eqs. (1)-(2) of the module docstring on a private copy of the scene.

    Args:
        scene_config: the scene (its task's object sets the pads' rest positions; the
            kinematics are the arm's and the gripper's).
        sensor_noise_std: sigma_s [m] of each reading (> 0, or 0 with force_model_std > 0).
        force_model_std: sigma_F [N] per axis of G, a floor for unmodelled forces.
        pad_mass_correction: include the pads' own inertia and weight in (1).

    ``x`` is (q, v, vdot) of the three arm joints; ``s`` the five readings [m].
    """

    def __init__(self, scene_config: SceneConfig | None = None, sensor_noise_std: float = 1e-6,
                 force_model_std: float = 0.0, pad_mass_correction: bool = True):
        config = dataclasses.replace(scene_config or SceneConfig())
        if not (np.isfinite(sensor_noise_std) and sensor_noise_std >= 0 and np.isfinite(force_model_std)
                and force_model_std >= 0 and (sensor_noise_std > 0 or force_model_std > 0)):
            raise ValueError("need sensor_noise_std >= 0 and force_model_std >= 0, not both 0")
        self.scene = scene = build_scene(DiagramBuilder(), config)
        plant = self.plant = scene.plant
        self._ctx = plant.CreateDefaultContext()
        place_object(scene, self._ctx)
        self._nv = plant.num_velocities()
        self._qv0 = np.concatenate([plant.GetPositions(self._ctx), np.zeros(self._nv)])
        self._arm_q = np.array([j.position_start() for j in scene.arm_joints])
        self._arm_v = np.array([j.velocity_start() for j in scene.arm_joints])
        self._arm_qv_v = plant.num_positions() + self._arm_v
        self._pad_bodies = [j.child_body() for j in scene.pad_joints]
        G = scene.grasp_frame
        self.pad_masses = np.array([b.default_mass() for b in self._pad_bodies]) if pad_mass_correction \
            else np.zeros(len(self._pad_bodies))
        for b in self._pad_bodies:
            if np.abs(b.CalcCenterOfMassInBodyFrame(self._ctx)).max() > 0:
                raise ValueError(f"pad {b.name()}: its centre of mass is not its body origin")
        self.N = np.ascontiguousarray(scene.pad_axes_G, dtype=float)
        # The pads' centres of mass (their body origins) in G: fixed, the pads held at their
        # preload positions relative to the palm.
        self._r_pads_G = np.array([plant.CalcRelativeTransform(self._ctx, G, b.body_frame()).translation()
                                   for b in self._pad_bodies])
        self.kappa = float(config.pad_stiffness)
        self.pad_rest = np.asarray(scene.pad_rest, dtype=float)
        self.gravity_W = plant.gravity_field().gravity_vector().copy()
        self.force_cov = (self.kappa * sensor_noise_std) ** 2 * (self.N.T @ self.N) + force_model_std**2 * np.eye(3)
        self.L = np.linalg.cholesky(self.force_cov)
        self.L_inv = np.linalg.inv(self.L)

    @staticmethod
    def _check_x(x):
        x = np.asarray(x, dtype=float)
        if x.shape != (9,) or not np.all(np.isfinite(x)):
            raise ValueError(f"x must be 9 finite numbers (q, v, vdot), got {x!r}")
        return x

    def kinematics(self, x):
        """(b_G = R_GW (a_G - g) (3), c (5) = (a_i - g) . n_i per pad, R_WG (3, 3)) at x:
        the accelerations of the grasp centre and of the pads' centres of mass moving
        rigidly with the hand (pads at their preload positions). G's acceleration is Drake's
        J_G vdot + bias; a pad's is G's shifted to its centre of mass, a_i = a_G + al x r_i +
        w x (w x r_i) (compiled: :func:`drake_tactile._grasp_kernels.pad_accelerations_into`)."""
        x = self._check_x(x)
        qv = self._qv0.copy()
        qv[self._arm_q] = x[0:3]
        qv[self._arm_qv_v] = x[3:6]
        plant, ctx, G, W = self.plant, self._ctx, self.scene.grasp_frame, self.plant.world_frame()
        plant.SetPositionsAndVelocities(ctx, qv)
        J = plant.CalcJacobianSpatialVelocity(ctx, JacobianWrtVariable.kV, G, _ZERO3, W, W)[:, self._arm_v]
        bias = plant.CalcBiasSpatialAcceleration(ctx, JacobianWrtVariable.kV, G, _ZERO3, W, W)
        R_WG = G.CalcPoseInWorld(ctx).rotation().matrix()
        b, c = np.empty(3), np.empty(len(self.N))
        _grasp_kernels.pad_accelerations_into(J, R_WG, bias.rotational(), bias.translational(), self.gravity_W, x,
                                              self.N, self._r_pads_G, b, c)
        return b, c, R_WG

    def spring_torque(self, q) -> np.ndarray:
        """T(q) (3, 5): the arm torque per metre of each reading that balances the pads'
        spring forces on the hand at arm configuration ``q`` (:func:`spring_torque_matrix`)."""
        q = np.asarray(q, dtype=float)
        if q.shape != (3,) or not np.all(np.isfinite(q)):
            raise ValueError(f"q must be 3 finite joint angles, got {q!r}")
        qv = self._qv0.copy()
        qv[self._arm_q] = q
        self.plant.SetPositionsAndVelocities(self._ctx, qv)
        return spring_torque_matrix(self.scene, self._ctx)

    def pad_forces(self, s, c) -> np.ndarray:
        """f (5) [N] of eq. (1) from the readings ``s`` and the pads' (a_i - g) . n_i ``c``."""
        s = np.asarray(s, dtype=float)
        if s.shape != (len(self.N),) or not np.all(np.isfinite(s)):
            raise ValueError(f"s must be {len(self.N)} finite readings, got {s!r}")
        return -self.kappa * s - self.pad_masses * c

    def net_force(self, x, s):
        """(F_G (3), b_G (3), R_WG): the pads' net force on the object and b = a_G - g, in G."""
        b, c, R = self.kinematics(x)
        return self.N.T @ self.pad_forces(s, c), b, R

    def whitened(self, x, s):
        """(y, h, F_G, b_G, R_WG): y = L^-1 F = m h + noise with unit covariance."""
        F, b, R = self.net_force(x, s)
        return self.L_inv @ F, self.L_inv @ b, F, b, R


def spring_torque_matrix(scene, plant_context) -> np.ndarray:
    """T = -kappa J_G^T R_WG N^T (n_arm, n_pads) at the configuration in ``plant_context``.

    Pad i's spring pushes the hand with kappa s_i along R_WG n_i (s_i < 0 when the pad is
    pushed back: the reaction of the force -kappa s_i n_i it exerts on its pad), on a line
    through the grasp centre G, at which every pad axis points; the arm joints balance it
    with the torque -J_G^T kappa R_WG N^T s, J_G the translational Jacobian of G on the arm
    joints. So T s is the arm torque that the pads' springs ask for at readings s, the
    slope d tau / d s of an exact inverse-dynamics model (measured on the training data
    across mass contexts: docs/direct_map.md)."""
    plant = scene.plant
    arm_v = [j.velocity_start() for j in scene.arm_joints]
    G = scene.grasp_frame
    Jg = plant.CalcJacobianTranslationalVelocity(plant_context, JacobianWrtVariable.kV, G, _ZERO3,
                                                 plant.world_frame(), plant.world_frame())[:, arm_v]
    R = G.CalcPoseInWorld(plant_context).rotation().matrix()
    return -scene.config.pad_stiffness * Jg.T @ (R @ scene.pad_axes_G.T)


def external_force_identifiable(b_W, tol: float = 1e-9) -> dict:
    """Whether (m, F_ext_W), constant over the samples, are identifiable from
    F_W,k = m b_W,k + F_ext_W (rows of ``b_W`` (n, 3)): the rank of the stacked
    [b_W,k, I] (4 when b_W varies) and its smallest singular value, relative to the largest."""
    b = np.atleast_2d(np.asarray(b_W, dtype=float))
    A = np.concatenate([np.concatenate([bk[:, None], np.eye(3)], axis=1) for bk in b])
    s = np.linalg.svd(A, compute_uv=False)
    return {"rank": int(np.sum(s > tol * s[0])), "relative_smallest_singular_value": float(s[-1] / s[0])}


def mass_force_update(z, P, F_G, b_G, R_WG, cov_F, Omega):
    """One linear Kalman update of z = (m, F_ext_W) (4) with covariance P (4, 4) from the
    net force F_G = m b_G + R_WG^T F_ext_W + noise(cov_F), random walk Omega (4) or (4, 4).
    Returns (z, P)."""
    z = np.asarray(z, dtype=float)
    P_pred = P + (np.diag(Omega) if np.ndim(Omega) == 1 else np.asarray(Omega, dtype=float))
    H = np.concatenate([np.asarray(b_G, dtype=float)[:, None], np.asarray(R_WG, dtype=float).T], axis=1)
    S = H @ P_pred @ H.T + cov_F
    K = np.linalg.solve(S, H @ P_pred).T
    z_new = z + K @ (F_G - H @ z)
    A = np.eye(4) - K @ H
    P_new = A @ P_pred @ A.T + K @ cov_F @ K.T
    return z_new, 0.5 * (P_new + P_new.T)
