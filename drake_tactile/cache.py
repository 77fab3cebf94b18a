"""The on-disk cache: one place for its folders, its keys, and verify-or-recompute.

Every cached file (recorded training data and DAgger recordings, trained maps) is an
:class:`Entry`: a content file and a JSON sidecar, named by a key that hashes everything
that made it (each kind's key function lives with the kind: data.trial_key,
learning.model_key). Reading an entry checks that its
sidecar is a JSON object, that the content's sha256 is the one recorded at writing and that
the content parses (the caller's ``parse``); an entry that fails is reported once, naming
the damaged file and why, and made again; writing is atomic (a reader sees the old entry or
the new one, never a part), with the user's umask.

Folders: ``$DRAKE_TACTILE_CACHE`` (default ``<repository>/.cache``), ``data/``, ``models/``
and ``ik/`` below it.
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import json
import os
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from drake_tactile.artifacts import atomic_write_bytes

__all__ = ["CACHE_ROOT", "DATA_DIR", "MODEL_DIR", "IK_DIR", "Entry", "EntryProblem", "entry_problem", "entry_lock",
           "load_or_make"]

_REPO = Path(__file__).resolve().parent.parent
CACHE_ROOT = Path(os.environ.get("DRAKE_TACTILE_CACHE", _REPO / ".cache"))
DATA_DIR = CACHE_ROOT / "data"
"""Recorded trials (drake_tactile/data.py) and DAgger recordings (dagger.py)."""
MODEL_DIR = CACHE_ROOT / "models"
"""Trained maps (drake_tactile/learning.py)."""
IK_DIR = CACHE_ROOT / "ik"
"""The IK solutions along the tasks' hand paths (drake_tactile/trajectories.py)."""


class EntryProblem(ValueError):
    """An entry that cannot be used; the message names the damaged file and why."""


def _one_line(err) -> str:
    return " ".join(str(err).split())


@dataclass(frozen=True)
class Entry:
    """A cached content file with its JSON sidecar holding the content's sha256 under
    ``digest_field`` (and what else its writer records)."""

    path: Path
    """The content file."""
    digest_field: str = "sha256"
    sidecar_suffix: str = ".json"

    @property
    def sidecar(self) -> Path:
        return self.path.with_suffix(self.sidecar_suffix)

    def exists(self) -> bool:
        """Whether anything of the entry is on disk (a content file or a sidecar)."""
        return self.path.exists() or self.sidecar.exists()

    def read_sidecar(self) -> dict:
        """The sidecar, a JSON object holding a ``digest_field`` string; else :class:`EntryProblem`."""
        try:
            meta = json.loads(self.sidecar.read_text())
        except (OSError, ValueError) as err:
            raise EntryProblem(f"{self.sidecar}: unreadable ({type(err).__name__}: {_one_line(err)})") from None
        if not isinstance(meta, dict) or not isinstance(meta.get(self.digest_field), str):
            raise EntryProblem(f"{self.sidecar}: lacks the {self.digest_field} record of its content")
        return meta

    def read_content(self) -> bytes:
        """The content file's bytes; else :class:`EntryProblem`."""
        try:
            return self.path.read_bytes()
        except OSError as err:
            raise EntryProblem(f"{self.path}: unreadable ({type(err).__name__}: {err.strerror or err})") from None

    def check_digest(self, data: bytes, meta: dict) -> None:
        """:class:`EntryProblem` unless ``data`` has the sha256 recorded in ``meta``."""
        digest = hashlib.sha256(data).hexdigest()
        if digest != meta[self.digest_field]:
            raise EntryProblem(f"{self.path}: content sha256 {digest[:12]}... ({len(data)} bytes) differs from the one "
                               f"recorded in {self.sidecar.name} ({meta[self.digest_field][:12]}..., "
                               f"{meta.get('bytes')} bytes): changed since it was written")

    def read(self) -> tuple[bytes, dict]:
        """(content, sidecar) of an entry whose content has its recorded digest; else
        :class:`EntryProblem` naming the faulty file."""
        meta = self.read_sidecar()
        data = self.read_content()
        self.check_digest(data, meta)
        return data, meta

    def write(self, data: bytes, meta: dict, *, sidecar_first: bool = False) -> dict:
        """Writes the content and its sidecar (with the content's digest and size added),
        each atomically; returns the sidecar written. ``sidecar_first``: the sidecar before
        the content (an interrupted write then leaves a sidecar whose digest the old content
        fails: the entry reads as damaged, never as the old content under new metadata)."""
        meta = dict(meta, **{self.digest_field: hashlib.sha256(data).hexdigest(), "bytes": len(data)})
        text = json.dumps(meta, indent=1).encode()
        if sidecar_first:
            atomic_write_bytes(self.sidecar, text)
            atomic_write_bytes(self.path, data)
        else:
            atomic_write_bytes(self.path, data)
            atomic_write_bytes(self.sidecar, text)
        return meta

    def update_sidecar(self, meta: dict) -> None:
        """Rewrites the sidecar alone (e.g. a figure computed from an entry, recorded with it)."""
        atomic_write_bytes(self.sidecar, json.dumps(meta, indent=1).encode())


def entry_problem(entry: Entry, parse: Callable[[bytes, dict], object]) -> tuple[object, dict, str | None]:
    """(object, sidecar, None) of a usable entry, (None, None, why) of an unusable one: read
    (:meth:`Entry.read`) and ``parse(content, sidecar)`` (raising :class:`EntryProblem` or
    ``ValueError`` for content it cannot use)."""
    try:
        data, meta = entry.read()
        return parse(data, meta), meta, None
    except (EntryProblem, ValueError) as err:
        return None, None, _one_line(err)


@contextlib.contextmanager
def entry_lock(path: Path):
    """Holds an exclusive lock on the cache entry at ``path`` (``flock`` on ``<path>.lock``
    beside it) for the block: processes that share a cache (two runs, test workers, a
    pool's workers) make an entry once, the others wait and then find it made."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd = os.open(path.with_name(path.name + ".lock"), os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | os.O_CLOEXEC, 0o666)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)  # closing releases the lock


def load_or_make(entry: Entry, parse: Callable[[bytes, dict], object], make: Callable[[], tuple[object, bytes, dict]],
                 *, label: str, redo: str = "making it again", log=None,
                 sidecar_first: bool = False) -> tuple[object, dict, bool]:
    """The one verify-or-recompute of the cache: (object, sidecar, cached) of ``entry``.

    A usable entry is read and parsed (:func:`entry_problem`). An absent entry, or one that
    fails (reported once through ``log``, default stderr: ``<label>: cached entry unusable:
    <why>; <redo>``), is made by ``make()`` -> (object, content, sidecar) and written
    atomically (:meth:`Entry.write`)."""
    log = log or (lambda msg: print(msg, file=sys.stderr, flush=True))
    if entry.exists():
        obj, meta, problem = entry_problem(entry, parse)
        if problem is None:
            return obj, meta, True
    with entry_lock(entry.path):  # another process may be making it: wait, then look again
        if entry.exists():
            obj, meta, problem = entry_problem(entry, parse)
            if problem is None:
                return obj, meta, True
            log(f"  {label}: cached entry unusable: {problem}; {redo}")
        obj, data, meta = make()
        meta = entry.write(data, meta, sidecar_first=sidecar_first)
    return obj, meta, False
