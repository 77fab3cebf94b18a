"""Configs in files and hashes: YAML through pydrake's ``yaml_load_typed`` (unknown keys are
errors naming them) and ``yaml_dump_typed``; ``config_hash`` keys caches and runs."""

from __future__ import annotations

import dataclasses
import hashlib
from pathlib import Path
from typing import TypeVar

import yaml
from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed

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


def replace(config: C, **changes) -> C:
    """``dataclasses.replace`` re-exported for convenience."""
    return dataclasses.replace(config, **changes)
