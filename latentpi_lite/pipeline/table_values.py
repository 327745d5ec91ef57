"""The four FetchPush tables as per-seed values beside the paper's means, and contrasts pooled over their cells.

:func:`fetchpush_table_values` reads the sweep's records into ``table -> (method, column) ->
per-seed values``; :func:`paper_mean` is the paper's number for a cell; :func:`cell_models` names
the trained models a cell reads (two cells of different tables may read the same ones).
:func:`pooled_contrasts` pools latent PI - latent P and latent PI - MDN over the distinct cells of
Tables Ia and Ib (success) and IIa and IIb (AUC), as the field pools over tasks (rliable).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from latentpi_lite.core import intervals, statistics
from latentpi_lite.experiments.fetchpush import layout
from latentpi_lite.experiments.fetchpush import tables as ef
from latentpi_lite.experiments.methods import LABELS as METHOD_LABELS  # "latent_pi" -> "latent PI", ...

TABLE_LABELS = {"table_1a": "Table Ia", "table_1b": "Table Ib", "table_2a": "Table IIa", "table_2b": "Table IIb"}


TableValues = dict[str, dict[tuple[str, float], np.ndarray]]
"""table -> (method, column) -> per-seed values (column: C, or the data fraction)."""


def fetchpush_table_values(records: Sequence[dict], settings) -> TableValues:
    """Per-seed values of every cell of the four tables from the FetchPush sweep's records
    (``settings``: the :class:`~latentpi_lite.experiments.fetchpush.settings.FetchPushSettings` behind them)."""
    values: TableValues = {}
    for table in layout.TABLES:
        data = ef.build_table(table, records, settings)
        methods = {cell.row: cell.method for cell in ef.table_cells(table)}
        values[table] = {(methods[row], column): np.array([per_seed[s] for s in sorted(per_seed)])
                         for (row, column), per_seed in data.values.items()}
    return values


def paper_mean(table: str, method: str, column: float) -> float:
    """The paper's mean (%) of ``method`` in ``table`` at ``column``."""
    row = next(cell.row for cell in ef.table_cells(table) if cell.method == method)
    return ef.PAPER_VALUES[table][(row, method)][column][0]


METRIC_LABELS = {"success_percent": "success", "robustness_auc": "robustness AUC"}


def cell_models(table: str, method: str, column: float) -> tuple:
    """``(metric, method, n_skills, data_fraction)``: which trained models a table cell reads, and what of them."""
    cell = next(c for c in ef.table_cells(table) if c.method == method and c.column == column)
    return (layout.TABLE_SPECS[table]["metric"], method, cell.n_skills, cell.data_fraction)


@dataclass
class PooledContrast:
    """``a`` against ``b`` on one metric, pooled over the distinct cells of two tables: the mean over
    strata (pairs of cells, each pair once) of ``mean(a) - mean(b)``, with its interval
    (:func:`~latentpi_lite.core.intervals.contrast_interval`: a model shared by two strata counts
    once, with the summed weight), the paper's own pooled difference over the same strata, and the
    probability of improvement averaged over strata (rliable's pooling; a description at 3 seeds)."""

    a_label: str
    b_label: str
    metric: str
    tables: str                        # e.g. "Tables Ia and Ib"
    strata: list[str]                  # e.g. "Table Ia, C = 5"
    estimate: float
    ci_low: float
    ci_high: float
    se: float
    df: float
    paper_estimate: float
    mean_prob_improvement: float

    @property
    def contradicts_paper_size(self) -> bool:
        return not self.ci_low <= self.paper_estimate <= self.ci_high


POOLED_PAIRS = (("latent_pi", "latent_p"), ("latent_pi", "mdn"))
POOLED_TABLES = {"success": ("table_1a", "table_1b"), "robustness AUC": ("table_2a", "table_2b")}


def pooled_contrasts(values: TableValues, n_episodes: int | None = None) -> list[PooledContrast]:
    """Latent PI - latent P and latent PI - MDN, on success (Tables Ia, Ib) and on AUC (IIa, IIb),
    each pooled over its distinct strata (:class:`PooledContrast`); ``n_episodes`` floors the
    success cells' variances as the comparisons' do. Cells with fewer than 2 seeds leave a contrast out."""
    out = []
    for metric, tables in POOLED_TABLES.items():
        for a, b in POOLED_PAIRS:
            strata: dict[tuple, tuple[str, float, float]] = {}
            cells: dict[tuple, np.ndarray] = {}
            for table in tables:
                for column in layout.table_columns(table):
                    key = (cell_models(table, a, column), cell_models(table, b, column))
                    label = ef.column_label(table, column) + ("" if layout.TABLE_SPECS[table]["axis"] == "n_skills"
                                                              else " data")
                    if key not in strata:
                        strata[key] = (f"{TABLE_LABELS[table]}, {label}", paper_mean(table, a, column),
                                       paper_mean(table, b, column))
                        cells.setdefault(key[0], values[table][(a, column)])
                        cells.setdefault(key[1], values[table][(b, column)])
            if min(len(v) for v in cells.values()) < 2:
                continue
            order = list(cells)
            weights = np.zeros(len(order))
            for a_cell, b_cell in strata:
                weights[order.index(a_cell)] += 1 / len(strata)
                weights[order.index(b_cell)] -= 1 / len(strata)
            floor = n_episodes if metric == "success" else None
            interval = intervals.contrast_interval([cells[c] for c in order], weights, 0.95, floor)
            out.append(PooledContrast(
                METHOD_LABELS[a], METHOD_LABELS[b], metric,
                "Tables " + " and ".join(TABLE_LABELS[t].removeprefix("Table ") for t in tables),
                [label for label, _, _ in strata.values()], interval["estimate"], interval["ci_low"],
                interval["ci_high"], interval["se"], interval["df"],
                float(np.mean([pa - pb for _, pa, pb in strata.values()])),
                float(np.mean([statistics.probability_of_improvement(cells[ka], cells[kb]) for ka, kb in strata]))))
    return out
