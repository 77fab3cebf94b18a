"""Typed configuration of every experiment knob.

Each knob lives in a dataclass with a documented default; YAML files are read with
pydrake's ``yaml_load_typed``, which rejects unknown keys, so a typo in a config file is
an error that names the key. ``load_config`` / ``dump_config`` are the only YAML entry
points; ``config_hash`` keys on-disk caches by the config that made them.
"""

import dataclasses
import hashlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import TypeVar

from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed

TASKS = ("ball", "dumbbell")


@dataclass
class SceneConfig:
    """The physical scene: arm, five-pad gripper and the held object (see models/sdf/).

    Units are SI (m, s, N); masses are in the paper's units (the arm weighs 0.205, the
    largest ball 0.03, see models/sdf/lwr3.sdf).
    """

    task: str = "ball"
    """``ball`` (a sphere) or ``dumbbell`` (a ball held, a second ball on a hinge)."""
    time_step: float = 1e-3
    """Discrete plant step [s]; also the control period."""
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
    except RuntimeError as err:  # yaml_load_typed reports unknown keys this way
        raise ValueError(f"{path}: {err}") from err


def dump_config(config) -> str:
    """The config as YAML text (all fields, resolved)."""
    return yaml_dump_typed(config)


def config_hash(*configs, length: int = 16) -> str:
    """A stable hash of one or more configs (of their YAML), for cache keys."""
    text = "\n---\n".join(f"{type(c).__name__}\n{dump_config(c)}" for c in configs)
    return hashlib.sha256(text.encode()).hexdigest()[:length]


def replace(config: C, **changes) -> C:
    """``dataclasses.replace`` re-exported for convenience."""
    return dataclasses.replace(config, **changes)


__all__ = ["TASKS", "SceneConfig", "load_config", "dump_config", "config_hash", "replace", "field"]
