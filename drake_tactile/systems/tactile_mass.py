"""The object's mass from the pads' physics (:mod:`drake_tactile.tactile_physics`), filtered.

:class:`TactilePhysicsMassEstimator` pairs the completed step's measured arm sample
x_k = (q_k, v_k, vdot_k) with the tactile reading s at its end (as the learned tactile
pathway does), forms the pads' net force F_G and b_G = a_G - g (eqs. 1-2 of
``tactile_physics``), whitens them with the force covariance's Cholesky factor L and runs
the paper's scalar Kalman update (eqs. 10-11, :func:`kalman_mass_update`) on

    y = L^-1 F_G = m L^-1 b_G + noise,   noise ~ N(0, I).

The residual force F_ext = F - m b (in world, after the update) is an output: given the
mass, it is the external force on the object; along b it is confounded with the mass
(``tactile_physics`` module docstring).

With ``estimate_external_force`` the filter is instead the joint linear Kalman filter of
z = (m, F_ext_W) (:func:`~drake_tactile.tactile_physics.mass_force_update`), F_ext a
random walk in world: identifiable when the hand's acceleration varies, not in a static
hold (then the prior splits the vertical force between mass and push).

Prefilter (``prefilter_hz`` > 0): F_G and b_G pass through the same first-order low-pass
(y_k = a y_{k-1} + (1 - a) u_k, a = exp(-2 pi f dt), started at the first sample; updates
begin after 3 time constants of samples) before the update; F = m b is linear in m, so the filtered pair obeys it for a constant mass,
while the noise of a measured acceleration in b (a regression on a noisy regressor is
biased towards zero) is averaged.

Multi-rate (``period_steps`` N > 1): the update runs every N dt on the N samples since the
last one, read from one ``samples`` input (N 14, newest first, each [x, s];
systems/sample_buffer.py keeps them in C++) instead of ``x`` and ``s``: the per-step
filter's updates on the samples since the last update in turn, in one callback (the pads'
kinematics per sample, the Context read and written once), so at every update the state is
the per-step filter's. The prefilter's warm-up and the max(N, 50) steps after it update one
by one (:class:`~drake_tactile.systems.sample_buffer.MultiRateUpdates`).

Ports:
    inputs:   x      (9)  measured q, v, vdot of the arm's completed step
              s      (5)  the tactile readings at its end [m]
              (samples (N 14) instead of both, with ``period_steps`` N > 1)
    outputs:  mass            (1)  from state
              mass_variance   (1)  from state
              external_force  (3)  [N], world frame, from state

Discrete state: [m], [Q], [F_ext] (and [P] (16) of the joint filter), updated every
``time_step`` at offset 0, the t = 0 update skipped with ``skip_first``.
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import LeafSystem

from drake_tactile.config import DEFAULT_PRIOR_MASS, KalmanConfig
from drake_tactile.systems.kalman import MassPrior, kalman_mass_update
from drake_tactile.systems.sample_buffer import MultiRateUpdates, SampleLayout, period_steps_of
from drake_tactile.tactile_physics import TactilePhysics, mass_force_update


class TactilePhysicsMassEstimator(LeafSystem):
    """Args:
        physics: the :class:`~drake_tactile.tactile_physics.TactilePhysics` model (its
            sensor_noise_std and force_model_std set the observation covariance).
        time_step: update period [s].
        m0, Q0, Omega: the mass prior mean, variance and per-step random-walk variance.
        skip_first: no update at t = 0.
        m_floor: optional lower clip of the mass estimate.
        estimate_external_force: the joint (m, F_ext) filter instead of the scalar one.
        force_std0, force_Omega: its F_ext prior std [N] and per-step random-walk variance.
        prefilter_hz: cutoff [Hz] of the low-pass on F and b (module docstring; 0: off).
    """

    def __init__(self, physics: TactilePhysics, *, time_step: float = 1e-3, m0: float = DEFAULT_PRIOR_MASS,
                 Q0: float = KalmanConfig.Q0, Omega: float = KalmanConfig.Omega, skip_first: bool = True,
                 m_floor: float | None = None, estimate_external_force: bool = False, force_std0: float = 1.0,
                 force_Omega: float = 1e-8, prefilter_hz: float = 0.0, period_steps: int = 1):
        super().__init__()
        self.period_steps = period_steps_of(period_steps)
        self.layout = SampleLayout((("x", 9), ("s", len(physics.N))), self.period_steps)
        if not (np.isfinite(time_step) and time_step > 0):
            raise ValueError(f"time_step must be > 0, got {time_step}")
        if not (np.isfinite(m0) and np.isfinite(Q0) and Q0 > 0 and np.isfinite(Omega) and Omega >= 0):
            raise ValueError(f"need finite m0, Q0 > 0 and Omega >= 0, got {m0}, {Q0}, {Omega}")
        if not (force_std0 > 0 and force_Omega >= 0):
            raise ValueError("force_std0 must be > 0 and force_Omega >= 0")
        if not (np.isfinite(prefilter_hz) and prefilter_hz >= 0):
            raise ValueError(f"prefilter_hz must be finite and >= 0, got {prefilter_hz}")
        self._pf_a = float(np.exp(-2 * np.pi * prefilter_hz * time_step)) if prefilter_hz > 0 else None
        # Updates start once the filter has seen 3 time constants of samples.
        self._pf_warmup = int(np.ceil(3.0 / (2 * np.pi * prefilter_hz * time_step))) if prefilter_hz > 0 else 0
        self.physics = physics
        self.time_step = float(time_step)
        self._Omega = float(Omega)
        self._skip_first = bool(skip_first)
        self._m_floor = None if m_floor is None else float(m_floor)
        self._joint = bool(estimate_external_force)
        self._z_Omega = np.array([self._Omega] + [float(force_Omega)] * 3)
        self._P0 = np.diag([float(Q0)] + [float(force_std0) ** 2] * 3)

        self.x_port = self.s_port = self.samples_port = None
        if self.period_steps > 1:
            self.samples_port = self.DeclareVectorInputPort("samples", self.layout.size)
        else:
            self.x_port = self.DeclareVectorInputPort("x", 9)
            self.s_port = self.DeclareVectorInputPort("s", len(physics.N))
        self._m_index = self.DeclareDiscreteState(np.array([float(m0)]))
        self._Q_index = self.DeclareDiscreteState(np.array([float(Q0)]))
        self._F_index = self.DeclareDiscreteState(np.zeros(3))
        self._P_index = self.DeclareDiscreteState(self._P0.ravel()) if self._joint else None
        # Prefilter memory: [F (3), b (3), samples seen (1)].
        self._pf_index = self.DeclareDiscreteState(np.zeros(7)) if self._pf_a is not None else None
        self._rate = MultiRateUpdates(self, self.time_step, self.period_steps, self._pf_warmup,
                                      self._update, skip_first=self._skip_first)
        self.mass_port = self.DeclareStateOutputPort("mass", self._m_index)
        self.mass_variance_port = self.DeclareStateOutputPort("mass_variance", self._Q_index)
        self.external_force_port = self.DeclareStateOutputPort("external_force", self._F_index)

    def set_initial(self, context, prior: MassPrior) -> None:
        """Overwrite the prior in ``context`` (this system's); F_ext back to 0."""
        m0, Q0 = prior.m0, prior.Q0
        context.get_mutable_discrete_state(self._m_index).SetAtIndex(0, float(m0))
        context.get_mutable_discrete_state(self._Q_index).SetAtIndex(0, float(Q0))
        context.get_mutable_discrete_state(self._F_index).SetFromVector(np.zeros(3))
        if self._pf_index is not None:
            context.get_mutable_discrete_state(self._pf_index).SetFromVector(np.zeros(7))
        if self._joint:
            P0 = self._P0.copy()
            P0[0, 0] = float(Q0)
            context.get_mutable_discrete_state(self._P_index).SetFromVector(P0.ravel())
        self._rate.reset(context)

    def _update(self, context, discrete_state):
        if self._skip_first and context.get_time() < 0.5 * self.time_step:
            return
        parts = self._rate.take(context, discrete_state, self.layout, self.samples_port,
                                {"x": self.x_port, "s": self.s_port})
        X, S = parts["x"], parts["s"]
        m = context.get_discrete_state(self._m_index).GetAtIndex(0)
        Q = context.get_discrete_state(self._Q_index).GetAtIndex(0)
        memory = None if self._pf_a is None else context.get_discrete_state(self._pf_index).get_value()
        if self._joint:
            P = context.get_discrete_state(self._P_index).get_value().reshape(4, 4)
            F_ext = context.get_discrete_state(self._F_index).get_value()
        updated = False
        n = X.shape[0]
        for i in range(n):
            x, s = X[i], S[i]
            if not (np.all(np.isfinite(x)) and np.all(np.isfinite(s))):
                t = self._rate.sample_time(context, i, n)
                raise RuntimeError(f"TactilePhysicsMassEstimator at t={t}: non-finite input x={x}, s={s}")
            F, b, R_WG = self.physics.net_force(x, s)
            if memory is not None:
                u = np.concatenate([F, b])
                f = u if memory[6] == 0.0 else self._pf_a * memory[:6] + (1.0 - self._pf_a) * u
                memory = np.append(f, memory[6] + 1.0)
                if memory[6] < self._pf_warmup:
                    continue  # the filter still remembers its first samples: no update yet
                F, b = f[:3], f[3:]
            y, h = self.physics.L_inv @ F, self.physics.L_inv @ b
            if self._joint:
                z = np.concatenate([[m], F_ext])
                z, P = mass_force_update(z, P, F, b, R_WG, self.physics.force_cov, self._z_Omega)
                m_next, Q_next, F_ext = z[0], P[0, 0], z[1:]
            else:
                m_next, Q_next = kalman_mass_update(m, Q, y, np.zeros(3), h, np.ones(3), self._Omega)
                F_ext = R_WG @ (F - m_next * b)
            if self._m_floor is not None:
                m_next = max(m_next, self._m_floor)
            m, Q, updated = m_next, Q_next, True
        if memory is not None:
            discrete_state.get_mutable_vector(self._pf_index).SetFromVector(memory)
        if not updated:
            return  # no sample past the prefilter's warm-up: the estimate stays
        if self._joint:
            discrete_state.get_mutable_vector(self._P_index).SetFromVector(P.ravel())
        discrete_state.get_mutable_vector(self._m_index).SetAtIndex(0, m)
        discrete_state.get_mutable_vector(self._Q_index).SetAtIndex(0, Q)
        discrete_state.get_mutable_vector(self._F_index).SetFromVector(F_ext)
