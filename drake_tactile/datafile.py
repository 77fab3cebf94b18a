"""Training-data files: one recording a file pair, written atomically and checked on load.

File format (one per trial): ``<name>.npz`` with exactly the arrays

    q (N, 3) [rad], v (N, 3) [rad/s], vdot (N, 3) [rad/s^2], tau (N, 3) [N m],
    s (N, 5) [m], mass (N,) [paper units], t (N,) [s] (t_k = k dt, the step's start)

all float64 and finite (``mass`` >= 0, ``t`` increasing), and ``<name>.json`` metadata
(configs, Drake version, seed, git commit, PID tracking errors, and ``npz_sha256``, the
sha256 of the npz file's bytes). The npz is written deterministically (fixed zip
timestamps), so equal arrays give equal bytes and the digest is a content hash. Both files
are written atomically (temporary file + rename; the npz last). The name holds a hash of
everything that made it (:func:`drake_tactile.data.trial_key`). A cached entry is used only if it passes
:func:`load_trial`'s checks (readable, exactly these arrays with these shapes, dtypes and
ranges, the digest matching); otherwise :func:`drake_tactile.data.collect` reports it on stderr, one line
naming the file and the reason, and records it again.
"""

from __future__ import annotations

import io
import zipfile
import zlib
from pathlib import Path

import numpy as np

from drake_tactile.cache import Entry, EntryProblem

ARRAYS = ("q", "v", "vdot", "tau", "s", "mass", "t")
"""The arrays of every data file, in this order."""
COLUMNS = {"q": 3, "v": 3, "vdot": 3, "tau": 3, "s": 5, "mass": None, "t": None}
"""Columns of each array (None: 1-D); every array has one row per sample."""
FORMAT_VERSION = 2
"""Bumped when the meaning of the recorded data changes (invalidates the cache)."""


def drake_version() -> str:
    """The installed Drake's version (provenance of a recording)."""
    try:
        from importlib.metadata import version

        return version("drake")
    except Exception:  # noqa: BLE001
        return "unknown"


class InvalidDataFile(ValueError):
    """A data file (or its metadata) that cannot be used; the message names the file."""


_NPZ_READ_ERRORS = (zipfile.BadZipFile, zipfile.LargeZipFile, EOFError, ValueError, KeyError, OSError,
                    zlib.error, MemoryError, NotImplementedError)


MAX_MAGNITUDE = 1e8
"""The largest |value| of a recorded signal (angles, rates, accelerations, torques, readings,
masses): the robot's own stay below ~1e4, so a value beyond this is a damaged file."""


def check_trial_arrays(arrays: dict, source="arrays") -> int:
    """Checks the arrays of one trial against the file format (exactly :data:`ARRAYS`, float64,
    one row per sample with :data:`COLUMNS` columns, finite, ``mass`` >= 0, ``t`` strictly
    increasing); returns the number of samples. Raises :class:`InvalidDataFile` naming
    ``source`` and the array."""
    missing, extra = sorted(set(ARRAYS) - set(arrays)), sorted(set(arrays) - set(ARRAYS))
    if missing or extra:
        raise InvalidDataFile(f"{source}: arrays must be exactly {list(ARRAYS)}; missing {missing}, unexpected {extra}")
    n = None
    for k in ARRAYS:
        a = arrays[k]
        if not isinstance(a, np.ndarray) or a.dtype != np.float64:
            raise InvalidDataFile(f"{source}: array {k!r}: dtype {getattr(a, 'dtype', type(a).__name__)} (expected float64)")
        if n is None:
            n = a.shape[0] if a.ndim else 0
        want = (n,) if COLUMNS[k] is None else (n, COLUMNS[k])
        if n < 1:
            raise InvalidDataFile(f"{source}: array {k!r}: shape {a.shape}, no samples")
        if a.shape != want:
            raise InvalidDataFile(f"{source}: array {k!r}: shape {a.shape} (expected {want}: {n} samples as in 'q')")
        if not np.isfinite(a).all():
            row = int(np.argwhere(~np.isfinite(a))[0][0])
            raise InvalidDataFile(f"{source}: array {k!r}: non-finite value at sample {row}")
        if k != "t" and a.size and np.max(np.abs(a)) > MAX_MAGNITUDE:
            row = int(np.argwhere(np.abs(a) > MAX_MAGNITUDE)[0][0])
            raise InvalidDataFile(f"{source}: array {k!r}: |value| {np.max(np.abs(a)):.3g} at sample {row}, beyond "
                                  f"{MAX_MAGNITUDE:g} (no signal of this robot comes near)")
    if (arrays["mass"] < 0).any():
        raise InvalidDataFile(f"{source}: array 'mass': negative mass")
    if n > 1 and not (np.diff(arrays["t"]) > 0).all():
        raise InvalidDataFile(f"{source}: array 't': times not strictly increasing")
    return n


def npz_bytes(arrays: dict, names=ARRAYS) -> bytes:
    """The bytes of an uncompressed .npz of ``arrays[name]`` for ``names`` (what ``np.savez``
    writes, with a fixed zip timestamp, so equal arrays give equal bytes)."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_STORED, allowZip64=True) as zf:
        for k in names:
            info = zipfile.ZipInfo(f"{k}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            info.external_attr = 0o600 << 16
            with zf.open(info, "w", force_zip64=True) as f:
                np.lib.format.write_array(f, np.asanyarray(arrays[k]), allow_pickle=False)
    return buf.getvalue()


def trial_entry(path) -> Entry:
    """The cache entry of a data file: the npz and its .json metadata (``npz_sha256``)."""
    return Entry(Path(path), digest_field="npz_sha256")


def save_trial(path: Path, arrays: dict, metadata: dict) -> Path:
    """Writes ``path`` (.npz, exactly :data:`ARRAYS`, checked by :func:`check_trial_arrays`)
    and its .json metadata, with ``npz_sha256``, ``bytes`` and ``n_samples`` added, each
    atomically (the metadata first: an interrupted write leaves an entry that reads as
    damaged)."""
    path = Path(path)
    n = check_trial_arrays(arrays, f"{path} (recorded data)")
    trial_entry(path).write(npz_bytes(arrays), dict(metadata, n_samples=n), sidecar_first=True)
    return path


def load_trial(path) -> tuple[dict, dict]:
    """(arrays, metadata) of a data file written by :func:`save_trial`, checked: the
    metadata is a JSON object with ``npz_sha256``, the npz is readable with the arrays
    :func:`check_trial_arrays` accepts, ``n_samples`` and ``key`` (if recorded) match, and
    the npz's sha256 is ``npz_sha256`` (drake_tactile.cache.Entry). Raises
    :class:`InvalidDataFile` naming the file and the reason (``FileNotFoundError`` if the
    npz does not exist)."""
    path = Path(path)
    entry = trial_entry(path)
    data = path.read_bytes()
    try:
        metadata = entry.read_sidecar()
    except EntryProblem as err:
        raise InvalidDataFile(str(err)) from None
    if not data:
        raise InvalidDataFile(f"{path}: empty file")
    try:
        z = np.load(io.BytesIO(data), allow_pickle=False)
    except _NPZ_READ_ERRORS as err:
        raise InvalidDataFile(f"{path}: unreadable npz ({type(err).__name__}: {err})") from None
    if not isinstance(z, np.lib.npyio.NpzFile):
        raise InvalidDataFile(f"{path}: not an npz archive (a single {type(z).__name__})")
    arrays = {}
    with z:
        for name in z.files:
            try:
                arrays[name] = z[name]
            except _NPZ_READ_ERRORS as err:
                raise InvalidDataFile(f"{path}: array {name!r} unreadable ({type(err).__name__}: {err})") from None
    n = check_trial_arrays(arrays, path)
    if metadata.get("n_samples", n) != n:
        raise InvalidDataFile(f"{path}: {n} samples, its metadata says {metadata['n_samples']}")
    key = metadata.get("key")
    if key is not None and not path.stem.endswith(str(key)):
        raise InvalidDataFile(f"{path}: metadata key {key!r} is not this file's")
    try:
        entry.check_digest(data, metadata)
    except EntryProblem as err:
        raise InvalidDataFile(str(err)) from None
    return arrays, metadata


def trial_file_problem(path) -> str | None:
    """Why the data entry at ``path`` (npz + json) cannot be used, or None if it can (the
    checks of :func:`load_trial`)."""
    try:
        load_trial(path)
    except InvalidDataFile as err:
        return str(err)
    except OSError as err:
        return f"{path}: unreadable ({type(err).__name__}: {err})"
    return None
