"""Results folders that are either complete or absent.

:class:`ResultsFolder` builds a whole run in a temporary sibling folder and swaps it into
place on success, after writing ``manifest.json`` (the config hash and every file's size
and sha256) last. An exception inside the ``with`` block (or a kill) leaves the previous
folder untouched; the temporary folder is removed on an exception, and a leftover of a
killed process is removed by the next ``ResultsFolder`` on that target. It replaces only a
folder of its own (:func:`check_results_target`): an empty one or one holding this tool's
``manifest.json``; any other folder, the current directory, the home folder, the
repository and a folder holding a ``.git`` are refused before anything is written.

Folders get the modes of the user's umask, like the files :mod:`drake_tactile.artifacts`
writes.

The swap uses Linux's ``renameat2(RENAME_EXCHANGE)`` when available (one atomic step:
readers see the old folder or the new one, never none). Elsewhere it is two renames (old
folder aside, new into place), and a kill between them leaves the target absent with the
complete new run in ``.<name>.tmp-*`` and the old one in ``.<name>.old-*``; the next
``ResultsFolder`` on that target puts the old folder back.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import errno
import json
import os
import shutil
import tempfile
from pathlib import Path

from drake_tactile.artifacts import _UMASK, _fsync_dir, file_sha256, strict_json_dumps
from drake_tactile.errors import InputError

__all__ = ["MANIFEST", "ResultsFolder", "UnsafeTarget", "check_output_file", "check_output_folder", "check_results_target",
           "verify_manifest"]

MANIFEST = "manifest.json"
"""Name of the manifest inside a results folder."""
MANIFEST_FORMAT = "drake_tactile.results/1"


# --------------------------------------------------------------------------- folders

_RENAME_EXCHANGE = 2
_AT_FDCWD = -100


def _exchange(a: Path, b: Path) -> bool:
    """Atomically swap two existing paths (Linux renameat2); False where unsupported."""
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or None, use_errno=True)
        fn = libc.renameat2
    except (OSError, AttributeError):
        return False
    fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    fn.restype = ctypes.c_int
    if fn(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE) == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.ENOSYS, errno.EINVAL, errno.ENOTSUP, errno.EOPNOTSUPP):
        return False
    raise OSError(err, f"renameat2({a}, {b}, RENAME_EXCHANGE): {os.strerror(err)}")


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _sibling_pid(name: str) -> int | None:
    # ".<target>.tmp-<pid>-<random>" / ".<target>.old-<pid>-<random>"
    try:
        return int(name.rsplit("-", 2)[-2])
    except (ValueError, IndexError):
        return None


def _manifest_files(root: Path) -> dict:
    files = {}
    for p in sorted(root.rglob("*")):
        if p.is_file() and p.name != MANIFEST:
            rel = p.relative_to(root).as_posix()
            files[rel] = {"bytes": p.stat().st_size, "sha256": file_sha256(p)}
    return files


def verify_manifest(folder) -> list[str]:
    """Problems of a results folder against its ``manifest.json`` (empty list: every file
    listed exists with the recorded size and sha256, and no other file is present)."""
    folder = Path(folder)
    try:
        manifest = json.loads((folder / MANIFEST).read_text())
        listed = manifest["files"]
    except (OSError, ValueError, KeyError, TypeError) as err:
        return [f"{folder / MANIFEST}: unreadable manifest ({type(err).__name__}: {err})"]
    problems = []
    actual = _manifest_files(folder)
    for rel, rec in listed.items():
        got = actual.get(rel)
        if got is None:
            problems.append(f"{rel}: listed in the manifest but missing")
        elif got != rec:
            problems.append(f"{rel}: size/sha256 differ from the manifest")
    for rel in sorted(set(actual) - set(listed)):
        problems.append(f"{rel}: present but not in the manifest")
    return problems


REPO_ROOT = Path(__file__).resolve().parent.parent


class UnsafeTarget(InputError):
    """An output folder that :class:`ResultsFolder` will not replace (exit 2 in the tools)."""


def _is_results_folder(folder: Path) -> bool:
    try:
        manifest = json.loads((folder / MANIFEST).read_text())
    except (OSError, ValueError):
        return False
    return isinstance(manifest, dict) and manifest.get("format") == MANIFEST_FORMAT


def check_results_target(target) -> Path:
    """``target`` as an absolute path if a run may be written there (replacing what is there),
    else :class:`UnsafeTarget` saying why. Allowed: a path that does not exist yet, an empty
    folder, or a results folder of this tool (its ``manifest.json``). Refused: a file, any
    other folder, and always the current directory, the home folder, the repository and
    their ancestors, and a folder that holds a ``.git`` (a repository's work tree)."""
    path = Path(target).expanduser().absolute()
    if path.name in ("", ".", ".."):
        path = path.resolve()
    _check_ancestors(path, f"--out {target}", UnsafeTarget)
    real = path.resolve()
    if path.is_symlink():  # a link to a folder elsewhere: the run goes where it points, the link stays
        if not real.is_dir():
            raise UnsafeTarget(f"--out {target}: a symbolic link to {real}, which is not a folder")
        path = real
    protected = {"the repository": REPO_ROOT, "the home folder": Path.home().resolve(),
                 "the current directory": Path.cwd().resolve()}
    for what, p in protected.items():
        if real == p:
            raise UnsafeTarget(f"--out {target}: refusing to replace {what} ({p}); name a new or empty folder, "
                               "e.g. results/<name>")
        if real in p.parents:
            raise UnsafeTarget(f"--out {target}: refusing to replace {real}, which holds {what} ({p})")
    if not path.exists() and not path.is_symlink():
        return path
    if not path.is_dir():
        raise UnsafeTarget(f"--out {target}: {path} exists and is not a folder")
    if (path / ".git").exists():
        raise UnsafeTarget(f"--out {target}: refusing to replace {path}: it holds a .git (a repository)")
    try:
        empty = next(path.iterdir(), None) is None
    except OSError as err:
        raise UnsafeTarget(f"--out {target}: cannot list {path}: {err.strerror or err}") from None
    if not empty and not _is_results_folder(path):
        raise UnsafeTarget(f"--out {target}: refusing to replace {path}: it is not empty and holds no "
                           f"{MANIFEST} of a previous run (only a results folder of this tool or an empty "
                           "folder is replaced)")
    return path


def _check_ancestors(path: Path, what: str, error=InputError) -> None:
    """``error`` unless the nearest existing ancestor of ``path`` is a folder (``--out F/sub``
    where F is a file)."""
    for parent in path.parents:
        if parent.exists():
            if not parent.is_dir():
                raise error(f"{what}: {parent} is a file, not a folder")
            return


def check_output_file(target, option: str = "--out", *, owned=None) -> Path:
    """``target`` as an absolute path if a tool may write its output file there, else an
    :class:`~drake_tactile.errors.InputError` naming ``option`` and why (checked before any
    work): not a folder, below folders (not files), in a folder this process may write, and,
    where a file is there already, one that ``owned(path)`` recognises as this tool's output
    (None: any existing file is replaced)."""
    path = Path(target).expanduser().absolute()
    if path.name in ("", ".", ".."):
        raise InputError(f"{option} {target}: names a folder, not a file")
    _check_ancestors(path, f"{option} {target}")
    if path.is_dir():
        raise InputError(f"{option} {target}: is a folder; name a file (e.g. {path / 'out'}{path.suffix})")
    parent = next((p for p in path.parents if p.exists()), None)
    if parent is not None and not os.access(parent, os.W_OK | os.X_OK):
        raise InputError(f"{option} {target}: cannot write in {parent} (permission denied)")
    if path.exists() or path.is_symlink():
        if not path.is_file():
            raise InputError(f"{option} {target}: exists and is not a regular file")
        if owned is not None and not owned(path):
            raise InputError(f"{option} {target}: refusing to overwrite {path}: it is not an output of this tool "
                             "(name a new file, or remove it)")
    return path


def check_output_folder(target, option: str = "--out") -> Path:
    """``target`` as an absolute path if a tool may create or add to the folder there, else
    an :class:`~drake_tactile.errors.InputError` naming ``option`` and why (checked before
    any work): a folder or nothing yet, below folders (not files), writable."""
    path = Path(target).expanduser().absolute()
    _check_ancestors(path, f"{option} {target}")
    if path.exists() and not path.is_dir():
        raise InputError(f"{option} {target}: exists and is not a folder")
    existing = path if path.exists() else next((p for p in path.parents if p.exists()), None)
    if existing is not None and not os.access(existing, os.W_OK | os.X_OK):
        raise InputError(f"{option} {target}: cannot write in {existing} (permission denied)")
    return path


class ResultsFolder:
    """A run's output folder, written in a temporary sibling and moved into place at the end.

    Usage::

        with ResultsFolder("results/ball", config_hash=h) as out:
            out.write_text("config.yaml", text)          # or write any file under out.path
            np.savez(out.path / "traces" / "a.npz", ...)
            out.write_json("metrics.json", metrics)      # strict JSON

    Inside the block, ``out.path`` is the temporary folder ``<parent>/.<name>.tmp-<pid>-*``;
    the target is untouched. Only a folder :func:`check_results_target` allows is replaced.
    On a normal exit ``manifest.json`` (format, ``config_hash``,
    ``extra``, and every file's relative path, size in bytes and sha256) is written last,
    then the temporary folder replaces the target (an existing target is swapped out and
    deleted only after the new folder is in place). On an exception the temporary folder is
    deleted and the target is left as it was. After the block, ``out.path`` is the target.
    """

    def __init__(self, target, *, config_hash: str | None = None, extra: dict | None = None):
        self.target = check_results_target(target)
        self.config_hash = config_hash
        self.extra = dict(extra or {})
        self.path: Path | None = None
        self._tmp: Path | None = None

    # -- helpers usable inside the block
    def file(self, rel) -> Path:
        """Absolute path of ``rel`` inside the folder being written (parents created)."""
        if self._tmp is None:
            raise RuntimeError("ResultsFolder is not open (use it in a with block)")
        rel = Path(rel)
        if rel.is_absolute() or ".." in rel.parts:
            raise ValueError(f"file must be relative to the results folder, got {rel}")
        p = self._tmp / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        return p

    def write_bytes(self, rel, data: bytes) -> Path:
        p = self.file(rel)
        p.write_bytes(data)
        return p

    def write_text(self, rel, text: str) -> Path:
        return self.write_bytes(rel, text.encode("utf-8"))

    def write_json(self, rel, obj, indent: int | None = 1) -> Path:
        """Strict JSON (:func:`strict_json_dumps`) of ``obj``."""
        return self.write_text(rel, strict_json_dumps(obj, indent=indent))

    # -- lifecycle
    def _cleanup_stale(self) -> None:
        parent, name = self.target.parent, self.target.name
        if not parent.is_dir():
            return
        olds = []
        for p in parent.iterdir():
            for kind in ("tmp", "old"):
                if p.name.startswith(f".{name}.{kind}-"):
                    pid = _sibling_pid(p.name)
                    if pid is not None and pid != os.getpid() and _pid_alive(pid):
                        continue
                    if kind == "old":
                        olds.append(p)
                    else:
                        shutil.rmtree(p, ignore_errors=True)
        for p in sorted(olds, key=lambda q: q.stat().st_mtime):
            if not self.target.exists():
                os.replace(p, self.target)  # a killed two-rename swap: restore the old run
            else:
                shutil.rmtree(p, ignore_errors=True)

    def __enter__(self) -> "ResultsFolder":
        self.target = check_results_target(self.target)  # again: the folder may have changed since
        self.target.parent.mkdir(parents=True, exist_ok=True)
        self._cleanup_stale()
        self._tmp = Path(tempfile.mkdtemp(dir=self.target.parent, prefix=f".{self.target.name}.tmp-{os.getpid()}-"))
        self.path = self._tmp
        return self

    def __exit__(self, exc_type, exc, tb) -> bool:
        tmp, self._tmp = self._tmp, None
        if exc_type is not None:
            shutil.rmtree(tmp, ignore_errors=True)
            self.path = None
            return False
        try:
            manifest = {**self.extra, "format": MANIFEST_FORMAT, "config_hash": self.config_hash,
                        "files": _manifest_files(tmp)}
            (tmp / MANIFEST).write_text(strict_json_dumps(manifest, indent=1))
            self._commit(tmp)
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            self.path = None
            raise
        self.path = self.target
        return False

    def _commit(self, tmp: Path) -> None:
        target = self.target
        os.chmod(tmp, 0o777 & ~_UMASK)
        if not target.exists():
            os.replace(tmp, target)
            _fsync_dir(target.parent)
            return
        if _exchange(tmp, target):  # tmp now holds the old run
            _fsync_dir(target.parent)
            shutil.rmtree(tmp, ignore_errors=True)
            return
        old = Path(tempfile.mkdtemp(dir=target.parent, prefix=f".{target.name}.old-{os.getpid()}-"))
        os.rmdir(old)
        os.replace(target, old)
        try:
            os.replace(tmp, target)
        except BaseException:
            os.replace(old, target)
            raise
        _fsync_dir(target.parent)
        shutil.rmtree(old, ignore_errors=True)
