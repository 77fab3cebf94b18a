"""Which part of the object's wrench on the hand the pads can read: the rank of their wrench map.

A frictionless pad i reads one number, the normal force f_i it exerts along its axis n_i at
its contact point r_i (relative to the grasp centre G). Together the pads put the wrench

    [F; M_G] = W f,    W = [[n_1 ... n_k], [r_1 x n_1 ... r_k x n_k]]   (6, k)

on the object, and their readings determine of the object's wrench on the hand exactly the
part in W's column space. The structured direct map and the tactile pathway read the force
(the top rows); a moment about G is visible only through the bottom rows.

For pads on a sphere centred at G every contact point is r_i = -R n_i, so r_i x n_i = 0: the
bottom rows vanish whatever the pads' number or placement, and rank W <= 3. The five pads
see the object's force (rank 3) and never a moment about the grasp centre, so an object
whose centre of mass leaves G puts a moment on the hand (m c x (a - g)) that no reading of
theirs contains: the orientation-locked mount carries it (drake_tactile/scene.py). A sixth
pad on the sphere adds no rank. A contact whose normal misses G (a pad pressing on a bar
off the centre) adds moment rows; sensing each pad's tangential force (three axes a pad)
would give every pad three columns.

:func:`wrench_map` builds W from the scene's pads; :func:`wrench_rank` its rank relative
to its largest singular value.
"""

from __future__ import annotations

import numpy as np

__all__ = ["wrench_map", "wrench_rank", "pad_contact_points"]


def pad_contact_points(pad_axes_G, radius: float) -> np.ndarray:
    """Where pads pushing along ``pad_axes_G`` (rows, unit, towards the object) touch a
    sphere of ``radius`` centred at the grasp centre: r_i = -radius n_i, rows (k, 3)."""
    n = np.asarray(pad_axes_G, dtype=float)
    return -float(radius) * n


def wrench_map(axes, points, *, tangential: bool = False) -> np.ndarray:
    """W (6, k) of pads pushing along ``axes`` (rows) at ``points`` (rows, relative to the
    grasp centre); ``tangential``: each pad also reads the two force components across its
    axis (three columns a pad)."""
    axes = np.asarray(axes, dtype=float)
    points = np.asarray(points, dtype=float)
    if axes.shape != points.shape or axes.shape[1:] != (3,):
        raise ValueError(f"axes and points must be (k, 3) alike, got {axes.shape} and {points.shape}")
    cols = []
    for n, r in zip(axes, points):
        directions = [n]
        if tangential:
            t1 = np.cross(n, [1.0, 0.0, 0.0] if abs(n[0]) < 0.9 else [0.0, 1.0, 0.0])
            t1 /= np.linalg.norm(t1)
            directions += [t1, np.cross(n, t1)]
        cols += [np.concatenate([d, np.cross(r, d)]) for d in directions]
    return np.array(cols).T


def wrench_rank(W, rtol: float = 1e-9) -> tuple[int, np.ndarray]:
    """(rank, singular values) of ``W``: the singular values above ``rtol`` times the largest."""
    s = np.linalg.svd(np.asarray(W, dtype=float), compute_uv=False)
    return int(np.sum(s > rtol * s.max())) if s.size and s.max() > 0 else 0, s
