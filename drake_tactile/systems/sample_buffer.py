"""The samples an estimator has not yet seen, buffered in Drake's C++ primitives.

A multi-rate estimator runs its update every N plant steps, at t_k = k dt with k a
multiple of N, on the N samples u_{k-N+1}, ..., u_k of its inputs since its last update.
:func:`make_sample_buffer` keeps them: a ``Multiplexer`` stacks the named inputs into one
sample u (n), and a discrete ``LinearSystem`` of period dt, a shift register with state
[u_{k-1}; ...; u_{k-N+1}] ((N - 1) n), outputs

    samples = [u_k; u_{k-1}; ...; u_{k-N+1}]   (N n, newest first)

with u_k passed straight through (the sample the estimator's own update at t_k would read
from its inputs). Its update runs on the plant's grid (period dt, offset 0), so at t_k the
register holds the samples of the N - 1 steps before, exactly those a per-step estimator
would have read; at the start of a trial it holds zeros (the samples of the steps before
t = 0, which a filter that skips its update at t = 0 never uses). No Python runs per step.

:class:`SampleLayout` names the parts of one sample and unpacks a ``samples`` vector into
one array a part, oldest sample first. :class:`MultiRateUpdates` declares an estimator's
update events (every N steps, and every step while it starts) and tracks which samples it
has taken; :func:`check_grid` refuses an N whose update times would leave the plant's grid.
The register's step is a dense (N - 1) n square matrix product, so its cost grows as N^2
(docs/speed.md), and, being arithmetic, it turns a non-finite sample into NaN in every slot
(0 * NaN) and -0.0 into 0.0: after a non-finite input the estimator's next update fails at
the window's first sample, not at the bad one (the run fails either way).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LinearSystem, Multiplexer, PassThrough


@dataclass(frozen=True)
class SampleLayout:
    """The named parts of one sample, in order, and the number of samples N."""

    sizes: tuple
    """((name, size), ...): the parts of one sample, in the order they are stacked."""
    n_samples: int

    def __post_init__(self):
        if int(self.n_samples) < 1:
            raise ValueError(f"n_samples must be >= 1, got {self.n_samples}")
        if not self.sizes or any(int(size) < 1 for _, size in self.sizes):
            raise ValueError(f"every part needs a size >= 1, got {self.sizes}")

    @property
    def sample_size(self) -> int:
        return sum(int(size) for _, size in self.sizes)

    @property
    def size(self) -> int:
        return self.sample_size * int(self.n_samples)

    def unpack(self, samples) -> dict:
        """``samples`` (N n, newest first) -> {name: (N, size) array, oldest sample first}."""
        U = np.asarray(samples, dtype=float).reshape(int(self.n_samples), self.sample_size)[::-1]
        out, start = {}, 0
        for name, size in self.sizes:
            out[name] = np.ascontiguousarray(U[:, start:start + int(size)])
            start += int(size)
        return out


def shift_register(sample_size: int, n_samples: int, time_step: float) -> LinearSystem:
    """The discrete ``LinearSystem`` x+ = A x + B u, y = C x + D u of the module docstring:
    state the last N - 1 samples, output [u; x] (N samples, newest first)."""
    n, m = int(sample_size), (int(n_samples) - 1) * int(sample_size)
    if m < 1:
        raise ValueError("a shift register needs n_samples >= 2")
    A = np.zeros((m, m))
    A[n:, :m - n] = np.eye(m - n)
    B = np.zeros((m, n))
    B[:n] = np.eye(n)
    C = np.vstack([np.zeros((n, m)), np.eye(m)])
    D = np.vstack([np.eye(n), np.zeros((m, n))])
    return LinearSystem(A, B, C, D, float(time_step))


def make_sample_buffer(layout: SampleLayout, time_step: float):
    """A ``Diagram`` with one input port per part of ``layout`` (named as the part) and
    output ``samples`` (``layout.size``), the last ``layout.n_samples`` samples, newest first
    (module docstring). With N = 1 it is the stacked current sample."""
    if not (np.isfinite(time_step) and time_step > 0):
        raise ValueError(f"time_step must be > 0, got {time_step}")
    builder = DiagramBuilder()
    stack = builder.AddNamedSystem("stack", Multiplexer([int(size) for _, size in layout.sizes]))
    for i, (name, size) in enumerate(layout.sizes):
        builder.ExportInput(stack.get_input_port(i), name)
    if int(layout.n_samples) == 1:
        out = builder.AddNamedSystem("samples", PassThrough(layout.sample_size))
    else:
        out = builder.AddNamedSystem("shift_register", shift_register(layout.sample_size, layout.n_samples,
                                                                       time_step))
    builder.Connect(stack.get_output_port(0), out.get_input_port(0))
    builder.ExportOutput(out.get_output_port(0), "samples")
    diagram = builder.Build()
    diagram.set_name(f"sample_buffer_{int(layout.n_samples)}")
    return diagram


ONE_SHOT_PERIOD = 1e9
"""[s] the period of an event meant to fire once (its offset): longer than any trial."""

START_STEPS = 50
"""Steps a multi-rate estimator runs at the full rate after its own warm-up: 5x the slowest
settling time of the per-step estimators on the validation trajectories (mass_settle_s at
N = 1: 4 ms for dynamics, tactile and tactile_physics, 10 ms for inertial; ball eight 0.925,
results/validation/ball_period), so the first estimates, which move the most, are not held."""


def period_steps_of(period_steps) -> int:
    """``period_steps`` as an int, or ValueError unless it is an integer >= 1."""
    if int(period_steps) != period_steps or period_steps < 1:
        raise ValueError(f"period_steps must be an integer >= 1, got {period_steps}")
    return int(period_steps)


class MultiRateUpdates:
    """The update events and bookkeeping of an estimator that runs every N plant steps.

    Declared on ``system`` (a LeafSystem, in its ``__init__``): one periodic discrete update
    of period N dt at offset 0 (the plant's grid), and, for the first ``warmup_steps`` +
    max(N, :data:`START_STEPS`) steps, one event at each other step t_j = j dt (a periodic
    event of a period longer than any trial: it fires once, at its offset j dt, the very
    double the plant's step time is). So the estimator runs at the full rate while it starts
    (its own warm-up, e.g. a prefilter's, then its first estimates, which move the most: a
    prior held for N steps at the start of a trial kicks a low-gain loop off its path) and
    every N steps after. A discrete state
    holds the last step whose sample was taken; each update takes the samples since, the
    newest of the buffered N (:meth:`new_rows`). With N = 1 it declares the one per-step
    event and no state."""

    def __init__(self, system, time_step: float, period_steps: int, warmup_steps: int, update,
                 skip_first: bool = True):
        N = period_steps_of(period_steps)
        self.period_steps, self.time_step = N, float(time_step)
        system.DeclarePeriodicDiscreteUpdateEvent(period_sec=N * self.time_step, offset_sec=0.0, update=update)
        self._taken_index = None
        if N > 1:
            self.start_steps = int(warmup_steps) + max(N, START_STEPS)
            for j in range(1, self.start_steps):
                if j % N:
                    system.DeclarePeriodicDiscreteUpdateEvent(period_sec=ONE_SHOT_PERIOD,
                                                              offset_sec=j * self.time_step, update=update)
            # The same update as a forced event: one update at a context's time on demand
            # (System.CalcForcedDiscreteVariableUpdate), the periodic ones being several.
            system.DeclareForcedDiscreteUpdateEvent(update)
            self._first_taken = 0.0 if skip_first else -1.0
            self._taken_index = system.DeclareDiscreteState(np.array([self._first_taken]))
        else:
            self.start_steps = 0

    def step(self, context) -> int:
        """The index k of the update's time t_k = k dt."""
        return int(round(context.get_time() / self.time_step))

    def sample_time(self, context, i: int, n: int) -> float:
        """The time of sample i (oldest first) of the n an update takes, on the plant's grid."""
        return (self.step(context) - (n - 1 - i)) * self.time_step

    def new_rows(self, context, discrete_state, n_rows: int) -> slice:
        """The rows (of ``n_rows`` samples, oldest first, the newest at this update's step)
        not yet taken; records them as taken in ``discrete_state``."""
        if self._taken_index is None:
            return slice(0, n_rows)
        k = self.step(context)
        if context.get_time() != k * self.time_step:
            raise RuntimeError(f"update at t = {context.get_time()!r}, off the plant's grid (step {k} is at "
                               f"{k * self.time_step!r}): it would read the wrong samples (check_grid)")
        taken = int(context.get_discrete_state(self._taken_index).GetAtIndex(0))
        new = k - taken
        if not 1 <= new <= n_rows:
            raise RuntimeError(f"update at step {k}: {new} samples since the last update at step {taken}, "
                               f"the buffer holds {n_rows}")
        discrete_state.get_mutable_vector(self._taken_index).SetAtIndex(0, float(k))
        return slice(n_rows - new, n_rows)

    def take(self, context, discrete_state, layout: SampleLayout, samples_port, ports: dict) -> dict:
        """{part name: (n, size) array, oldest first} of the samples this update takes: the
        ``ports``' current values (n = 1) when the system reads no ``samples_port``, else the
        buffered ones not yet taken (recorded as taken, :meth:`new_rows`)."""
        if samples_port is None:
            return {name: port.Eval(context)[None, :] for name, port in ports.items()}
        parts = layout.unpack(samples_port.Eval(context))
        rows = self.new_rows(context, discrete_state, layout.n_samples)
        return {name: part[rows] for name, part in parts.items()}

    def reset(self, context) -> None:
        """A trial's start: no sample taken (with ``skip_first`` the t = 0 one is never used)."""
        if self._taken_index is not None:
            context.get_mutable_discrete_state(self._taken_index).SetAtIndex(0, self._first_taken)


def check_grid(n_samples: int, time_step: float, n_steps: int) -> None:
    """Raises ValueError unless every update time of a period N dt (m N dt, as Drake computes
    a periodic event's times) equals the plant's step time (m N) dt over ``n_steps`` steps:
    an update one rounding error off the plant's grid would fire apart from the plant's
    step and read the wrong sample (e.g. N = 25 at dt = 1 ms misses 82 of the first 480)."""
    N, dt = int(n_samples), float(time_step)

    def off_grid(n):
        m = np.arange(1, int(n_steps) // n + 2, dtype=float)
        return m[m * (n * dt) != (m * n) * dt]

    bad = off_grid(N)
    if bad.size:
        ok = [n for n in (1, 2, 4, 5, 8, 10, 16, 20, 32, 40, 64) if not off_grid(n).size]
        raise ValueError(f"estimator_period_steps {N} puts {bad.size} of its update times off the plant's "
                         f"{dt} s grid (first at step {int(bad[0]) * N}); choose one of {ok}")
