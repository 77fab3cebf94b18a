"""The command-line tools' common contract: exit codes, one-line errors, worker processes
that die with their parent.

Every tool in ``experiments/`` runs its ``main`` through :func:`run`, which turns what
happened into an exit code (docs/tools.md "Exit codes"):

* 0: done; 1: trials ran and some failed (the tool returns it; the failures are recorded);
* 2: bad input or environment: one line ``error: ...`` naming the key, file or address
  (:class:`InputError`, an ``OSError`` with the file it concerns, argparse's usage errors);
* 130: interrupted (Ctrl-C, SIGTERM or SIGHUP): one line, no traceback; what was written is either
  complete or absent (results folders and cache files are written atomically);
* 70 (``EX_SOFTWARE``): anything else is a bug: one line with the exception, and the path
  of a log file holding the whole traceback.

:func:`checking` marks the part of a tool that validates its input: a ``ValueError`` raised
there is bad input (exit 2); raised later, during the long work, it is a bug. Tools
validate everything before the long work starts.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import signal
import sys
import tempfile
import threading
import time
import traceback
from pathlib import Path

from drake_tactile.errors import InputError, one_line

EXIT_OK, EXIT_FAILED_TRIALS, EXIT_INPUT, EXIT_BUG, EXIT_INTERRUPTED = 0, 1, 2, 70, 130

__all__ = ["InputError", "checking", "run", "one_line", "die_with_parent", "worker_signals", "write_traceback_log",
           "add_config_arguments", "experiment_config", "apply_overrides", "QUICK",
           "EXIT_OK", "EXIT_FAILED_TRIALS", "EXIT_INPUT", "EXIT_BUG", "EXIT_INTERRUPTED"]


# ----------------------------------------------------------------------------- the config of a tool

QUICK = {"trials": 1, "test_steps": 400, "data.max_steps": 400, "learning.torque.n_epochs": 1,
         "learning.sensor.n_epochs": 1, "learning.direct.n_epochs": 1, "learning.direct_structured.n_epochs": 1,
         "learning.direct_masses": "[0.005,0.02,0.04,0.06]"}
"""What ``--quick`` sets (a smoke run: as many recorded steps as test steps, one trial, one
epoch, 4 of the direct maps' 12 contexts; and the last test trajectory only, where the
config names none)."""


def add_config_arguments(parser, *, task_default: str | None = "ball", task_required: bool = False,
                         quick: bool = False, run_flags: bool = False) -> None:
    """The tools' one config convention: ``--task``, ``--config FILE.yaml`` (an
    ``ExperimentConfig``; unknown keys are errors), ``--set key=value`` (repeatable);
    with ``quick``, ``--quick``; with ``run_flags``, ``--strategies``, ``--trials``,
    ``--seed``, ``--batch`` and ``--split``. :func:`experiment_config` applies them in one order."""
    from drake_tactile.tasks import task_names

    parser.add_argument("--task", choices=task_names(), default=None if task_required else task_default,
                        required=task_required,
                        help=f"the task ({', '.join(task_names())})" + (f"; default {task_default}" if task_default
                                                                         and not task_required else ""))
    parser.add_argument("--config", help="YAML file of ExperimentConfig (unknown keys are errors)")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="override a config field (dotted path, value parsed as YAML; repeatable)")
    if quick:
        parser.add_argument("--quick", action="store_true",
                            help="a short smoke run: " + ", ".join(f"{k}={v}" for k, v in QUICK.items())
                                 + ", the last test trajectory")
    if run_flags:
        parser.add_argument("--strategies", help="comma-separated subset of the strategies")
        parser.add_argument("--trials", type=int, help="trials per strategy and trajectory (default 3)")
        parser.add_argument("--seed", type=int, help="the experiment's random seed (default 0)")
        parser.add_argument("--batch", type=int, metavar="K",
                            help="test trials of a strategy stepped together in one plant (config 'batch'; 1: one at a time)")
        parser.add_argument("--split", choices=("test", "validation"), default=None,
                            help="run the trials on the test (default) or the validation trajectories")


def apply_overrides(config, assignments) -> None:
    """``--set key=value`` options: :func:`~drake_tactile.config.apply_override` for each;
    a bad one is an :class:`InputError` naming it (exit 2)."""
    from drake_tactile.config import apply_override

    for assignment in assignments:
        try:
            apply_override(config, assignment)
        except ValueError as err:
            raise InputError(f"--set {assignment}: {err}") from None


def experiment_config(args, base=None):
    """The ``ExperimentConfig`` of :func:`add_config_arguments`' options, in the one order
    every tool uses: the ``--config`` file (else ``base``, else the defaults), ``--task``,
    ``--quick``, the ``--set`` overrides, then the run flags (``--strategies``, ``--trials``,
    ``--seed``, ``--batch``, ``--split``). A missing or invalid file or a bad value is an
    :class:`InputError` naming it."""
    from drake_tactile.config import ExperimentConfig, load_config

    if getattr(args, "config", None):
        try:
            config = load_config(args.config, ExperimentConfig)
        except (FileNotFoundError, ValueError) as err:
            raise InputError(f"--config: {err}") from None
    else:
        config = base if base is not None else ExperimentConfig()
    if getattr(args, "task", None) is not None:
        config.task = args.task
    quick = getattr(args, "quick", False)
    if quick:
        apply_overrides(config, [f"{k}={v}" for k, v in QUICK.items()])
    apply_overrides(config, getattr(args, "set", None) or [])
    if getattr(args, "strategies", None):
        config.strategies = [s.strip() for s in args.strategies.split(",") if s.strip()]
    for name in ("trials", "seed", "batch", "split"):
        if getattr(args, name, None) is not None:
            setattr(config, name, getattr(args, name))
    if quick and not config.test_trajectories:
        from drake_tactile.trajectories import trajectory_names

        with checking("--quick"):
            config.test_trajectories = trajectory_names(config.task, config.trajectory)[-1:]
    return config


@contextlib.contextmanager
def checking(what: str = ""):
    """Within the block, a ``ValueError`` (or ``TypeError`` of a value, or a missing file)
    is the user's input: it is re-raised as :class:`InputError` (prefixed with ``what``)."""
    try:
        yield
    except InputError:
        raise
    except (ValueError, TypeError, FileNotFoundError, NotADirectoryError, IsADirectoryError) as err:
        text = one_line(err) or type(err).__name__
        raise InputError(f"{what}: {text}" if what else text) from err


def _os_error_line(err: OSError) -> str:
    what = err.strerror or one_line(err) or type(err).__name__
    if err.filename is not None:
        where = os.fsdecode(err.filename)
        if getattr(err, "filename2", None) is not None:
            where += f" -> {os.fsdecode(err.filename2)}"
        return f"{where}: {what}"
    return one_line(err) or what


def _log_dir() -> Path:
    base = os.environ.get("DRAKE_TACTILE_LOG_DIR")
    return Path(base) if base else Path(tempfile.gettempdir())


def write_traceback_log(tool: str, argv=None) -> Path | None:
    """Writes the exception being handled (its whole traceback) to a log file of ``tool``
    (``$DRAKE_TACTILE_LOG_DIR``, else the temp folder); returns its path (None if no folder
    could take it)."""
    return _write_log(tool, argv)


def _write_log(tool: str, argv) -> Path | None:
    text = (f"drake_tactile {tool}, {time.strftime('%Y-%m-%d %H:%M:%S')}, pid {os.getpid()}\n"
            f"argv: {list(argv) if argv is not None else sys.argv}\n\n{traceback.format_exc()}")
    for folder in (_log_dir(), Path(tempfile.gettempdir())):
        try:
            folder.mkdir(parents=True, exist_ok=True)
            fd, path = tempfile.mkstemp(dir=folder, prefix=f"drake_tactile-{tool}-", suffix=".log")
            with os.fdopen(fd, "w") as f:
                f.write(text)
            return Path(path)
        except OSError:
            continue
    return None


def _raise_interrupt(signum, frame):
    raise KeyboardInterrupt(f"signal {signum}")


def run(main, argv=None, *, tool: str) -> int:
    """``main(argv)``'s exit code under the contract of this module (docstring)."""
    previous = {}
    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGTERM, signal.SIGHUP):  # stop like Ctrl-C (SIGHUP: the terminal closed)
            previous[sig] = signal.signal(sig, _raise_interrupt)
    try:
        code = main(argv)
        return EXIT_OK if code is None else int(code)
    except SystemExit as exc:  # argparse: usage errors (2) and --help (0)
        if exc.code is None or isinstance(exc.code, int):
            return exc.code or 0
        print(exc.code, file=sys.stderr)
        return EXIT_INPUT
    except KeyboardInterrupt:
        print(f"{tool}: interrupted; nothing half-written was kept", file=sys.stderr, flush=True)
        return EXIT_INTERRUPTED
    except InputError as err:
        print(f"error: {one_line(err)}", file=sys.stderr, flush=True)
        return EXIT_INPUT
    except OSError as err:
        print(f"error: {_os_error_line(err)}", file=sys.stderr, flush=True)
        return EXIT_INPUT
    except Exception as err:  # noqa: BLE001 - the contract: a bug is one line and a log
        log = _write_log(tool, argv)
        where = f"; traceback in {log}" if log is not None else ""
        print(f"internal error (a bug): {type(err).__name__}: {one_line(err)}{where}", file=sys.stderr, flush=True)
        return EXIT_BUG
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


# ----------------------------------------------------------------------------- workers

_PR_SET_PDEATHSIG = 1


def die_with_parent(sig: int = signal.SIGTERM) -> None:
    """Ask the kernel to send ``sig`` to this process when its parent dies (Linux
    ``prctl(PR_SET_PDEATHSIG)``; elsewhere a daemon thread that polls the parent's pid), so
    a worker does not outlive a killed tool. Call it first thing in a worker process."""
    parent = os.getppid()
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        if libc.prctl(_PR_SET_PDEATHSIG, int(sig), 0, 0, 0) == 0:
            if os.getppid() != parent:  # the parent died before the call
                os.kill(os.getpid(), sig)
            return
    except (OSError, AttributeError):
        pass

    def watch():
        while os.getppid() == parent:
            time.sleep(0.5)
        os.kill(os.getpid(), sig)

    threading.Thread(target=watch, daemon=True, name="die-with-parent").start()


def worker_signals() -> None:
    """In a worker process of a tool's pool: Ctrl-C goes to the tool, which stops its pool
    (the worker ignores SIGINT and prints nothing), and the worker dies with its parent."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    # A pool's workers start with Ctrl-C, SIGTERM and SIGHUP blocked (drake_tactile.pool):
    # SIGTERM again ends the worker (it is how it dies with its parent), SIGHUP too.
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGTERM, signal.SIGHUP})
    die_with_parent()
