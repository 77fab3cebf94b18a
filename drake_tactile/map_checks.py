"""Physics checks of the learned maps against Drake's own model (independent of LWPR).

* :func:`inertia_identification`: a learned torque map's d tau / d vdot (LWPR's analytic
  Jacobian) against the true d tau / d vdot, the columns of the mass matrix of arm + gripper
  + object, from the oracle's inverse dynamics (finite difference, exact as tau is affine in
  vdot). Along PID-tracked training paths vdot is nearly a function of (q, v); a ratio far
  below 1 means the map cannot predict the torque off the training manifold.
* :func:`sensor_gain_check`: the direct map's d tau / d s against the static physics of
  the pads, -kappa J_G^T R_WG e_i (the torque that balances pad i's spring force along its
  axis e_i, carried to the arm joints through the grasp frame's translational Jacobian J_G).

Both evaluate along a task trajectory's desired (q, v, vdot) at evenly spaced steps.
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import DiagramBuilder

from drake_tactile.config import ExperimentConfig
from drake_tactile.scene import build_scene, settled_state
from drake_tactile.systems.oracle import OracleFeedforward
from drake_tactile.tactile_physics import spring_torque_matrix
from drake_tactile.trajectories import joint_trajectory


def _steps(n_steps: int, n_points: int) -> np.ndarray:
    return np.linspace(0.05 * n_steps, 0.95 * n_steps, n_points).astype(int)


def inertia_identification(config: ExperimentConfig, regressor, mass: float, trajectory: float,
                           n_points: int = 24) -> np.ndarray:
    """Ratios (n_points, 3): the learned diagonal d tau_j / d vdot_j of ``regressor`` (an
    LWPR x -> tau trained at ``mass``) over the true one, along ``trajectory``."""
    jt = joint_trajectory(config.task, trajectory, config.trajectory)
    oracle = OracleFeedforward(config.scene)
    state = settled_state(config.scene, jt.q0(), mass)
    out = []
    for k in _steps(jt.n_steps, n_points):
        x = jt.desired(k * config.scene.time_step)
        _, J = regressor.predict_J(x)
        tau0 = oracle.torque(x, state, mass)
        true = np.empty(3)
        for j in range(3):
            xp = x.copy()
            xp[6 + j] += 1.0
            true[j] = oracle.torque(xp, state, mass)[j] - tau0[j]
        out.append(np.diag(J[:, 6:9]) / true)
    return np.array(out)


def sensor_gain_check(config: ExperimentConfig, direct, s_reference: np.ndarray, trajectory: float,
                      n_points: int = 12) -> np.ndarray:
    """Ratios (n_points, 5): the direct map's d tau / d s_i projected on the physical column
    T e_i, T = -kappa J_G^T R_WG N^T (:func:`drake_tactile.tactile_physics.spring_torque_matrix`,
    the torque that balances pad i's spring force on the hand), over that column's squared
    norm (1 = physics). ``s_reference`` (n_steps, 5) supplies the sensor part of the query
    point at each step."""
    jt = joint_trajectory(config.task, trajectory, config.trajectory)
    scene = build_scene(DiagramBuilder(), config.scene)
    ctx = scene.plant.CreateDefaultContext()
    out = []
    for k in _steps(jt.n_steps, n_points):
        x = jt.desired(k * config.scene.time_step)
        _, J = direct.predict_J(np.concatenate([x, s_reference[min(k, len(s_reference) - 1)]]))
        for joint, q in zip(scene.arm_joints, x[:3]):
            joint.set_angle(ctx, q)
        phys = spring_torque_matrix(scene, ctx)
        learned = J[:, 9:9 + phys.shape[1]]
        out.append([float(learned[:, i] @ phys[:, i] / (phys[:, i] @ phys[:, i])) for i in range(phys.shape[1])])
    return np.array(out)
