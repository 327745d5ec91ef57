"""Task-agnostic sweep runner: jobs -> one cached JSON result per job, run in parallel with joblib.

A *job* is a frozen dataclass naming everything that changes its result (:class:`Job`, or a
task's own frozen dataclass with an ``experiment`` field): its settings, the content hashes of
the files it reads (``Job.inputs``) and the version of the code that computes it
(``Job.code_version``). Its cache key (:func:`job_key`) is the sha256 of canonical JSON of the
job's type name, its fields and :data:`RESULT_SCHEMA_VERSION`, so changing one setting, one input
file or one experiment's code version re-runs only the jobs that carry it.

:func:`run_jobs` calls ``job_fn(job) -> dict`` for every job whose result is not cached yet and
writes ``<results_dir>/<experiment>/<key>.json`` atomically, inside the worker, as soon as the job
ends; so an interrupted sweep loses at most the jobs that were running, and a rerun computes only
what is missing. A result file (a *record*) holds::

    key, schema_version, job_type, job (the fields), result (what job_fn returned),
    wall_time_s, started_utc, finished_utc, provenance (git commit, machine, versions, profile)

A cached record is used only if it is complete, current and its ``result`` passes the caller's
``check_result`` (keys, types, finite values, ranges; see :mod:`latentpi_lite.core.schema`); anything
else is logged with its path and recomputed.

Jobs run through ``joblib.Parallel`` under ``joblib.parallel_config(backend=...)``: ``"loky"``
(processes, the default), ``"threading"``, or any registered backend (``"dask"``, ``"ray"``) by
name. ``job_fn`` must be picklable: a module-level function. Before computing a job, the worker
takes a *claim* on it, ``<key>.claim`` beside the record (created exclusively, holding the
owner's pid and host, refreshed while the job runs), so that several runs, or the workers of a
cluster, sharing one results folder split the jobs instead of each computing all of them; a run
that finds a job claimed waits for its record. A claim whose owner died (its pid is gone on this
host) or that was not refreshed for :data:`CLAIM_TIMEOUT_S` is stale and broken.

SIGTERM in the main thread raises ``KeyboardInterrupt`` while a sweep (or a :func:`sweep_options`
block) runs, and an interrupted sweep kills its loky workers before the exception goes on; loky
workers also exit on their own when the process that started them dies (even by SIGKILL).
"""

from __future__ import annotations

import dataclasses
import datetime as _dt
import hashlib
import json
import logging
import math
import os
import pickle
import re
import signal
import socket
import threading
import time
import contextvars
import traceback
from collections.abc import Mapping
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Callable, Iterable, Iterator

import numpy as np

from latentpi_lite.pipeline import config, provenance
from latentpi_lite.core import schema

logger = logging.getLogger(__name__)

RESULT_SCHEMA_VERSION = 2
"""Bump when the layout of a record or the meaning of a result changes: every key changes with it."""

CLAIM_TIMEOUT_S = 600.0
"""A claim not refreshed for this long (seconds) is stale: its owner stopped without removing it."""

ResultCheck = Callable[[dict, dict], list]
"""``check_result(job_fields, result) -> problems``: strings, empty when the result is sound.
``job_fields`` is the record's ``"job"`` entry (:func:`job_fields` of the job)."""

_SAFE_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.\-]*$")
_SHA256 = re.compile(r"^[0-9a-f]{64}$")
_SCALARS = (str, int, float, bool, type(None))


def _is_int(value: Any) -> bool:
    return isinstance(value, (int, np.integer)) and not isinstance(value, bool)


class JobFailedError(RuntimeError):
    """One or more jobs of a sweep raised; the message names them. Finished jobs stay cached."""


# --------------------------------------------------------------------------- jobs


def _check_param_value(value: Any, where: str) -> Any:
    """Params hold JSON scalars or (nested) tuples of them; lists become tuples (hashable)."""
    if isinstance(value, (list, tuple)):
        return tuple(_check_param_value(item, where) for item in value)
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        raise ValueError(f"{where} must be finite, got {value!r}")
    if not isinstance(value, _SCALARS):
        raise ValueError(f"{where} must be a str, int, float, bool, None or a tuple of them, got {value!r}")
    return value


@dataclasses.dataclass(frozen=True)
class Job:
    """One unit of a sweep: train/evaluate one method, on one task, for one seed.

    ============== ============= ==============================================================
    field          type          meaning
    ============== ============= ==============================================================
    experiment     str           which table/figure it belongs to; the results sub-folder name
    task           str           e.g. ``"fetchpush"``, ``"letters"``
    method         str           e.g. ``"latent_pi"``, ``"latent_p"``, ``"mdn"``, ``"bc"``
    n_skills       int or None   number of skills C (``None`` for methods without skills)
    data_fraction  float         fraction of the demonstrations trained on, in ``(0, 1]``
    seed           int >= 0      the training/evaluation seed
    profile        str           ``"quick"`` or ``"full"``; defaults to the active profile, and
                                 :func:`run_jobs` runs ``job_fn`` under it
    params         tuple         every other setting that changes the result, as sorted
                                 ``(name, value)`` pairs; a dict is accepted and sorted
    inputs         tuple         the content hashes of the files the job reads, as sorted
                                 ``(name, sha256 hex or None)`` pairs (None: not there yet)
    code_version   int >= 0      the experiment's ``CODE_VERSION``, bumped by hand when the code
                                 that computes the result changes what it computes
    ============== ============= ==============================================================
    """

    experiment: str
    task: str
    method: str
    n_skills: int | None
    data_fraction: float
    seed: int
    profile: str = dataclasses.field(default_factory=config.profile_name)
    params: tuple = ()
    inputs: tuple = ()
    code_version: int = 0

    def __post_init__(self) -> None:
        for name in ("experiment", "task", "method"):
            value = getattr(self, name)
            if not isinstance(value, str) or not _SAFE_NAME.match(value):
                raise ValueError(
                    f"Job.{name} must be a non-empty name of letters, digits, '_', '-', '.', got {value!r}"
                )
        if self.n_skills is not None and not (_is_int(self.n_skills) and self.n_skills >= 1):
            raise ValueError(f"Job.n_skills must be None or an int >= 1, got {self.n_skills!r}")
        if isinstance(self.data_fraction, bool) or not isinstance(self.data_fraction, (int, float, np.number)):
            raise ValueError(f"Job.data_fraction must be a number in (0, 1], got {self.data_fraction!r}")
        if not 0.0 < float(self.data_fraction) <= 1.0:
            raise ValueError(f"Job.data_fraction must be in (0, 1], got {self.data_fraction!r}")
        if not (_is_int(self.seed) and self.seed >= 0):
            raise ValueError(f"Job.seed must be an int >= 0, got {self.seed!r}")
        if self.profile not in ("quick", "full"):
            raise ValueError(f"Job.profile must be 'quick' or 'full', got {self.profile!r}")
        if not (_is_int(self.code_version) and self.code_version >= 0):
            raise ValueError(f"Job.code_version must be an int >= 0, got {self.code_version!r}")
        # Normalise so that equal settings give equal keys: 1 and 1.0 are the same data fraction,
        # numpy ints are ints, and params are sorted (name, value) pairs whatever order came in.
        object.__setattr__(self, "data_fraction", float(self.data_fraction))
        object.__setattr__(self, "seed", int(self.seed))
        if self.n_skills is not None:
            object.__setattr__(self, "n_skills", int(self.n_skills))
        object.__setattr__(self, "code_version", int(self.code_version))
        object.__setattr__(self, "params", self._normalise_pairs(self.params, "params"))
        inputs = self._normalise_pairs(self.inputs, "inputs")
        for name, digest in inputs:
            if digest is not None and not (isinstance(digest, str) and _SHA256.match(digest)):
                raise ValueError(f"Job.inputs[{name!r}] must be a sha256 hex digest or None, got {digest!r}")
        object.__setattr__(self, "inputs", inputs)

    @staticmethod
    def _normalise_pairs(pairs_in: Any, field_name: str) -> tuple:
        items = pairs_in.items() if isinstance(pairs_in, Mapping) else pairs_in
        try:
            pairs = [tuple(item) for item in items]
        except TypeError as exc:
            raise ValueError(f"Job.{field_name} must be a dict or (name, value) pairs, got {pairs_in!r}") from exc
        normalised = {}
        for pair in pairs:
            if len(pair) != 2 or not isinstance(pair[0], str) or not pair[0]:
                raise ValueError(f"Job.{field_name} entries must be (name, value) with a str name, got {pair!r}")
            name, value = pair
            if name in normalised:
                raise ValueError(f"Job.{field_name} names {name!r} twice")
            normalised[name] = _check_param_value(value, f"Job.{field_name}[{name!r}]")
        return tuple(sorted(normalised.items()))

    def input_hash(self, name: str) -> str | None:
        """The content hash the job was listed with for input ``name`` (KeyError naming it if absent)."""
        for key, value in self.inputs:
            if key == name:
                return value
        raise KeyError(f"job has no input {name!r}; it has {[key for key, _ in self.inputs]}")

    def param(self, name: str, default: Any = ...) -> Any:
        """The value of ``params[name]``; ``default`` if given and absent, else a KeyError naming it."""
        for key, value in self.params:
            if key == name:
                return value
        if default is ...:
            raise KeyError(f"job has no param {name!r}; it has {[key for key, _ in self.params]}")
        return default

    @classmethod
    def from_fields(cls, fields: Mapping[str, Any]) -> "Job":
        """Rebuild a job from a record's ``"job"`` entry (JSON lists back to tuples)."""
        return cls(**dict(fields))


def _check_job(job: Any) -> None:
    if not dataclasses.is_dataclass(job) or isinstance(job, type):
        raise ValueError(f"a job must be a frozen dataclass instance, got {job!r}")
    if not type(job).__dataclass_params__.frozen:
        raise ValueError(f"job type {type(job).__name__} must be declared @dataclass(frozen=True)")
    experiment = getattr(job, "experiment", None)
    if not isinstance(experiment, str) or not _SAFE_NAME.match(experiment):
        raise ValueError(
            f"job {job!r} needs an 'experiment' field that is a folder name (letters, digits, '_', '-', '.')"
        )


def job_fields(job: Any) -> dict[str, Any]:
    """The job's fields as JSON-ready values (tuples -> lists), in declaration order."""
    _check_job(job)

    def jsonable(value: Any) -> Any:
        return [jsonable(item) for item in value] if isinstance(value, tuple) else value

    return {field.name: jsonable(_check_param_value(getattr(job, field.name), f"job field {field.name}"))
            for field in dataclasses.fields(job)}


def _canonical_job_json(job: Any) -> str:
    payload = {"job_type": type(job).__name__, "fields": job_fields(job), "schema_version": RESULT_SCHEMA_VERSION}
    return json.dumps(payload, sort_keys=True, separators=(",", ":"), ensure_ascii=True, allow_nan=False)


def job_key(job: Any) -> str:
    """sha256 (hex) of ``{"job_type", "fields", "schema_version"}`` as canonical JSON.

    Canonical: keys sorted, no whitespace (``separators=(",", ":")``), ASCII, tuples as lists.
    Stable across processes and Python runs (no ``hash()``), and changed by any field, by the
    job's type name and by :data:`RESULT_SCHEMA_VERSION`.
    """
    return hashlib.sha256(_canonical_job_json(job).encode("ascii")).hexdigest()


_INPUT_HASHES: dict[tuple, str] = {}


def input_hash(path: str | os.PathLike, hash_file: Callable[[Path], str]) -> str | None:
    """``hash_file(path)`` (a content hash for :attr:`Job.inputs`), or ``None`` if there is no file.

    Computed once per file version in this process: remembered by (path, size, mtime, inode),
    so listing a sweep's jobs does not re-read the same data file for every job.
    """
    path = Path(path)
    try:
        stat = path.stat()
    except FileNotFoundError:
        return None
    version = (str(path.resolve()), stat.st_size, stat.st_mtime_ns, stat.st_ino, hash_file)
    if version not in _INPUT_HASHES:
        _INPUT_HASHES[version] = hash_file(path)
    return _INPUT_HASHES[version]


def result_path(job: Any, results_dir: str | os.PathLike | None = None) -> Path:
    """``<results_dir>/<experiment>/<key>.json`` (``results_dir`` defaults to :func:`config.results_dir`)."""
    root = Path(results_dir) if results_dir is not None else config.results_dir()
    return root / job.experiment / f"{job_key(job)}.json"


# --------------------------------------------------------------------------- records


def _to_jsonable(obj: Any) -> Any:
    """``json.dumps`` fallback: numpy scalars and arrays, paths; anything else is an error."""
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"{type(obj).__name__} is not JSON-serialisable: {obj!r}")


def _record_json(record: dict) -> str:
    return json.dumps(record, indent=2, sort_keys=True, default=_to_jsonable) + "\n"


def result_problems(fields: dict, result: Any, check_result: ResultCheck | None) -> list[str]:
    """Why ``result`` cannot be used (empty: it can): not an object, or ``check_result``'s problems.

    A check that raises counts as a problem (a result too broken to check is broken).
    """
    if not isinstance(result, dict):
        return [f"result is {type(result).__name__}, not a JSON object"]
    if check_result is None:
        return []
    try:
        return [str(problem) for problem in check_result(fields, result)]
    except Exception as error:  # noqa: BLE001 -- e.g. a KeyError on a result missing a section
        return [f"result could not be checked: {type(error).__name__}: {error}"]


def _read_valid_record(path: Path, expected_key: str | None = None, expected_fields: dict | None = None,
                       check_result: ResultCheck | None = None, log: bool = True) -> dict | None:
    """The record at ``path`` if it is complete, current and sound, else ``None`` (the reason
    logged unless ``log`` is False: a re-read of a file already reported)."""
    try:
        record = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        return None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        if log:
            logger.warning("ignoring unreadable result file %s (it will be recomputed): %s", path, exc)
        return None
    problems = []
    if not isinstance(record, dict):
        problems.append("not a JSON object")
    else:
        missing = {"key", "schema_version", "job_type", "job", "result"} - record.keys()
        if missing:
            problems.append(f"missing {sorted(missing)}")
        else:
            if record["schema_version"] != RESULT_SCHEMA_VERSION:
                problems.append(f"schema {record['schema_version']!r} != {RESULT_SCHEMA_VERSION}")
            if record["key"] != path.stem:
                problems.append(f"key {record['key']!r} does not match the file name")
            if expected_key is not None and record["key"] != expected_key:
                problems.append(f"key {record['key']!r} != expected {expected_key!r}")
            if expected_fields is not None and record["job"] != expected_fields:
                problems.append("job fields differ from the job")
            if not problems:
                problems += result_problems(record["job"], record["result"], check_result)
    if problems:
        if log:
            logger.warning("ignoring result file %s (it will be recomputed): %s", path, "; ".join(problems))
        return None
    return record


# --------------------------------------------------------------------------- claims


def claim_path(record_path: Path) -> Path:
    """``<key>.claim`` beside ``<key>.json``: who is computing that job now."""
    return record_path.with_suffix(".claim")


def _pid_alive(pid: int) -> bool:
    """Whether process ``pid`` runs on this host (a zombie counts as dead)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:          # another user's live process
        return True
    try:
        with open(f"/proc/{pid}/stat", encoding="ascii", errors="replace") as stat:
            return stat.read().rsplit(")", 1)[1].split()[0] != "Z"
    except (OSError, IndexError):
        return True


def _read_claim(path: Path) -> dict | None:
    """The claim's owner ``{"pid", "host", "started_utc"}``; ``{}`` if being written or unreadable,
    ``None`` if there is no claim."""
    try:
        owner = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        return None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        return {}
    return owner if isinstance(owner, dict) else {}


def claim_stale_reason(path: Path, owner: dict, timeout_s: float = CLAIM_TIMEOUT_S) -> str | None:
    """Why the claim at ``path`` held by ``owner`` is stale, or ``None`` while it is live."""
    try:
        age_s = time.time() - path.stat().st_mtime
    except FileNotFoundError:
        return "it is gone"
    if age_s > timeout_s:
        return f"not refreshed for {age_s:.0f} s (timeout {timeout_s:.0f} s)"
    pid, host = owner.get("pid"), owner.get("host")
    if host == socket.gethostname() and _is_int(pid) and not _pid_alive(int(pid)):
        return f"its owner, pid {pid} on {host}, is not running"
    return None


def _try_claim(path: Path, timeout_s: float) -> bool:
    """Create the claim exclusively (True), or find a live one (False); a stale one is broken."""
    for _ in range(3):
        try:
            fd = os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o666)
        except FileExistsError:
            owner = _read_claim(path)
            if owner is None:
                continue                                   # released meanwhile: try again
            reason = claim_stale_reason(path, owner, timeout_s)
            if reason is None:
                return False
            if _read_claim(path) == owner:                 # not re-claimed since it was read
                logger.warning("breaking the stale claim %s held by %s: %s", path, owner, reason)
                path.unlink(missing_ok=True)
            continue
        with os.fdopen(fd, "w", encoding="utf-8") as handle:
            json.dump({"pid": os.getpid(), "host": socket.gethostname(), "started_utc": _utc_now()}, handle)
        return True
    return False


@contextmanager
def _claim_heartbeat(path: Path, timeout_s: float) -> Iterator[None]:
    """Refresh the claim's mtime every ``timeout_s / 5`` while the job runs, then remove the claim."""
    stop = threading.Event()

    def beat() -> None:
        while not stop.wait(timeout_s / 5):
            try:
                os.utime(path)
            except OSError:
                return

    thread = threading.Thread(target=beat, name=f"claim {path.name}", daemon=True)
    thread.start()
    try:
        yield
    finally:
        stop.set()
        thread.join()
        path.unlink(missing_ok=True)


_PARENT_WATCH: dict[str, int] = {}


def _exit_with_parent(parent_pid: int) -> None:
    """In a worker started by the sweep's process: exit as soon as that process is gone.

    A loky worker otherwise outlives a parent killed by SIGKILL for minutes (loky's idle timeout).
    Started once per worker; does nothing in the parent itself or in workers it did not start.
    """
    if os.getpid() == parent_pid or os.getppid() != parent_pid or _PARENT_WATCH.get("pid") == parent_pid:
        return
    _PARENT_WATCH["pid"] = parent_pid

    def watch() -> None:
        while os.getppid() == parent_pid:
            time.sleep(1.0)
        os._exit(1)

    threading.Thread(target=watch, name="exit with the sweep's process", daemon=True).start()


@contextmanager
def _job_environment(job: Any):
    """Run under the job's profile (workers may have been started under another) and seed.

    Seeds ``random``, numpy's global generator and torch's from ``job.seed`` (:func:`config.set_seed`)
    so that a job that forgets to seed still gives the same numbers in whichever worker, backend
    and order it runs. ``job_fn`` should still seed what it uses.
    """
    saved = os.environ.get(config.QUICK_ENV_VAR)
    profile = getattr(job, "profile", None)
    try:
        if profile in ("quick", "full"):
            config.set_profile(profile)
        seed = getattr(job, "seed", None)
        if _is_int(seed) and seed >= 0:
            config.set_seed(int(seed))
        yield
    finally:
        if saved is None:
            os.environ.pop(config.QUICK_ENV_VAR, None)
        else:
            os.environ[config.QUICK_ENV_VAR] = saved


def _callable_name(fn: Callable) -> str:
    name = getattr(fn, "__qualname__", None)
    return f"{getattr(fn, '__module__', '?')}.{name}" if name else repr(fn)


def _utc_now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="milliseconds")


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
        _exit_with_parent(parent_pid)
    fields = job_fields(job)
    claim = claim_path(path)

    def written_by_other() -> dict | None:
        return _read_valid_record(path, key, fields, check_result, log=False) if path.exists() else None

    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        record = written_by_other()
        if record is None:
            if not _try_claim(claim, claim_timeout_s):
                return {"key": key, "claimed": _read_claim(claim) or {}}
            record = written_by_other()           # finished by another run just before our claim
            if record is not None:
                claim.unlink(missing_ok=True)
        if record is not None:
            return {"key": key, "record": record, "by_other": True}
    except Exception as exc:  # noqa: BLE001 -- e.g. an unwritable results folder
        return {"key": key, "error": _picklable_exception(exc), "traceback": traceback.format_exc()}
    started = _utc_now()
    start = time.perf_counter()
    try:
        with _claim_heartbeat(claim, claim_timeout_s):
            with _job_environment(job):
                result = job_fn(job)
                if not isinstance(result, dict):
                    raise TypeError(f"job_fn must return a dict, got {type(result).__name__}")
                wall_time_s = time.perf_counter() - start
                record = {
                    "key": key,
                    "schema_version": RESULT_SCHEMA_VERSION,
                    "job_type": type(job).__name__,
                    "job": fields,
                    "result": result,
                    "wall_time_s": round(wall_time_s, 6),
                    "started_utc": started,
                    "finished_utc": _utc_now(),
                    "provenance": provenance.provenance_record(
                        command=f"sweep.run_jobs({_callable_name(job_fn)})"
                    ),
                }
                text = _record_json(record)
            # Check what a later run will read (the JSON round trip), before it can be cached.
            stored = json.loads(text)
            problems = result_problems(stored["job"], stored["result"], check_result)
            if problems:
                raise ValueError(f"job_fn returned a result that fails its check: {'; '.join(problems)}")
            provenance.atomic_write_text(path, text)
        return {"key": key, "record": stored}
    except Exception as exc:  # noqa: BLE001 -- reported to the parent with the job named
        return {"key": key, "error": _picklable_exception(exc), "traceback": traceback.format_exc()}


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


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised in the main thread so that the run stops its workers before it exits."""


def _raise_terminated(signum: int, frame: Any) -> None:
    signal.signal(signal.SIGTERM, signal.SIG_DFL)     # a second SIGTERM ends the process at once
    raise Terminated(f"stopped by signal {signum} (SIGTERM)")


def stop_local_workers() -> None:
    """Kill the workers of joblib's reusable loky executor now, if it has any (idempotent)."""
    try:
        from joblib.externals.loky import reusable_executor
    except ImportError:
        return
    executor = getattr(reusable_executor, "_executor", None)
    if executor is not None:
        executor.shutdown(wait=False, kill_workers=True)


@contextmanager
def stop_workers_on_interrupt() -> Iterator[None]:
    """While the block runs: SIGTERM raises :class:`Terminated` (a ``KeyboardInterrupt``) in the main
    thread instead of killing the process outright, and a ``KeyboardInterrupt`` (Ctrl-C or
    SIGTERM) kills the loky workers before it propagates, so nothing is left running.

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
        stop_local_workers()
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


_ACTIVE_OPTIONS: contextvars.ContextVar[SweepOptions] = contextvars.ContextVar("sweep_options",
                                                                               default=SweepOptions())
_ACTIVE_LOGS: contextvars.ContextVar[tuple[list, ...]] = contextvars.ContextVar("sweep_logs", default=())


@contextmanager
def sweep_options(n_jobs: int | None = None, backend: str | None = None,
                  scheduler_address: str | None = None) -> Iterator[list[SweepResults]]:
    """Set the defaults of every :func:`run_jobs` call inside the block, and log what they did.

    Arguments left None keep the enclosing defaults (outermost: 1 job, ``"loky"``, no address).
    Yields a list that receives the :class:`SweepResults` of each ``run_jobs`` call made inside
    the block (nested blocks log to every enclosing list), so a caller such as ``reproduce`` can
    say what each stage computed and what it read from the cache. Inside the block SIGTERM and
    Ctrl-C stop the local workers (:func:`stop_workers_on_interrupt`)::

        with sweep_options(n_jobs=2, backend="dask") as log:
            experiments_fetchpush.table_1a()
        print(sum(results.n_computed for results in log))
    """
    current = _ACTIVE_OPTIONS.get()
    options = SweepOptions(
        n_jobs=current.n_jobs if n_jobs is None else n_jobs,
        backend=current.backend if backend is None else backend,
        scheduler_address=current.scheduler_address if scheduler_address is None else scheduler_address,
    )
    log: list[SweepResults] = []
    options_token = _ACTIVE_OPTIONS.set(options)
    logs_token = _ACTIVE_LOGS.set((*_ACTIVE_LOGS.get(), log))
    try:
        with stop_workers_on_interrupt():
            yield log
    finally:
        _ACTIVE_LOGS.reset(logs_token)
        _ACTIVE_OPTIONS.reset(options_token)


def run_jobs(jobs: Iterable[Any], job_fn: Callable[[Any], dict], results_dir: str | os.PathLike | None = None,
             n_jobs: int | None = None, backend: str | None = None, progress: bool = True,
             scheduler_address: str | None = None, check_result: ResultCheck | None = None,
             claim_timeout_s: float = CLAIM_TIMEOUT_S) -> SweepResults:
    """Run ``job_fn`` on every job not cached yet; return every job's record in input order.

    ============ ================================================================================
    argument     meaning
    ============ ================================================================================
    jobs         frozen dataclass instances with an ``experiment`` field (e.g. :class:`Job`);
                 duplicates are computed once
    job_fn       module-level (picklable) ``job_fn(job) -> dict`` of JSON-able values (numpy
                 scalars/arrays are converted): metrics, per-episode outcomes, timings, device
    results_dir  cache root; default :func:`config.results_dir`
    n_jobs       joblib's ``n_jobs`` (``1``: in this process, ``-1``: one per core); None: the
                 active :func:`sweep_options` (default 1)
    backend      joblib backend name: ``"loky"``, ``"threading"``, ``"multiprocessing"``, or a
                 cluster backend, ``"dask"`` or ``"ray"`` (see :func:`cluster_backend`); None:
                 the active :func:`sweep_options` (default ``"loky"``)
    progress     show a tqdm bar over finished jobs
    scheduler_address  ``"dask"``/``"ray"`` only: the cluster to use (default: the active
                 :func:`sweep_options`, else a local one)
    check_result module-level ``check_result(job_fields, result) -> problems`` (see
                 :data:`ResultCheck`): a cached result with problems is logged and recomputed,
                 a computed one with problems fails its job (and is not cached)
    claim_timeout_s  seconds after which an unrefreshed claim is stale (:data:`CLAIM_TIMEOUT_S`)
    returns      :class:`SweepResults`, a list of records (see the module docstring)
    ============ ================================================================================

    A cached record is reused only if it parses, has the current schema version, its key and
    job fields match the job and its result passes ``check_result``; anything else (corrupt,
    partial, stale, out of range) is logged with its path and recomputed. A job another run has
    claimed is waited for and its record read (computed here if that run dies). ``job_fn`` runs
    under ``job.profile`` with the global generators seeded from ``job.seed`` (with
    ``backend="threading"`` the jobs share this process's profile and generators). If jobs
    raise, the other jobs still run and are cached, then :class:`JobFailedError` names the failed
    jobs (chained from the first job's exception, with its traceback in the message).
    """
    from tqdm.auto import tqdm

    jobs = list(jobs)
    options = _ACTIVE_OPTIONS.get()
    n_jobs = options.n_jobs if n_jobs is None else n_jobs
    backend = options.backend if backend is None else backend
    scheduler_address = options.scheduler_address if scheduler_address is None else scheduler_address
    if not callable(job_fn):
        raise ValueError(f"job_fn must be callable, got {job_fn!r}")
    if check_result is not None and not callable(check_result):
        raise ValueError(f"check_result must be callable or None, got {check_result!r}")
    if isinstance(n_jobs, bool) or not isinstance(n_jobs, int) or n_jobs == 0:
        raise ValueError(f"n_jobs must be a non-zero int (joblib convention, -1 = all cores), got {n_jobs!r}")
    if not isinstance(backend, str) or not backend:
        raise ValueError(f"backend must be a joblib backend name, got {backend!r}")
    if isinstance(claim_timeout_s, bool) or not isinstance(claim_timeout_s, (int, float)) \
            or not claim_timeout_s > 0:
        raise ValueError(f"claim_timeout_s must be a positive number of seconds, got {claim_timeout_s!r}")
    root = Path(results_dir) if results_dir is not None else config.results_dir()
    if root.exists() and not root.is_dir():
        raise ValueError(f"results_dir {root} exists and is not a folder")
    if backend == "threading" and n_jobs != 1:
        # Threads share os.environ: jobs cannot each switch the profile. (Nor do the global
        # generators give per-job numbers: job_fn must use its own seeded generators.)
        active = config.profile_name()
        other = sorted({job.profile for job in jobs if getattr(job, "profile", None) not in (None, active)})
        if other:
            raise ValueError(
                f"backend 'threading' runs jobs in this process's {config.profile_name()!r} profile; "
                f"jobs with profile {other} need a process backend such as 'loky'"
            )

    start = time.perf_counter()
    keys = [job_key(job) for job in jobs]            # validates every job before anything runs
    records: dict[str, dict] = {}
    pending: dict[str, Any] = {}                     # key -> job, first occurrence, input order
    for job, key in zip(jobs, keys):
        if key in records or key in pending:
            continue
        path = root / job.experiment / f"{key}.json"
        record = _read_valid_record(path, expected_key=key, expected_fields=job_fields(job),
                                    check_result=check_result)
        if record is not None:
            records[key] = record
        else:
            pending[key] = job
    n_cached = len(records)

    failures: dict[str, dict] = {}                  # key -> {"error", "traceback"}
    computed_here: set[str] = set()
    by_other: set[str] = set()
    if pending:
        experiments = sorted({job.experiment for job in pending.values()})
        bar = tqdm(total=len(pending), disable=not progress, unit="job",
                   desc=f"{','.join(experiments)} ({n_cached} cached)")
        try:
            with stop_workers_on_interrupt(), cluster_backend(backend, n_jobs, scheduler_address):
                todo = dict(pending)
                while todo:
                    claimed = _run_pass(todo, job_fn, root, backend, n_jobs, check_result, claim_timeout_s,
                                        records, failures, computed_here, by_other, bar)
                    todo = _wait_for_claims(claimed, root, check_result, claim_timeout_s, records,
                                            by_other, bar)
        finally:
            bar.close()
    failed_jobs = [job for key, job in pending.items() if key in failures]   # input order
    if failed_jobs:
        first_error = failures[job_key(failed_jobs[0])]
        names = "\n  ".join(repr(job) for job in failed_jobs)
        message = (
            f"{len(failed_jobs)} of {len(pending)} jobs failed (the other {len(pending) - len(failed_jobs)} "
            f"are cached under {root}):\n  {names}\nthe first of them raised "
            f"{type(first_error['error']).__name__}: {first_error['error']}\n{first_error['traceback']}"
        )
        raise JobFailedError(message) from first_error["error"]

    wall_time_s = time.perf_counter() - start
    results = SweepResults([records[key] for key in keys], n_computed=len(computed_here),
                           n_cached=n_cached + len(by_other), wall_time_s=wall_time_s,
                           n_by_other_runs=len(by_other))
    logger.info("sweep %s", results.summary())
    for log in _ACTIVE_LOGS.get():
        log.append(results)
    return results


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


def _wait_for_claims(claimed: dict[str, Any], root: Path, check_result: ResultCheck | None,
                     claim_timeout_s: float, records: dict, by_other: set, bar) -> dict[str, Any]:
    """Wait until each job claimed by another run has a record (read it) or its claim is gone or
    stale (return it, to be computed here). Polls every 0.2 s, slowing to every 2 s."""
    waiting, free = dict(claimed), {}
    if waiting:
        logger.info("waiting for %d job(s) that another run is computing", len(waiting))
    delay = 0.2
    while waiting:
        time.sleep(delay)
        delay = min(2.0, delay * 1.5)
        for key, job in list(waiting.items()):
            path = root / job.experiment / f"{key}.json"
            record = _read_valid_record(path, key, job_fields(job), check_result, log=False) \
                if path.exists() else None
            if record is not None:
                records[key] = record
                by_other.add(key)
                bar.update(1)
                del waiting[key]
                continue
            claim = claim_path(path)
            owner = _read_claim(claim)
            if owner is None or claim_stale_reason(claim, owner, claim_timeout_s) is not None:
                free[key] = waiting.pop(key)
    return free


def load_results(results_dir: str | os.PathLike | None, experiment: str, strict: bool = True,
                 check_result: ResultCheck | None = None) -> list[dict]:
    """Every current record of ``experiment`` under ``results_dir`` (``None``: the default cache).

    Records of an older :data:`RESULT_SCHEMA_VERSION` are skipped (stale, not wrong). A file
    that cannot be read as a record, or whose result fails ``check_result``, raises
    ``ValueError`` naming it (``strict=False``: skipped with a warning). Sorted by job type and fields, so the order does not depend on the file
    system. Note: this returns *all* cached jobs of the experiment, including ones from earlier
    settings; to get exactly a given set of jobs, call :func:`run_jobs` on them (all cache hits).
    """
    if not isinstance(experiment, str) or not _SAFE_NAME.match(experiment):
        raise ValueError(f"experiment must be a folder name (letters, digits, '_', '-', '.'), got {experiment!r}")
    root = Path(results_dir) if results_dir is not None else config.results_dir()
    folder = root / experiment
    if not folder.is_dir():
        raise ValueError(f"no results for experiment {experiment!r}: {folder} is not a folder")
    records, bad = [], []
    for path in sorted(folder.glob("*.json")):
        record = _read_valid_record(path, check_result=check_result)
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
