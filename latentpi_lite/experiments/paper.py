"""The paper's reported numbers and claims, read from the package data file ``data/paper_tables.json``.

The file transcribes Tables Ia-IIb of "Skill Acquisition with Switching Latent PI Controllers"
(mean and std in percent, per row and column) and its five claims. This module is the one reader:
:func:`table_values` gives one table keyed by (paper row label, our method name), and
:func:`claims` the claims in the paper's order. A malformed file raises a ``ValueError`` that names
the path and the entry.
"""

from __future__ import annotations

import functools
import json
import math
import re
from pathlib import Path
from typing import Any

from latentpi_lite.experiments.methods import METHODS

DATA_DIR = Path(__file__).resolve().parents[1] / "data"
PAPER_TABLES_PATH = DATA_DIR / "paper_tables.json"

#: Our table name -> its entry in the JSON file.
TABLE_ENTRIES = {
    "table_1a": "table_1a_success_vs_skills",
    "table_1b": "table_1b_success_vs_data_fraction",
    "table_2a": "table_2a_robustness_auc_vs_skills",
    "table_2b": "table_2b_robustness_auc_vs_data_fraction",
}

#: The paper's row label (without its "(C)" suffix) -> our method name (from the method registry).
ROW_METHODS = {method.paper_row: method.name for method in METHODS.values()}

N_CLAIMS = 5

_SUFFIX = re.compile(r"\s*\(\d+\)$")


@functools.cache
def paper_tables(path: Path = PAPER_TABLES_PATH) -> dict[str, Any]:
    """The parsed JSON file (cached per path), checked: four tables of finite (mean, std) pairs, five claims."""
    try:
        data = json.loads(Path(path).read_text())
    except (OSError, ValueError) as error:
        raise ValueError(f"{path}: cannot read the paper's tables ({error})") from error
    if not isinstance(data, dict):
        raise ValueError(f"{path}: expected a JSON object, got {type(data).__name__}")
    for table, entry in TABLE_ENTRIES.items():
        spec = data.get(entry)
        if not isinstance(spec, dict) or not isinstance(spec.get("columns"), list) or not isinstance(spec.get("rows"), dict):
            raise ValueError(f"{path}: entry {entry!r} ({table}) needs 'columns' (list) and 'rows' (object)")
        for row, cells in spec["rows"].items():
            if _SUFFIX.sub("", row) not in ROW_METHODS:
                raise ValueError(f"{path}: {entry} row {row!r} names no known method ({', '.join(ROW_METHODS)})")
            if len(cells) != len(spec["columns"]):
                raise ValueError(f"{path}: {entry} row {row!r} has {len(cells)} cells for {len(spec['columns'])} columns")
            for cell in cells:
                if (not isinstance(cell, list) or len(cell) != 2
                        or not all(isinstance(v, (int, float)) and math.isfinite(v) and 0 <= v <= 100 for v in cell)):
                    raise ValueError(f"{path}: {entry} row {row!r}: cell {cell!r} is not a [mean, std] pair in %")
    claims_list = data.get("claims")
    if not (isinstance(claims_list, list) and len(claims_list) == N_CLAIMS
            and all(isinstance(text, str) and text for text in claims_list)):
        raise ValueError(f"{path}: 'claims' must be a list of {N_CLAIMS} non-empty strings")
    return data


def table_values(table: str, path: Path = PAPER_TABLES_PATH) -> dict[tuple[str, str], dict[float, tuple[float, float]]]:
    """One table: (paper row label, our method) -> column (C or data fraction) -> (mean, std) in %."""
    if table not in TABLE_ENTRIES:
        raise ValueError(f"table must be one of {', '.join(TABLE_ENTRIES)}, got {table!r}")
    spec = paper_tables(path)[TABLE_ENTRIES[table]]
    return {(row, ROW_METHODS[_SUFFIX.sub("", row)]):
            {column: (float(mean), float(std)) for column, (mean, std) in zip(spec["columns"], cells)}
            for row, cells in spec["rows"].items()}


def claims(path: Path = PAPER_TABLES_PATH) -> tuple[str, ...]:
    """The paper's five claims, in its order."""
    return tuple(paper_tables(path)["claims"])
