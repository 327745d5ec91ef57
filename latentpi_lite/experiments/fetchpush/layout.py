"""What the paper's Tables Ia-IIb hold: their rows (the method registry), columns, metric and axis.

One home for the tables' shape, read by the tables (:mod:`.tables`) and by the check of the
paper's file (:mod:`latentpi_lite.experiments.paper`), so the file fills our tables and never
shapes them.
"""

from __future__ import annotations

from latentpi_lite.experiments import methods

SKILL_COUNTS = (5, 10, 20, 100)            # Table Ia / IIa columns
DATA_FRACTIONS = (0.25, 0.50, 0.75, 1.00)  # Table Ib / IIb columns
#: Table Ib / IIb rows: each method at the C the paper reports (BC has no skills).
DATA_FRACTION_SKILLS = {name: method.reported_n_skills for name, method in methods.METHODS.items()}

TABLES = ("table_1a", "table_1b", "table_2a", "table_2b")


#: What each table reports, over which axis, and whether methods without skills (BC) have a row
#: (Table Ia: no; Table IIa: yes, the same value in every column).
TABLE_SPECS = {
    "table_1a": {"metric": "success_percent", "axis": "n_skills", "skill_free_row": False,
                 "title": "Table Ia: FetchPush success rate (%) vs number of skills C (100 % of the data)"},
    "table_1b": {"metric": "success_percent", "axis": "data_fraction", "skill_free_row": True,
                 "title": "Table Ib: FetchPush success rate (%) vs fraction of the training data"},
    "table_2a": {"metric": "robustness_auc", "axis": "n_skills", "skill_free_row": True,
                 "title": "Table IIa: robustness AUC (%) vs number of skills C (100 % of the data)"},
    "table_2b": {"metric": "robustness_auc", "axis": "data_fraction", "skill_free_row": True,
                 "title": "Table IIb: robustness AUC (%) vs fraction of the training data"},
}


def _table_spec(table: str) -> dict:
    if table not in TABLE_SPECS:
        raise ValueError(f"table must be one of {TABLES}, got {table!r}")
    return TABLE_SPECS[table]


def table_rows(table: str) -> list[tuple[str, str]]:
    """A table's rows ``(paper row label, method)``: the methods of the registry
    (:data:`methods.METHODS`) in its order, those without skills only where the table has a row for
    them; over the data fraction (Ib, IIb) a label carries the C the method is reported at: ``"MDN (10)"``."""
    spec = _table_spec(table)
    rows = []
    for method in methods.METHODS.values():
        if not (method.has_skills or spec["skill_free_row"]):
            continue
        suffix = f" ({method.reported_n_skills})" if method.has_skills and spec["axis"] == "data_fraction" else ""
        rows.append((method.paper_row + suffix, method.name))
    return rows


def table_columns(table: str) -> tuple[float, ...]:
    """A table's columns: :data:`SKILL_COUNTS` (Ia, IIa) or :data:`DATA_FRACTIONS` (Ib, IIb)."""
    return SKILL_COUNTS if _table_spec(table)["axis"] == "n_skills" else DATA_FRACTIONS


def table_shape(table: str) -> tuple[list[tuple[str, str]], tuple[float, ...]]:
    """A table's rows (:func:`table_rows`) and columns (:func:`table_columns`): what the paper's
    file must hold for it (:mod:`latentpi_lite.experiments.paper` checks)."""
    return table_rows(table), table_columns(table)
