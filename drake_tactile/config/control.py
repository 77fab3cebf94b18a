"""The test-time controller and the model-based estimators."""


from dataclasses import dataclass, field
from typing import ClassVar

from drake_tactile.config.check import NONNEGATIVE, POSITIVE, Rule

DEFAULT_PRIOR_MASS = 0.0175
"""The estimators' prior mass where a task gives none: the middle of the ball's labelled
masses (0.005, 0.03)."""


@dataclass
class KalmanConfig:
    """Kalman mass-estimator knobs (eqs. 10-11): initial mean m0, initial variance Q0,
    transition noise Omega (paper 6.4: 1e-9)."""
    RULES: ClassVar[dict] = {"m0": Rule(low=0.0, sentinel=-1.0), "Q0": POSITIVE, "Omega": NONNEGATIVE}
    """What each field may hold (:class:`Rule`, checked by :func:`check_config`)."""


    m0: float = -1.0
    """-1: the task's prior (``TaskSpec.prior_mass``: 0.0175 for the paper's tasks)."""
    Q0: float = 1e-2
    Omega: float = 1e-9


@dataclass
class ModelBasedConfig:
    """The model-based estimators of strategies ``inertial`` (an EKF over the object's 10
    inertial parameters, systems/inertial_estimator.py) and ``tactile_physics`` (the mass
    from the pads' physics, systems/tactile_mass.py). Both start from ``control.kalman``'s
    m0 (and ``tactile_physics`` from its Q0 and Omega)."""
    RULES: ClassVar[dict] = {
        "tau_model_std": NONNEGATIVE, "iterations": Rule(low=1), "omega_mass": NONNEGATIVE,
        "omega_shape": NONNEGATIVE, "force_model_std": NONNEGATIVE, "prefilter_hz": Rule(low=0.0, sentinel=-1.0)}
    """What each field may hold (:class:`Rule`, checked by :func:`check_config`)."""


    tau_model_std: float = 1e-3
    """A floor [N m] added (in variance) to the sensing model's torque noise in the inertial
    EKF's R: the torque a rigid payload model cannot explain (pads and object moving in
    the grip; measured along the big eight with the true payload: 3e-4 to 8e-4 N m rms per
    joint, 0.03 N m in the first steps)."""
    outlier_nis: float = 16.0
    """Normalised innovation squared above which an EKF sample is down-weighted (chi^2 with
    3 degrees of freedom: 16 is its 99.9 % point); <= 0 disables."""
    iterations: int = 5
    """Most linearisation passes per EKF update (1: the plain EKF)."""
    omega_mass: float = 1e-6
    """Random-walk variance per step of alpha = log(m)/2 (1e-6: 0.2 % of the mass a step)."""
    omega_shape: float = 1e-10
    """Random-walk variance per step of the other log-Cholesky parameters."""
    force_model_std: float = 0.0
    """A floor [N] per axis added to the covariance of the pads' net force (tactile_physics)."""
    prefilter_hz: float = -1.0
    """Cutoff [Hz] of the low-pass both estimators apply to both sides of their linear
    models (tau and Y; the pads' force and b) before the update; 0 = off; -1 = half the
    sensing model's acceleration cutoff (filled in by ``resolve``) (off for the ideal model's exact acceleration,
    10 Hz for the realistic one's 20 Hz; measured on the big eight, one trial, realistic
    sensing: inertial mass nMSE 0.31 / 0.082 / 0.047 and tactile_physics 0.094 / 0.043 /
    0.023 with off / 5 Hz / 10 Hz). Averages the noise of a measured acceleration, which
    biases a regression on it towards zero mass."""



OBSERVATION_FILTER_HZ = {"ideal": 0.0, "realistic": 10.0}
"""The default ``control.observation_filter_hz`` per sensing model: off for the ideal model's exact
signals; under realistic sensing chosen on the validation trajectories (docs/defaults.md,
"Matched observations")."""


@dataclass
class ControlConfig:
    """The composite test controller (paper 6.4) and the test-time measurement noise."""
    RULES: ClassVar[dict] = {
        "feedback_fraction": Rule(low=0.0, sentinel=-1.0), "fixed_mass": NONNEGATIVE,
        "torque_model_std": NONNEGATIVE, "sensor_model_std": NONNEGATIVE, "object_loss_m": POSITIVE,
        "estimator": Rule(choices=("exact", "linearized")), "estimator_period_steps": Rule(low=1),
        "observation_filter_hz": Rule(low=0.0, high=250.0, sentinel=-1.0)}
    """What each field may hold (:class:`Rule`, checked by :func:`check_config`)."""


    feedback_fraction: float = -1.0
    """Low-gain PD as a fraction of the training PID gains; -1: the task's (the paper's: ball
    0.01, dumbbell 0.04; ``TaskSpec.feedback_fraction``), filled in by ``resolve``."""
    fixed_mass: float = 0.03
    """The wrong, fixed mass of strategy ``fixed_mass`` (paper Fig. 11)."""
    kalman: KalmanConfig = field(default_factory=KalmanConfig)
    torque_model_std: float = 0.0
    """A floor [N m] added (in variance, beside the sensing model's torque noise) to the torque maps' LWPR confidence in the Kalman
    filter's Sigma: the model error off the training manifold that LWPR's bound misses."""
    sensor_model_std: float = 0.0
    """The same floor [m] for the sensor maps."""
    object_loss_m: float = 0.01
    """A test trial whose object moves farther than this from the grasp centre [m] (at any
    step) has lost it: it is recorded as failed, not scored."""
    model_based: ModelBasedConfig = field(default_factory=ModelBasedConfig)
    """The estimators of ``inertial`` and ``tactile_physics``."""
    estimator: str = "exact"
    """The Kalman mass estimator of ``dynamics``, ``tactile`` and ``fused``: ``exact`` evaluates the
    learned map at the measured sample every step (the paper; one Python callback a step),
    ``linearized`` expands it to first order about the planned path and runs in C++
    (systems/linearized_kalman.py; several times cheaper a step)."""
    observation_filter_hz: float = -1.0
    """Cutoff f [Hz] of the matched filter of the Kalman filters of ``dynamics``, ``tactile``
    and ``fused`` (systems/matched_observation.py): the measured positions and the observation
    (torque, pads) pass through the same two first-order low-passes at f, and the sample's
    velocity and acceleration are the filtered positions' differences, so the model's side and
    the measured side of the observation lag alike and the acceleration's noise is averaged
    out; 0: off, the station's sample (positions unfiltered, velocity and acceleration lagging
    by different amounts) against the unfiltered observation (the paper's pairing); -1: the
    sensing model's default (:data:`OBSERVATION_FILTER_HZ`, filled in by ``resolve``)."""
    estimator_period_steps: int = 1
    """N: the mass estimators of ``dynamics``, ``tactile`` and ``fused`` (the exact filter), ``inertial``
    and ``tactile_physics`` update every N plant steps on the N samples since their last
    update, buffered in C++ (systems/sample_buffer.py): the per-step filter's estimate at every
    N-th step, held between (the feed-forward's estimate up to N - 1 steps old); 1: every step.
    The linearized filter runs in C++ every step and ignores it. N must keep the updates on the
    plant's grid (systems/sample_buffer.py's ``check_grid``: at 1 ms, e.g. 2, 4, 5, 8, 10, 16,
    20, 40)."""
