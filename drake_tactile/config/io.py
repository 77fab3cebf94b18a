"""Configs in files and hashes: YAML through pydrake's ``yaml_load_typed`` (unknown keys are
errors naming them) and ``yaml_dump_typed``; ``config_hash`` keys caches and runs."""

from __future__ import annotations

import dataclasses
import hashlib
import re
from pathlib import Path
from typing import TypeVar

import yaml
from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed

C = TypeVar("C")


MAX_CONFIG_BYTES = 1 << 20
"""The largest config file read (1 MiB; the full resolved config is ~10 kB)."""


class _UniqueKeyLoader(yaml.SafeLoader):
    """PyYAML's safe loader, refusing a key given twice in one mapping (PyYAML and
    ``yaml_load_typed`` keep the last one silently)."""

    def construct_mapping(self, node, deep=False):
        seen = {}
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=deep)
            try:
                hash(key)
            except TypeError:
                continue  # an unhashable key: PyYAML's own error follows
            if key in seen:
                raise ValueError(f"duplicate key {key!r} on line {key_node.start_mark.line + 1} "
                                 f"(first on line {seen[key] + 1})")
            seen[key] = key_node.start_mark.line
        return super().construct_mapping(node, deep=deep)


def read_config_text(path: str | Path) -> str:
    """The text of the config file ``path``: a regular file (not a folder, FIFO or device)
    of at most :data:`MAX_CONFIG_BYTES`, UTF-8, whose mappings give no key twice; else
    ``FileNotFoundError`` (absent) or ``ValueError`` naming the file and why."""
    import stat

    path = Path(path)
    try:
        st = path.stat()
    except FileNotFoundError:
        raise FileNotFoundError(f"config file not found: {path}") from None
    except OSError as err:
        raise ValueError(f"{path}: cannot read the config ({err.strerror or err})") from None
    if not stat.S_ISREG(st.st_mode):
        kind = ("a folder" if stat.S_ISDIR(st.st_mode) else "a FIFO" if stat.S_ISFIFO(st.st_mode)
                else "a device" if stat.S_ISCHR(st.st_mode) or stat.S_ISBLK(st.st_mode) else "not a file")
        raise ValueError(f"{path}: is {kind}, not a config file")
    if st.st_size > MAX_CONFIG_BYTES:
        raise ValueError(f"{path}: {st.st_size} bytes, more than a config file holds ({MAX_CONFIG_BYTES})")
    try:
        text = path.read_bytes()[:MAX_CONFIG_BYTES + 1].decode("utf-8")
    except UnicodeDecodeError as err:
        raise ValueError(f"{path}: not UTF-8 text ({err.reason} at byte {err.start})") from None
    except OSError as err:
        raise ValueError(f"{path}: cannot read the config ({err.strerror or err})") from None
    try:
        yaml.load(text, Loader=_UniqueKeyLoader)
    except ValueError as err:
        raise ValueError(f"{path}: {err}") from None
    except yaml.YAMLError:
        pass  # yaml_load_typed reports bad YAML in its own words
    return text


def load_config(path: str | Path, schema: type[C], *, defaults: C | None = None) -> C:
    """Reads a YAML file into ``schema`` (:func:`read_config_text`'s checks first); unknown
    keys are an error naming them."""
    text = read_config_text(path)
    try:
        return yaml_load_typed(schema=schema, data=text, defaults=defaults if defaults is not None else schema())
    except (RuntimeError, ValueError, TypeError, yaml.YAMLError) as err:  # unknown keys, bad YAML, wrong types
        text = " ".join(line.strip() for line in str(err).splitlines() if line.strip()) or type(err).__name__
        raise ValueError(f"{path}: {text}") from err


_DUMPED: dict[tuple[type, str], str] = {}


def dump_config(config) -> str:
    """The config as YAML text (all fields, resolved). Remembered per value (the dataclass's
    repr, every field's included): Drake's yaml_dump_typed costs ~5 ms a call, and cache keys
    dump the same configs hundreds of times a run."""
    key = (type(config), repr(config))
    text = _DUMPED.get(key)
    if text is None:
        if len(_DUMPED) >= 4096:
            _DUMPED.clear()
        text = _DUMPED[key] = yaml_dump_typed(config)
    return text


def config_hash(*configs, length: int = 16) -> str:
    """A stable hash of one or more configs (of their YAML), for cache keys. A field a class
    lists in ``HASH_OMITS_AT_DEFAULT`` (fields added after caches were keyed) is left out of
    the text while it holds that default, so that adding a knob keeps every existing key
    (and the recorded data's noise seeds, which derive from them)."""
    text = "\n---\n".join(f"{type(c).__name__}\n{_hashed_text(c)}" for c in configs)
    return hashlib.sha256(text.encode()).hexdigest()[:length]


def _hashed_text(config) -> str:
    text = dump_config(config)
    for name, default in getattr(type(config), "HASH_OMITS_AT_DEFAULT", {}).items():
        if getattr(config, name) == default:
            text = re.sub(rf"(?m)^{re.escape(name)}: [^\n]*\n", "", text)
    return text


def replace(config: C, **changes) -> C:
    """``dataclasses.replace`` re-exported for convenience."""
    return dataclasses.replace(config, **changes)
