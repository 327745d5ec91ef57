"""Where sweep jobs run: joblib backends (loky processes, Dask, Ray), and interrupts.

:func:`cluster_backend` connects joblib to a Dask or Ray cluster (or a local one). SIGTERM in the
main thread raises :class:`Terminated` (a ``KeyboardInterrupt``) while a sweep (or any block under
:func:`stop_workers_on_interrupt`, e.g. a ``reproduce`` stage) runs, and an interrupted sweep kills
its loky workers and removes the claims they and it held.
"""

from __future__ import annotations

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


