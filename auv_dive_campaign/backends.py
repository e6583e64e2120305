"""
Execution backends: a local process pool, or Dask distributed for clusters.

A backend runs ``fn(batch)`` jobs somewhere and hands back futures. The runner needs
only ``n_workers``, ``submit(fn, arg)``, ``wait_first(futures)``, ``is_crash(exc)``,
``recover()`` and ``close()``. Results depend only on each run's task (its seed), never
on the backend, the worker or the order of completion.
"""
from __future__ import annotations

import concurrent.futures as cf
import logging
import multiprocessing
import os
import threading
import time
from concurrent.futures.process import BrokenProcessPool
from typing import Any, Callable, Sequence

from .errors import CampaignConfigError

#: s between two checks of a pool worker that its parent is still alive
PARENT_CHECK_PERIOD = 0.2


def _watch_parent(parent: int, period: float = PARENT_CHECK_PERIOD) -> None:
    """End this worker process as soon as ``parent`` is gone (it was re-parented)."""
    while True:
        if os.getppid() != parent:
            os._exit(1)     # the parent died (even kill -9): leave no orphan running
        time.sleep(period)


def _worker_init(parent: int | None = None) -> None:
    """Pool worker set-up: one BLAS thread, and end with the parent process.

    A daemon thread polls ``os.getppid()``: when ``campaign run`` dies, even by SIGKILL
    (no atexit, no pool shutdown), every worker exits within `PARENT_CHECK_PERIOD`,
    also in the middle of a run (the check does not need the worker's main thread).
    """
    # One BLAS thread per worker: the runs are small and the pool already uses every core.
    for var in ('OMP_NUM_THREADS', 'OPENBLAS_NUM_THREADS', 'MKL_NUM_THREADS'):
        os.environ.setdefault(var, '1')
    if parent is not None:
        if os.getppid() != parent:
            os._exit(1)
        threading.Thread(target=_watch_parent, args=(parent,), daemon=True,
                         name='parent-watch').start()


class InlineBackend:
    """Run every job in the calling process, one after another (debugging, tiny campaigns)."""

    n_workers = 1

    def submit(self, fn: Callable[..., Any], arg: Any) -> cf.Future[Any]:
        """Run the job now; return a finished future."""
        fut: cf.Future[Any] = cf.Future()
        try:
            fut.set_result(fn(arg))
        except Exception as exc:  # noqa: BLE001 - delivered through the future
            fut.set_exception(exc)
        return fut

    def wait_first(self, futures: Sequence[cf.Future[Any]]) -> list[cf.Future[Any]]:
        """Every job is already done."""
        return list(futures)

    @staticmethod
    def is_crash(exc: BaseException) -> bool:
        """No worker to lose."""
        return False

    def recover(self) -> None:
        """Nothing to recover."""

    def close(self) -> None:
        """Nothing to close."""


class LocalBackend:
    """
    ``ProcessPoolExecutor`` on this machine; default one worker per core.

    ``start_method`` is the multiprocessing start method ('spawn' by default: safe with
    threads in the parent and portable; the child keeps the parent's environment).
    """

    def __init__(self, workers: int | None = None, start_method: str = 'spawn') -> None:
        if workers is not None and workers <= 0:
            msg = f'workers must be > 0, got {workers}'
            raise CampaignConfigError(msg)
        self.n_workers = workers or os.cpu_count() or 1
        self._ctx = multiprocessing.get_context(start_method)
        self._pool = self._new_pool()

    def _new_pool(self) -> cf.ProcessPoolExecutor:
        return cf.ProcessPoolExecutor(max_workers=self.n_workers, mp_context=self._ctx,
                                      initializer=_worker_init, initargs=(os.getpid(),))

    def submit(self, fn: Callable[..., Any], arg: Any) -> cf.Future[Any]:
        """Submit one job."""
        return self._pool.submit(fn, arg)

    def wait_first(self, futures: Sequence[cf.Future[Any]]) -> list[cf.Future[Any]]:
        """Block until at least one future is done; return the done ones."""
        done, _ = cf.wait(futures, return_when=cf.FIRST_COMPLETED)
        return list(done)

    @staticmethod
    def is_crash(exc: BaseException) -> bool:
        """Tell whether a worker process died (the job may be retried)."""
        return isinstance(exc, BrokenProcessPool)

    def recover(self) -> None:
        """Replace a broken pool with a fresh one (no-op while the pool is healthy)."""
        if getattr(self._pool, '_broken', False):
            self._pool.shutdown(wait=False, cancel_futures=True)
            self._pool = self._new_pool()

    def close(self) -> None:
        """Shut the pool down."""
        self._pool.shutdown(wait=True, cancel_futures=True)

    def __enter__(self) -> LocalBackend:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class DaskBackend:
    """
    Dask distributed: a scheduler address (real cluster) or a `LocalCluster`.

    With ``scheduler`` (e.g. ``tcp://10.0.0.5:8786``) jobs go to that cluster, whose
    workers must have ``auv_dive`` installed. Without it a ``LocalCluster`` of
    ``workers`` single-threaded workers is started on 127.0.0.1 (``processes=False``
    uses threads in this process: cheap to start, fine for tests). Its dashboard (an
    unauthenticated web UI) is off unless ``dashboard`` gives a port or ``host:port``;
    a bare port listens on 127.0.0.1 only.
    """

    def __init__(self, scheduler: str | None = None, workers: int | None = None,
                 processes: bool = True, dashboard: str | None = None) -> None:
        # optional and heavy: Dask only when this backend is used
        from distributed import Client, LocalCluster
        if workers is not None and workers <= 0:
            msg = f'workers must be > 0, got {workers}'
            raise CampaignConfigError(msg)
        self._cluster = None
        if scheduler:
            self.client = Client(scheduler)
        else:
            # processes=False talks in-process (inproc://): no socket, no host to bind.
            # The scheduler always serves HTTP (health routes); without a dashboard it
            # gets a free port on 127.0.0.1 and no Bokeh dashboard.
            where: dict[str, Any] = {'host': '127.0.0.1'} if processes else {}
            address = dashboard_address(dashboard)
            self._cluster = LocalCluster(
                n_workers=workers or os.cpu_count() or 1, threads_per_worker=1,
                processes=processes, dashboard_address=address or '127.0.0.1:0',
                scheduler_kwargs={'dashboard': address is not None},
                silence_logs=logging.WARNING, **where)
            self.client = Client(self._cluster)
        if workers and scheduler is None:
            self.client.wait_for_workers(workers)

    @property
    def n_workers(self) -> int:
        """Total worker threads on the cluster (at least 1)."""
        info = self.client.scheduler_info().get('workers', {})
        return max(1, sum(int(w.get('nthreads', 1)) for w in info.values()))

    def submit(self, fn: Callable[..., Any], arg: Any) -> Any:
        """Submit one job (never cached by key: ``pure=False``)."""
        return self.client.submit(fn, arg, pure=False)

    def wait_first(self, futures: Sequence[Any]) -> list[Any]:
        """Block until at least one future is done; return the done ones."""
        from distributed import wait  # optional: Dask (see __init__)
        done, _ = wait(list(futures), return_when='FIRST_COMPLETED')
        return list(done)

    @staticmethod
    def is_crash(exc: BaseException) -> bool:
        """Tell whether workers died running the job (Dask already retried it)."""
        # optional: Dask (see __init__)
        from distributed import KilledWorker
        from distributed.comm.core import CommClosedError  # optional: Dask
        return isinstance(exc, (KilledWorker, CommClosedError))

    def recover(self) -> None:
        """Nothing to do: Dask's nannies restart dead workers."""

    def close(self) -> None:
        """Close the client (and the local cluster if this backend started it)."""
        self.client.close()
        if self._cluster is not None:
            self._cluster.close()

    def __enter__(self) -> DaskBackend:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def dashboard_address(dashboard: str | None) -> str | None:
    """Dask ``dashboard_address`` for a ``--dashboard`` value: None (off), port -> localhost.

    Raises:
        CampaignConfigError: not a port or host:port.
    """
    if dashboard is None or dashboard == '':
        return None
    host, sep, port = str(dashboard).rpartition(':')
    if not port.isdigit() or not 0 <= int(port) <= 65535:
        msg = f'--dashboard must be a port or host:port, got {dashboard!r}'
        raise CampaignConfigError(msg)
    return f'{host if sep and host else "127.0.0.1"}:{int(port)}'


def make_backend(name: str = 'local', *, workers: int | None = None,
                 scheduler: str | None = None, processes: bool = True,
                 dashboard: str | None = None) -> Any:
    """Return a backend by name: 'local', 'dask' or 'inline'."""
    if name == 'inline':
        return InlineBackend()
    if name == 'local':
        if scheduler:
            msg = '--scheduler needs --backend dask'
            raise CampaignConfigError(msg)
        return LocalBackend(workers)
    if name == 'dask':
        dashboard_address(dashboard)        # a bad value fails before the cluster starts
        return DaskBackend(scheduler, workers, processes, dashboard)
    if dashboard is not None:
        msg = '--dashboard needs --backend dask'
        raise CampaignConfigError(msg)
    msg = f'backend must be local, dask or inline, got {name!r}'
    raise CampaignConfigError(msg)
