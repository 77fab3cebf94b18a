"""The process pool of a run: Dask distributed, one pool for data collection, training and
trials (and the sweep's cells).

``Pool(workers)`` starts a ``LocalCluster`` of ``workers`` single-threaded worker
processes on this machine; with ``workers == 1`` there is no cluster and the work runs in
this process. ``Pool(scheduler=ADDRESS)`` uses an existing Dask cluster instead (started
with ``dask scheduler`` and ``dask worker ADDRESS``): its workers must import this package
and see this machine's files (the cache and the results folder). Leaving the ``with`` block
closes the client and the local cluster's workers, also on an error or Ctrl-C. The local
workers follow :func:`drake_tactile.cli.worker_signals`: Ctrl-C goes to the tool, and a
worker dies with the tool.

Work goes in as plain functions of picklable arguments: :meth:`Pool.map_unordered` runs
``fn(item, *shared)`` for every item (``shared`` sent to each worker once, not per item)
and yields the results as they finish; :meth:`Pool.submit` starts one call and returns its
future.
"""

from __future__ import annotations

import logging
import signal
import socket

from drake_tactile.errors import InputError

__all__ = ["Pool", "check_scheduler", "DEFERRED_SIGNALS"]

DEFERRED_SIGNALS = {signal.SIGINT, signal.SIGTERM, signal.SIGHUP}
"""Held back while a local pool starts and while it closes (:class:`Pool`)."""


def check_scheduler(address: str, timeout_s: float = 5.0) -> None:
    """An :class:`~drake_tactile.errors.InputError` naming ``address`` unless something
    accepts a TCP connection there within ``timeout_s`` (checked before any work; Dask's own
    client waits ~40 s and then fails with a traceback)."""
    from urllib.parse import urlsplit

    parts = urlsplit(address if "://" in address else f"tcp://{address}")
    if parts.scheme not in ("tcp", "tls"):
        raise InputError(f"--scheduler {address}: expected tcp://HOST:PORT (or tls://), got scheme {parts.scheme!r}")
    try:
        host, port = parts.hostname, parts.port
    except ValueError as err:
        raise InputError(f"--scheduler {address}: {err}") from None
    if not host or port is None:
        raise InputError(f"--scheduler {address}: expected tcp://HOST:PORT")
    try:
        socket.create_connection((host, port), timeout=timeout_s).close()
    except OSError as err:
        raise InputError(f"--scheduler {address}: nothing answers at {host}:{port} "
                         f"({err.strerror or type(err).__name__}); start one with `dask scheduler`") from None


class _ClosingHeartbeat(logging.Filter):
    """Drops a worker's "Failed to communicate with scheduler during heartbeat" record while
    the worker is closing: the scheduler of a pool that is shutting down may go first, and
    Dask logs the lost heartbeat as an error with tracebacks although nothing failed."""

    def __init__(self, worker):
        super().__init__()
        self.worker = worker

    def filter(self, record: logging.LogRecord) -> bool:
        if "Failed to communicate with scheduler during heartbeat" not in record.getMessage():
            return True
        status = str(getattr(self.worker, "status", ""))
        return not any(word in status for word in ("closing", "closed", "failed"))


class _Shutdown(logging.Filter):
    """Drops the scheduler's "... caused the cluster to lose scattered data" record while the
    pool closes on purpose: objects a caller still held (a ``submit``'s shared arguments) go
    with the workers then, as they should, and Dask logs that as an error."""

    def filter(self, record: logging.LogRecord) -> bool:
        return "lose scattered data" not in record.getMessage()


def _worker_setup(dask_worker=None) -> None:
    """Runs in every local worker process when it starts (a Dask worker plugin)."""
    from drake_tactile.cli import worker_signals

    if dask_worker is not None:
        logging.getLogger("distributed.worker").addFilter(_ClosingHeartbeat(dask_worker))

    try:
        worker_signals()
    except ValueError:  # not the process's main thread: handlers cannot be set there
        import signal

        from drake_tactile.cli import die_with_parent

        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGTERM, signal.SIGHUP})
        die_with_parent()


class Pool:
    """Dask workers for a run (module docstring). ``workers``: local worker processes
    (1: none, the work runs here, unless ``always_dask``: a cluster of one worker process);
    ``scheduler``: an existing cluster's address instead."""

    def __init__(self, workers: int = 1, scheduler: str | None = None, *, always_dask: bool = False):
        if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
            raise ValueError(f"workers must be an integer >= 1, got {workers!r}")
        self.workers, self.scheduler, self.always_dask = workers, scheduler, always_dask
        self.client = None
        self.security = None
        """The local cluster's TLS credentials (None: no local cluster)."""
        self._cluster = None

    def __enter__(self) -> "Pool":
        if self.scheduler is not None:
            check_scheduler(self.scheduler)
            from dask.distributed import Client

            try:
                # security=None: Dask's own configuration (distributed.comm.tls.*), docs/tools.md
                self.client = Client(self.scheduler, timeout="10s")
            except (OSError, TimeoutError) as err:
                raise InputError(f"--scheduler {self.scheduler}: no Dask scheduler answered ({err})") from None
        elif self.workers > 1 or self.always_dask:
            from dask.distributed import Client, LocalCluster
            from distributed.diagnostics.plugin import WorkerPlugin
            from distributed.security import Security

            class ToolWorker(WorkerPlugin):
                name = "drake_tactile-worker"

                def setup(self, worker):
                    _worker_setup(worker)

            # Ctrl-C, SIGTERM and SIGHUP wait while the pool starts: the threads Dask starts
            # now (and the worker processes they spawn, which inherit the mask) never see
            # them, so no worker is interrupted while it imports; a signal that came
            # meanwhile is delivered to this thread when the pool is up, and closes it.
            # (multiprocessing's resource tracker, when it is launched by a spawn, unblocks
            # SIGINT and SIGTERM in the spawning thread: it is launched here, first.)
            from multiprocessing import resource_tracker

            resource_tracker.ensure_running()
            deferred = signal.pthread_sigmask(signal.SIG_BLOCK, DEFERRED_SIGNALS)
            try:
                # TLS with mutual authentication under credentials made for this pool alone
                # (kept in memory, handed to the workers at their start): a process that
                # does not hold them cannot connect. No dashboard; the scheduler's HTTP
                # endpoint on a free local port.
                self.security = Security.temporary()
                self._cluster = LocalCluster(n_workers=self.workers, threads_per_worker=1, processes=True,
                                             protocol="tls://", security=self.security, dashboard_address=None,
                                             scheduler_kwargs={"dashboard_address": "127.0.0.1:0"},
                                             silence_logs=logging.ERROR)
                self.client = Client(self._cluster, security=self.security)
                self.client.register_plugin(ToolWorker())
                signal.pthread_sigmask(signal.SIG_SETMASK, deferred)  # a pending Ctrl-C is raised here
            except BaseException:
                signal.pthread_sigmask(signal.SIG_BLOCK, DEFERRED_SIGNALS)
                try:
                    self.close()
                finally:
                    signal.pthread_sigmask(signal.SIG_SETMASK, deferred)
                raise
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        """Stops the local cluster (its workers first, then its scheduler), then the client
        (idempotent). In the other order the client's goodbye can reach the scheduler while
        a worker still beats its heart to it, and that worker logs the scheduler's going as
        an error with two tracebacks (measured: benchmarks/good_run_stderr.py)."""
        client, cluster, self.client, self._cluster = self.client, self._cluster, None, None
        if cluster is not None:
            scheduler_log = logging.getLogger("distributed.scheduler")
            quiet = _Shutdown()
            scheduler_log.addFilter(quiet)
            try:
                cluster.close()
            finally:
                scheduler_log.removeFilter(quiet)
        if client is not None:
            client.close()

    @property
    def parallel(self) -> bool:
        """True when the work goes to Dask workers (not run in this process)."""
        return self.client is not None

    @property
    def size(self) -> int:
        """Worker processes the work is spread over (1 when it runs here)."""
        return len(self.client.scheduler_info()["workers"]) if self.client is not None else 1

    def describe(self) -> str:
        if self.client is None:
            return "1 process (no pool)"
        return f"dask {self.client.scheduler.address}, {self.size} worker(s)"

    def _shared(self, shared) -> list:
        # Each object in a one-item list, so that a container is sent whole, not its items.
        return [self.client.scatter([obj], broadcast=True, hash=False)[0] for obj in shared]

    def map_unordered(self, fn, items, *shared):
        """``fn(item, *shared)`` for every item, the results yielded as they finish (in the
        order of ``items`` when the work runs here). Items start in the order given. Leaving
        the iteration early cancels what has not started."""
        items = list(items)
        if self.client is None:
            for item in items:
                yield fn(item, *shared)
            return
        from dask.distributed import as_completed

        args = self._shared(shared)
        futures = [self.client.submit(fn, item, *args, pure=False) for item in items]
        try:
            for future in as_completed(futures):
                yield future.result()
        finally:
            self.client.cancel([f for f in futures if not f.done()])
            self.client.cancel(args)  # the shared objects are released, not lost when the pool closes

    def submit(self, fn, *args):
        """Starts ``fn(*args)`` on a worker; returns its Dask future (``.result()``,
        ``.done()``, ``.cancel()``). Only on a parallel pool."""
        if self.client is None:
            raise RuntimeError("Pool.submit needs Dask workers (workers > 1 or a scheduler)")
        return self.client.submit(fn, *args, pure=False)
