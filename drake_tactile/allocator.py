"""A faster C allocator for the processes that simulate: the CLI re-executes itself with
``LD_PRELOAD``.

glibc's ``malloc``/``free`` (with ``malloc_consolidate``) are ~21 % of a plant-and-station
benchmark here (``perf record python benchmarks/step_cost.py --plant-only``: Drake's
discrete step allocates and frees its scratch every step, numpy its temporaries). With
mimalloc, tcmalloc or jemalloc preloaded a plant step is ~25-30 % cheaper and the results
are bit for bit the same (docs/speed.md). A library cannot be swapped in after the process has started (memory already
handed out by one allocator must be freed by it), so :func:`preload_fast_allocator`, the
first statement of a simulating CLI, re-executes the interpreter with the library in
``LD_PRELOAD`` before anything heavy is imported; child processes (the trial and data
pools, the direct map's training helper, a Dask ``LocalCluster``) inherit the environment.

``DRAKE_TACTILE_ALLOCATOR`` chooses: ``auto`` (default: the first of :data:`CANDIDATES`
installed, else the system's), ``system`` (glibc's, no re-execution), a name of
:data:`CANDIDATES`, or a path to a shared library. Debian/Ubuntu: ``apt-get install
libmimalloc2.0`` (or ``libtcmalloc-minimal4``, ``libjemalloc2``); without one the system
allocator is used, with the same results, slower.

``python -m drake_tactile.allocator`` prints the library ``auto`` would preload (nothing
if none): ``LD_PRELOAD=$(python -m drake_tactile.allocator) dask worker ...`` gives a
hand-started Dask worker the same allocator.
"""

from __future__ import annotations

import os
import sys

ENV = "DRAKE_TACTILE_ALLOCATOR"
"""Environment variable choosing the allocator (module docstring)."""
CANDIDATES = (
    ("mimalloc", "libmimalloc.so.2"),
    ("tcmalloc", "libtcmalloc_minimal.so.4"),
    ("jemalloc", "libjemalloc.so.2"),
)
"""(name, soname) in order of preference (their costs: docs/speed.md, ``step_cost.py
--plant-only``)."""
_MARK = "DRAKE_TACTILE_ALLOCATOR_PRELOADED"
_LIB_DIRS = ("/usr/lib/x86_64-linux-gnu", "/usr/lib/aarch64-linux-gnu", "/usr/lib64", "/usr/lib",
             "/usr/local/lib", "/lib/x86_64-linux-gnu", "/lib/aarch64-linux-gnu")


def find_allocator(choice: str | None = None) -> str | None:
    """The path of the library ``choice`` (default: ``$DRAKE_TACTILE_ALLOCATOR`` or
    ``auto``) names, or None for the system allocator. ``ValueError`` for an unknown name
    or a path that is not a file; a named allocator that is not installed is
    ``FileNotFoundError``."""
    choice = (os.environ.get(ENV, "auto") if choice is None else choice).strip() or "auto"
    if choice == "system":
        return None
    if os.sep in choice:
        if not os.path.isfile(choice):
            raise ValueError(f"{ENV}={choice}: no such file")
        return os.path.abspath(choice)
    names = dict(CANDIDATES)
    if choice != "auto" and choice not in names:
        raise ValueError(f"{ENV}={choice!r}: expected auto, system, a path, or one of {', '.join(names)}")
    wanted = CANDIDATES if choice == "auto" else ((choice, names[choice]),)
    for _, soname in wanted:
        for d in _LIB_DIRS:
            path = os.path.join(d, soname)
            if os.path.isfile(path):
                return path
    if choice != "auto":
        raise FileNotFoundError(f"{ENV}={choice}: {names[choice]} not found in {', '.join(_LIB_DIRS)}")
    return None


def active_allocator() -> str:
    """Which allocator this process runs on: the preloaded library's file name if one of
    :data:`CANDIDATES` (or the ``DRAKE_TACTILE_ALLOCATOR`` path) is mapped into it, else
    ``"system"`` (read from ``/proc/self/maps``; ``"unknown"`` where that cannot be read)."""
    try:
        with open("/proc/self/maps") as f:
            maps = f.read()
    except OSError:
        return "unknown"
    wanted = [soname for _, soname in CANDIDATES]
    chosen = os.environ.get(ENV, "")
    if os.sep in chosen:
        wanted.append(os.path.basename(os.path.realpath(chosen)))
    for line in maps.splitlines():
        name = os.path.basename(line.rsplit(" ", 1)[-1])
        # The mapped file is the library itself: libmimalloc.so.2 may be libmimalloc.so.2.0.
        for soname in wanted:
            if name == soname or name.startswith(soname + "."):
                return soname
    return "system"


def preload_fast_allocator() -> None:
    """Re-executes this interpreter (same arguments, same environment plus ``LD_PRELOAD``)
    on the allocator :func:`find_allocator` picks; returns without doing anything when it
    picks the system's, when not on Linux, or when this process (or its parent) already
    did. Call it first, before heavy imports: what ran before is run again. A bad
    ``DRAKE_TACTILE_ALLOCATOR`` is reported on stderr and the system allocator is used."""
    if not sys.platform.startswith("linux") or os.environ.get(_MARK):
        return
    try:
        lib = find_allocator()
    except (ValueError, FileNotFoundError) as err:
        print(f"warning: {err}; using the system allocator", file=sys.stderr)
        return
    if lib is None:
        return
    preload = os.environ.get("LD_PRELOAD", "")
    if lib in preload.replace(" ", ":").split(":"):
        return
    env = dict(os.environ, **{_MARK: lib, "LD_PRELOAD": f"{lib}:{preload}" if preload else lib})
    sys.stdout.flush()
    sys.stderr.flush()
    try:
        os.execve(sys.executable, sys.orig_argv, env)
    except OSError as err:
        print(f"warning: could not re-execute with LD_PRELOAD={lib} ({err}); using the system allocator",
              file=sys.stderr)


if __name__ == "__main__":
    try:
        found = find_allocator()
    except (ValueError, FileNotFoundError) as err:
        sys.exit(f"error: {err}")
    if found:
        print(found)
