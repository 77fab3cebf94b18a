"""The tactile readout: the five sensor values ``s`` from the gripper's state.

Paper sec. 6.2: "As sensor reading s, we used the current position of a box (relative to
the resting position)". Here s_i = q_pad_i - rest_i [m], the pad's joint position minus its
spring's rest position (``Scene.pad_rest``). A pad pushed back by the object reads
negative; a heavier or harder-pressing object makes that pad's reading more negative.

Optional measurement noise: zero-mean Gaussian with standard deviation ``noise_std`` [m]
per channel, drawn once from ``seed`` into a table of ``noise_steps`` rows and indexed by
the control step ``round(t / time_step)`` (wrapping around after ``noise_steps``), so that
evaluating the output twice at one time gives the same value and a seed reproduces a trial.

Two implementations of the same readout:

* :class:`TactileSensor`, the LeafSystem (a Python callback each evaluation; data collection);
* :func:`make_tactile_readout`, the same arithmetic wired from Drake primitives into a small
  ``Diagram`` with the same ports (no Python per step; the test loop): ``MatrixGain`` (pick the
  pad positions) + ``ConstantVectorSource(-rest)`` + a zero-order-hold ``TrajectorySource`` of
  the same noise table (breaks at (k - 1/2) time_step, so it reads row round(t / time_step)),
  summed by an ``Adder`` in the LeafSystem's order: (q + (-rest)) + noise, bit for bit
  ``q - rest + noise`` (tests/test_tactile.py compares the two). It does not wrap around: past
  ``noise_steps`` it holds the last row.
"""

import numpy as np
from pydrake.systems.framework import BasicVector, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import Adder, ConstantVectorSource, MatrixGain, TrajectorySource
from pydrake.trajectories import PiecewisePolynomial


def _check_args(pad_rest, pad_position_indices, noise_std, time_step):
    rest = np.asarray(pad_rest, dtype=float).copy()
    n = rest.size
    if n == 0 or not np.all(np.isfinite(rest)):
        raise ValueError("pad_rest must be a non-empty finite vector")
    idx = np.arange(n) if pad_position_indices is None else np.asarray(pad_position_indices, dtype=int)
    if idx.shape != (n,):
        raise ValueError(f"pad_position_indices must have {n} entries, got {idx.shape}")
    if not (np.isfinite(noise_std) and noise_std >= 0.0):
        raise ValueError(f"noise_std must be finite and >= 0, got {noise_std!r}")
    if not time_step > 0.0:
        raise ValueError("time_step must be > 0")
    return rest, idx


def noise_table(noise_std: float, seed: int, noise_steps: int, n: int) -> np.ndarray | None:
    """The pre-drawn sensor noise, (noise_steps, n), or None for noise_std 0."""
    return np.random.default_rng(seed).normal(0.0, noise_std, size=(int(noise_steps), n)) if noise_std > 0.0 else None


class TactileSensor(LeafSystem):
    """Input ``gripper_state`` (the gripper instance's [q_pads, v_pads], 10); output ``s`` (5).

    Args:
        pad_rest: each pad's spring rest position [m] (``Scene.pad_rest``).
        pad_position_indices: where the pads' positions sit in ``gripper_state``
            (``Scene.pad_state_indices()``; default the first five entries).
        noise_std: per-channel Gaussian noise standard deviation [m]; 0 disables noise.
        seed: the noise seed.
        time_step: the control period used to index the noise table [s].
        noise_steps: rows of the pre-drawn noise table.
    """

    def __init__(
        self,
        pad_rest,
        pad_position_indices=None,
        noise_std: float = 0.0,
        seed: int = 0,
        time_step: float = 1e-3,
        noise_steps: int = 20000,
    ):
        super().__init__()
        self._rest, idx = _check_args(pad_rest, pad_position_indices, noise_std, time_step)
        n = self._rest.size
        self._idx = idx
        self._dt = float(time_step)
        self._noise = noise_table(noise_std, seed, noise_steps, n)
        self._state_port = self.DeclareVectorInputPort("gripper_state", 2 * n)
        self.noise_std = float(noise_std)
        prerequisites = {self._state_port.ticket()}
        if self._noise is not None:
            prerequisites.add(self.time_ticket())
        self._s_port = self.DeclareVectorOutputPort("s", BasicVector(n), self._calc_s, prerequisites_of_calc=prerequisites)

    def _calc_s(self, context, output):
        q = self._state_port.Eval(context)[self._idx]
        s = q - self._rest
        if self._noise is not None:
            k = int(round(context.get_time() / self._dt)) % self._noise.shape[0]
            s = s + self._noise[k]
        output.SetFromVector(s)


def make_tactile_readout(
    pad_rest,
    pad_position_indices=None,
    noise_std: float = 0.0,
    seed: int = 0,
    time_step: float = 1e-3,
    noise_steps: int = 20000,
    n_state: int | None = None,
):
    """:class:`TactileSensor`'s readout built from Drake primitives (module docstring): a
    ``Diagram`` named "tactile" with input ``gripper_state`` (``n_state``, default twice the
    pads) and output ``s``. Same arguments and the same noise as :class:`TactileSensor`."""
    rest, idx = _check_args(pad_rest, pad_position_indices, noise_std, time_step)
    n = rest.size
    n_state = 2 * n if n_state is None else int(n_state)
    select = np.zeros((n, n_state))
    select[np.arange(n), idx] = 1.0
    noise = noise_table(noise_std, seed, noise_steps, n)
    builder = DiagramBuilder()
    pick = builder.AddNamedSystem("pad_positions", MatrixGain(select))
    sum_ = builder.AddNamedSystem("reading", Adder(2 if noise is None else 3, n))
    minus_rest = builder.AddNamedSystem("minus_rest", ConstantVectorSource(-rest))
    builder.Connect(pick.get_output_port(), sum_.get_input_port(0))
    builder.Connect(minus_rest.get_output_port(), sum_.get_input_port(1))
    if noise is not None:
        breaks = (np.arange(noise.shape[0] + 1) - 0.5) * float(time_step)
        samples = np.vstack([noise, noise[-1:]]).T
        src = builder.AddNamedSystem("noise", TrajectorySource(PiecewisePolynomial.ZeroOrderHold(breaks, samples)))
        builder.Connect(src.get_output_port(), sum_.get_input_port(2))
    builder.ExportInput(pick.get_input_port(), "gripper_state")
    builder.ExportOutput(sum_.get_output_port(), "s")
    diagram = builder.Build()
    diagram.set_name("tactile")
    return diagram
