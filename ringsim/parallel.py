"""Where independent tasks run: in-process, a local process pool, or a Dask cluster.

The one home of parallel execution in ringsim: the sweeps and the linear studies (grid, size
study) use the same executors.  All have the same small interface — ``submit(fn, *args)``
returns a future, ``results(futures)`` yields ``(future, result)`` as tasks finish,
``close()`` stops the workers — so callers do not care where a task runs.  Callers place
results by an index they carry, so nothing depends on the completion order.

- :class:`SerialExecutor` runs each task in the calling process when its result is asked for.
- :class:`PoolExecutor` is a :class:`~concurrent.futures.ProcessPoolExecutor` whose workers
  never inherit the driver's state (numba, BLAS and tqdm threads make ``fork`` unsafe):
  ``forkserver`` where the OS has it — a clean server process imports the ``preload`` modules
  once and forks the workers from that state — else ``spawn``.  Each worker runs one BLAS
  thread (``threadpoolctl``: the tasks are many small dense solves, and threaded BLAS in every
  worker only contends for the cores) and exits as soon as its driver is gone.
- :class:`DaskExecutor` submits to a Dask distributed scheduler (``tcp://host:8786``) or to a
  :class:`~distributed.LocalCluster` it starts (extra ``dask``), with no dashboard unless asked.

A lost worker, forkserver or scheduler is a :class:`~ringsim.errors.SweepError` saying what
happened, raised from :meth:`results`.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import itertools
import multiprocessing
import os
import re
import threading

from . import validate
from .errors import OptionalDependencyError, ParameterError, SweepError

__all__ = ["SerialExecutor", "PoolExecutor", "DaskExecutor", "make_executor", "cpu_count",
           "map_ordered", "single_threaded_blas", "start_forkserver", "start_workers_early",
           "CONNECT_TIMEOUT", "WORKER_PRELOAD"]

#: What the forkserver imports before forking ringsim's workers: the sweep tasks, the
#: simulator and the compiled kernel (:mod:`ringsim.sweep._preload`).
WORKER_PRELOAD = ("ringsim.sweep._preload",)

#: Seconds to wait for a Dask scheduler before giving up (``--connect-timeout``).
CONNECT_TIMEOUT = 5.0

_END = object()
# Exceptions by which distributed reports lost tasks, a dead worker or scheduler.
_DASK_LOST = ("CancelledError", "FutureCancelledError", "KilledWorker", "CommClosedError")
_ADDRESS = re.compile(r"^(tcp|tls)://[^\s/:]+(:\d{1,5})?/?$")


def cpu_count():
    """Cores this process may use (the affinity mask where the OS has one)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # macOS, Windows
        return os.cpu_count() or 1


def single_threaded_blas():
    """Limit BLAS to one thread in this process (``threadpoolctl``); returns the limiter
    (usable as a context manager).  numpy's and scipy's BLAS are loaded first, so both are
    limited."""
    from threadpoolctl import threadpool_limits

    import numpy  # noqa: F401  (load the BLAS libraries so threadpoolctl finds them)
    import scipy.linalg  # noqa: F401

    return threadpool_limits(limits=1, user_api="blas")


def _watch_driver(conn):
    """Exit this worker as soon as the driver is gone (its end of ``conn`` closes).

    A pool worker blocks on a queue whose write end every worker also holds, so it never sees
    the driver die: without this, ``kill -9`` of a sweep would leave its workers behind.
    """
    try:
        conn.recv()
    except (EOFError, OSError):
        pass
    os._exit(1)


def _worker_init(conn, initializer):
    threading.Thread(target=_watch_driver, args=(conn,), daemon=True,
                     name="ringsim-driver-watch").start()
    single_threaded_blas()
    if initializer is not None:
        initializer()


class _LazyFuture:
    """A task of :class:`SerialExecutor`, run when its result is first asked for."""

    def __init__(self, fn, args):
        self._fn, self._args, self._done, self._value, self._error = fn, args, False, None, None

    def _run(self):
        if not self._done:
            try:
                self._value = self._fn(*self._args)
            except BaseException as exc:  # re-raised by result(), like a real future
                self._error = exc
            self._done = True
            self._fn = self._args = None

    def result(self):
        self._run()
        if self._error is not None:
            raise self._error
        return self._value

    def cancel(self):
        return False


class SerialExecutor:
    """Every task in the calling process, in submission order."""

    name = "serial"
    workers = 1

    def submit(self, fn, *args):
        return _LazyFuture(fn, args)

    def results(self, futures):
        for fut in futures:
            yield fut, fut.result()

    def imap_unordered(self, fn, tasks, window=None):
        """``fn(task)`` of every task, one at a time, in order."""
        for task in tasks:
            yield fn(task)

    def close(self, cancel=False):
        pass

    def describe(self):
        return "serial (in-process)"


class PoolExecutor:
    """A local process pool of ``workers`` fresh interpreters.

    Parameters
    ----------
    workers : int
    initializer : callable, optional
        Run once in every worker after it starts (e.g. load a compiled kernel).
    preload : sequence of str
        Modules the forkserver imports before forking workers.
    context : {"forkserver", "spawn"}, optional
        Start method; default ``"forkserver"`` where available, else ``"spawn"``.  ``"fork"``
        is refused (a forked numba/threads state is unsafe).
    """

    name = "pool"

    def __init__(self, workers, initializer=None, preload=(), context=None):
        self.workers = validate.positive_int("workers", workers)
        if context is None:
            methods = multiprocessing.get_all_start_methods()
            context = "forkserver" if "forkserver" in methods else "spawn"
        if context not in ("spawn", "forkserver"):
            raise ParameterError(f"context must be 'spawn' or 'forkserver', got {context!r}")
        self.context = context
        ctx = multiprocessing.get_context(context)
        if context == "forkserver" and preload:
            # Takes effect when this process starts its forkserver (once); harmless after.
            ctx.set_forkserver_preload(["numpy", *preload])
        # Only the driver holds the write end: it closes when the driver exits or is killed.
        self._alive_r, self._alive_w = ctx.Pipe(duplex=False)
        self._pool = cf.ProcessPoolExecutor(max_workers=self.workers, mp_context=ctx,
                                            initializer=_worker_init,
                                            initargs=(self._alive_r, initializer))
        # Start the workers from a thread: starting one blocks until the forkserver has
        # imported its preload modules (~0.5 s), time the driver can spend on other work.
        self._starter = threading.Thread(target=self._start_workers, daemon=True,
                                         name="ringsim-pool-start")
        self._starter.start()

    def _start_workers(self):
        try:
            for _ in range(self.workers):
                self._pool.submit(os.getpid)
        except (RuntimeError, cf.process.BrokenProcessPool):
            pass  # closed or broken before it started: reported by results()

    def submit(self, fn, *args):
        try:
            return self._pool.submit(fn, *args)
        except cf.process.BrokenProcessPool as exc:
            raise _lost_worker(exc) from None

    def results(self, futures):
        try:
            for fut in cf.as_completed(futures):
                yield fut, fut.result()
        except cf.process.BrokenProcessPool as exc:
            raise _lost_worker(exc) from None

    def imap_unordered(self, fn, tasks, window=None):
        """``fn(task)`` of every task as they finish, at most ``window`` in flight (default
        four per worker), so memory stays flat however many tasks there are."""
        window = window or 4 * self.workers
        it = iter(tasks)
        pending = set()
        try:
            while True:
                while len(pending) < window:
                    task = next(it, _END)
                    if task is _END:
                        break
                    pending.add(self.submit(fn, task))
                if not pending:
                    return
                done, pending = cf.wait(pending, return_when=cf.FIRST_COMPLETED)
                for fut in done:
                    yield fut.result()
        except cf.process.BrokenProcessPool as exc:
            raise _lost_worker(exc) from None

    def close(self, cancel=False):
        self._starter.join()
        self._pool.shutdown(wait=True, cancel_futures=cancel)
        self._alive_w.close()
        self._alive_r.close()

    def describe(self):
        return f"process pool ({self.context}), {self.workers} workers"


def start_forkserver(preload=()):
    """Start this process's forkserver now, importing ``preload`` (no-op where there is none).

    A :class:`PoolExecutor` starts it on first use and waits for it: the server imports its
    preload modules (numba, the compiled kernel: about a second) before it can fork a worker.
    Started early, e.g. before the driver itself imports, loads and validates a sweep, those
    imports run on the other core meanwhile.  Idempotent.

    Parameters
    ----------
    preload : sequence of str
        Modules the forkserver imports before forking (``numpy`` is always first).
    """
    if "forkserver" not in multiprocessing.get_all_start_methods():
        return
    from multiprocessing import forkserver

    ctx = multiprocessing.get_context("forkserver")
    if preload:
        ctx.set_forkserver_preload(["numpy", *preload])
    forkserver.ensure_running()


def start_workers_early(workers=None, scheduler=None, dask_local=False):
    """:func:`start_forkserver` with :data:`WORKER_PRELOAD` for the executor that
    :func:`make_executor` builds from these options (none for in-process or remote runs)."""
    if dask_local and scheduler is None:  # the LocalCluster's workers fork from it too
        start_forkserver(("distributed", *WORKER_PRELOAD))
    elif scheduler is None and (workers is None and cpu_count() > 1 or (
            isinstance(workers, int) and not isinstance(workers, bool) and workers > 1)):
        start_forkserver(WORKER_PRELOAD)


def _lost_worker(exc):
    return SweepError("a worker process of the pool died (killed, or out of memory); the "
                      "finished runs are kept: rerun with --resume to continue")


@contextlib.contextmanager
def _dask_losses():
    """A lost scheduler or worker as one SweepError that says ``--resume`` continues."""
    try:
        yield
    except (OSError, TimeoutError) as exc:
        raise SweepError(f"lost the connection to the Dask scheduler ({type(exc).__name__}); "
                         f"the finished runs are kept: rerun with --resume to continue") \
            from None
    except Exception as exc:
        if type(exc).__name__ in _DASK_LOST:
            raise SweepError(f"the Dask cluster lost the tasks ({type(exc).__name__}: the "
                             f"scheduler or a worker died); the finished runs are kept: rerun "
                             f"with --resume to continue") from None
        raise


def _local_cluster(LocalCluster, n, processes, dashboard, preload):
    import logging

    import dask

    # Without a dashboard nobody reads Dask's diagnostics, and by default they cost: workers
    # sample their stacks every 10 ms (several per cent of the runs on a busy core), and the
    # scheduler, which lives in this process, keeps ~12 kB of logs per task (transitions,
    # task stream, computations): 24 MB per 2000 tasks, growing with the sweep.
    options = {} if dashboard else {
        "distributed.worker.profile.enabled": False,
        "distributed.admin.low-level-log-length": 10,
        "distributed.admin.log-length": 100,
        "distributed.scheduler.dashboard.tasks.task-stream-length": 10,
        "distributed.diagnostics.computations.max-history": 1}
    if processes and "forkserver" in multiprocessing.get_all_start_methods():
        start_forkserver(("distributed", *preload))
        options["distributed.worker.multiprocessing-method"] = "forkserver"
    with dask.config.set(options):
        return LocalCluster(n_workers=n, threads_per_worker=1, processes=processes,
                            dashboard_address=":0",  # a free port: never clashes
                            scheduler_kwargs={"dashboard": bool(dashboard)},
                            silence_logs=logging.ERROR)


class DaskExecutor:
    """A Dask distributed cluster: an existing scheduler or a new :class:`LocalCluster`.

    Parameters
    ----------
    address : str, optional
        Scheduler address (``tcp://host:8786``); None starts a LocalCluster.
    workers : int, optional
        Workers of the LocalCluster (default: every core).
    processes : bool
        LocalCluster workers as processes (default) or threads of this process.
    initializer : callable, optional
        Run once on every worker (``Client.run``).
    timeout : float
        Seconds to wait for the scheduler [s].
    dashboard : bool
        Serve the Dask dashboard of a LocalCluster (on a free port).
    preload : sequence of str
        Modules a LocalCluster's worker processes start with: they are forked from this
        process's forkserver (:func:`start_forkserver`), which imports ``distributed`` and
        these first, instead of each starting a fresh interpreter that imports everything.
    """

    name = "dask"

    def __init__(self, address=None, workers=None, processes=True, initializer=None,
                 timeout=CONNECT_TIMEOUT, dashboard=False, preload=()):
        try:
            import logging

            from distributed import Client, LocalCluster
        except ImportError:
            raise OptionalDependencyError("--scheduler and --dask-local need Dask: pip install "
                                          "'ringsim[dask]' (dask[distributed])") from None
        timeout = validate.number("connect timeout", timeout, "s", "positive")
        if address is not None and (not isinstance(address, str) or not _ADDRESS.match(address)):
            raise SweepError(f"--scheduler {str(address)[:60]!r} is not a Dask scheduler "
                             f"address; write tcp://HOST:PORT or tls://HOST:PORT (e.g. "
                             f"tcp://10.0.0.5:8786)")
        self._cluster = self._client = None
        self.address = address
        # distributed logs lost connections at ERROR level on stderr; the executor reports
        # them as one SweepError instead
        self._loggers = {name: logging.getLogger(name).level
                         for name in ("distributed", "distributed.client", "tornado")}
        for name in self._loggers:
            logging.getLogger(name).setLevel(logging.CRITICAL)
        try:
            if address is None:
                n = validate.positive_int("workers", workers if workers is not None
                                          else cpu_count())
                self._cluster = _local_cluster(LocalCluster, n, processes, dashboard, preload)
                self._client = Client(self._cluster, timeout=timeout)
            else:
                self._client = Client(address, timeout=timeout)
        except Exception as exc:  # noqa: BLE001 - distributed raises many kinds here
            self.close()
            where = address or "the LocalCluster"
            raise SweepError(f"cannot connect to the Dask scheduler at {where} within "
                             f"{timeout:g} s ({type(exc).__name__})") from None
        self.dashboard_link = self._cluster.dashboard_link if dashboard and self._cluster \
            else None
        self.workers = max(1, len(self._client.scheduler_info().get("workers", {})))
        self.processes = processes
        if initializer is not None:
            self._client.run(initializer)

    def submit(self, fn, *args):
        # pure=False: a task is work to run, never a cached value to deduplicate.
        return self._client.submit(fn, *args, pure=False)

    def results(self, futures):
        from distributed import as_completed

        with _dask_losses():
            for fut in as_completed(futures):
                yield fut, fut.result()

    def imap_unordered(self, fn, tasks, window=None):
        """``fn(task)`` of every task as they finish, at most ``window`` in flight (default
        four per worker): chunked submission with flat memory on the scheduler."""
        from distributed import as_completed

        window = window or 4 * self.workers
        it = iter(tasks)
        first = [self.submit(fn, t) for t in itertools.islice(it, window)]
        if not first:
            return
        ac = as_completed(first)
        with _dask_losses():
            for fut in ac:
                value = fut.result()
                task = next(it, _END)
                if task is not _END:
                    ac.add(self.submit(fn, task))
                yield value

    def close(self, cancel=False):
        import logging

        if self._client is not None:
            with contextlib.suppress(Exception):
                self._client.close()
        if self._cluster is not None:
            with contextlib.suppress(Exception):
                self._cluster.close()
        self._client = self._cluster = None
        for name, level in getattr(self, "_loggers", {}).items():
            logging.getLogger(name).setLevel(level)

    def describe(self):
        if self.address:
            return f"dask scheduler {self.address}, {self.workers} workers"
        kind = "processes" if self.processes else "threads"
        return f"dask LocalCluster, {self.workers} workers ({kind})"


def make_executor(workers=None, scheduler=None, dask_local=False, dask_processes=True,
                  initializer=None, preload=(), timeout=CONNECT_TIMEOUT, dashboard=False):
    """The executor for the CLI options ``--workers``, ``--scheduler``, ``--dask-local``.

    Parameters
    ----------
    workers : int, optional
        Local workers (default every core); 1 runs serially in-process.
    scheduler : str, optional
        Address of a running Dask scheduler.
    dask_local : bool
        Start a Dask LocalCluster of ``workers`` workers.
    dask_processes : bool
        LocalCluster workers as processes (default) or threads.
    initializer : callable, optional
        Run once in every worker.
    preload : sequence of str
        Modules a local pool's forkserver imports first.
    timeout : float
        Dask connect timeout [s].
    dashboard : bool
        Dask LocalCluster: serve the dashboard.
    """
    if scheduler is not None and dask_local:
        raise ParameterError("give --scheduler or --dask-local, not both")
    if scheduler is not None:
        if workers is not None:
            raise ParameterError("--workers sets the local workers; a --scheduler cluster has "
                                 "its own")
        return DaskExecutor(address=scheduler, initializer=initializer, timeout=timeout)
    if dask_local:
        return DaskExecutor(workers=workers, processes=dask_processes, initializer=initializer,
                            timeout=timeout, dashboard=dashboard, preload=preload)
    workers = validate.positive_int("workers", workers if workers is not None else cpu_count())
    if workers == 1:
        return SerialExecutor()
    return PoolExecutor(workers, initializer=initializer, preload=preload)


def map_ordered(fn, tasks, workers=1, progress=None, desc="tasks"):
    """``[fn(*t) for t in tasks]`` on ``workers`` local processes, results in task order.

    Parameters
    ----------
    fn : callable
        A module-level function (it is sent to the workers).
    tasks : sequence of tuple
    workers : int
        1 runs in this process.
    progress : bool, optional
        A progress report (see :mod:`ringsim.progress`).
    """
    from .progress import progress_bar

    workers = validate.positive_int("workers", workers)
    tasks = list(tasks)
    out = [None] * len(tasks)
    ex = SerialExecutor() if workers == 1 or len(tasks) <= 1 else \
        PoolExecutor(min(workers, len(tasks)))
    try:
        with progress_bar(len(tasks), desc, unit="task", enabled=progress) as bar:
            futures = {ex.submit(fn, *t): i for i, t in enumerate(tasks)}
            for fut, value in ex.results(list(futures)):
                out[futures[fut]] = value
                bar.update()
    finally:
        ex.close(cancel=True)
    return out
