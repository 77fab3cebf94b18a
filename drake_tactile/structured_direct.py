"""The structured direct map (beyond the paper): tau = mu_0(theta, theta_dot, theta_ddot) + T(theta) s.

The paper's sec. 5 argues that "the sum of forces measured at the tactile sensors equals the
force that the manipulated object exerts on the robotic hand", and that this force with the
robot's state and desired acceleration determines the torque. This map has that structure:

* T(q) (s + r s_dot), with T(q) = -kappa J_G(q)^T R_WG(q) N^T
  (:func:`~drake_tactile.tactile_physics.spring_torque_matrix`): the torque that balances
  the force the pads' damped springs put on the hand, kappa s + d s_dot per pad
  (r = d / kappa, the pads' damping over their stiffness; s_dot the readings' backward
  difference, optionally low-passed), from the pads' calibration (stiffness kappa, damping d, axes N) and the
  arm's kinematics, nothing learned; so d tau / d s is physical by construction;
* mu_0(x): one LWPR x -> tau, learned from the same unlabelled mass contexts as the paper's
  direct map, on the labels tau - T(q^) (s + r s_dot) (what is left once the pads' force
  is accounted for: the arm, the gripper and the pads' own inertia, the same function of x
  in every context).

No context is labelled or inferred: the readings carry the object's effect (its mass, a
dumbbell's swing, a push) into the torque through T. The learned part reads no pad, so its
inputs are the 9 of the torque maps, not the 14 of the paper's map.
"""

from __future__ import annotations

import numpy as np

from drake_tactile.config import SceneConfig
from drake_tactile.sensing import lowpass_coefficient
from drake_tactile.tactile_physics import TactilePhysics

N_X = 9
"""Inputs of mu_0: (q, v, vdot) of the three arm joints."""


class StructuredDirectModel:
    """tau(x, s, s_dot) = arm(x) + T(q) (s + r s_dot) (module docstring). ``arm``: a fitted
    regressor x -> tau (the project's LWPR); ``scene_config``: the scene whose pads and arm
    define T; ``pad_damping``: include the pads' damping force (r = d / kappa), else r = 0
    (the springs alone)."""

    def __init__(self, arm, scene_config: SceneConfig, pad_damping: bool = True, rate_cutoff_hz: float = 0.0):
        if not (np.isfinite(rate_cutoff_hz) and rate_cutoff_hz >= 0):
            raise ValueError(f"rate_cutoff_hz must be finite and >= 0, got {rate_cutoff_hz}")
        self.arm = arm
        self.scene_config = scene_config
        self.rate_weight = scene_config.pad_damping / scene_config.pad_stiffness if pad_damping else 0.0
        """r [s]: the weight of s_dot in the pads' force per stiffness."""
        self.rate_cutoff_hz = float(rate_cutoff_hz)
        """Cutoff of the first-order low-pass on the readings' backward difference (0: none)."""
        self._physics = TactilePhysics(scene_config)

    def __getstate__(self):
        # The tactile physics' private plant does not pickle (worker processes): rebuilt on load.
        state = dict(self.__dict__)
        del state["_physics"]
        return state

    def __setstate__(self, state):
        self.__dict__.update(state)
        self._physics = TactilePhysics(self.scene_config)

    @property
    def rate_pole(self) -> float:
        """a of the rate filter y_k = a y_{k-1} + (1 - a) (s_k - s_{k-1}) / dt (0: no filter)."""
        return lowpass_coefficient(self.rate_cutoff_hz, self.scene_config.time_step) if self.rate_cutoff_hz > 0 \
            else 0.0

    def rate_filter(self, n: int):
        """The rate estimate as a Drake ``LinearSystem`` (period dt, state [s_{k-1}, y_{k-1}],
        :func:`drake_tactile.sensing.filtered_difference`'s form with a = :attr:`rate_pole`)."""
        return filtered_difference_system(n, self.rate_pole, self.scene_config.time_step)

    def reading_rates(self, s, t) -> np.ndarray:
        """:attr:`rate_filter` run over a recorded context's readings ``s`` (n, 5), restarted
        (s_{-1} = s_0, y = 0) at every recording's first sample (where ``t`` restarts), as
        the test diagram starts it at a trial's first step."""
        return filtered_differences(s, t, self.rate_pole, self.scene_config.time_step)

    def tactile_matrix(self, q) -> np.ndarray:
        """T(q) (3, 5) [N m per m of reading]."""
        return self._physics.spring_torque(q)

    def tactile_matrices(self, Q) -> np.ndarray:
        """T(q) for every row of ``Q`` (n, 3): (n, 3, 5)."""
        Q = np.atleast_2d(np.asarray(Q, dtype=float))
        return np.array([self._physics.spring_torque(q) for q in Q])

    def deflection(self, S, S_dot) -> np.ndarray:
        """s + r s_dot: the pads' force per stiffness [m]."""
        return np.asarray(S, dtype=float) + self.rate_weight * np.asarray(S_dot, dtype=float)

    def tactile_torque(self, X, S, S_dot) -> np.ndarray:
        """T(q) (s + r s_dot) per row of X (n, >= 3: q first), S and S_dot (n, 5): (n, 3)."""
        T = self.tactile_matrices(np.atleast_2d(X)[:, :3])
        return np.einsum("nij,nj->ni", T, np.atleast_2d(self.deflection(S, S_dot)))

    def labels(self, X, S, S_dot, tau) -> np.ndarray:
        """The learned part's training targets tau - T(q) (s + r s_dot) (rows of the arrays)."""
        return np.atleast_2d(np.asarray(tau, dtype=float)) - self.tactile_torque(X, S, S_dot)

    def predict(self, X, S, S_dot) -> np.ndarray:
        """tau (n, 3) at rows of X (n, 9), S and S_dot (n, 5)."""
        X = np.atleast_2d(np.asarray(X, dtype=float))
        return np.asarray(self.arm.predict(X)).reshape(len(X), -1) + self.tactile_torque(X, S, S_dot)


def filtered_differences(s, t, a: float, time_step: float) -> np.ndarray:
    """y_k = a y_{k-1} + (1 - a) (s_k - s_{k-1}) / dt over the rows of ``s``, restarted at each
    row where ``t`` does not increase (and at the first): there s_{k-1} = s_k and y_{k-1} = 0."""
    s, t = np.asarray(s, dtype=float), np.asarray(t, dtype=float)
    out = np.zeros_like(s)
    starts = set(np.concatenate([[0], np.nonzero(np.diff(t) <= 0)[0] + 1]).tolist())
    y = np.zeros(s.shape[1])
    for k in range(len(s)):
        if k in starts:
            y = np.zeros(s.shape[1])
            continue
        y = a * y + (1.0 - a) * (s[k] - s[k - 1]) / time_step
        out[k] = y
    return out


def filtered_difference_system(n: int, a: float, time_step: float):
    """:func:`filtered_differences` as a discrete ``LinearSystem`` (state [s_{k-1}, y_{k-1}],
    direct feedthrough of s_k)."""
    from pydrake.systems.primitives import LinearSystem

    c = (1.0 - a) / time_step
    I, Z = np.eye(n), np.zeros((n, n))
    A = np.block([[Z, Z], [-c * I, a * I]])
    B = np.vstack([I, c * I])
    C = np.hstack([-c * I, a * I])
    return LinearSystem(A, B, C, c * I, time_period=time_step)
