"""Task-agnostic sweep runner: jobs -> one cached JSON record per job, run in parallel with joblib.

:func:`run_jobs` calls ``job_fn(job) -> dict`` for every job whose record is not cached yet and
writes ``<results_dir>/<experiment>/<key>.json`` atomically, inside the worker, as soon as the job
ends; so an interrupted sweep loses at most the jobs that were running, and a rerun computes only
what is missing. The parts: :mod:`~latentpi_lite.runner.jobs` (jobs, keys, records and their
checks), :mod:`~latentpi_lite.runner.claims` (per-job claims shared by concurrent runs),
:mod:`~latentpi_lite.runner.backends` (loky, Dask, Ray; interrupts); import their names from
there.

Jobs run through ``joblib.Parallel`` under ``joblib.parallel_config(backend=...)``: ``"loky"``
(processes, the default), ``"threading"``, or any registered backend (``"dask"``, ``"ray"``) by
name. ``job_fn`` must be picklable: a module-level function.
"""

from __future__ import annotations

import functools
import json
import logging
import os
import pickle
import time
import traceback
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable

from latentpi_lite import config, provenance, validate

from latentpi_lite.runner.backends import cluster_backend, stop_workers_on_interrupt
from latentpi_lite.runner.claims import (CLAIM_TIMEOUT_S, claim_heartbeat, claim_path, claim_stale_reason,
                                         describe_owner, exit_with_parent, read_claim, release_claim,
                                         release_claims, try_claim)
from latentpi_lite.runner.jobs import (RESULT_SCHEMA_VERSION, SAFE_NAME, ResultCheck, job_fields, job_key,
                                       read_valid_record, record_json, result_path, result_problems, utc_now)

logger = logging.getLogger(__name__)

class JobFailedError(RuntimeError):
    """One or more jobs of a sweep raised; the message names them. Finished jobs stay cached."""


@contextmanager
def _job_environment(job: Any):
    """Seed ``random``, numpy's global generator and torch's from ``job.seed``
    (:func:`config.set_seed`), so that a job that forgets to seed still gives the same numbers in
    whichever worker, backend and order it runs. ``job_fn`` should still seed what it uses; what
    it reads (folders, the profile) comes with the job and the bound ``job_fn``, never from the
    worker's environment."""
    seed = getattr(job, "seed", None)
    if validate.is_int(seed) and seed >= 0:
        config.set_seed(int(seed))
    yield


def _callable_name(fn: Callable) -> str:
    while isinstance(fn, functools.partial):         # e.g. a job function with its folder bound
        fn = fn.func
    name = getattr(fn, "__qualname__", None)
    return f"{getattr(fn, '__module__', '?')}.{name}" if name else repr(fn)


def _picklable_exception(exc: BaseException) -> BaseException:
    try:
        pickle.loads(pickle.dumps(exc))
        return exc
    except Exception:
        return RuntimeError(f"{type(exc).__name__}: {exc}")


def _run_and_store(job: Any, job_fn: Callable[[Any], dict], path: Path, key: str,
                   check_result: ResultCheck | None = None, claim_timeout_s: float = CLAIM_TIMEOUT_S,
                   parent_pid: int | None = None) -> dict:
    """Worker side: claim one job, run it, write its record atomically.

    Returns ``{"key", "record"}`` (computed here, or ``"by_other": True`` when another run wrote
    it first), ``{"key", "claimed": owner}`` (another live run is computing it) or
    ``{"key", "error", "traceback"}``. Failures are returned, not raised, so one bad job does
    not cancel the others of the sweep.
    """
    if parent_pid is not None:
        exit_with_parent(parent_pid)
    fields = job_fields(job)
    claim = claim_path(path)

    def written_by_other() -> dict | None:
        return read_valid_record(path, key, fields, check_result, log=False) if path.exists() else None

    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        record = written_by_other()
        owner = None
        if record is None:
            owner = try_claim(claim, claim_timeout_s)
            if owner is None:
                return {"key": key, "claimed": read_claim(claim) or {}}
            record = written_by_other()           # finished by another run just before our claim
            if record is not None:
                release_claim(claim, owner)
        if record is not None:
            return {"key": key, "record": record, "by_other": True}
    except Exception as exc:  # noqa: BLE001 -- e.g. an unwritable results folder
        return {"key": key, "error": _picklable_exception(exc), "traceback": traceback.format_exc()}
    try:
        with claim_heartbeat(claim, claim_timeout_s, owner):
            text = _computed_record(job, job_fn, key, fields)
            # Check what a later run will read (the JSON round trip), before it can be cached.
            stored = json.loads(text)
            problems = result_problems(stored["job"], stored["result"], check_result)
            if problems:
                raise ValueError(f"job_fn returned a result that fails its check: {'; '.join(problems)}")
            provenance.atomic_write_text(path, text)
        return {"key": key, "record": stored}
    except Exception as exc:  # noqa: BLE001 -- reported to the parent with the job named
        return {"key": key, "error": _picklable_exception(exc), "traceback": traceback.format_exc()}


def _computed_record(job: Any, job_fn: Callable[[Any], dict], key: str, fields: dict) -> str:
    """Run ``job_fn(job)`` seeded (:func:`_job_environment`) and return its record as JSON text:
    the key, schema version, job fields, result, timing and provenance (naming the job's profile)."""
    started = utc_now()
    start = time.perf_counter()
    with _job_environment(job):
        result = job_fn(job)
    if not isinstance(result, dict):
        raise TypeError(f"job_fn must return a dict, got {type(result).__name__}")
    return record_json({
        "key": key,
        "schema_version": RESULT_SCHEMA_VERSION,
        "job_type": type(job).__name__,
        "job": fields,
        "result": result,
        "wall_time_s": round(time.perf_counter() - start, 6),
        "started_utc": started,
        "finished_utc": utc_now(),
        "provenance": provenance.provenance_record(command=f"sweep.run_jobs({_callable_name(job_fn)})",
                                                   profile=getattr(job, "profile", None)),
    })


class SweepResults(list):
    """The records of :func:`run_jobs`, in the order of its input jobs (a plain ``list`` of dicts),
    with the bookkeeping of the run as attributes: ``n_computed`` and ``n_cached`` (distinct jobs
    run now / read from the cache, including ``n_by_other_runs`` that a concurrent run on the
    same folder computed while this one waited) and ``wall_time_s``."""

    def __init__(self, records: Iterable[dict], n_computed: int, n_cached: int, wall_time_s: float,
                 n_by_other_runs: int = 0):
        super().__init__(records)
        self.n_computed = n_computed
        self.n_cached = n_cached
        self.wall_time_s = wall_time_s
        self.n_by_other_runs = n_by_other_runs      # of n_cached: computed meanwhile by another run

    def summary(self) -> str:
        distinct = self.n_computed + self.n_cached
        others = f" ({self.n_by_other_runs} by another run meanwhile)" if self.n_by_other_runs else ""
        return (f"{len(self)} jobs ({distinct} distinct): {self.n_computed} computed, "
                f"{self.n_cached} cached{others}, {self.wall_time_s:.1f} s")


def run_jobs(jobs: Iterable[Any], job_fn: Callable[[Any], dict], results_dir: str | os.PathLike,
             n_jobs: int = 1, backend: str = "loky", progress: bool = True,
             scheduler_address: str | None = None, check_result: ResultCheck | None = None,
             claim_timeout_s: float = CLAIM_TIMEOUT_S, log: list | None = None) -> SweepResults:
    """Run ``job_fn`` on every job not cached yet; return every job's record in input order.

    ============ ================================================================================
    argument     meaning
    ============ ================================================================================
    jobs         frozen dataclass instances with an ``experiment`` field (e.g. :class:`~latentpi_lite.runner.jobs.Job`);
                 duplicates are computed once
    job_fn       module-level (picklable) ``job_fn(job) -> dict`` of JSON-able values (numpy
                 scalars/arrays are converted): metrics, per-episode outcomes, timings, device
    results_dir  cache root (a run's :attr:`RunContext.results_dir`: pass
                 ``**ctx.sweep_args()``, which gives it with the four options below)
    n_jobs       joblib's ``n_jobs`` (``1``: in this process, ``-1``: one per core)
    backend      joblib backend name: ``"loky"``, ``"threading"``, ``"multiprocessing"``, or a
                 cluster backend, ``"dask"`` or ``"ray"`` (see :func:`cluster_backend`)
    progress     show a tqdm bar over finished jobs
    scheduler_address  ``"dask"``/``"ray"`` only: the cluster to use (None: a local one)
    check_result module-level ``check_result(job_fields, result) -> problems`` (see
                 :data:`ResultCheck`): a cached result with problems is logged and recomputed,
                 a computed one with problems fails its job (and is not cached)
    claim_timeout_s  seconds after which an unrefreshed claim is stale (:data:`CLAIM_TIMEOUT_S`)
    log          a list the :class:`SweepResults` is appended to (None: none), e.g. a stage's
                 :attr:`RunContext.job_log`
    returns      :class:`SweepResults`, a list of records (see the module docstring)
    ============ ================================================================================

    A cached record is reused only if it parses, has the current schema version, its key and
    job fields match the job and its result passes ``check_result``; anything else (corrupt,
    partial, stale, out of range) is logged with its path and recomputed. A job another run has
    claimed is waited for and its record read (computed here if that run dies). ``job_fn`` runs
    with the global generators seeded from ``job.seed`` (with ``backend="threading"`` the jobs
    share this process's generators: ``job_fn`` must use its own seeded ones). If jobs
    raise, the other jobs still run and are cached, then :class:`JobFailedError` names the failed
    jobs (chained from the first job's exception, with its traceback in the message).
    """
    jobs = list(jobs)
    root = _check_run_arguments(job_fn, results_dir, n_jobs, backend, check_result, claim_timeout_s, log)
    start = time.perf_counter()
    keys = [job_key(job) for job in jobs]            # validates every job before anything runs
    outcome = _Outcome()
    pending = _read_cache(jobs, keys, root, check_result, outcome)
    n_cached = len(outcome.records)
    if pending:
        _compute(pending, job_fn, root, backend, n_jobs, scheduler_address, check_result, claim_timeout_s,
                 progress, f"{','.join(sorted({job.experiment for job in pending.values()}))} ({n_cached} cached)",
                 outcome)
    _raise_failures(pending, outcome.failures, root)
    results = SweepResults([outcome.records[key] for key in keys], n_computed=len(outcome.computed_here),
                           n_cached=n_cached + len(outcome.by_other), wall_time_s=time.perf_counter() - start,
                           n_by_other_runs=len(outcome.by_other))
    logger.info("sweep %s", results.summary())
    if log is not None:
        log.append(results)
    return results


def _check_run_arguments(job_fn, results_dir, n_jobs, backend, check_result, claim_timeout_s, log) -> Path:
    """ValueError naming the first bad argument of :func:`run_jobs`; returns the results folder."""
    if not callable(job_fn):
        raise ValueError(f"job_fn must be callable, got {job_fn!r}")
    if check_result is not None and not callable(check_result):
        raise ValueError(f"check_result must be callable or None, got {check_result!r}")
    if not validate.is_int(n_jobs) or n_jobs == 0:
        raise ValueError(f"n_jobs must be a non-zero int (joblib convention, -1 = all cores), got {n_jobs!r}")
    if not isinstance(backend, str) or not backend:
        raise ValueError(f"backend must be a joblib backend name, got {backend!r}")
    if not validate.is_number(claim_timeout_s) \
            or not claim_timeout_s > 0:
        raise ValueError(f"claim_timeout_s must be a positive number of seconds, got {claim_timeout_s!r}")
    if log is not None and not isinstance(log, list):
        raise ValueError(f"log must be a list or None, got {log!r}")
    return validate.folder_argument(results_dir, "results_dir")


@dataclass
class _Outcome:
    """What a sweep has so far: ``records`` (key -> record), ``failures`` (key -> ``{"error",
    "traceback"}``), the keys computed here and those another run computed meanwhile."""

    records: dict[str, dict] = field(default_factory=dict)
    failures: dict[str, dict] = field(default_factory=dict)
    computed_here: set[str] = field(default_factory=set)
    by_other: set[str] = field(default_factory=set)


def _read_cache(jobs: list, keys: list[str], root: Path, check_result: ResultCheck | None,
                outcome: _Outcome) -> dict[str, Any]:
    """Put every valid cached record into ``outcome.records``; return the rest, key -> job (first
    occurrence, input order)."""
    pending: dict[str, Any] = {}
    for job, key in zip(jobs, keys):
        if key in outcome.records or key in pending:
            continue
        record = read_valid_record(root / job.experiment / f"{key}.json", expected_key=key,
                                    expected_fields=job_fields(job), check_result=check_result)
        if record is not None:
            outcome.records[key] = record
        else:
            pending[key] = job
    return pending


def _compute(pending: dict[str, Any], job_fn: Callable, root: Path, backend: str, n_jobs: int,
             scheduler_address: str | None, check_result: ResultCheck | None, claim_timeout_s: float,
             progress: bool, description: str, outcome: _Outcome) -> None:
    """Run ``pending`` on the backend until each has a record or a failure: a pass over the
    workers, then a wait for the jobs another run holds (those whose claim lapses run again).
    On an interrupt the workers are stopped and this run's claims removed."""
    from tqdm.auto import tqdm

    bar = tqdm(total=len(pending), disable=not progress, unit="job", desc=description)
    claims = [claim_path(root / job.experiment / f"{key}.json") for key, job in pending.items()]

    def release_own_claims(worker_pids: set[int]) -> None:
        release_claims(claims, {os.getpid(), *worker_pids})

    try:
        with stop_workers_on_interrupt(on_stopped=release_own_claims), \
                cluster_backend(backend, n_jobs, scheduler_address):
            todo = dict(pending)
            while todo:
                claimed = _run_pass(todo, job_fn, root, backend, n_jobs, check_result, claim_timeout_s,
                                    outcome.records, outcome.failures, outcome.computed_here, outcome.by_other, bar)
                todo = _wait_for_claims(claimed, root, check_result, claim_timeout_s, outcome.records,
                                        outcome.by_other, bar)
    finally:
        bar.close()


def _raise_failures(pending: dict[str, Any], failures: dict[str, dict], root: Path) -> None:
    """:class:`JobFailedError` naming every failed job (input order), chained from the first one's
    exception with its traceback in the message; nothing if none failed."""
    failed_jobs = [job for key, job in pending.items() if key in failures]
    if not failed_jobs:
        return
    first_error = failures[job_key(failed_jobs[0])]
    names = "\n  ".join(repr(job) for job in failed_jobs)
    message = (
        f"{len(failed_jobs)} of {len(pending)} jobs failed (the other {len(pending) - len(failed_jobs)} "
        f"are cached under {root}):\n  {names}\nthe first of them raised "
        f"{type(first_error['error']).__name__}: {first_error['error']}\n{first_error['traceback']}"
    )
    raise JobFailedError(message) from first_error["error"]


def _run_pass(todo: dict[str, Any], job_fn: Callable, root: Path, backend: str, n_jobs: int,
              check_result: ResultCheck | None, claim_timeout_s: float, records: dict, failures: dict,
              computed_here: set, by_other: set, bar) -> dict[str, Any]:
    """Dispatch ``todo`` (key -> job) to the workers once; returns the jobs another run had claimed."""
    import joblib

    tasks = (
        joblib.delayed(_run_and_store)(job, job_fn, root / job.experiment / f"{key}.json", key,
                                       check_result, claim_timeout_s, os.getpid())
        for key, job in todo.items()
    )
    claimed: dict[str, Any] = {}
    with joblib.parallel_config(backend=backend, n_jobs=n_jobs):
        for output in joblib.Parallel(return_as="generator_unordered")(tasks):
            key = output["key"]
            if "record" in output:
                records[key] = output["record"]
                (by_other if output.get("by_other") else computed_here).add(key)
                bar.update(1)
            elif "claimed" in output:
                claimed[key] = todo[key]
            else:
                failures[key] = output
                bar.update(1)
    return claimed


CLAIM_WAIT_LOG_S = 60.0
"""While a run waits on another's claim it logs a WARNING naming the job and the owner, then again
every this many seconds, so a run stalled by a claim says so."""


def _wait_for_claims(claimed: dict[str, Any], root: Path, check_result: ResultCheck | None,
                     claim_timeout_s: float, records: dict, by_other: set, bar) -> dict[str, Any]:
    """Wait until each job claimed by another run has a record (read it) or its claim is gone or
    stale (return it, to be computed here). Polls every 0.2 s, slowing to every 2 s; logs a
    WARNING per claim (key, claim file, owner) when the wait starts and every
    :data:`CLAIM_WAIT_LOG_S` seconds while it lasts."""
    waiting, free = dict(claimed), {}
    if waiting:
        logger.info("waiting for %d job(s) that another run is computing", len(waiting))
    started = time.monotonic()
    next_warning = {key: started for key in waiting}
    delay = 0.2
    while waiting:
        for key, job in list(waiting.items()):
            path = root / job.experiment / f"{key}.json"
            record = read_valid_record(path, key, job_fields(job), check_result, log=False) \
                if path.exists() else None
            if record is not None:
                records[key] = record
                by_other.add(key)
                bar.update(1)
                del waiting[key]
                continue
            claim = claim_path(path)
            owner = read_claim(claim)
            if owner is None or claim_stale_reason(claim, owner, claim_timeout_s) is not None:
                free[key] = waiting.pop(key)
                continue
            now = time.monotonic()
            if now >= next_warning[key]:
                if next_warning[key] == started:                  # the first for this claim
                    logger.warning("waiting for job %s of %s: its claim %s is held by %s", key,
                                   job.experiment, claim, describe_owner(owner))
                else:
                    logger.warning("still waiting after %.0f s for job %s of %s: its claim %s is held by %s",
                                   now - started, key, job.experiment, claim, describe_owner(owner))
                next_warning[key] = now + CLAIM_WAIT_LOG_S
        if waiting:
            time.sleep(delay)
            delay = min(2.0, delay * 1.5)
    return free


def load_results(results_dir: str | os.PathLike, experiment: str, strict: bool = True,
                 check_result: ResultCheck | None = None) -> list[dict]:
    """Every current record of ``experiment`` under ``results_dir``.

    Records of an older :data:`RESULT_SCHEMA_VERSION` are skipped (stale, not wrong). A file
    that cannot be read as a record, or whose result fails ``check_result``, raises
    ``ValueError`` naming it (``strict=False``: skipped with a warning). Sorted by job type and fields, so the order does not depend on the file
    system. Note: this returns *all* cached jobs of the experiment, including ones from earlier
    settings; to get exactly a given set of jobs, call :func:`run_jobs` on them (all cache hits).
    """
    if not isinstance(experiment, str) or not SAFE_NAME.match(experiment):
        raise ValueError(f"experiment must be a folder name (letters, digits, '_', '-', '.'), got {experiment!r}")
    folder = validate.folder_argument(results_dir, "results_dir") / experiment
    if not folder.is_dir():
        raise ValueError(f"no results for experiment {experiment!r}: {folder} is not a folder")
    records, bad = [], []
    for path in sorted(folder.glob("*.json")):
        record = read_valid_record(path, check_result=check_result)
        if record is not None:
            records.append(record)
            continue
        try:
            stale = json.loads(path.read_text(encoding="utf-8")).get("schema_version") != RESULT_SCHEMA_VERSION
        except Exception:  # noqa: BLE001 -- unreadable counts as bad, not stale
            stale = False
        if not stale:
            bad.append(path)
    if bad and strict:
        raise ValueError(f"{len(bad)} unreadable result file(s) in {folder}: {[str(p) for p in bad]}")
    records.sort(key=lambda record: json.dumps([record["job_type"], record["job"]], sort_keys=True))
    return records


class MissingResultsError(LookupError):
    """Some of the jobs asked for have no valid cached record; the message says how many and which."""


def cached_records(jobs: Iterable[Any], results_dir: str | os.PathLike,
                   check_result: ResultCheck | None = None) -> list[dict]:
    """The cached records of exactly ``jobs``, in their order, computing nothing.

    For readers of a sweep's results (the report): a job without a valid record (missing, stale,
    failing ``check_result``) raises :class:`MissingResultsError` naming the first few, so a
    reader never silently works from part of a sweep.
    """
    root = validate.folder_argument(results_dir, "results_dir")
    records, missing = [], []
    for job in jobs:
        path = result_path(job, root)
        record = read_valid_record(path, expected_key=job_key(job), expected_fields=job_fields(job),
                                    check_result=check_result)
        if record is None:
            missing.append(path)
        else:
            records.append(record)
    if missing:
        shown = ", ".join(str(path) for path in missing[:3]) + (" ..." if len(missing) > 3 else "")
        raise MissingResultsError(f"{len(missing)} of {len(missing) + len(records)} jobs have no valid cached "
                                  f"record under {root} ({shown}); run the stage that computes them first")
    return records
