"""Typed configuration of every experiment knob.

Each knob lives in a dataclass with a documented default; YAML files are read with
pydrake's ``yaml_load_typed``, which rejects unknown keys, so a typo in a config file is
an error that names the key. ``load_config`` / ``dump_config`` are the only YAML entry
points; ``config_hash`` keys on-disk caches by the config that made them.
"""

import copyreg
import dataclasses
import hashlib
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import TypeVar

import yaml
from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed
from pydrake.multibody.plant import MultibodyPlantConfig

TASKS = ("ball", "dumbbell")


@dataclass
class SceneConfig:
    """The physical scene: arm, five-pad gripper and the held object (see models/sdf/).

    Units are SI (m, s, N); masses are in the paper's units (the arm weighs 0.205, the
    largest ball 0.03, see models/sdf/lwr3.sdf).
    """

    task: str = "ball"
    """``ball`` (a sphere) or ``dumbbell`` (a ball held, a second ball on a hinge)."""
    plant: MultibodyPlantConfig = field(default_factory=lambda: MultibodyPlantConfig(
        time_step=1e-3,
        contact_model="point",
        discrete_contact_approximation="sap",
        sap_near_rigid_threshold=0.0,
        use_sampled_output_ports=False,
    ))
    """The plant's settings (drake_tactile/scene.py says why each): a discrete SAP plant at
    1 ms (``plant.time_step``, also the control period), point contact,
    ``sap_near_rigid_threshold`` 0 (the default softens contact for light objects) and
    output ports that are not sampled (a latched measurement must see x_k at t_k)."""
    pad_stiffness: float = 1000.0
    """Each sensor pad's spring constant kappa [N/m] (its PD actuator's proportional gain)."""
    pad_damping: float = 3.0
    """Each pad's damping [N s/m] (the PD actuator's derivative gain)."""
    finger_preload: float = 2.0
    """Grip preload of each finger pad [N]; the palm pad gets twice this, so that the five
    preloads cancel (the fingers sit 30 deg past the equator: 4 * sin 30 deg = 2)."""
    initial_mass: float = 0.03
    """Object mass set when the scene is built (the context's default)."""
    mass_floor: float = 1e-6
    """A mass of exactly zero is singular in Drake: requested masses below this are
    raised to it (in ``scene.set_object_mass``, the only place a mass changes)."""
    settle_time: float = 0.3
    """Longest simulated time [s] the settle routine runs to bring pads and object to rest."""

    @property
    def time_step(self) -> float:
        """The plant's (and the controllers') step [s]: ``plant.time_step``."""
        return self.plant.time_step


def _plant_config_from_fields(fields: dict) -> MultibodyPlantConfig:
    return MultibodyPlantConfig(**fields)


def _reduce_plant_config(config: MultibodyPlantConfig):
    return _plant_config_from_fields, ({f.name: getattr(config, f.name) for f in type(config).__fields__},)


# pydrake's MultibodyPlantConfig does not pickle; configs cross process boundaries (worker pools).
copyreg.pickle(MultibodyPlantConfig, _reduce_plant_config)

C = TypeVar("C")


def load_config(path: str | Path, schema: type[C], *, defaults: C | None = None) -> C:
    """Reads a YAML file into ``schema``; unknown keys are an error naming them."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"config file not found: {path}")
    try:
        return yaml_load_typed(
            schema=schema, filename=str(path), defaults=defaults if defaults is not None else schema()
        )
    except (RuntimeError, ValueError, TypeError, yaml.YAMLError) as err:  # unknown keys, bad YAML, wrong types
        text = " ".join(line.strip() for line in str(err).splitlines() if line.strip()) or type(err).__name__
        raise ValueError(f"{path}: {text}") from err


def dump_config(config) -> str:
    """The config as YAML text (all fields, resolved)."""
    return yaml_dump_typed(config)


def config_hash(*configs, length: int = 16) -> str:
    """A stable hash of one or more configs (of their YAML), for cache keys."""
    text = "\n---\n".join(f"{type(c).__name__}\n{dump_config(c)}" for c in configs)
    return hashlib.sha256(text.encode()).hexdigest()[:length]


def _field_names(obj) -> set:
    """The fields of a config dataclass or of a pydrake struct (``__fields__``, e.g.
    ``MultibodyPlantConfig``); empty for anything else."""
    if dataclasses.is_dataclass(obj):
        return {f.name for f in dataclasses.fields(obj)}
    return {f.name for f in getattr(type(obj), "__fields__", ())}


def apply_override(config, assignment: str) -> None:
    """``"a.b.c=value"``: sets a (nested) dataclass field of ``config`` in place; the value
    is parsed as YAML and must have the field's type (an int for a float is accepted).
    An unknown key or a wrong type is a ``ValueError`` naming it."""

    if "=" not in assignment:
        raise ValueError(f"expected key=value, got {assignment!r}")
    key, text = assignment.split("=", 1)
    value = yaml.safe_load(text)
    obj = config
    parts = key.strip().split(".")
    for name in parts[:-1]:
        if name not in _field_names(obj):
            raise ValueError(f"unknown config key {key!r} (no field {name!r})")
        obj = getattr(obj, name)
    leaf = parts[-1]
    if leaf not in _field_names(obj):
        raise ValueError(f"unknown config key {key!r} (no field {leaf!r})")
    old = getattr(obj, leaf)
    if isinstance(old, float) and isinstance(value, int) and not isinstance(value, bool):
        value = float(value)
    if isinstance(old, float) and isinstance(value, str):  # YAML 1.1 reads "1e-12" as a string
        try:
            value = float(value)
        except ValueError:
            pass
    if old is not None and not isinstance(value, type(old)) and not (isinstance(old, list) and isinstance(value, list)):
        raise ValueError(f"{key}: expected {type(old).__name__}, got {value!r}")
    setattr(obj, leaf, value)


def apply_cli_overrides(config, assignments) -> None:
    """For command-line tools' ``--set key=value`` options: :func:`apply_override` for each;
    a bad one exits the program with its message (SystemExit)."""
    for assignment in assignments:
        try:
            apply_override(config, assignment)
        except ValueError as err:
            print(f"error: --set: {err}", file=sys.stderr)
            raise SystemExit(2) from None


def add_config_arguments(parser) -> None:
    """The command-line tools' one config convention: ``--config FILE.yaml`` (an
    ``ExperimentConfig``) then ``--set key=value`` overrides (repeatable)."""
    parser.add_argument("--config", help="YAML file of ExperimentConfig (unknown keys are errors)")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="override a config field (dotted path, value parsed as YAML; repeatable)")


def config_from_args(args, task: str | None = None):
    """The ``ExperimentConfig`` of :func:`add_config_arguments`' options: the file (or the
    defaults), ``task`` if given, then the ``--set`` overrides. A missing or invalid file or
    a bad override exits with a one-line message on stderr and exit code 2."""
    config = ExperimentConfig()
    if getattr(args, "config", None):
        try:
            config = load_config(args.config, ExperimentConfig)
        except (FileNotFoundError, ValueError) as err:
            print(f"error: --config: {err}", file=sys.stderr)
            raise SystemExit(2) from None
    if task is not None:
        config.task = task
    apply_cli_overrides(config, getattr(args, "set", []) or [])
    return config


def replace(config: C, **changes) -> C:
    """``dataclasses.replace`` re-exported for convenience."""
    return dataclasses.replace(config, **changes)


__all__ = ["TASKS", "SceneConfig", "load_config", "dump_config", "config_hash", "apply_override", "apply_cli_overrides",
           "add_config_arguments", "config_from_args", "replace", "field"]


# ---------------------------------------------------------------------------------------
# Trajectories, PID training control and data collection (drake_tactile/trajectories.py,
# drake_tactile/data.py).
# ---------------------------------------------------------------------------------------


@dataclass
class EightConfig:
    """The ball task's figure-8 (paper Fig. 1) in the vertical plane x = center[0], in front
    of the robot: y = s W sin(2u), z = center[2] + s H sin(u) for size scale s, u one turn.
    The big eight (s = 1) is 2W wide and 2H tall; the motion starts and ends at the lowest
    point (u = -pi/2), so the peak of the speed profile falls on the top lobe's tip, the
    sharpest turn (largest hand acceleration)."""

    center: list[float] = field(default_factory=lambda: [0.55, 0.0, 0.55])
    """Centre (crossing point) of the eight in world coordinates [m]."""
    half_width: float = 0.07
    """W: half the width (lateral, world y) of the big eight [m]."""
    half_height: float = 0.36
    """H: half the height (world z) of the big eight [m]."""
    start_phase: float = -1.5707963267948966
    """Curve parameter u where the motion starts and ends (-pi/2: the bottom tip)."""


@dataclass
class LineConfig:
    """The dumbbell task's horizontal line (paper Fig. 5/13): the hand swings along world x,
    x = x_center + A sin(phi), phi from 0 to 2 pi periods, at lateral offset y and height z.
    Along x at y = 0.2 the line lies within 15-30 deg of the arm's vertical plane, so the
    hand's acceleration swings the dumbbell about its hinge (the grasp frame's +y, parallel
    to the pitch axes)."""

    x_center: float = 0.55
    """Centre of the swing along world x [m]."""
    y: float = 0.2
    """Lateral offset of the line (world y) [m]."""
    amplitude: float = 0.2
    """A: half the swing's length [m]."""
    periods: float = 2.0
    """Swing periods during the motion."""


@dataclass
class TrajectoryConfig:
    """Desired hand paths, their timing, and the inverse kinematics (trajectories.py).

    A trajectory is named by a number: for the ball task the size scale of the big eight
    (0.9, 0.95, 1.0 in the paper; any scale the workspace allows works), for the dumbbell
    task the height z of the line [m]. Names 'small'/'medium'/'big' and 'low'/'middle'/'high'
    are the paper's three."""

    time_step: float = 1e-3
    """Control step [s] of the planned joint trajectory; must equal ``scene.plant.time_step``
    (``experiment.resolve`` checks)."""
    motion_steps: int = 5000
    """Steps of motion (one eight, or the swing's periods) [paper: 5000]."""
    ball_hold_steps: int = 0
    """Steps of holding still after the figure-8."""
    dumbbell_hold_steps: int = 1000
    """Steps of holding still after the swing [paper: 1000]."""
    eight: EightConfig = field(default_factory=EightConfig)
    line: LineConfig = field(default_factory=LineConfig)
    ball_sizes: list[float] = field(default_factory=lambda: [0.9, 0.95, 1.0])
    """The ball task's three trajectories (small, medium, big eight)."""
    dumbbell_heights: list[float] = field(default_factory=lambda: [0.45, 0.55, 0.65])
    """The dumbbell task's three trajectories: line heights z [m] (low, middle, high)."""
    ik_tolerance: float = 1e-9
    """Damped-least-squares IK stops when the hand position error is below this [m];
    a point not reached within 1e-6 m is an error."""
    ik_damping: float = 1e-6
    """lambda^2 of the damped least squares step dq = J^T (J J^T + lambda^2 I)^-1 e."""
    ik_max_iterations: int = 200
    """Iterations allowed per point."""
    elbow_guess: list[float] = field(default_factory=lambda: [0.0, 0.2, 1.6])
    """Initial guess of the first point's IK: the elbow-bent (q_elbow > 0, elbow above the
    shoulder-hand line) branch; later points warm-start from their predecessor."""
    reach_margin: float = 0.03
    """A hand point must lie in [|L1 - L2| + margin, L1 + L2 - margin] from the shoulder
    (L1 upper arm, L2 elbow to grasp centre) [m]: the straight and folded arm are singular."""
    min_elbow_angle: float = 0.1
    """|q_elbow| must stay above this [rad] (away from the straight-arm singularity)."""


@dataclass
class PidConfig:
    """Drake ``PidController`` gains on the three active joints (yaw, shoulder, elbow), used
    to record the training data (paper 6.4: P gain high enough to follow the paths; I
    initialised to hold the arm against gravity, otherwise negligible). The composite test
    controller uses 1 % (ball) / 4 % (dumbbell) of kp and kd.

    Chosen for the light arm (0.205 + up to 0.06 object): kp = 2000 N m/rad (joint natural
    frequencies ~ 200-600 rad/s); kd = 3 N m s/rad damps it while keeping kd dt / I_min below
    the explicit-discretisation limit 2 at dt = 1 ms (kd = 6 chattered with the heavy
    dumbbell: period-2 torque oscillation of +-20 N m); ki = 50 N m/(rad s). Measured hand
    tracking (grasp-frame origin) on the full paths: RMSE 0.02-0.1 mm, max < 0.3 mm at
    m = 0.005 ... 0.06 (bound tested: RMSE < 1 mm, max < 2 mm; tests/test_pid.py)."""

    kp: list[float] = field(default_factory=lambda: [2000.0, 2000.0, 2000.0])
    """Proportional gains [N m/rad]."""
    ki: list[float] = field(default_factory=lambda: [50.0, 50.0, 50.0])
    """Integral gains [N m/(rad s)]; the integral starts at tau_hold / ki."""
    kd: list[float] = field(default_factory=lambda: [3.0, 3.0, 3.0])
    """Derivative gains [N m s/rad]."""


@dataclass
class ExcitationConfig:
    """Persistent excitation of training trajectories (beyond the paper; data.py,
    trajectories.excited_trajectory).

    An excited copy of a training trajectory adds to every joint a smooth multisine,
    sum_f (acc / (2 pi f)^2) sin(2 pi f t + phase), faded in and out over ``ramp_s`` (so the
    motion still starts and ends at rest); joint j uses the frequencies times
    (1 + joint_spread j), phases are seeded. With the paper's data alone (two PID-tracked
    eights) the joint acceleration is almost a function of (q, v), so a learned torque map
    cannot tell the arm's inertia apart (measured: its d tau / d vdot is 0.4-16 % of Drake's
    mass matrix) and the torque-based mass estimate destabilises the composite loop.
    The high frequencies keep the copies within ~2 mrad of the path in q while their
    accelerations vary by several rad/s^2."""

    acc: float = 2.0
    """Acceleration amplitude of each sine [rad/s^2]."""
    freqs_hz: list[float] = field(default_factory=lambda: [4.1, 5.3, 6.7])
    """Sine frequencies [Hz] (of joint 0; see joint_spread)."""
    joint_spread: float = 0.13
    """Joint j's frequencies are freqs_hz * (1 + joint_spread * j) (decorrelates joints)."""
    ramp_s: float = 0.3
    """Fade-in and fade-out time (sin^2 window) [s]."""
    seed: int = 0
    """Seed of the phases (with the copy index and the trajectory)."""


@dataclass
class DataConfig:
    """Training-data collection under PID control (data.py, paper 6.5)."""

    max_steps: int = 0
    """If > 0, simulate only the first max_steps steps of each trajectory (short test runs
    at the real speed); 0 = the whole trajectory."""
    workers: int = 2
    """Parallel worker processes (the machine has 2 cores)."""
    excitation: ExcitationConfig = field(default_factory=ExcitationConfig)
    """The signal of excited trajectory copies (how many a map uses: LearningConfig)."""

__all__ += ["EightConfig", "LineConfig", "TrajectoryConfig", "PidConfig", "ExcitationConfig", "DataConfig"]


@dataclass
class SensingConfig:
    """How the station measures the robot (drake_tactile/sensing.py); the same model and
    parameters serve training data and test trials, and they key the data cache.

    ``model`` chooses the default of every field left at -1: ``ideal`` (the paper's
    simulated robot: exact joint positions, velocities and step accelerations; white torque
    and pad noise) or ``realistic`` (a real arm of the LWR-III class: quantised, noisy
    encoders; velocity and acceleration by causal filtered finite differences, so noisy and
    lagging; joint torque sensors with noise and a per-trial bias; pads with noise and a
    slow random-walk drift). An explicitly set field wins in either model. The README's
    "Sensing" section gives each realistic default's source.
    """

    model: str = "ideal"
    """``ideal`` or ``realistic``."""
    encoder_resolution_rad: float = -1.0
    """Joint position quantisation step [rad]; 0 = none (ideal). Realistic: 0.01 deg, the
    LWR-III's link-side joint position sensor."""
    encoder_noise_std_rad: float = -1.0
    """White noise on the joint positions before quantisation [rad]; ideal 0."""
    velocity_cutoff_hz: float = -1.0
    """Cutoff of the first-order low-pass on the backward difference of the measured
    positions that gives the velocity [Hz]; 0 = the exact velocity (ideal)."""
    acceleration_cutoff_hz: float = -1.0
    """Cutoff of the low-pass on the backward difference of the measured velocity that gives
    the step acceleration [Hz]; 0 = the exact step acceleration (v_{k+1} - v_k)/dt (ideal)."""
    torque_noise_std: float = -1.0
    """White noise of the joint torque sensors [N m]; ideal 1e-4."""
    torque_bias_std: float = -1.0
    """Std of each torque sensor's constant offset, drawn per trial from its seed [N m];
    ideal 0."""
    tactile_noise_std: float = -1.0
    """White noise of each pad reading [m] (kappa times it is a force); ideal 1e-6."""
    tactile_drift_std: float = -1.0
    """Random-walk drift of each pad reading [m / sqrt(s)]; ideal 0."""
    joint_noise_scale: float = 1.0
    """Multiplies every joint-side noise level (encoder noise and resolution, torque noise
    and bias): 1 = the model's values (for noise studies)."""
    tactile_noise_scale: float = 1.0
    """Multiplies the pads' noise and drift."""


@dataclass
class DisturbanceConfig:
    """An external force pushing the held object (station input ``object.external_force``,
    a world-frame force at the held body's centre): ``force_N`` from ``start_s`` for
    ``duration_s`` seconds of a test trial, zero otherwise (and by default)."""

    force_N: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    start_s: float = 0.0
    duration_s: float = 0.0

    def active(self) -> bool:
        return self.duration_s > 0 and any(f != 0.0 for f in self.force_N)


__all__ += ["SensingConfig", "DisturbanceConfig"]


# ---------------------------------------------------------------------------------------
# Test-time control, learning and experiments (strategies.py, experiment.py).
# ---------------------------------------------------------------------------------------


@dataclass
class KalmanConfig:
    """Kalman mass-estimator knobs (eqs. 10-11): initial mean m0, initial variance Q0,
    transition noise Omega (paper 6.4: 1e-9)."""

    m0: float = 0.0175
    Q0: float = 1e-2
    Omega: float = 1e-9


@dataclass
class ModelBasedConfig:
    """The model-based estimators of strategies ``inertial`` (an EKF over the object's 10
    inertial parameters, systems/inertial_estimator.py) and ``tactile_physics`` (the mass
    from the pads' physics, systems/tactile_mass.py). Both start from ``control.kalman``'s
    m0 (and ``tactile_physics`` from its Q0 and Omega)."""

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
    sensing model's acceleration cutoff (off for the ideal model's exact acceleration,
    10 Hz for the realistic one's 20 Hz; measured on the big eight, one trial, realistic
    sensing: inertial mass nMSE 0.31 / 0.082 / 0.047 and tactile_physics 0.094 / 0.043 /
    0.023 with off / 5 Hz / 10 Hz). Averages the noise of a measured acceleration, which
    biases a regression on it towards zero mass."""

    def prefilter_for(self, acceleration_cutoff_hz: float) -> float:
        if self.prefilter_hz >= 0:
            return self.prefilter_hz
        return 0.5 * acceleration_cutoff_hz


@dataclass
class ControlConfig:
    """The composite test controller (paper 6.4) and the test-time measurement noise."""

    feedback_fraction: float = -1.0
    """Low-gain PD as a fraction of the training PID gains; < 0 means the paper's value for
    the task: 0.01 (ball), 0.04 (dumbbell)."""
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
    """The Kalman mass estimator of ``dynamics`` and ``tactile``: ``exact`` evaluates the
    learned map at the measured sample every step (the paper; one Python callback a step),
    ``linearized`` expands it to first order about the planned path and runs in C++
    (systems/linearized_kalman.py; several times cheaper a step)."""

    def feedback_fraction_for(self, task: str) -> float:
        if self.feedback_fraction >= 0:
            return self.feedback_fraction
        return {"ball": 0.01, "dumbbell": 0.04}[task]


@dataclass
class LwprParams:
    """LWPR hyper-parameters of one map (names as in drake_tactile.lwpr.LWPR; see
    shared LWPR_SPEC.md for their meaning). ``norm_in``/``norm_out`` are taken from the
    training data's ranges (the LWPR doc's advice) unless given."""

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


EXCITED_COPIES = {"torque": {"ball": 2, "dumbbell": 4}, "sensor": {"ball": 2, "dumbbell": 4},
                  "direct": {"ball": 1, "dumbbell": 0}}
"""Excited copies per training trajectory (per labelled mass or context) of each map, per
task, chosen on the task's validation trajectory (``split: validation``; torque and sensor
maps among 0, 1, 2, 4, the direct map among 0, 1, 2 (ball) and 0, 1 (dumbbell); README
"Defaults")."""


@dataclass
class LearningConfig:
    """What is learned from the PID data (paper 6.5)."""

    m1: float = 0.005
    """Lighter labelled mass of the torque and sensor maps."""
    m2: float = -1.0
    """Heavier labelled mass; < 0: the task's paper value (ball 0.03, dumbbell 0.06)."""
    direct_masses: list[float] = field(default_factory=lambda: [round(0.005 * k, 3) for k in range(1, 13)])
    """The direct map's unlabelled contexts (paper: 0.005 ... 0.06 in steps of 0.005)."""
    torque: LwprParams = field(default_factory=lambda: LwprParams(init_D_acc=30.0, n_epochs=10))
    sensor: LwprParams = field(default_factory=lambda: LwprParams(init_D_acc=30.0, n_epochs=10))
    direct: LwprParams = field(default_factory=LwprParams)
    torque_excited_copies: int = -1
    """Excited copies (DataConfig.excitation) of each training trajectory added to the
    torque maps' data, per labelled mass; 0 = the paper's data alone (2 PID-tracked
    trajectories). Needed for the dynamics pathway (see ExcitationConfig). -1 = the task's
    default, chosen on its validation trajectory (:data:`EXCITED_COPIES`; README
    "Defaults"), filled in by ``experiment.resolve``."""
    sensor_excited_copies: int = -1
    """Likewise for the sensor maps."""
    direct_excited_copies: int = -1
    """Likewise for the direct map (per unlabelled context; 0 = the paper's data)."""
    direct_dagger_rounds: int = 0
    """DAgger-style aggregation rounds of the direct map (drake_tactile/dagger.py): each
    round runs the ``direct`` strategy's closed loop with the previous round's map on the
    training trajectories under the mass schedule, adds the recorded samples (measured
    sample and pads -> measured applied torque) to the data and retrains from scratch;
    0 = the paper's map (PID data only)."""
    direct_dagger_trials: int = 1
    """Closed-loop trials per training trajectory and DAgger round (each its own seed)."""

    def excited_copies(self, kind: str) -> int:
        n = {"torque": self.torque_excited_copies, "sensor": self.sensor_excited_copies,
             "direct": self.direct_excited_copies}[kind]
        if n < 0:
            raise ValueError(f"learning.{kind}_excited_copies must be >= 0 (or -1 for the task's default, "
                             f"filled in by experiment.resolve), got {n}")
        return int(n)

    def with_task_defaults(self, task: str) -> "LearningConfig":
        """A copy with the -1 (task default) excited-copy counts filled in."""
        out = dataclasses.replace(self)
        for kind, per_task in EXCITED_COPIES.items():
            name = f"{kind}_excited_copies"
            if getattr(out, name) == -1:
                setattr(out, name, per_task[task])
        return out

    def m2_for(self, task: str) -> float:
        return self.m2 if self.m2 > 0 else {"ball": 0.03, "dumbbell": 0.06}[task]


@dataclass
class MassScheduleConfig:
    """The true object mass during a test trial (applied between 1 ms steps).

    kind ``linear``: from ``start`` to ``end`` over the trial (default: the task's paper
    schedule, ball 0.03 -> 0, dumbbell 0 -> 0.06; set start/end >= 0 to override);
    ``sine``: start + amplitude sin(2 pi t / period); ``steps``: ``values[i]`` from
    ``times[i]`` [s] on (``values[0]`` before ``times[0]``)."""

    kind: str = "linear"
    start: float = -1.0
    end: float = -1.0
    amplitude: float = 0.01
    period: float = 2.0
    times: list[float] = field(default_factory=list)
    values: list[float] = field(default_factory=list)


@dataclass
class ExperimentConfig:
    """One whole experiment (``experiments/run_diagram.py``)."""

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
    task's default (trajectories.VALIDATION_TRAJECTORIES: ball 0.925, dumbbell 0.5). Their
    PID data give the regression's whole-trajectory nMSE; ``split: validation`` runs the
    trials on them."""
    split: str = "test"
    """Which trajectories the trials run on: ``test`` (test_trajectories) or ``validation``
    (validation_trajectories)."""
    test_steps: int = 0
    """If > 0, run only this many steps of each test trial (--quick)."""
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


__all__ += ["KalmanConfig", "ModelBasedConfig", "ControlConfig", "LwprParams", "LearningConfig", "MassScheduleConfig", "ExperimentConfig"]
