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

from drake_tactile.station import Station, set_object_contexts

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


def run_batch(simulator: Simulator, stations: list, n_steps: list, mass_fns: list, shift_fns: list | None = None,
              *, on_step: Callable[[int], None] | None = None) -> list:
    """:func:`run_trial` for the K copies of a batched station (drake_tactile/rig.py's
    :func:`~drake_tactile.rig.build_batch_rig`) in one simulator: before every step, every
    copy's context (``mass_fns[k](j, t_j)``, and ``shift_fns[k]`` if given) is set at once
    (:func:`~drake_tactile.station.set_object_contexts`), then one ``AdvanceTo`` steps all
    copies. Runs to the longest ``n_steps``; a copy whose trial is
    shorter holds its last step's context after its end (its logs there are not used).
    ``on_step(j)`` after each step. Returns each copy's masses as set, shape (n_steps[k],)."""
    k = len(stations)
    shift_fns = [None] * k if shift_fns is None else list(shift_fns)
    if not (len(n_steps) == len(mass_fns) == len(shift_fns) == k):
        raise ValueError(f"run_batch needs n_steps, a mass and a shift schedule per copy ({k})")
    if any(n < 0 for n in n_steps):
        raise ValueError(f"n_steps must be >= 0, got {list(n_steps)}")
    dt = stations[0].time_step
    context = simulator.get_mutable_context()
    t0 = context.get_time()
    masses = [np.empty(n) for n in n_steps]
    total = max(n_steps) if n_steps else 0
    m_now = [0.0] * k
    s_now = [0.0] * k
    for j in range(total):
        t = t0 + j * dt
        for i, (n, mass_fn, shift_fn) in enumerate(zip(n_steps, mass_fns, shift_fns)):
            if j < n:
                m_now[i] = mass_fn(j, t)
                s_now[i] = 0.0 if shift_fn is None else shift_fn(j, t)
        for i, m in enumerate(set_object_contexts(stations, context, m_now, s_now)):
            if j < n_steps[i]:
                masses[i][j] = m
        simulator.AdvanceTo(t0 + (j + 1) * dt)
        if on_step is not None:
            on_step(j + 1)
    return masses
