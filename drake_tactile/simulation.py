"""Running one trial of a diagram with a mass schedule.

Drake allows no event to change a parameter, so a time-varying object mass (the hidden
context) is applied *between* ``Simulator.AdvanceTo`` calls through
:meth:`drake_tactile.station.Station.set_object_mass` (its cost: docs/speed.md).

Convention: control step k runs from t_k = k dt to t_{k+1}; ``mass_fn(k, t_k)`` is the
object mass during step k (set just before the plant's discrete update at t_k). With
``mass_fn=None`` the mass in the context is left alone and the trial runs in one
``AdvanceTo``.
"""

from __future__ import annotations

from typing import Callable

import numpy as np
from pydrake.systems.analysis import Simulator

from drake_tactile.station import Station

MassSchedule = Callable[[int, float], float]
"""mass_fn(k, t_k) -> the object mass during control step k."""


def run_trial(
    simulator: Simulator,
    station: Station,
    n_steps: int,
    mass_fn: MassSchedule | None = None,
    *,
    chunk_steps: int = 1,
    on_chunk: Callable[[int], None] | None = None,
    shift_fn: Callable[[int, float], float] | None = None,
) -> np.ndarray:
    """Advances ``simulator`` (its context already set to the trial's initial state at time
    t0, normally 0, e.g. by :meth:`Station.reset`) by ``n_steps`` control steps of the
    station's time step.

    ``mass_fn`` is applied (:meth:`Station.set_object_context`, with ``shift_fn(k, t_k)``, the
    moving weight's shift, if given) before every chunk of ``chunk_steps`` steps (the
    context of the chunk's first step holds for the whole chunk; use 1 for a per-step
    schedule). ``on_chunk(k)`` is called after each chunk with the
    number of steps done. Returns the mass actually set for each step (after the scene's
    mass floor), shape (n_steps,).
    """
    if n_steps < 0:
        raise ValueError(f"n_steps must be >= 0, got {n_steps}")
    if chunk_steps < 1:
        raise ValueError(f"chunk_steps must be >= 1, got {chunk_steps}")
    dt = station.time_step
    context = simulator.get_mutable_context()
    t0 = context.get_time()
    masses = np.empty(n_steps)
    if mass_fn is None:
        if shift_fn is not None:
            raise ValueError("a shift schedule needs a mass schedule (mass_fn)")
        masses[:] = station.GetOutputPort("object.mass").Eval(station.system.GetMyContextFromRoot(context))[0]
        simulator.AdvanceTo(t0 + n_steps * dt)
        if on_chunk is not None:
            on_chunk(n_steps)
        return masses
    k = 0
    while k < n_steps:
        t = t0 + k * dt
        m = station.set_object_context(context, mass_fn(k, t), 0.0 if shift_fn is None else shift_fn(k, t))
        n = min(chunk_steps, n_steps - k)
        masses[k:k + n] = m
        simulator.AdvanceTo(t0 + (k + n) * dt)
        k += n
        if on_chunk is not None:
            on_chunk(k)
    return masses
