"""The paper's reported numbers and claims, read from the package data file ``data/paper_tables.json``.

The file transcribes Tables Ia-IIb of "Skill Acquisition with Switching Latent PI Controllers"
(mean and std in percent, per row and column) and its five claims. This module is the one reader,
and reads the file only when a value is asked for (never at import): :func:`table_values` gives
one table keyed by (paper row label, our method name) and our column values, :func:`claims` the
claims in the paper's order.

The file fills our tables; it does not shape them. Each table's rows (the method registry) and
columns (C values or data fractions) are :func:`latentpi_lite.experiments.fetchpush.layout.table_shape`;
the file must hold exactly those rows and columns, nothing missing and nothing extra, and exactly
the bytes whose sha256 is :data:`PAPER_TABLES_SHA256`. A file that breaks either rule, or is
malformed, raises a ``ValueError`` that names the path and the entry (and the row or column, or
the expected and found hash).
"""

from __future__ import annotations

import functools
import hashlib
import json
import math
import os
from pathlib import Path
from typing import Any, Sequence

from latentpi_lite import validate

DATA_DIR = Path(__file__).resolve().parents[1] / "data"
#: The file read when a function's ``path`` is None (another file, e.g. a copy, must still have
#: the pinned hash).
PAPER_TABLES_PATH = DATA_DIR / "paper_tables.json"
#: The sha256 of the transcription: a file with other bytes is refused.
PAPER_TABLES_SHA256 = "d460934a0f1310c0d53593c553f2f086bb2a39c0c30086425356d4c58991dfaa"

#: Our table name -> its entry in the JSON file.
TABLE_ENTRIES = {
    "table_1a": "table_1a_success_vs_skills",
    "table_1b": "table_1b_success_vs_data_fraction",
    "table_2a": "table_2a_robustness_auc_vs_skills",
    "table_2b": "table_2b_robustness_auc_vs_data_fraction",
}

N_CLAIMS = 5

#: One table's shape: its rows ``(paper row label, our method)`` and its column values, in order.
Shape = tuple[Sequence[tuple[str, str]], Sequence[float]]


def table_shapes() -> dict[str, Shape]:
    """Our tables' shapes, table -> (rows, columns), from the tables' own definition."""
    from latentpi_lite.experiments.fetchpush import layout

    return {table: layout.table_shape(table) for table in TABLE_ENTRIES}


def _column_text(column: Any) -> str:
    return f"{column:g}" if isinstance(column, (int, float)) else repr(column)


def _check_table(path: Path, table: str, entry: str, spec: Any, shape: Shape) -> None:
    """ValueError naming ``path``, ``entry`` and what is wrong: not columns (list) and rows
    (object), a column or row missing or extra against ``shape``, a malformed cell."""
    if not isinstance(spec, dict) or not isinstance(spec.get("columns"), list) or not isinstance(spec.get("rows"), dict):
        raise ValueError(f"{path}: entry {entry!r} ({table}) needs 'columns' (list) and 'rows' (object)")
    rows, columns = shape
    found = spec["columns"]
    for column in found:
        if not validate.is_number(column) or not math.isfinite(column):
            raise ValueError(f"{path}: {entry} ({table}): column {column!r} is not a finite number")
    if len(set(map(float, found))) != len(found):
        raise ValueError(f"{path}: {entry} ({table}): columns {found} repeat a column")
    missing = [column for column in columns if float(column) not in set(map(float, found))]
    extra = [column for column in found if float(column) not in set(map(float, columns))]
    if missing or extra:
        raise ValueError(f"{path}: {entry} ({table}): " + "; ".join(
            [f"missing column {_column_text(c)}" for c in missing] + [f"extra column {_column_text(c)}" for c in extra])
            + f" (our columns: {', '.join(map(_column_text, columns))})")
    labels = [label for label, _ in rows]
    missing_rows = [label for label in labels if label not in spec["rows"]]
    extra_rows = [label for label in spec["rows"] if label not in labels]
    if missing_rows or extra_rows:
        raise ValueError(f"{path}: {entry} ({table}): " + "; ".join(
            [f"missing row {label!r}" for label in missing_rows] + [f"extra row {label!r}" for label in extra_rows])
            + f" (our rows: {', '.join(map(repr, labels))})")
    for row, cells in spec["rows"].items():
        if not isinstance(cells, list) or len(cells) != len(found):
            raise ValueError(f"{path}: {entry} row {row!r} has "
                             f"{len(cells) if isinstance(cells, list) else repr(cells)} cells for {len(found)} columns")
        for cell in cells:
            if (not isinstance(cell, list) or len(cell) != 2
                    or not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
                               and 0 <= v <= 100 for v in cell)):
                raise ValueError(f"{path}: {entry} row {row!r}: cell {cell!r} is not a [mean, std] pair in %")


def _parse(path: Path) -> tuple[dict[str, Any], str]:
    """The file's JSON object and the sha256 of its bytes (read again when the file changes)."""
    try:
        stat = path.stat()
    except OSError as error:
        raise ValueError(f"{path}: cannot read the paper's tables ({error})") from error
    return _parse_version(path, (stat.st_mtime_ns, stat.st_size, stat.st_ino))


@functools.lru_cache(maxsize=8)
def _parse_version(path: Path, version: tuple[int, int, int]) -> tuple[dict[str, Any], str]:
    try:
        raw = path.read_bytes()
        data = json.loads(raw)
    except (OSError, ValueError) as error:
        raise ValueError(f"{path}: cannot read the paper's tables ({error})") from error
    if not isinstance(data, dict):
        raise ValueError(f"{path}: expected a JSON object, got {type(data).__name__}")
    return data, hashlib.sha256(raw).hexdigest()


def paper_tables(path: str | os.PathLike | None = None) -> dict[str, Any]:
    """The parsed JSON file (default :data:`PAPER_TABLES_PATH`), checked on every call: our four
    tables' rows and columns exactly (:func:`table_shapes`), finite (mean, std) pairs in %, five
    claims, then the pinned sha256 :data:`PAPER_TABLES_SHA256`."""
    path = Path(PAPER_TABLES_PATH if path is None else path).resolve()
    data, found = _parse(path)
    for table, shape in table_shapes().items():
        _check_table(path, table, TABLE_ENTRIES[table], data.get(TABLE_ENTRIES[table]), shape)
    claims_list = data.get("claims")
    if not (isinstance(claims_list, list) and len(claims_list) == N_CLAIMS
            and all(isinstance(text, str) and text for text in claims_list)):
        raise ValueError(f"{path}: 'claims' must be a list of {N_CLAIMS} non-empty strings")
    if found != PAPER_TABLES_SHA256:
        raise ValueError(f"{path}: not the pinned transcription of the paper: sha256 expected "
                         f"{PAPER_TABLES_SHA256}, found {found}")
    return data


def table_values(table: str, path: str | os.PathLike | None = None
                 ) -> dict[tuple[str, str], dict[float, tuple[float, float]]]:
    """One table: (paper row label, our method) -> column (C or data fraction) -> (mean, std) in %,
    rows and columns in our tables' order (:func:`table_shapes`)."""
    if table not in TABLE_ENTRIES:
        raise ValueError(f"table must be one of {', '.join(TABLE_ENTRIES)}, got {table!r}")
    spec = paper_tables(path)[TABLE_ENTRIES[table]]
    rows, columns = table_shapes()[table]
    position = {float(column): index for index, column in enumerate(spec["columns"])}
    return {(label, method): {column: tuple(float(v) for v in spec["rows"][label][position[float(column)]])
                              for column in columns}
            for label, method in rows}


def method_values(table: str, method: str, path: str | os.PathLike | None = None) -> dict[float, tuple[float, float]]:
    """One method's row of ``table``: column -> (mean, std) in %; ValueError if the table has no such row."""
    for (_, name), columns in table_values(table, path).items():
        if name == method:
            return columns
    raise ValueError(f"{table} has no row for method {method!r}")


def claims(path: str | os.PathLike | None = None) -> tuple[str, ...]:
    """The paper's five claims, in its order."""
    return tuple(paper_tables(path)["claims"])
