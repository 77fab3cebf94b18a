"""Running one trial of a diagram with a mass schedule.

Drake allows no event to change a parameter, so a time-varying object mass (the hidden
context) is applied *between* ``Simulator.AdvanceTo`` calls through
:func:`drake_tactile.scene.set_object_mass` (measured: ~40 us a 1 ms chunk).

Convention: control step k runs from t_k = k dt to t_{k+1}; ``mass_fn(k, t_k)`` is the
object mass during step k (set just before the plant's discrete update at t_k). With
``mass_fn=None`` the mass in the context is left alone and the trial runs in one
``AdvanceTo``.
"""

from __future__ import annotations

from typing import Callable

import numpy as np
from pydrake.systems.analysis import Simulator

from drake_tactile.pid import hold_torque
from drake_tactile.scene import Scene, set_object_mass, settle

MassSchedule = Callable[[int, float], float]
"""mass_fn(k, t_k) -> the object mass during control step k."""


def run_trial(
    simulator: Simulator,
    scene: Scene,
    n_steps: int,
    mass_fn: MassSchedule | None = None,
    *,
    chunk_steps: int = 1,
    on_chunk: Callable[[int], None] | None = None,
) -> np.ndarray:
    """Advances ``simulator`` (its context already set to the trial's initial state at time
    t0, normally 0) by ``n_steps`` control steps of ``scene.config.time_step``.

    ``mass_fn`` is applied before every chunk of ``chunk_steps`` steps (the mass of the
    chunk's first step holds for the whole chunk; use 1 for a per-step schedule).
    ``on_chunk(k)`` is called after each chunk with the number of steps done.
    (``AdvanceTo`` initializes the simulator if the caller has not; call
    ``simulator.Initialize()`` yourself after setting the initial state to have the t0
    publish events see it.) Returns the mass actually set for each
    step (after the scene's mass floor), shape (n_steps,).
    """
    if n_steps < 0:
        raise ValueError(f"n_steps must be >= 0, got {n_steps}")
    if chunk_steps < 1:
        raise ValueError(f"chunk_steps must be >= 1, got {chunk_steps}")
    dt = scene.config.time_step
    context = simulator.get_mutable_context()
    plant_context = scene.plant.GetMyMutableContextFromRoot(context)
    t0 = context.get_time()
    masses = np.empty(n_steps)
    if mass_fn is None:
        masses[:] = float(sum(b.get_mass(plant_context) for b in scene.object_bodies))
        simulator.AdvanceTo(t0 + n_steps * dt)
        if on_chunk is not None:
            on_chunk(n_steps)
        return masses
    k = 0
    while k < n_steps:
        m = set_object_mass(scene, plant_context, mass_fn(k, t0 + k * dt))
        n = min(chunk_steps, n_steps - k)
        masses[k:k + n] = m
        simulator.AdvanceTo(t0 + (k + n) * dt)
        k += n
        if on_chunk is not None:
            on_chunk(k)
    return masses


def reset_to_rest(simulator: Simulator, scene: Scene, q0, mass: float, loggers=()):
    """The common start of every trial: the root context back to its defaults at t = 0,
    the object at ``mass`` (:func:`~drake_tactile.scene.set_object_mass`), the arm still at
    ``q0`` with pads, object (and a dumbbell's hinge) settled, the ``loggers``' logs cleared.

    Returns (root context, plant context, the arm torque holding it against gravity). The
    caller sets its controllers' states and then calls ``simulator.Initialize()``."""
    context = simulator.get_mutable_context()
    simulator.get_system().SetDefaultContext(context)
    context.SetTime(0.0)
    plant_context = scene.plant.GetMyMutableContextFromRoot(context)
    set_object_mass(scene, plant_context, mass)
    settle(scene, plant_context, q0)
    for logger in loggers:
        logger.FindMutableLog(context).Clear()
    return context, plant_context, hold_torque(scene, plant_context)
