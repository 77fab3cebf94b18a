"""Results on disk that are either complete or absent: strict JSON and atomic files.

* :func:`strict_json_dumps` converts numpy scalars and arrays and writes non-finite floats
  as ``null``, so the output is always valid JSON (RFC 8259 has no NaN or Infinity).
* :func:`atomic_write_bytes` / :func:`atomic_write_text` write a temporary file in the
  target's directory, flush it to disk and rename it over the target (``os.replace``): a
  reader sees the old content or the new, never a partial file; :func:`save_figure` writes
  a matplotlib figure that way.

Whole results folders, swapped into place with a manifest: :mod:`drake_tactile.results_folder`.

Files get the modes of the user's umask (as ``open`` would give them), so a shared cache or
results folder is readable by the group the umask lets read it.
"""

from __future__ import annotations

import platform
import hashlib
import json
import math
import os
import tempfile
from pathlib import Path

import numpy as np


__all__ = [
    "atomic_write",
    "atomic_write_bytes",
    "atomic_write_text",
    "save_figure",
    "git_commit",
    "versions",
    "file_sha256",
    "strict_json_dumps",
    "to_strict_json",
]


# --------------------------------------------------------------------------- provenance


def git_commit() -> str:
    """The repository's HEAD commit, or "unknown" (provenance only: never an error)."""
    import subprocess

    try:
        return subprocess.run(["git", "rev-parse", "HEAD"], cwd=Path(__file__).resolve().parent.parent,
                              capture_output=True, text=True, timeout=5).stdout.strip() or "unknown"
    except Exception:  # noqa: BLE001 - provenance only
        return "unknown"


def versions() -> dict:
    """The interpreter, Drake, numpy and the allocator a run used (provenance)."""
    from importlib.metadata import PackageNotFoundError, version

    import numpy

    from drake_tactile.allocator import active_allocator

    try:
        drake = version("drake")
    except PackageNotFoundError:  # a pydrake built from source
        drake = "unknown"
    return {"python": platform.python_version(), "drake": drake,
            "numpy": numpy.__version__, "allocator": active_allocator()}


# --------------------------------------------------------------------------- JSON


def to_strict_json(obj):
    """``obj`` as plain JSON types: numpy scalars -> int/float/bool, arrays and tuples ->
    lists, ``Path`` -> str, NaN and +-inf -> None; dict keys become str (numpy integer keys
    via int). Anything else that ``json`` cannot write raises ``TypeError`` naming its type."""
    if obj is None or isinstance(obj, (bool, str)):
        return obj
    if isinstance(obj, np.bool_):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        f = float(obj)
        return f if math.isfinite(f) else None
    if isinstance(obj, np.ndarray):
        return to_strict_json(obj.tolist())
    if isinstance(obj, dict):
        out = {}
        for k, v in obj.items():
            if isinstance(k, np.integer):
                k = int(k)
            if isinstance(k, (int, float, bool)) or k is None:
                k = json.dumps(k)
            elif not isinstance(k, str):
                raise TypeError(f"JSON object keys must be str or numbers, got {type(k).__name__}")
            out[k] = to_strict_json(v)
        return out
    if isinstance(obj, (list, tuple)):
        return [to_strict_json(v) for v in obj]
    if isinstance(obj, os.PathLike):
        return os.fspath(obj)
    raise TypeError(f"cannot write an object of type {type(obj).__name__} as JSON")


def strict_json_dumps(obj, **kwargs) -> str:
    """``json.dumps`` of :func:`to_strict_json` (``obj``) with ``allow_nan=False``: never
    emits NaN or Infinity. Keyword arguments go to ``json.dumps`` (e.g. ``indent=1``)."""
    kwargs.pop("allow_nan", None)
    return json.dumps(to_strict_json(obj), allow_nan=False, **kwargs)


# --------------------------------------------------------------------------- files

_UMASK = os.umask(0o022)
os.umask(_UMASK)


def _fsync_dir(path: Path) -> None:
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def atomic_write(path, write) -> Path:
    """Writes ``path`` atomically with ``write(file)`` (a binary file object of a temporary
    file in the same directory, then fsync and ``os.replace``); creates the parent
    directories. A failure leaves ``path`` as it was. Returns the path."""
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    except OSError as err:  # name the file being written, not mkstemp's temporary name
        raise type(err)(err.errno, f"cannot write: {err.strerror}", str(path)) from None
    try:
        os.fchmod(fd, 0o666 & ~_UMASK)  # mkstemp's 0600 would hide a shared cache from the group
        with os.fdopen(fd, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    _fsync_dir(path.parent)
    return path


def atomic_write_bytes(path, data: bytes) -> Path:
    """Writes ``data`` to ``path`` atomically (:func:`atomic_write`). Returns the path."""
    return atomic_write(path, lambda f: f.write(data))


def atomic_write_text(path, text: str, encoding: str = "utf-8") -> Path:
    """:func:`atomic_write_bytes` of ``text`` encoded with ``encoding``."""
    return atomic_write_bytes(path, text.encode(encoding))


def save_figure(fig, path, dpi: int = 120) -> Path:
    """A matplotlib figure laid out tight and written to ``path`` atomically
    (:func:`atomic_write`, the format from the suffix), then closed. Returns the path."""
    import matplotlib.pyplot as plt

    path = Path(path)
    try:
        fig.tight_layout()
        atomic_write(path, lambda f: fig.savefig(f, format=path.suffix.lstrip(".") or "png", dpi=dpi))
    finally:
        plt.close(fig)
    return path


def file_sha256(path) -> str:
    """Hex sha256 of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()
