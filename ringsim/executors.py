"""Where the runs of a sweep execute: in-process, a local process pool, or a Dask cluster.

All executors have the same small interface — ``submit(fn, *args)`` returns a future,
``as_completed(futures)`` yields them as they finish, ``close()`` stops the workers — so the
driver (:func:`ringsim.sweeprun.run_sweep`) does not care where a task runs.  Results carry
their point index and are placed by it, so nothing depends on the completion order.

- :class:`SerialExecutor` runs each task in the calling process when its result is asked for
  (so results still arrive one at a time).
- :class:`PoolExecutor` is a :class:`~concurrent.futures.ProcessPoolExecutor` whose workers
  never inherit the driver's state (numba, BLAS and tqdm threads make ``fork`` unsafe):
  ``forkserver`` where the OS has it — a clean server process imports numpy, scipy, numba and
  the simulator once and forks the workers from that state, which on a 2-core machine starts
  the pool ~0.4 s sooner than ``spawn`` — else ``spawn`` (Windows).  Each worker loads the
  compiled kernel from numba's on-disk cache at start-up instead of in its first run.
- :class:`DaskExecutor` submits to a Dask distributed scheduler (``tcp://host:8786``) or to a
  :class:`~distributed.LocalCluster` it starts (needs the ``dask`` extra).
"""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing
import os
import threading

from .errors import OptionalDependencyError, ParameterError, SweepError

__all__ = ["SerialExecutor", "PoolExecutor", "DaskExecutor", "make_executor"]


# Imported by the forkserver before it forks workers: the heavy part of a worker's start-up.
_PRELOAD = ("numpy", "numba", "scipy.linalg", "h5py", "ringsim.simulation", "ringsim._kernel",
            "ringsim.linear", "ringsim.gainsfile", "ringsim.sweeprun")


def cpu_count():
    """Cores this process may use (the affinity mask where the OS has one)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # macOS, Windows
        return os.cpu_count() or 1


def _check_workers(workers):
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ParameterError(f"workers must be an integer >= 1, got {workers!r}")
    return workers


def warm_up():
    """Import the simulator and load the compiled kernel in this process.

    A tiny all-human ring is simulated: it has the kernel's argument types, so numba loads the
    cached machine code of the real runs (or compiles it once) here rather than in a timed
    run.
    """
    from .scenario import scenario_from_dict
    from .simulation import simulate

    tiny = scenario_from_dict({"ring": {"vehicles": 3}, "av": {"ids": [], "controller": "human"},
                               "integrator": {"horizon": 0.02, "log_interval": 0.01}})
    simulate(tiny)
    return os.getpid()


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


def _worker_init(conn):
    threading.Thread(target=_watch_driver, args=(conn,), daemon=True,
                     name="ringsim-driver-watch").start()
    warm_up()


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

    def as_completed(self, futures):
        for fut in futures:
            fut._run()
            yield fut

    def close(self, cancel=False):
        pass

    def describe(self):
        return "serial (in-process)"


class PoolExecutor:
    """A local process pool of ``workers`` spawned interpreters.

    Parameters
    ----------
    workers : int
    context : {"forkserver", "spawn"}, optional
        Start method; default ``"forkserver"`` where available, else ``"spawn"``.  ``"fork"``
        is refused (a forked numba/threads state is unsafe).
    """

    name = "pool"

    def __init__(self, workers, context=None):
        self.workers = _check_workers(workers)
        if context is None:
            methods = multiprocessing.get_all_start_methods()
            context = "forkserver" if "forkserver" in methods else "spawn"
        if context not in ("spawn", "forkserver"):
            raise ParameterError(f"context must be 'spawn' or 'forkserver', got {context!r}")
        self.context = context
        ctx = multiprocessing.get_context(context)
        if context == "forkserver":
            # Takes effect when this process starts its forkserver (once); harmless after.
            ctx.set_forkserver_preload(list(_PRELOAD))
        # Only the driver holds the write end: it closes when the driver exits or is killed.
        self._alive_r, self._alive_w = ctx.Pipe(duplex=False)
        self._pool = cf.ProcessPoolExecutor(max_workers=self.workers, mp_context=ctx,
                                            initializer=_worker_init,
                                            initargs=(self._alive_r,))
        # Start the workers from a thread: starting one blocks until the forkserver has
        # imported its preload modules (~0.5 s), time the driver spends designing the gains.
        # A submit from the driver waits on the pool's lock until the workers are started.
        self._starter = threading.Thread(target=self._start_workers, daemon=True,
                                         name="ringsim-pool-start")
        self._starter.start()

    def _start_workers(self):
        for _ in range(self.workers):
            self._pool.submit(os.getpid)

    def submit(self, fn, *args):
        return self._pool.submit(fn, *args)

    def as_completed(self, futures):
        try:
            yield from cf.as_completed(futures)
        except cf.process.BrokenProcessPool as exc:
            raise SweepError(f"a worker process died ({exc}); the finished runs are kept: "
                             f"rerun with --resume") from None

    def close(self, cancel=False):
        self._starter.join()
        self._pool.shutdown(wait=True, cancel_futures=cancel)
        self._alive_w.close()
        self._alive_r.close()

    def describe(self):
        return f"process pool ({self.context}), {self.workers} workers"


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
    """

    name = "dask"

    def __init__(self, address=None, workers=None, processes=True):
        try:
            import logging

            from distributed import Client, LocalCluster
        except ImportError:
            raise OptionalDependencyError("--scheduler and --dask-local need Dask: pip install "
                                          "'ringsim[dask]' (dask[distributed])") from None
        self._cluster = None
        self.address = address
        try:
            if address is None:
                n = _check_workers(workers if workers is not None else cpu_count())
                self._cluster = LocalCluster(n_workers=n, threads_per_worker=1,
                                             processes=processes, dashboard_address=None,
                                             silence_logs=logging.ERROR)
                self._client = Client(self._cluster)
            else:
                self._client = Client(address, timeout=10)
        except (OSError, TimeoutError) as exc:
            self.close()
            raise SweepError(f"cannot connect to the Dask scheduler at {address}: "
                             f"{exc}") from None
        self.workers = max(1, len(self._client.scheduler_info().get("workers", {})))
        self.processes = processes
        # Load the kernel on every worker now, so no run's simulate time includes it.
        self._client.run(warm_up)

    def submit(self, fn, *args):
        # pure=False: a task is a simulation to run, never a cached value to deduplicate.
        return self._client.submit(fn, *args, pure=False)

    def as_completed(self, futures):
        from distributed import as_completed

        yield from as_completed(futures)

    def close(self, cancel=False):
        client = getattr(self, "_client", None)
        if client is not None:
            client.close()
        if self._cluster is not None:
            self._cluster.close()

    def describe(self):
        if self.address:
            return f"dask scheduler {self.address}, {self.workers} workers"
        kind = "processes" if self.processes else "threads"
        return f"dask LocalCluster, {self.workers} workers ({kind})"


def make_executor(workers=None, scheduler=None, dask_local=False, dask_processes=True):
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
    """
    if scheduler is not None and dask_local:
        raise ParameterError("give --scheduler or --dask-local, not both")
    if scheduler is not None:
        if workers is not None:
            raise ParameterError("--workers sets the local workers; a --scheduler cluster has "
                                 "its own")
        return DaskExecutor(address=scheduler)
    if dask_local:
        return DaskExecutor(workers=workers, processes=dask_processes)
    workers = _check_workers(workers if workers is not None else cpu_count())
    return SerialExecutor() if workers == 1 else PoolExecutor(workers)
