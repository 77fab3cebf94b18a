"""What a config value may hold, checked for every field of a config (its type, list items
included, finiteness and each class's ``RULES``), and the dotted ``--set`` overrides."""

from __future__ import annotations

import dataclasses
import math
import typing
from dataclasses import dataclass

import yaml
from pydrake.multibody.plant import MultibodyPlantConfig

from drake_tactile.errors import InputError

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
    for name in field_names(after):
        a, b = getattr(before, name), getattr(after, name)
        key = f"{prefix}{name}"
        if dataclasses.is_dataclass(b) or isinstance(b, MultibodyPlantConfig):
            out += changed_fields(a, b, f"{key}.")
        elif a != b:
            out.append((key, b))
    return out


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


def field_names(obj) -> list[str]:
    """The fields of a config dataclass or of a pydrake struct (``__fields__``, e.g.
    ``MultibodyPlantConfig``), in declaration order; empty for anything else."""
    if dataclasses.is_dataclass(obj):
        return [f.name for f in dataclasses.fields(obj)]
    return [f.name for f in getattr(type(obj), "__fields__", ())]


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
        if name not in field_names(obj):
            raise ConfigError(f"unknown config key {key!r} (no field {name!r})")
        obj = getattr(obj, name)
    leaf = parts[-1]
    if leaf not in field_names(obj):
        raise ConfigError(f"unknown config key {key!r} (no field {leaf!r})")
    t = field_type(obj, leaf)
    try:
        setattr(obj, leaf, _coerce(key, t, value))
    except TypeError as err:  # a pydrake struct refusing the value
        raise ConfigError(f"{key}: {err}") from None
