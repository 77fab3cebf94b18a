"""A sweep's grid and its cells (drake_tactile/sweep.py runs them): the grid parsed from
``key=v1,v2`` texts, one :class:`Cell` per combination and seed with its resolved config,
and the cell's record on disk (``<out>/cells/<cell_id>.json``)."""

from __future__ import annotations

import copy
import dataclasses
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from drake_tactile.config import ExperimentConfig, apply_override, config_hash

FORBIDDEN_GRID_KEYS = ("seed", "data.workers")
"""``seed`` is the sweep's own axis (``seeds``); ``data.workers`` is fixed to 1 in a cell."""


def split_values(text: str) -> list[str]:
    """Splits ``"v1,v2,..."`` at the commas outside brackets, braces and quotes, so that a
    value may itself be a YAML list (``"[0.9],[0.9,1.0]"`` is two values). Each value is
    returned stripped; an empty value is a ``ValueError``."""
    values, depth, quote, start = [], 0, None, 0
    for i, ch in enumerate(text):
        if quote:
            if ch == quote:
                quote = None
        elif ch in "'\"":
            quote = ch
        elif ch in "[{":
            depth += 1
        elif ch in "]}":
            depth -= 1
            if depth < 0:
                raise ValueError(f"unbalanced brackets in {text!r}")
        elif ch == "," and depth == 0:
            values.append(text[start:i])
            start = i + 1
    if depth != 0 or quote:
        raise ValueError(f"unbalanced brackets or quotes in {text!r}")
    values.append(text[start:])
    values = [v.strip() for v in values]
    if any(not v for v in values):
        raise ValueError(f"empty value in {text!r}")
    return values


def parse_grid(specs) -> dict[str, list[str]]:
    """``["key=v1,v2", ...]`` -> ``{key: ["v1", "v2"], ...}`` in the order given (the values
    as YAML text, as ``--set`` takes them). A key given twice, a key without values, or a key
    the sweep sets itself (:data:`FORBIDDEN_GRID_KEYS`) is a ``ValueError``. Whether a key
    exists and a value has its field's type is checked by :func:`make_cells`."""
    grid: dict[str, list[str]] = {}
    for spec in specs:
        if "=" not in spec:
            raise ValueError(f"grid: expected key=v1,v2,..., got {spec!r}")
        key, text = spec.split("=", 1)
        key = key.strip()
        if not key:
            raise ValueError(f"grid: no key in {spec!r}")
        if key in grid:
            raise ValueError(f"grid: key {key!r} given twice")
        if key in FORBIDDEN_GRID_KEYS:
            raise ValueError(f"grid: {key!r} cannot be a grid key (seeds are the sweep's --seeds; "
                             "data.workers is 1 inside a Dask worker)")
        try:
            grid[key] = split_values(text)
        except ValueError as err:
            raise ValueError(f"grid: {key}: {err}") from None
    return grid


@dataclass
class Cell:
    """One grid combination x one seed, with its resolved config."""

    overrides: dict[str, str]
    """Grid key -> the value's YAML text, in grid order."""
    seed: int
    config: ExperimentConfig
    """Resolved (``experiment.resolve``), ``seed`` set, ``data.workers`` = 1."""
    cell_id: str
    """``config_hash(config)``: the name of the cell's result file."""

    def grid_values(self) -> dict:
        """The grid keys' values as they stand in the config (JSON-ready)."""
        return {k: _jsonable(get_field(self.config, k)) for k in self.overrides}


def get_field(config, key: str):
    """The value of dotted field ``key`` of a (nested) dataclass config."""
    obj = config
    for name in key.split("."):
        obj = getattr(obj, name)
    return obj


def _jsonable(v):
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    if isinstance(v, np.generic):
        return v.item()
    return v


def cell_config(base: ExperimentConfig, overrides: dict[str, str], seed: int) -> ExperimentConfig:
    """``base`` with ``overrides`` applied (:func:`config.apply_override`) and ``seed``, resolved,
    ``data.workers`` = 1. A bad key or value is a ``ValueError`` naming it."""
    from drake_tactile.resolve import resolve

    c = copy.deepcopy(base)
    for key, text in overrides.items():
        apply_override(c, f"{key}={text}")
    c.seed = int(seed)
    c = resolve(c)
    c.data = dataclasses.replace(c.data, workers=1)
    return c


def make_cells(base: ExperimentConfig, grid: dict[str, list[str]], seeds) -> list[Cell]:
    """Every combination of ``grid`` (the first key varies slowest) x every seed in
    ``seeds`` (an int n means seeds ``base.seed + 0 ... n - 1``). Two combinations that
    resolve to the same config (e.g. ``0`` and ``0.0``) are a ``ValueError``."""
    import itertools

    if isinstance(seeds, int):
        if seeds < 1:
            raise ValueError(f"seeds must be >= 1, got {seeds}")
        seeds = [base.seed + i for i in range(seeds)]
    seeds = list(seeds)
    if not seeds:
        raise ValueError("no seeds")
    keys = list(grid)
    cells, seen = [], {}
    for combo in itertools.product(*(grid[k] for k in keys)):
        overrides = dict(zip(keys, combo))
        for seed in seeds:
            c = cell_config(base, overrides, seed)
            cid = config_hash(c)
            if cid in seen:
                raise ValueError(f"grid values {seen[cid]} and {overrides} (seed {seed}) give the same config")
            seen[cid] = overrides
            cells.append(Cell(overrides, int(seed), c, cid))
    return cells


# ----------------------------------------------------------------------------- files


def cell_path(out_dir: Path, cell_id: str) -> Path:
    return Path(out_dir) / "cells" / f"{cell_id}.json"


def read_cell(out_dir: Path, cell_id: str) -> tuple[dict | None, str | None]:
    """(the saved record of a cell, None), (None, None) if there is none, or (None, why) if
    its file is there but is not a complete record of it (damaged)."""
    path = cell_path(out_dir, cell_id)
    if not path.exists():
        return None, None
    try:
        rec = json.loads(path.read_text())
    except (OSError, ValueError) as err:
        return None, f"unreadable ({type(err).__name__}: {' '.join(str(err).split())})"
    if not isinstance(rec, dict) or rec.get("cell_id") != cell_id or "trials" not in rec:
        return None, "not a complete record of this cell (cell_id or trials missing)"
    return rec, None


def load_cell(out_dir: Path, cell_id: str) -> dict | None:
    """The saved record of a cell, or None if it is missing or not a complete record of it."""
    return read_cell(out_dir, cell_id)[0]
