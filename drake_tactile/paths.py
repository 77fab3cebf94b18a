"""Desired hand paths: the one-peak timing and the two path families of the paper (6.3).

Timing: the path parameter follows the one-peak sinusoidal profile
sigma(tau) = tau - sin(2 pi tau)/(2 pi), tau = t/T, whose rate (1 - cos 2 pi tau) has one
peak at T/2 and, with its derivative, vanishes at both ends: every motion starts and ends
at rest (zero velocity and acceleration). For the eight, sigma is the fraction of arc length,
so the hand *speed* has exactly one peak. For the line, sigma is the fraction of the swing's
phase (phi = 2 pi periods sigma), so the *phase rate* has one peak while the hand reverses
at the turning points.

* :func:`eight_path`: a figure-8 in the vertical plane x = ``eight.center[0]`` in front of
  the robot, traversed once in ``motion_steps`` steps; a trajectory is named by its size
  scale (the ball task's 0.9, 0.95, 1.0 of the big eight), scaled about the crossing point.
* :func:`line_path`: the hand swings along a horizontal line parallel to world x for
  ``line.periods`` periods in ``motion_steps`` steps; named by the line's height z [m] (the
  dumbbell task's 0.45, 0.55, 0.65).

Which family a task uses, with how many steps of holding still after it, is the task's
(drake_tactile/tasks.py).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from drake_tactile.config import TrajectoryConfig

def speed_profile(tau):
    """sigma(tau) = tau - sin(2 pi tau)/(2 pi) and its first two derivatives w.r.t. tau."""
    tau = np.asarray(tau, dtype=float)
    w = 2.0 * np.pi
    return tau - np.sin(w * tau) / w, 1.0 - np.cos(w * tau), w * np.sin(w * tau)


# --------------------------------------------------------------------------- paths


@dataclass
class HandPath:
    """A desired hand path sampled at every control step k = 0..N (N = motion + hold steps)."""

    task: str
    name: float
    t: np.ndarray
    """(N+1,) times [s]."""
    p: np.ndarray
    """(N+1, 3) hand position (grasp frame origin) in world [m]."""
    v: np.ndarray
    """(N+1, 3) hand velocity [m/s] (analytic)."""
    a: np.ndarray
    """(N+1, 3) hand acceleration [m/s^2] (analytic)."""
    path_rate: np.ndarray
    """(N+1,) d sigma / dt, the one-peak profile's rate [1/s]."""

    @property
    def peak_speed(self) -> float:
        return float(np.max(np.linalg.norm(self.v, axis=1)))

    @property
    def peak_acceleration(self) -> float:
        return float(np.max(np.linalg.norm(self.a, axis=1)))


def _time_grid(config: TrajectoryConfig, hold_steps: int):
    n_motion = int(config.motion_steps)
    if n_motion < 2:
        raise ValueError("motion_steps must be >= 2")
    n = n_motion + int(hold_steps)
    t = np.arange(n + 1) * config.time_step
    T = n_motion * config.time_step
    tau = np.clip(t / T, 0.0, 1.0)
    sigma, dsigma, ddsigma = speed_profile(tau)
    moving = t <= T
    return t, T, sigma, np.where(moving, dsigma / T, 0.0), np.where(moving, ddsigma / T**2, 0.0)


def _eight_curve(u, c, W, H):
    """Gerono-type eight: position, d/du, d2/du2 (each (len(u), 3))."""
    u = np.asarray(u, dtype=float)
    one, zero = np.ones_like(u), np.zeros_like(u)
    p = np.stack([c[0] * one, c[1] + W * np.sin(2 * u), c[2] + H * np.sin(u)], axis=1)
    dp = np.stack([zero, 2 * W * np.cos(2 * u), H * np.cos(u)], axis=1)
    ddp = np.stack([zero, -4 * W * np.sin(2 * u), -H * np.sin(u)], axis=1)
    return p, dp, ddp


def eight_path(scale: float, config: TrajectoryConfig, hold_steps: int, task: str = "ball") -> HandPath:
    """The figure-8 (``config.eight``) at ``scale`` of the big eight, traversed once at
    constant arc-length fraction sigma(t) (one-peak speed), then ``hold_steps`` at rest."""
    ec = config.eight
    scale = float(scale)
    c, W, H = np.asarray(ec.center, dtype=float), scale * ec.half_width, scale * ec.half_height
    t, T, sigma, dsigma, ddsigma = _time_grid(config, hold_steps)
    # Arc length s(u) on a fine grid (Simpson's rule per cell), inverted by interpolation.
    n_grid = 40000
    u_grid = ec.start_phase + np.linspace(0.0, 2 * np.pi, n_grid + 1)
    um = 0.5 * (u_grid[:-1] + u_grid[1:])
    speed = lambda u: np.linalg.norm(_eight_curve(u, c, W, H)[1], axis=1)  # noqa: E731
    cell = (u_grid[1] - u_grid[0]) / 6.0 * (speed(u_grid[:-1]) + 4 * speed(um) + speed(u_grid[1:]))
    s_grid = np.concatenate([[0.0], np.cumsum(cell)])
    L = s_grid[-1]
    from scipy.interpolate import CubicSpline

    u_of_s = CubicSpline(s_grid, u_grid)
    s = L * sigma
    u = u_of_s(s)
    p, dp, ddp = _eight_curve(u, c, W, H)
    norm_dp = np.linalg.norm(dp, axis=1)
    sdot, sddot = L * dsigma, L * ddsigma
    udot = sdot / norm_dp
    uddot = sddot / norm_dp - udot**2 * np.einsum("ij,ij->i", dp, ddp) / norm_dp**2
    v = dp * udot[:, None]
    a = ddp * (udot**2)[:, None] + dp * uddot[:, None]
    return HandPath(task, scale, t, p, v, a, dsigma)


def line_path(height: float, config: TrajectoryConfig, hold_steps: int, task: str = "dumbbell") -> HandPath:
    """The horizontal swing (``config.line``) at height z = ``height``: ``periods`` periods
    of x = x_c + A sin(phi), phi = 2 pi periods sigma(t), then ``hold_steps`` at rest."""
    lc = config.line
    z = float(height)
    t, T, sigma, dsigma, ddsigma = _time_grid(config, hold_steps)
    k = 2 * np.pi * lc.periods
    phi, dphi, ddphi = k * sigma, k * dsigma, k * ddsigma
    n = t.size
    p = np.stack([lc.x_center + lc.amplitude * np.sin(phi), np.full(n, lc.y), np.full(n, z)], axis=1)
    v = np.zeros_like(p)
    a = np.zeros_like(p)
    v[:, 0] = lc.amplitude * np.cos(phi) * dphi
    a[:, 0] = lc.amplitude * (np.cos(phi) * ddphi - np.sin(phi) * dphi**2)
    return HandPath(task, z, t, p, v, a, dsigma)


