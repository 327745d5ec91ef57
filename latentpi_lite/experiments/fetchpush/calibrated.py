"""FetchPush's calibration results, read from package data: ``latentpi_lite/data/calibration.json``.

The file holds, per entry, a ``value`` and its ``provenance`` (the stage and rule that produced
it, its records and figure, the date, the commit, the measured numbers behind it):

===========================  ================================================  ==========================
entry                        value                                             written by
===========================  ================================================  ==========================
``fetchpush.noise_levels``   the robustness tables' noise grid                 ``calibration.calibrate``
``fetchpush.n_train_demos``  the training demonstrations (100 % of the data)   ``study_report.calibrate``
``fetchpush.action_weight``  lambda, the action term's weight                  ``study_report.calibrate``
``fetchpush.method_updates`` the full profile's Adam updates per method        ``study_report.calibrate``
``training_study.pinned``    the training study's pinned earlier recipe        nobody (frozen)
===========================  ================================================  ==========================

:func:`load` reads and checks it (a malformed file raises ValueError naming the file and the
entry); :mod:`.settings` and :mod:`.study_settings` take their defaults from it. :func:`write_values`
is what the calibrating functions call: atomic, with provenance, and refusing a value that differs
from the file's unless told (every calibrated value is in the keys of the jobs that read it).
Why: docs/decisions.md, 'Calibration as data (issue 23)'.
"""

from __future__ import annotations

import functools
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from latentpi_lite import provenance
from latentpi_lite.experiments import methods

#: The package's calibration file (read relative to the package).
CALIBRATION_PATH = Path(__file__).resolve().parents[2] / "data" / "calibration.json"
FORMAT = 1
ENTRIES = ("fetchpush.noise_levels", "fetchpush.n_train_demos", "fetchpush.action_weight",
           "fetchpush.method_updates", "training_study.pinned")


@dataclass(frozen=True)
class Calibration:
    """The checked values of a calibration file (``path``: where they were read)."""

    noise_levels: tuple[float, ...]
    n_train_demos: int
    action_weight: float
    method_updates: tuple[tuple[str, int], ...]
    study_pinned: dict[str, Any]
    path: Path

    def study_pinned_copy(self) -> dict[str, Any]:
        """A fresh copy of the study's pinned recipe (dotted setting names to values)."""
        return dict(self.study_pinned)


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _is_number(value: Any) -> bool:
    return (isinstance(value, (int, float)) and not isinstance(value, bool)) and math.isfinite(value)


def _noise_levels(value: Any) -> tuple[float, ...]:
    if not isinstance(value, list) or len(value) < 2 or not all(_is_number(v) for v in value):
        raise ValueError(f"must be a list of >= 2 finite numbers, got {value!r}")
    levels = tuple(float(v) for v in value)
    if levels[0] != 0.0 or any(b <= a for a, b in zip(levels, levels[1:])):
        raise ValueError(f"must start at 0 and increase, got {value!r}")
    return levels


def _count(value: Any) -> int:
    if not _is_int(value) or value < 1:
        raise ValueError(f"must be an int >= 1, got {value!r}")
    return int(value)


def _weight(value: Any) -> float:
    if not _is_number(value) or value <= 0:
        raise ValueError(f"must be a finite number > 0, got {value!r}")
    return float(value)


def _method_updates(value: Any) -> tuple[tuple[str, int], ...]:
    if (not isinstance(value, list) or not value
            or not all(isinstance(pair, list) and len(pair) == 2 and pair[0] in methods.METHODS and _is_int(pair[1])
                       and pair[1] >= 1 for pair in value)
            or len({pair[0] for pair in value}) != len(value)):
        raise ValueError(f"must be distinct [method, updates >= 1] pairs of methods {list(methods.METHODS)}, got {value!r}")
    return tuple((str(name), int(updates)) for name, updates in value)


def _pinned(value: Any) -> dict[str, Any]:
    if not isinstance(value, dict) or not value:
        raise ValueError(f"must be a non-empty object of dotted setting names, got {value!r}")
    out: dict[str, Any] = {}
    for name, item in value.items():
        if not isinstance(name, str) or name.count(".") != 1:
            raise ValueError(f"names must be 'part.field', got {name!r}")
        if isinstance(item, list):
            if not all(_is_number(v) for v in item):
                raise ValueError(f"{name}: a list must hold finite numbers, got {item!r}")
            item = tuple(item)
        elif not (isinstance(item, (str, bool)) or _is_number(item)):
            raise ValueError(f"{name}: must be a finite number, a string, a bool or a list of numbers, got {item!r}")
        out[name] = item
    return out


_CHECKS = {"fetchpush.noise_levels": _noise_levels, "fetchpush.n_train_demos": _count,
           "fetchpush.action_weight": _weight, "fetchpush.method_updates": _method_updates,
           "training_study.pinned": _pinned}


def _read_raw(path: Path) -> dict[str, Any]:
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as error:
        raise ValueError(f"calibration file {path}: cannot be read as JSON ({error})") from error
    if not isinstance(data, dict) or data.get("format") != FORMAT or not isinstance(data.get("entries"), dict):
        raise ValueError(f"calibration file {path}: must be an object with format {FORMAT} and 'entries'")
    missing = [name for name in ENTRIES if name not in data["entries"]]
    unknown = sorted(set(data["entries"]) - set(ENTRIES))
    if missing or unknown:
        raise ValueError(f"calibration file {path}: entries missing {missing}, unknown {unknown}")
    return data


def check_entry(path: Path, name: str, entry: Any) -> Any:
    """The checked value of entry ``name`` (ValueError naming ``path`` and ``name`` if malformed)."""
    if not isinstance(entry, dict) or "value" not in entry or not isinstance(entry.get("provenance"), dict) \
            or not isinstance(entry["provenance"].get("stage"), str):
        raise ValueError(f"calibration file {path}, entry {name!r}: must be an object with a 'value' and a "
                         "'provenance' object naming its 'stage'")
    try:
        return _CHECKS[name](entry["value"])
    except ValueError as error:
        raise ValueError(f"calibration file {path}, entry {name!r}: {error}") from None


def load(path: str | Path | None = None) -> Calibration:
    """The calibration at ``path`` (default :data:`CALIBRATION_PATH`), checked; cached per path
    (:func:`write_values` clears the cache)."""
    return _load(Path(CALIBRATION_PATH if path is None else path).resolve())


@functools.lru_cache(maxsize=None)
def _load(path: Path) -> Calibration:
    entries = _read_raw(path)["entries"]
    values = {name: check_entry(path, name, entries[name]) for name in ENTRIES}
    return Calibration(noise_levels=values["fetchpush.noise_levels"], n_train_demos=values["fetchpush.n_train_demos"],
                       action_weight=values["fetchpush.action_weight"],
                       method_updates=values["fetchpush.method_updates"],
                       study_pinned=values["training_study.pinned"], path=path)


def _as_json(value: Any) -> Any:
    if isinstance(value, (tuple, list)):
        return [_as_json(v) for v in value]
    if isinstance(value, dict):
        return {k: _as_json(v) for k, v in value.items()}
    return value


def write_values(values: dict[str, Any], stage_provenance: dict[str, Any], path: str | Path | None = None,
                 allow_change: bool = False, command: str | None = None) -> Path:
    """Write ``values`` (``{entry: value}``) into the calibration file at ``path`` (default the
    package's), each with ``stage_provenance`` plus the date, commit and command, atomically.

    Refuses (ValueError, nothing written) a value that differs from the file's unless
    ``allow_change``: a changed calibration changes the key of every job that reads it. The
    study's pinned recipe is never written. Returns the path."""
    path = Path(CALIBRATION_PATH if path is None else path).resolve()
    data = _read_raw(path)
    for name in ENTRIES:                                 # the file as it is must be sound
        check_entry(path, name, data["entries"][name])
    writable = set(ENTRIES) - {"training_study.pinned"}
    if not values or not set(values) <= writable:
        raise ValueError(f"can write only entries {sorted(writable)}, got {sorted(values)}")
    record = provenance.provenance_record(command=command)
    changed = []
    for name, value in values.items():
        new = {"value": _as_json(value),
               "provenance": dict(stage_provenance.get(name, {}), date_utc=record["date_utc"],
                                  commit=record["git"]["commit"], dirty=record["git"]["dirty"],
                                  command=record["command"])}
        new["provenance"].setdefault("stage", "unnamed")
        checked = check_entry(path, name, new)
        if checked != check_entry(path, name, data["entries"][name]):
            changed.append(f"{name}: {data['entries'][name]['value']!r} -> {new['value']!r}")
        data["entries"][name] = new
    if changed and not allow_change:
        raise ValueError(f"calibration file {path}: refusing to change {'; '.join(changed)} (every job that reads "
                         "it would be re-keyed); pass allow_change=True (--allow-change) to write it")
    provenance.atomic_write_text(path, json.dumps(data, indent=2) + "\n")
    _load.cache_clear()
    return path
