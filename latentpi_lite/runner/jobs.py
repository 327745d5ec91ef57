"""Sweep jobs and their records: what a job is, its cache key, where its record lives, how it is checked.

A *job* is a frozen dataclass naming everything that changes its result (:class:`Job`, or a
task's own frozen dataclass with an ``experiment`` field): its settings, the content hashes of
the files it reads (``Job.inputs``) and the version of the code that computes it
(``Job.code_version``: :mod:`latentpi_lite.runner.code_versions`). Its cache key
(:func:`job_key`) is the sha256 of canonical JSON of the job's type name, its fields and
:data:`RESULT_SCHEMA_VERSION`, so changing one setting, one input file or one experiment's code
re-runs only the jobs that carry it.

A result file (a *record*, ``<results_dir>/<experiment>/<key>.json``) holds::

    key, schema_version, job_type, job (the fields), result (what job_fn returned),
    wall_time_s, started_utc, finished_utc, provenance (git commit, machine, versions, profile)

A record is used only if it is complete, current and its ``result`` passes the caller's
``check_result`` (keys, types, finite values, ranges; see :mod:`latentpi_lite.core.schema`);
:func:`read_valid_record` logs anything else with its path.
"""

from __future__ import annotations

import dataclasses
import datetime as _dt
import hashlib
import json
import logging
import math
import os
import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any, Callable

import numpy as np

from latentpi_lite import config, validate

from latentpi_lite.runner.code_versions import is_source_version

logger = logging.getLogger("latentpi_lite.runner.sweep")

RESULT_SCHEMA_VERSION = 2
"""Bump when the layout of a record or the meaning of a result changes: every key changes with it."""


ResultCheck = Callable[[dict, dict], list]
"""``check_result(job_fields, result) -> problems``: strings, empty when the result is sound.
``job_fields`` is the record's ``"job"`` entry (:func:`job_fields` of the job)."""

SAFE_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.\-]*$")
_SHA256 = re.compile(r"^[0-9a-f]{64}$")
_SCALARS = (str, int, float, bool, type(None))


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
    profile        str           ``"quick"``, ``"full"`` or ``"paper"``, the profile its settings were resolved for;
                                 :func:`run_jobs` runs ``job_fn`` under it
    params         tuple         every other setting that changes the result, as sorted
                                 ``(name, value)`` pairs; a dict is accepted and sorted
    inputs         tuple         the content hashes of the files the job reads, as sorted
                                 ``(name, sha256 hex or None)`` pairs (None: not there yet)
    code_version   int or str    the experiment's ``CODE_VERSION`` (an int >= 0, bumped by hand when
                                 the code that computes the result changes what it computes) while
                                 that code is the registered one, else ``"source-v<int>-<sha256>"``
                                 of the code (:func:`latentpi_lite.runner.code_versions.code_version`)
    ============== ============= ==============================================================
    """

    experiment: str
    task: str
    method: str
    n_skills: int | None
    data_fraction: float
    seed: int
    profile: str
    params: tuple = ()
    inputs: tuple = ()
    code_version: int | str = 0

    def __post_init__(self) -> None:
        for name in ("experiment", "task", "method"):
            value = getattr(self, name)
            if not isinstance(value, str) or not SAFE_NAME.match(value):
                raise ValueError(
                    f"Job.{name} must be a non-empty name of letters, digits, '_', '-', '.', got {value!r}"
                )
        if self.n_skills is not None and not (validate.is_int(self.n_skills) and self.n_skills >= 1):
            raise ValueError(f"Job.n_skills must be None or an int >= 1, got {self.n_skills!r}")
        if not validate.is_number(self.data_fraction):
            raise ValueError(f"Job.data_fraction must be a number in (0, 1], got {self.data_fraction!r}")
        if not 0.0 < float(self.data_fraction) <= 1.0:
            raise ValueError(f"Job.data_fraction must be in (0, 1], got {self.data_fraction!r}")
        if not (validate.is_int(self.seed) and self.seed >= 0):
            raise ValueError(f"Job.seed must be an int >= 0, got {self.seed!r}")
        if self.profile not in config.PROFILE_NAMES:
            raise ValueError(f"Job.profile must be one of {config.PROFILE_NAMES}, got {self.profile!r}")
        if not ((validate.is_int(self.code_version) and self.code_version >= 0) or is_source_version(self.code_version)):
            raise ValueError("Job.code_version must be an int >= 0 or 'source-v<int>-<sha256 hex>', "
                             f"got {self.code_version!r}")
        # Normalise so that equal settings give equal keys: 1 and 1.0 are the same data fraction,
        # numpy ints are ints, and params are sorted (name, value) pairs whatever order came in.
        object.__setattr__(self, "data_fraction", float(self.data_fraction))
        object.__setattr__(self, "seed", int(self.seed))
        if self.n_skills is not None:
            object.__setattr__(self, "n_skills", int(self.n_skills))
        if validate.is_int(self.code_version):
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
    if not isinstance(experiment, str) or not SAFE_NAME.match(experiment):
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


def result_path(job: Any, results_dir: str | os.PathLike) -> Path:
    """``<results_dir>/<experiment>/<key>.json``."""
    return Path(results_dir) / job.experiment / f"{job_key(job)}.json"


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


def record_json(record: dict) -> str:
    """A record as the cache writes it: indented, sorted-key JSON with a final newline."""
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


def read_valid_record(path: Path, expected_key: str | None = None, expected_fields: dict | None = None,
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


def utc_now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="milliseconds")


