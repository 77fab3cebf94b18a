"""Typed configuration of every experiment knob.

Each knob lives in a dataclass with a documented default; YAML files are read with
pydrake's ``yaml_load_typed``, which rejects unknown keys, so a typo in a config file is
an error that names the key. ``load_config`` / ``dump_config`` are the only YAML entry
points; ``config_hash`` keys on-disk caches by the config that made them.
"""

import copyreg
import dataclasses
import hashlib
import math
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import ClassVar, TypeVar

import yaml
from drake_tactile.errors import InputError
from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed
from pydrake.multibody.plant import MultibodyPlantConfig


class ConfigError(InputError):
    """A config value that is not allowed; the message names its dotted key (exit 2 in the
    tools)."""


@dataclass(frozen=True)
class Rule:
    """What a config field may hold, beyond its type (checked by :func:`check_config`).

    Numbers (and each item of a list of numbers) must be finite and within ``low``/``high``
    (``open`` makes both bounds strict); ``sentinel`` is one extra value that means "the
    default for the task or model" (documented with the field); ``choices`` the allowed
    strings (or items); ``length`` / ``min_length`` a list's size."""

    low: float | None = None
    high: float | None = None
    open: bool = False
    sentinel: float | None = None
    choices: tuple | None = None
    length: int | None = None
    min_length: int = 0

    def describe(self) -> str:
        parts = []
        if self.choices is not None:
            parts.append("one of " + ", ".join(map(str, self.choices)))
        if self.low is not None and self.high is not None:
            parts.append(f"in {'(' if self.open else '['}{self.low:g}, {self.high:g}{')' if self.open else ']'}")
        elif self.low is not None:
            parts.append(f"{'>' if self.open else '>='} {self.low:g}")
        elif self.high is not None:
            parts.append(f"{'<' if self.open else '<='} {self.high:g}")
        text = " and ".join(parts) or "finite"
        if self.sentinel is not None:
            text += f" (or {self.sentinel:g} for the default)"
        return text

    def admits(self, v) -> bool:
        if self.choices is not None and v not in self.choices:
            return False
        if isinstance(v, str):
            return True
        if self.sentinel is not None and v == self.sentinel:
            return True
        if not math.isfinite(v):
            return False
        if self.low is not None and (v <= self.low if self.open else v < self.low):
            return False
        if self.high is not None and (v >= self.high if self.open else v > self.high):
            return False
        return True


POSITIVE = Rule(low=0.0, open=True)
NONNEGATIVE = Rule(low=0.0)
FRACTION = Rule(low=0.0, high=1.0)
FINITE = Rule()


def _type_name(t) -> str:
    return getattr(t, "__name__", str(t))


def _check_scalar(key: str, t, value, rule: Rule | None):
    """The value of a scalar field (bool, int, float or str) checked, an int given for a float
    made a float; else :class:`ConfigError` naming ``key``."""
    if t is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{key}: expected true or false, got {value!r}")
    elif t is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{key}: expected an integer, got {value!r}")
    elif t is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{key}: expected a number, got {value!r}")
        value = float(value)
        if not math.isfinite(value) and not (rule is not None and rule.sentinel is not None
                                             and value == rule.sentinel):
            raise ConfigError(f"{key}: must be finite, got {value!r}")
    elif t is str:
        if not isinstance(value, str):
            raise ConfigError(f"{key}: expected a string, got {value!r}")
    if rule is not None and not rule.admits(value):
        raise ConfigError(f"{key}: must be {rule.describe()}, got {value!r}")
    return value


def check_config(config, prefix: str = "") -> None:
    """Checks every field of a config dataclass and its nested configs, in place: types (list
    items included; an int given for a float becomes a float), finiteness and the class's
    ``RULES`` (:class:`Rule`). The first violation is a :class:`ConfigError` naming its
    dotted key. ``MultibodyPlantConfig`` is checked by building a plant with it (Drake's own
    validation)."""
    if isinstance(config, MultibodyPlantConfig):
        _check_plant_config(config, prefix)
        return
    hints = typing.get_type_hints(type(config))
    rules = getattr(type(config), "RULES", {})
    for f in dataclasses.fields(config):
        key = f"{prefix}{f.name}"
        t, value, rule = hints[f.name], getattr(config, f.name), rules.get(f.name)
        if typing.get_origin(t) is list:
            (item_t,) = typing.get_args(t)
            if not isinstance(value, list):
                raise ConfigError(f"{key}: expected a list of {_type_name(item_t)}, got {value!r}")
            if rule is not None and rule.length is not None and len(value) != rule.length:
                raise ConfigError(f"{key}: expected {rule.length} items, got {len(value)}: {value!r}")
            if rule is not None and len(value) < rule.min_length:
                raise ConfigError(f"{key}: expected at least {rule.min_length} item(s), got {value!r}")
            item_rule = None if rule is None else dataclasses.replace(rule, length=None, min_length=0)
            setattr(config, f.name, [_check_scalar(f"{key}[{i}]", item_t, v, item_rule) for i, v in enumerate(value)])
        elif dataclasses.is_dataclass(t) or t is MultibodyPlantConfig:
            if not isinstance(value, t):
                raise ConfigError(f"{key}: expected a {t.__name__} mapping, got {value!r}")
            check_config(value, prefix=f"{key}.")
        else:
            setattr(config, f.name, _check_scalar(key, t, value, rule))
    check = getattr(config, "check", None)
    if check is not None:
        check(prefix)


def changed_fields(before, after, prefix: str = "") -> list[tuple[str, object]]:
    """(dotted key, value in ``after``) of every field whose value differs between two
    configs of one schema (e.g. what ``resolve`` filled in), in field order."""
    out = []
    for name in sorted(_field_names(after), key=list(_field_names_ordered(after)).index):
        a, b = getattr(before, name), getattr(after, name)
        key = f"{prefix}{name}"
        if dataclasses.is_dataclass(b) or isinstance(b, MultibodyPlantConfig):
            out += changed_fields(a, b, f"{key}.")
        elif a != b:
            out.append((key, b))
    return out


def _field_names_ordered(obj) -> list[str]:
    if dataclasses.is_dataclass(obj):
        return [f.name for f in dataclasses.fields(obj)]
    return [f.name for f in getattr(type(obj), "__fields__", ())]


def _check_plant_config(config: MultibodyPlantConfig, prefix: str) -> None:
    from pydrake.multibody.plant import AddMultibodyPlant
    from pydrake.systems.framework import DiagramBuilder

    step = config.time_step
    if not (isinstance(step, (int, float)) and math.isfinite(step) and step > 0):
        raise ConfigError(f"{prefix}time_step: must be > 0 (a discrete plant), got {step!r}")
    try:
        AddMultibodyPlant(config, DiagramBuilder())
    except (RuntimeError, ValueError, TypeError, SystemExit) as err:  # pydrake raises SystemExit for some checks
        text = " ".join(line.strip() for line in str(err).splitlines() if line.strip())
        raise ConfigError(f"{prefix.rstrip('.')}: {text}") from None


@dataclass
class SceneConfig:
    """The physical scene: arm, five-pad gripper and the held object (see models/sdf/).

    Units are SI (m, s, N); masses are in the paper's units (the arm weighs 0.205, the
    largest ball 0.03, see models/sdf/lwr3.sdf).
    """
    RULES: ClassVar[dict] = {
        "pad_stiffness": POSITIVE, "pad_damping": NONNEGATIVE,
        "finger_preload": POSITIVE, "initial_mass": NONNEGATIVE, "mass_floor": POSITIVE, "settle_time": POSITIVE}
    """What each field may hold (:class:`Rule`, checked by :func:`check_config`)."""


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


_TRAJECTORY_KEYS = ("test_trajectories", "training_trajectories", "validation_trajectories")
_TRAJECTORY_HINT = ("trajectories are numbers: ball, the eight's size scale (the paper's small / medium / big = "
                    "0.9 / 0.95 / 1); dumbbell, the line's height z [m] (low / middle / high = 0.45 / 0.55 / 0.65)")


def _coerce(key: str, t, value):
    """``value`` (parsed from YAML) as type ``t``: YAML 1.1 leaves ``1e-1``, ``nan`` and
    ``inf`` as strings, which become floats where a float is expected (the range check at
    ``check_config`` then rejects what is not finite); an int given for a float becomes a
    float; a list's items are converted alike. Anything else of the wrong type is a
    :class:`ConfigError` naming ``key``."""
    if typing.get_origin(t) is list:
        (item_t,) = typing.get_args(t)
        if not isinstance(value, list):
            raise ConfigError(f"{key}: expected a list of {_type_name(item_t)} such as [1, 2], got {value!r}")
        return [_coerce(f"{key}[{i}]", item_t, v) for i, v in enumerate(value)]
    if t is float:
        if isinstance(value, str):
            try:
                return float(value)
            except ValueError:
                hint = f"; {_TRAJECTORY_HINT}" if key.split("[")[0].split(".")[-1] in _TRAJECTORY_KEYS else ""
                raise ConfigError(f"{key}: expected a number, got {value!r}{hint}") from None
        if isinstance(value, int) and not isinstance(value, bool):
            return float(value)
        if not isinstance(value, float):
            raise ConfigError(f"{key}: expected a number, got {value!r}")
        return value
    if t is int and isinstance(value, float) and value.is_integer():
        raise ConfigError(f"{key}: expected an integer, got {value!r} (write {int(value)})")
    if t in (bool, int, str) and (not isinstance(value, t) or (t is int and isinstance(value, bool))):
        kind = {bool: "true or false", int: "an integer", str: "a string"}[t]
        raise ConfigError(f"{key}: expected {kind}, got {value!r}")
    if dataclasses.is_dataclass(t) or t is MultibodyPlantConfig:
        raise ConfigError(f"{key}: is a group of settings; set its fields, e.g. {key}.<field>=value")
    return value


def field_type(obj, name: str):
    """The declared type of field ``name`` of a config dataclass (or of a pydrake struct such
    as ``MultibodyPlantConfig``, the type of its current value)."""
    if dataclasses.is_dataclass(obj):
        return typing.get_type_hints(type(obj))[name]
    return type(getattr(obj, name))


def apply_override(config, assignment: str) -> None:
    """``"a.b.c=value"``: sets a (nested) dataclass field of ``config`` in place; the value
    is parsed as YAML and converted to the field's type (:func:`_coerce`: list items
    included). An unknown key or a wrong type is a :class:`ConfigError` naming it; ranges
    are checked with the rest of the config (:func:`check_config`, at ``resolve``)."""

    if "=" not in assignment:
        raise ConfigError(f"expected key=value, got {assignment!r}")
    key, text = assignment.split("=", 1)
    key = key.strip()
    try:
        value = yaml.safe_load(text)
    except yaml.YAMLError as err:
        raise ConfigError(f"{key}: value {text!r} is not valid YAML ({' '.join(str(err).split())})") from None
    obj = config
    parts = key.split(".")
    for name in parts[:-1]:
        if name not in _field_names(obj):
            raise ConfigError(f"unknown config key {key!r} (no field {name!r})")
        obj = getattr(obj, name)
    leaf = parts[-1]
    if leaf not in _field_names(obj):
        raise ConfigError(f"unknown config key {key!r} (no field {leaf!r})")
    t = field_type(obj, leaf)
    try:
        setattr(obj, leaf, _coerce(key, t, value))
    except TypeError as err:  # a pydrake struct refusing the value
        raise ConfigError(f"{key}: {err}") from None


def replace(config: C, **changes) -> C:
    """``dataclasses.replace`` re-exported for convenience."""
    return dataclasses.replace(config, **changes)


__all__ = ["SceneConfig", "load_config", "dump_config", "config_hash", "apply_override", "replace", "field"]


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
    RULES: ClassVar[dict] = {"center": Rule(length=3), "half_width": POSITIVE, "half_height": POSITIVE}
    """What each field may hold (:class:`Rule`, checked by :func:`check_config`)."""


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
    RULES: ClassVar[dict] = {"amplitude": POSITIVE, "periods": POSITIVE}
    """What each field may hold (:class:`Rule`, checked by :func:`check_config`)."""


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
    RULES: ClassVar[dict] = {
        "time_step": POSITIVE, "motion_steps": Rule(low=2, high=10**6), "ball_hold_steps": Rule(low=0, high=10**6),
        "dumbbell_hold_steps": Rule(low=0, high=10**6), "ball_sizes": Rule(low=0.0, open=True, min_length=1),
        "dumbbell_heights": Rule(min_length=1), "ik_tolerance": POSITIVE, "ik_damping": NONNEGATIVE,
        "ik_max_iterations": Rule(low=1), "elbow_guess": Rule(length=3), "reach_margin": NONNEGATIVE,
        "min_elbow_angle": NONNEGATIVE}
    """What each field may hold (:class:`Rule`, checked by :func:`check_config`)."""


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
    RULES: ClassVar[dict] = {"kp": Rule(low=0.0, length=3), "ki": Rule(low=0.0, length=3), "kd": Rule(low=0.0, length=3)}
    """What each field may hold (:class:`Rule`, checked by :func:`check_config`)."""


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
    RULES: ClassVar[dict] = {"acc": NONNEGATIVE, "freqs_hz": Rule(low=0.0, open=True, min_length=1), "joint_spread": NONNEGATIVE,
                              "ramp_s": POSITIVE, "seed": NONNEGATIVE}
    """What each field may hold (:class:`Rule`, checked by :func:`check_config`)."""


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
    RULES: ClassVar[dict] = {"max_steps": NONNEGATIVE, "workers": Rule(low=1, high=256)}
    """What each field may hold (:class:`Rule`, checked by :func:`check_config`)."""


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
    RULES: ClassVar[dict] = {
        "model": Rule(choices=("ideal", "realistic")),
        **{name: Rule(low=0.0, sentinel=-1.0) for name in (
            "encoder_resolution_rad", "encoder_noise_std_rad", "velocity_cutoff_hz", "acceleration_cutoff_hz",
            "torque_noise_std", "torque_bias_std", "tactile_noise_std", "tactile_drift_std")},
        "joint_noise_scale": NONNEGATIVE, "tactile_noise_scale": NONNEGATIVE}
    """What each field may hold (:class:`Rule`, checked by :func:`check_config`)."""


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
    ``duration_s`` seconds of a test trial, zero otherwise (and by default). Each component
    within +-1000 N (the grip holds 6-12 N, README "Tools": a larger figure is a typo)."""
    RULES: ClassVar[dict] = {"force_N": Rule(low=-1e3, high=1e3, length=3), "start_s": NONNEGATIVE,
                              "duration_s": NONNEGATIVE}
    """What each field may hold (:class:`Rule`, checked by :func:`check_config`)."""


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
    RULES: ClassVar[dict] = {"m0": NONNEGATIVE, "Q0": POSITIVE, "Omega": NONNEGATIVE}
    """What each field may hold (:class:`Rule`, checked by :func:`check_config`)."""


    m0: float = 0.0175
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



@dataclass
class ControlConfig:
    """The composite test controller (paper 6.4) and the test-time measurement noise."""
    RULES: ClassVar[dict] = {
        "feedback_fraction": Rule(low=0.0, sentinel=-1.0), "fixed_mass": NONNEGATIVE,
        "torque_model_std": NONNEGATIVE, "sensor_model_std": NONNEGATIVE, "object_loss_m": POSITIVE,
        "estimator": Rule(choices=("exact", "linearized"))}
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
    """The Kalman mass estimator of ``dynamics`` and ``tactile``: ``exact`` evaluates the
    learned map at the measured sample every step (the paper; one Python callback a step),
    ``linearized`` expands it to first order about the planned path and runs in C++
    (systems/linearized_kalman.py; several times cheaper a step)."""



@dataclass
class LwprParams:
    """LWPR hyper-parameters of one map (names as in drake_tactile.lwpr.LWPR; see
    shared LWPR_SPEC.md for their meaning). ``norm_in``/``norm_out`` are taken from the
    training data's ranges (the LWPR doc's advice) unless given."""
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
                   "realistic": {"torque": 0.0, "sensor": 0.0, "direct": 10.0, "direct_structured": 10.0}}
"""The default of each map's ``learning.<kind>_input_filter_hz`` per sensing model: none for
the exact signals of the ideal model; under realistic sensing chosen on the validation
trajectories for the direct maps (README "Defaults"). The torque and sensor maps keep the
recorded samples: the Kalman filters of ``dynamics`` and ``tactile`` evaluate them at the
measured, causal sample, and a map fitted to lag-free data is worse there (README)."""


@dataclass
class LearningConfig:
    """What is learned from the PID data (paper 6.5)."""
    RULES: ClassVar[dict] = {
        "m1": NONNEGATIVE, "m2": Rule(low=0.0, open=True, sentinel=-1.0),
        "direct_masses": Rule(low=0.0, min_length=1),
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
    trajectories (README "Defaults")."""
    torque_excited_copies: int = -1
    """Excited copies (DataConfig.excitation) of each training trajectory added to the
    torque maps' data, per labelled mass; 0 = the paper's data alone (2 PID-tracked
    trajectories). Needed for the dynamics pathway (see ExcitationConfig). -1 = the task's
    default, chosen on its validation trajectory (``TaskSpec.excited_copies``; README
    "Defaults"), filled in by ``experiment.resolve``."""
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
    (data.offline_estimates); 0, the recorded causal samples; -1, the sensing model's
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


@dataclass
class MassScheduleConfig:
    """The true object mass during a test trial (applied between 1 ms steps).

    kind ``linear``: from ``start`` to ``end`` over the trial (default: the task's paper
    schedule, ball 0.03 -> 0, dumbbell 0 -> 0.06; set start/end >= 0 to override);
    ``sine``: start + amplitude sin(2 pi t / period); ``steps``: ``values[i]`` from
    ``times[i]`` [s] on (``values[0]`` before ``times[0]``)."""
    RULES: ClassVar[dict] = {
        "kind": Rule(choices=("linear", "sine", "steps")), "start": Rule(low=0.0, sentinel=-1.0),
        "end": Rule(low=0.0, sentinel=-1.0), "period": POSITIVE, "times": NONNEGATIVE, "values": NONNEGATIVE}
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
        "trials": Rule(low=1), "seed": NONNEGATIVE,
        "test_trajectories": FINITE, "training_trajectories": FINITE, "validation_trajectories": FINITE,
        "split": Rule(choices=("test", "validation")), "protocol": Rule(choices=("project", "paper")),
        "test_steps": NONNEGATIVE}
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
