"""Datasets: the recordings of each mass context concatenated, and the paper's split.

Dataset: :func:`load_dataset` concatenates a context's trajectories (ball: 2 x 5000 =
10000 points; dumbbell: 2 x 6000 = 12000); :func:`split_alternate` is the paper's split
(every second point trains, the others test). Beyond the paper, a dataset may add
``copies`` excited copies of each trajectory (:func:`drake_tactile.data.trial_trajectory`,
``config.ExcitationConfig``): the same PID recording on the path plus a small smooth
multisine, so that the acceleration varies independently of (q, v).
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from drake_tactile.data import CollectionConfigs, check_mass, collect
from drake_tactile.datafile import ARRAYS, load_trial
from drake_tactile.trajectories import parse_trajectory, training_trajectories


@dataclass
class Dataset:
    """Per mass context, the concatenation of its trajectories' samples."""

    task: str
    masses: list[float]
    trajectories: list[float]
    contexts: list[dict]
    """contexts[i]: the arrays (:data:`ARRAYS`) of masses[i], its trials concatenated."""
    paths: list[Path]
    """Trial files, mass-major, then trajectory, then excitation copy."""
    copies: int = 0
    """Excited copies per trajectory (0: the paper's data)."""
    plain: list | None = None
    """plain[i]: bool mask of context i's samples that come from the task's own trajectories
    (not from an excited copy)."""
    digests: list | None = None
    """sha256 of each file in ``paths`` (the ``npz_sha256`` :func:`load_trial` verified);
    None: computed from the files on demand."""
    input_filter_hz: float = 0.0
    """> 0: the arrays are the offline zero-phase estimates of :func:`offline_estimates`, not
    the recorded causal ones."""

    @property
    def input_key(self) -> str:
        """What a model cache key adds for the inputs' preparation ("" for the recorded ones)."""
        return "" if self.input_filter_hz == 0 else f"\noffline filter {self.input_filter_hz!r} Hz zero-phase, q tau s"

    def context_paths(self, i: int) -> list[Path]:
        n = len(self.trajectories) * (self.copies + 1)
        return self.paths[i * n:(i + 1) * n]

    def file_digests(self) -> list[str]:
        """sha256 of every file in ``paths`` (the model cache's key)."""
        if self.digests is None:
            self.digests = [hashlib.sha256(Path(p).read_bytes()).hexdigest() for p in self.paths]
        return list(self.digests)

    def context_digests(self, i: int) -> list[str]:
        n = len(self.trajectories) * (self.copies + 1)
        return self.file_digests()[i * n:(i + 1) * n]

    def x(self, i: int) -> np.ndarray:
        """Regression input (q, v, vdot) of context i, (N, 9)."""
        c = self.contexts[i]
        return np.hstack([c["q"], c["v"], c["vdot"]])

    def xs(self, i: int) -> np.ndarray:
        """Sensor-augmented input (q, v, vdot, s) of context i, (N, 14)."""
        return np.hstack([self.x(i), self.contexts[i]["s"]])


def zero_phase_lowpass(x: np.ndarray, time_step: float, cutoff_hz: float) -> np.ndarray:
    """``x`` (n, ...) through a 2nd-order Butterworth low-pass at ``cutoff_hz``, run forward
    and backward along axis 0 (zero phase: no lag; gain 1 / (1 + (f / f_c)^4))."""
    from scipy.signal import butter, filtfilt

    x = np.asarray(x, dtype=float)
    b, a = butter(2, cutoff_hz, fs=1.0 / time_step)
    return filtfilt(b, a, x, axis=0, padtype="odd", padlen=min(len(x) - 1, 3 * int(1.0 / (cutoff_hz * time_step))))


def offline_estimates(recording: dict, time_step: float, cutoff_hz: float) -> dict:
    """A recording's arrays as a practitioner prepares training data offline: the measured
    joint positions, the measured torque and the pad readings through the same
    :func:`zero_phase_lowpass` (both sides of every map alike), v by central differences of
    the filtered q and vdot by the step's forward difference (vdot_k = (v_{k+1} - v_k) / dt,
    the convention of the recorded sample). The recording on disk is left as it is."""
    out = dict(recording)
    q = zero_phase_lowpass(recording["q"], time_step, cutoff_hz)
    v = np.gradient(q, time_step, axis=0)
    vdot = np.empty_like(v)
    vdot[:-1] = (v[1:] - v[:-1]) / time_step
    vdot[-1] = vdot[-2]
    out.update(q=q, v=v, vdot=vdot, tau=zero_phase_lowpass(recording["tau"], time_step, cutoff_hz),
               s=zero_phase_lowpass(recording["s"], time_step, cutoff_hz))
    return out


def load_dataset(task: str, masses, trajectories=None, configs: CollectionConfigs | None = None, *,
                 copies: int = 0, cache_dir=None, progress: bool = True, input_filter_hz: float = 0.0,
                 pool=None) -> Dataset:
    """Collects (cached) and loads the data of ``masses`` x ``trajectories`` x (the
    trajectory and its ``copies`` excited copies; the uncached ones recorded on ``pool``).
    ``input_filter_hz`` > 0: every recording prepared by :func:`offline_estimates`."""
    configs = configs or CollectionConfigs()
    masses = [check_mass(m) for m in masses]
    if trajectories is None:
        trajectories = training_trajectories(task, configs.trajectory)
    trajectories = [parse_trajectory(task, tr, configs.trajectory) for tr in trajectories]
    paths = collect(task, masses, trajectories, configs, copies=copies, cache_dir=cache_dir, progress=progress,
                    pool=pool)
    contexts, plain, digests = [], [], []
    per_context = len(trajectories) * (copies + 1)
    for i in range(len(masses)):
        records = [load_trial(p) for p in paths[i * per_context:(i + 1) * per_context]]
        parts = [r[0] for r in records]
        if input_filter_hz > 0:
            parts = [offline_estimates(p, configs.trajectory.time_step, input_filter_hz) for p in parts]
        digests += [r[1]["npz_sha256"] for r in records]
        contexts.append({k: np.concatenate([p[k] for p in parts]) for k in ARRAYS})
        plain.append(np.concatenate([np.full(len(p["t"]), j % (copies + 1) == 0) for j, p in enumerate(parts)]))
    return Dataset(task, masses, trajectories, contexts, paths, copies, plain, digests, float(input_filter_hz))


def split_alternate(arrays: dict) -> tuple[dict, dict]:
    """The paper's split (6.5): even-indexed points train, odd-indexed points test."""
    return ({k: np.asarray(a)[0::2] for k, a in arrays.items()},
            {k: np.asarray(a)[1::2] for k, a in arrays.items()})
