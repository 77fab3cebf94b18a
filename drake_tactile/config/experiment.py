"""One whole experiment's config: the task, the strategies, the trials and every part's config."""


from dataclasses import dataclass, field
from typing import ClassVar

from drake_tactile.config.check import NONNEGATIVE, POSITIVE, ConfigError, FINITE, Rule
from drake_tactile.config.control import ControlConfig
from drake_tactile.config.learning import LearningConfig
from drake_tactile.config.motion import DataConfig, PidConfig, TrajectoryConfig
from drake_tactile.config.scene import MAX_OBJECT_MASS, SceneConfig

MAX_TRIALS = 1000
MAX_BATCH = 64
DEFAULT_BATCH = 4
"""ExperimentConfig.batch's default (benchmarks/batch_cost.py: docs/speed.md, "Batched trials")."""
"""The most trials per (strategy, trajectory) a config may ask for: 1000 trials of one are
~1.5 h of one core's plant steps at the paper's lengths; replicates of more belong in a
sweep over seeds (experiments/sweep.py --seeds)."""
from drake_tactile.config.sensing import DisturbanceConfig, SensingConfig

@dataclass
class MassScheduleConfig:
    """The true object mass during a test trial (applied between 1 ms steps).

    kind ``linear``: from ``start`` to ``end`` over the trial (default: the task's paper
    schedule, ball 0.03 -> 0, dumbbell 0 -> 0.06; set start/end >= 0 to override);
    ``sine``: start + amplitude sin(2 pi t / period); ``steps``: ``values[i]`` from
    ``times[i]`` [s] on (``values[0]`` before ``times[0]``)."""
    RULES: ClassVar[dict] = {
        "kind": Rule(choices=("linear", "sine", "steps")), "start": Rule(low=0.0, high=MAX_OBJECT_MASS, sentinel=-1.0),
        "end": Rule(low=0.0, high=MAX_OBJECT_MASS, sentinel=-1.0), "amplitude": Rule(low=0.0, high=MAX_OBJECT_MASS),
        "period": POSITIVE, "times": NONNEGATIVE, "values": Rule(low=0.0, high=MAX_OBJECT_MASS),
        "shift_scale": Rule(low=0.0, high=1.0)}
    """What each field may hold (:class:`Rule`, checked by :func:`check_config`)."""


    kind: str = "linear"
    start: float = -1.0
    """-1: the task's default (linear) or 0.015 (sine)."""
    end: float = -1.0
    """-1: the task's default (linear)."""
    amplitude: float = 0.01
    period: float = 2.0
    times: list[float] = field(default_factory=list)
    values: list[float] = field(default_factory=list)
    shift_scale: float = 1.0
    """For a task whose mass distribution moves: its weight's schedule scaled by this (0 holds
    the weight at the centre: the object is then a ball)."""

    def check(self, prefix: str = "") -> None:
        if self.kind == "steps":
            if not self.values or len(self.values) != len(self.times) + 1:
                raise ConfigError(f"{prefix}values: schedule kind 'steps' needs len(values) == len(times) + 1, "
                                  f"got {len(self.values)} values and {len(self.times)} times")
            if any(b <= a for a, b in zip(self.times, self.times[1:])):
                raise ConfigError(f"{prefix}times: must increase, got {self.times}")


@dataclass
class ExperimentConfig:
    """One whole experiment (``experiments/run_diagram.py``)."""
    RULES: ClassVar[dict] = {
        "trials": Rule(low=1, high=MAX_TRIALS), "seed": NONNEGATIVE,
        "test_trajectories": FINITE, "training_trajectories": FINITE, "validation_trajectories": FINITE,
        "split": Rule(choices=("test", "validation")), "protocol": Rule(choices=("project", "paper")),
        "test_steps": NONNEGATIVE, "batch": Rule(low=1, high=MAX_BATCH)}
    """What each field may hold (:class:`Rule`, checked by :func:`check_config`)."""


    task: str = "ball"
    strategies: list[str] = field(default_factory=list)
    """Strategies to test; empty: all that apply to the task."""
    trials: int = 3
    """Trials per (strategy, trajectory), differing in the measurement-noise seed."""
    seed: int = 0
    """The experiment's one random seed: test trial k's sensor noise is seeded with
    seed * 1000 + k, each recorded training trial's with a hash of seed and the trial's key
    (so another seed is a whole new replicate: new data, new maps). The excitation phases
    (``data.excitation.seed``) and LWPR's shuffling (``learning.*.seed``) are parts of the
    excitation signal's and the learner's definitions, not noise."""
    test_trajectories: list[float] = field(default_factory=list)
    """Empty: the task's three (ball sizes / dumbbell heights)."""
    training_trajectories: list[float] = field(default_factory=list)
    """Empty: the two extremal ones of the task's three."""
    validation_trajectories: list[float] = field(default_factory=list)
    """Trajectories for tuning, neither training nor test (a clash is an error). Empty: the
    task's default (``TaskSpec.validation``: ball 0.925, dumbbell 0.5). Their
    PID data give the regression's whole-trajectory nMSE; ``split: validation`` runs the
    trials on them."""
    split: str = "test"
    """Which trajectories the trials run on: ``test`` (test_trajectories) or ``validation``
    (validation_trajectories)."""
    protocol: str = "project"
    """How the learned maps' training data are made where their ``*_excited_copies`` are left
    at -1: ``project`` (the defaults chosen on validation, ``TaskSpec.excited_copies``) or
    ``paper`` (the paper's protocol: PID data on the two extremal trajectories alone, no
    excited copies). Explicit counts win in either."""
    test_steps: int = 0
    """If > 0, run only this many steps of each test trial (--quick)."""
    batch: int = DEFAULT_BATCH
    """Test trials of one strategy stepped together in one plant and one simulator
    (drake_tactile/rig.py's batched rig; the pool's unit of work); 1: one trial at a time.
    The default is the measured best throughput per core (docs/speed.md, "Batched trials")."""
    scene: SceneConfig = field(default_factory=SceneConfig)
    trajectory: TrajectoryConfig = field(default_factory=TrajectoryConfig)
    pid: PidConfig = field(default_factory=PidConfig)
    data: DataConfig = field(default_factory=DataConfig)
    learning: LearningConfig = field(default_factory=LearningConfig)
    control: ControlConfig = field(default_factory=ControlConfig)
    schedule: MassScheduleConfig = field(default_factory=MassScheduleConfig)
    sensing: SensingConfig = field(default_factory=SensingConfig)
    """The station's measurement model, for training data and test trials alike."""
    disturbance: DisturbanceConfig = field(default_factory=DisturbanceConfig)
    """An external push on the held object during test trials (none by default)."""
