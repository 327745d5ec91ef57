"""Where sweep jobs run: joblib backends (loky processes, Dask, Ray), the active options, interrupts.

:func:`sweep_options` hands ``n_jobs``, the backend and a scheduler address to every
:func:`latentpi_lite.runner.sweep.run_jobs` call inside it and logs what each computed;
:func:`cluster_backend` connects joblib to a Dask or Ray cluster (or a local one). SIGTERM in the
main thread raises :class:`Terminated` (a ``KeyboardInterrupt``) while a sweep or an options
block runs, and an interrupted sweep kills its loky workers and removes the claims they and it
held (:func:`stop_workers_on_interrupt`).
"""

from __future__ import annotations

import contextvars
import dataclasses
import logging
import os
import signal
import threading
import time
from contextlib import contextmanager
from typing import Any, Callable, Iterator

from latentpi_lite.runner.claims import pid_alive

logger = logging.getLogger("latentpi_lite.runner.sweep")

class Terminated(KeyboardInterrupt):
    """SIGTERM, raised in the main thread so that the run stops its workers before it exits."""


def _raise_terminated(signum: int, frame: Any) -> None:
    signal.signal(signal.SIGTERM, signal.SIG_DFL)     # a second SIGTERM ends the process at once
    raise Terminated(f"stopped by signal {signum} (SIGTERM)")


def stop_local_workers(wait_s: float = 0.0) -> set[int]:
    """Kill the workers of joblib's reusable loky executor now, if it has any (idempotent).

    Returns their pids; waits up to ``wait_s`` seconds until they are gone (the kill itself is
    sent from loky's manager thread), so that nothing they do can follow what the caller does next.
    """
    try:
        from joblib.externals.loky import reusable_executor
    except ImportError:
        return set()
    executor = getattr(reusable_executor, "_executor", None)
    if executor is None:
        return set()
    pids = {pid for pid in dict(getattr(executor, "_processes", None) or {}) if isinstance(pid, int)}
    executor.shutdown(wait=False, kill_workers=True)
    deadline = time.monotonic() + wait_s
    while any(pid_alive(pid) for pid in pids) and time.monotonic() < deadline:
        time.sleep(0.02)
    return pids


@contextmanager
def stop_workers_on_interrupt(on_stopped: Callable[[set[int]], Any] | None = None) -> Iterator[None]:
    """While the block runs: SIGTERM raises :class:`Terminated` (a ``KeyboardInterrupt``) in the main
    thread instead of killing the process outright, and a ``KeyboardInterrupt`` (Ctrl-C or
    SIGTERM) kills the loky workers before it propagates, so nothing is left running.

    ``on_stopped(worker_pids)``, if given, runs once the workers are gone (waited for up to 10 s),
    before the interrupt propagates: the sweep removes the claims it and they held.

    Installs the handler only in the main thread and only over the default one; nested blocks
    leave the outer one's in place.
    """
    installed = False
    if threading.current_thread() is threading.main_thread() \
            and signal.getsignal(signal.SIGTERM) == signal.SIG_DFL:
        signal.signal(signal.SIGTERM, _raise_terminated)
        installed = True
    try:
        yield
    except KeyboardInterrupt:
        worker_pids = stop_local_workers(wait_s=10.0 if on_stopped is not None else 0.0)
        if on_stopped is not None:
            try:
                on_stopped(worker_pids)
            except Exception:  # noqa: BLE001 -- the interrupt, not this, is what propagates
                logger.exception("cleaning up after the interrupt failed")
        raise
    finally:
        if installed and signal.getsignal(signal.SIGTERM) is _raise_terminated:
            signal.signal(signal.SIGTERM, signal.SIG_DFL)


@contextmanager
def cluster_backend(backend: str, n_jobs: int, scheduler_address: str | None = None) -> Iterator[None]:
    """Make ``backend`` usable by joblib for the duration of the block.

    ``"dask"``: connect a ``dask.distributed.Client`` to ``scheduler_address`` (a running
    cluster, e.g. ``tcp://head:8786``), or start a ``LocalCluster`` of ``n_jobs`` single-threaded
    worker processes when no address is given; the client (and a local cluster) close at the end.
    ``"ray"``: register Ray's joblib backend and ``ray.init(address=scheduler_address)``.
    Any other backend (``loky``, ``threading``, ...) needs nothing. Dask and Ray are optional
    extras (``pip install -e .[dask]`` / ``.[ray]``); a missing one raises ``ValueError`` saying so.
    """
    if backend == "dask":
        try:
            from dask.distributed import Client, LocalCluster
        except ImportError as error:
            raise ValueError("backend 'dask' needs dask.distributed: pip install -e '.[dask]'") from error
        if scheduler_address:
            with Client(scheduler_address):
                yield
        else:
            workers = n_jobs if n_jobs > 0 else (os.cpu_count() or 1)
            with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                              dashboard_address=None) as cluster, Client(cluster):
                yield
    elif backend == "ray":
        try:
            import ray
            from ray.util.joblib import register_ray
        except ImportError as error:
            raise ValueError("backend 'ray' needs Ray: pip install -e '.[ray]'") from error
        register_ray()
        started_here = not ray.is_initialized()
        if started_here:
            ray.init(address=scheduler_address)
        try:
            yield
        finally:
            if started_here:
                ray.shutdown()
    else:
        if scheduler_address:
            raise ValueError(f"scheduler_address is only used by the 'dask' and 'ray' backends, not {backend!r}")
        yield


@dataclasses.dataclass(frozen=True)
class SweepOptions:
    """How :func:`run_jobs` runs jobs when its caller does not say (see :func:`sweep_options`)."""

    n_jobs: int = 1
    backend: str = "loky"
    scheduler_address: str | None = None


ACTIVE_OPTIONS: contextvars.ContextVar[SweepOptions] = contextvars.ContextVar("sweep_options",
                                                                               default=SweepOptions())
ACTIVE_LOGS: contextvars.ContextVar[tuple[list, ...]] = contextvars.ContextVar("sweep_logs", default=())


@contextmanager
def sweep_options(n_jobs: int | None = None, backend: str | None = None,
                  scheduler_address: str | None = None) -> Iterator[list[Any]]:
    """Set the defaults of every :func:`run_jobs` call inside the block, and log what they did.

    Arguments left None keep the enclosing defaults (outermost: 1 job, ``"loky"``, no address).
    Yields a list that receives the :class:`SweepResults` of each ``run_jobs`` call made inside
    the block (nested blocks log to every enclosing list), so a caller such as ``reproduce`` can
    say what each stage computed and what it read from the cache. Inside the block SIGTERM and
    Ctrl-C stop the local workers (:func:`stop_workers_on_interrupt`)::

        with sweep_options(n_jobs=2, backend="dask") as log:
            fetchpush_tables.table_1a("full")
        print(sum(results.n_computed for results in log))
    """
    current = ACTIVE_OPTIONS.get()
    options = SweepOptions(
        n_jobs=current.n_jobs if n_jobs is None else n_jobs,
        backend=current.backend if backend is None else backend,
        scheduler_address=current.scheduler_address if scheduler_address is None else scheduler_address,
    )
    log: list[Any] = []
    options_token = ACTIVE_OPTIONS.set(options)
    logs_token = ACTIVE_LOGS.set((*ACTIVE_LOGS.get(), log))
    try:
        with stop_workers_on_interrupt():
            yield log
    finally:
        ACTIVE_LOGS.reset(logs_token)
        ACTIVE_OPTIONS.reset(options_token)


