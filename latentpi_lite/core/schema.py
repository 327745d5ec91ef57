"""Declared shapes of JSON results, so that a cached record is checked before it is used.

A *spec* says what one JSON value must be:

================ ===========================================================================
spec             a value matches it when it is
================ ===========================================================================
``str``          a string
``bool``         ``true`` or ``false``
``Number(...)``  an int or float (never a bool), finite, in ``[low, high]``; ``integer``: an
                 int; ``none``: ``null`` (or NaN: a missing value) is allowed too
``Array(...)``   nested lists ``ndim`` deep of such numbers (one check for the whole array)
``ListOf(s)``    a list whose items all match ``s`` (``length``: exactly that many)
``MapOf(s)``     an object whose values all match ``s`` (``keys``: exactly these keys)
``{name: s}``    an object holding at least these keys, each value matching its spec
================ ===========================================================================

:func:`problems` returns what does not match, each problem naming where (``result.success_percent``),
so the sweep runner can log it beside the file's path and recompute the job.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

MAX_PROBLEMS = 5                      # reported per value: enough to see what is wrong


@dataclass(frozen=True)
class Number:
    """A finite JSON number in ``[low, high]`` (see the module docstring)."""

    low: float = -math.inf
    high: float = math.inf
    integer: bool = False
    none: bool = False


@dataclass(frozen=True)
class Array:
    """Nested lists ``ndim`` deep of finite numbers in ``[low, high]`` (``none``: null/NaN allowed);
    ``shape``: the exact size of each level, ``None`` for any size at that level."""

    ndim: int
    low: float = -math.inf
    high: float = math.inf
    none: bool = False
    shape: tuple[int | None, ...] | None = None


@dataclass(frozen=True)
class ListOf:
    """A JSON list of items matching ``item`` (``length``: exactly that many)."""

    item: Any
    length: int | None = None


@dataclass(frozen=True)
class MapOf:
    """A JSON object whose values all match ``value`` (``keys``: exactly these keys, any order)."""

    value: Any
    keys: tuple[str, ...] | None = None


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _number_problems(value: Any, spec: Number, where: str) -> list[str]:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return [] if spec.none else [f"{where} is {value!r}, expected a number"]
    if not _is_number(value) or (spec.integer and not isinstance(value, int)):
        kind = "an int" if spec.integer else "a number"
        return [f"{where} is {type(value).__name__} {value!r:.60}, expected {kind}"]
    if not math.isfinite(value):
        return [f"{where} is {value!r}, expected a finite number"]
    if not spec.low <= value <= spec.high:
        return [f"{where} is {value!r}, outside [{spec.low}, {spec.high}]"]
    return []


def _array_problems(value: Any, spec: Array, where: str) -> list[str]:
    if not isinstance(value, list):
        return [f"{where} is {type(value).__name__}, expected a list {spec.ndim} deep"]
    try:
        boxed = np.array(value, dtype=object)     # ragged lists stop short of ndim levels
    except ValueError as error:
        return [f"{where} is not a rectangular list {spec.ndim} deep ({error})"]
    if boxed.ndim < spec.ndim or (boxed.size and isinstance(boxed.flat[0], list)) or boxed.ndim > spec.ndim:
        return [f"{where} is not a rectangular list {spec.ndim} deep (got {boxed.ndim} level(s), "
                f"shape {boxed.shape})"]
    if spec.shape is not None:
        wrong = [(level, size, want) for level, (size, want) in enumerate(zip(boxed.shape, spec.shape))
                 if want is not None and size != want]
        if wrong:
            return [f"{where} has shape {boxed.shape}, expected {spec.shape}"]
    allowed = {int, float} | ({type(None)} if spec.none else set())
    kinds = set(map(type, boxed.flat))
    if not kinds <= allowed:
        bad = sorted(kind.__name__ for kind in kinds - allowed)
        return [f"{where} holds {', '.join(bad)} where numbers belong"]
    numbers = boxed.astype(np.float64)             # None -> nan
    missing = np.isnan(numbers)
    if missing.any() and not spec.none:
        return [f"{where} holds NaN at index {tuple(int(i) for i in np.argwhere(missing)[0])}"]
    present = numbers[~missing]
    if not np.all(np.isfinite(present)):
        return [f"{where} holds a non-finite value ({present[~np.isfinite(present)][0]})"]
    if present.size and (present.min() < spec.low or present.max() > spec.high):
        return [f"{where} holds values in [{present.min()}, {present.max()}], outside [{spec.low}, {spec.high}]"]
    return []


def problems(value: Any, spec: Any, where: str = "result") -> list[str]:
    """What in ``value`` does not match ``spec`` (empty: it matches); at most :data:`MAX_PROBLEMS`."""
    found: list[str] = []
    if spec is str or spec is bool:
        if not isinstance(value, spec):
            found.append(f"{where} is {type(value).__name__} {value!r:.60}, expected {spec.__name__}")
    elif isinstance(spec, Number):
        found += _number_problems(value, spec, where)
    elif isinstance(spec, Array):
        found += _array_problems(value, spec, where)
    elif isinstance(spec, ListOf):
        if not isinstance(value, list):
            found.append(f"{where} is {type(value).__name__}, expected a list")
        elif spec.length is not None and len(value) != spec.length:
            found.append(f"{where} has {len(value)} items, expected {spec.length}")
        else:
            for index, item in enumerate(value):
                found += problems(item, spec.item, f"{where}[{index}]")
                if len(found) >= MAX_PROBLEMS:
                    break
    elif isinstance(spec, (MapOf, dict)):
        if not isinstance(value, dict):
            return [f"{where} is {type(value).__name__}, expected an object"]
        if isinstance(spec, MapOf):
            if spec.keys is not None and set(value) != set(spec.keys):
                found.append(f"{where} has keys {sorted(value)}, expected {sorted(spec.keys)}")
            items = [(name, item, spec.value) for name, item in value.items()]
        else:
            missing = [name for name in spec if name not in value]
            if missing:
                found.append(f"{where} lacks {missing}")
            items = [(name, value[name], item_spec) for name, item_spec in spec.items() if name in value]
        for name, item, item_spec in items:
            if len(found) >= MAX_PROBLEMS:
                break
            found += problems(item, item_spec, f"{where}.{name}")
    else:
        raise TypeError(f"not a schema spec: {spec!r}")
    return found[:MAX_PROBLEMS]
