"""What is learned from the PID data: each map's LWPR parameters, data and preparation."""


import dataclasses
from dataclasses import dataclass, field
from typing import ClassVar

from drake_tactile.config.check import NONNEGATIVE, POSITIVE, ConfigError, Rule
from drake_tactile.config.scene import MASS, MAX_OBJECT_MASS

@dataclass
class LwprParams:
    """LWPR hyper-parameters of one map (names as in drake_tactile.lwpr.LWPR; see
    shared LWPR_SPEC.md for their meaning). ``norm_in``/``norm_out`` are taken from the
    training data's ranges (the LWPR doc's advice) unless given. The defaults are this
    project's maps' settings (docs/defaults.md), not the library's reference defaults;
    every field but ``init_D_acc``, ``init_D_sensor`` and ``seed`` (LWPR's
    ``random_state``) is passed to LWPR under its own name (tests/test_learning.py)."""
    RULES: ClassVar[dict] = {
        "init_D": POSITIVE, "init_D_acc": Rule(low=0.0, open=True, sentinel=-1.0),
        "init_D_sensor": Rule(low=0.0, open=True, sentinel=-1.0), "init_alpha": POSITIVE,
        "w_gen": Rule(low=0.0, high=1.0, open=True), "w_prune": Rule(low=0.0, high=1.0), "penalty": NONNEGATIVE,
        "init_lambda": Rule(low=0.0, high=1.0), "final_lambda": Rule(low=0.0, high=1.0),
        "tau_lambda": Rule(low=0.0, high=1.0), "add_threshold": Rule(low=0.0, high=1.0), "cutoff": NONNEGATIVE,
        "n_epochs": Rule(low=1), "seed": NONNEGATIVE, "norm_in": POSITIVE, "norm_out": POSITIVE}
    """What each field may hold (:class:`Rule`, checked by :func:`check_config`)."""


    init_D: float = 300.0
    """Initial distance metric (diagonal) in the range-normalised input space."""
    init_D_acc: float = -1.0
    """init_D on the acceleration inputs (vdot); < 0: ``init_D``. Torques (and, through
    the object's inertial force, sensor values) are linear in vdot, so receptive fields
    may be wide along it (LWPR doc, tuning step 5; the paper hand-tuned widths per input)."""
    init_D_sensor: float = -1.0
    """init_D on the sensor inputs of the direct map; < 0: ``init_D``."""
    init_alpha: float = 250.0
    w_gen: float = 0.2
    w_prune: float = 1.0
    diag_only: bool = True
    update_D: bool = True
    meta: bool = False
    penalty: float = 1e-6
    init_lambda: float = 0.999
    final_lambda: float = 0.99999
    tau_lambda: float = 0.9999
    add_threshold: float = 0.5
    cutoff: float = 0.001
    n_epochs: int = 3
    seed: int = 0
    norm_in: list[float] = field(default_factory=list)
    norm_out: list[float] = field(default_factory=list)


INPUT_FILTER_HZ = {"ideal": {"torque": 0.0, "sensor": 0.0, "direct": 0.0, "direct_structured": 0.0},
                   "realistic": {"torque": 20.0, "sensor": 10.0, "direct": 10.0, "direct_structured": 10.0}}
"""The default of each map's ``learning.<kind>_input_filter_hz`` per sensing model: none for
the exact signals of the ideal model; under realistic sensing chosen on the validation
trajectories (the direct maps: docs/direct_map.md, "Realistic sensing"; the torque and sensor
maps together with the Kalman filters' matched observation, ``control.observation_filter_hz``:
docs/defaults.md, "Learning from a real robot's signals")."""


@dataclass
class LearningConfig:
    """What is learned from the PID data (paper 6.5)."""
    RULES: ClassVar[dict] = {
        "m1": MASS, "m2": Rule(low=0.0, high=MAX_OBJECT_MASS, open=True, sentinel=-1.0),
        "direct_masses": Rule(low=0.0, high=MAX_OBJECT_MASS, min_length=1),
        "torque_excited_copies": Rule(low=0, sentinel=-1), "sensor_excited_copies": Rule(low=0, sentinel=-1),
        "direct_excited_copies": Rule(low=0, sentinel=-1), "direct_structured_excited_copies": Rule(low=0, sentinel=-1),
        "direct_structured_rate_cutoff_hz": Rule(low=0.0, high=500.0),
        **{f"{kind}_input_filter_hz": Rule(low=0.0, high=250.0, sentinel=-1.0)
           for kind in ("torque", "sensor", "direct", "direct_structured")}, "direct_dagger_rounds": NONNEGATIVE,
        "direct_dagger_trials": Rule(low=1)}
    """What each field may hold (:class:`Rule`, checked by :func:`check_config`)."""


    m1: float = 0.005
    """Lighter labelled mass of the torque and sensor maps."""
    m2: float = -1.0
    """Heavier labelled mass; -1: the task's (the paper's: ball 0.03, dumbbell 0.06;
    ``TaskSpec.m2``), filled in by ``resolve``."""
    direct_masses: list[float] = field(default_factory=lambda: [round(0.005 * k, 3) for k in range(1, 13)])
    """The direct map's unlabelled contexts (paper: 0.005 ... 0.06 in steps of 0.005)."""
    torque: LwprParams = field(default_factory=lambda: LwprParams(init_D_acc=30.0, n_epochs=10))
    sensor: LwprParams = field(default_factory=lambda: LwprParams(init_D_acc=30.0, n_epochs=10))
    direct: LwprParams = field(default_factory=LwprParams)
    direct_structured: LwprParams = field(default_factory=lambda: LwprParams(init_D=30.0, init_D_acc=30.0, n_epochs=3))
    """The learned part mu_0 of the structured direct map (x -> tau - T(q) s;
    drake_tactile/structured_direct.py); init_D and n_epochs chosen on the validation
    trajectories (docs/direct_map.md)."""
    torque_excited_copies: int = -1
    """Excited copies (DataConfig.excitation) of each training trajectory added to the
    torque maps' data, per labelled mass; 0 = the paper's data alone (2 PID-tracked
    trajectories). Needed for the dynamics pathway (see ExcitationConfig). -1 = the task's
    default, chosen on its validation trajectory (``TaskSpec.excited_copies``;
    docs/defaults.md), filled in by ``experiment.resolve``."""
    sensor_excited_copies: int = -1
    """Likewise for the sensor maps."""
    direct_excited_copies: int = -1
    """Likewise for the direct map (per unlabelled context; 0 = the paper's data)."""
    direct_structured_excited_copies: int = -1
    """Likewise for the structured direct map's learned part (per unlabelled context)."""
    direct_structured_pad_damping: bool = True
    """The structured direct map's tactile term includes the pads' damping force
    (kappa s + d s_dot per pad); false: the springs alone (kappa s)."""
    direct_structured_rate_cutoff_hz: float = 0.0
    """Cutoff [Hz] of a first-order low-pass on the readings' backward difference s_dot (the
    same filter on the training data and in the loop); 0: none."""
    torque_input_filter_hz: float = -1.0
    """The torque maps' training data as a practitioner prepares them offline: > 0, the
    recorded joint positions, torques and pad readings low-passed at this cutoff forward and
    backward (zero phase, no lag), v and vdot differentiated from the filtered positions
    (dataset.offline_estimates); 0, the recorded causal samples; -1, the sensing model's
    default (:data:`INPUT_FILTER_HZ`). The recordings stay as they are; the filter is part
    of the model cache key."""
    sensor_input_filter_hz: float = -1.0
    """Likewise for the sensor maps."""
    direct_input_filter_hz: float = -1.0
    """Likewise for the direct map."""
    direct_structured_input_filter_hz: float = -1.0
    """Likewise for the structured direct map's learned part."""
    direct_dagger_rounds: int = 0
    """DAgger-style aggregation rounds of the direct map (drake_tactile/dagger.py): each
    round runs the ``direct`` strategy's closed loop with the previous round's map on the
    training trajectories under the mass schedule, adds the recorded samples (measured
    sample and pads -> measured applied torque) to the data and retrains from scratch;
    0 = the paper's map (PID data only)."""
    direct_dagger_trials: int = 1
    """Closed-loop trials per training trajectory and DAgger round (each its own seed)."""

    def excited_copies(self, kind: str) -> int:
        n = getattr(self, f"{kind}_excited_copies")
        if n < 0:
            raise ValueError(f"learning.{kind}_excited_copies must be >= 0 (or -1 for the task's default, "
                             f"filled in by experiment.resolve), got {n}")
        return int(n)

    def with_task_defaults(self, excited_copies, protocol: str = "project") -> "LearningConfig":
        """A copy with the -1 (default) excited-copy counts filled in: ``excited_copies`` (the
        task's validated defaults, ``TaskSpec.excited_copies``) under the project's protocol,
        0 (the paper's data alone) under the paper's."""
        out = dataclasses.replace(self)
        for kind, n in excited_copies.items():
            name = f"{kind}_excited_copies"
            if getattr(out, name) == -1:
                setattr(out, name, int(n) if protocol == "project" else 0)
        return out

    def input_filter(self, kind: str) -> float:
        """The resolved ``<kind>_input_filter_hz`` (a ``ValueError`` while still -1)."""
        hz = getattr(self, f"{kind}_input_filter_hz")
        if hz < 0:
            raise ValueError(f"learning.{kind}_input_filter_hz is still -1 (filled in by experiment.resolve)")
        return float(hz)


    def check(self, prefix: str = "") -> None:
        if self.m2 != -1.0 and self.m2 <= self.m1:
            raise ConfigError(f"{prefix}m2: must be above {prefix}m1 = {self.m1:g}, got {self.m2:g}")
