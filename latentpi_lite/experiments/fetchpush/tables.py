"""FetchPush experiments: the paper's Tables Ia, Ib, IIa, IIb and the success-vs-noise curves.

One function per table/figure (:func:`table_1a`, :func:`table_1b`, :func:`table_2a`,
:func:`table_2b`, :func:`noise_curves_figure`); ``python -m latentpi_lite reproduce --only table_1a``
calls them, notebook 04 calls them cell by cell (Table III: :mod:`.table3`; the noise grid's
calibration: :mod:`.calibration`). Each one

1. makes sure the demonstration files exist (:func:`.job.ensure_demonstrations`: collected once per
   results cache, under ``<results_dir>/fetchpush_demos``, written atomically);
2. lists its cells as :class:`latentpi_lite.runner.jobs.Job` s (:func:`table_jobs`) and runs them
   through :func:`latentpi_lite.runner.sweep.run_jobs` with :func:`.job.run_fetchpush_job` (cached,
   resumable, parallel);
3. writes ``figures/<table>.md`` and ``.csv`` (ours ``mean ± std`` over seeds beside the paper's, the
   per-seed values in the CSV) with provenance beside each.

All the tables share one experiment folder (:data:`EXPERIMENT`), so a cell that appears in
several tables (latent PI with C = 20 on 100 % of the data is in all five; BC on 100 % in Ib, IIa,
IIb and III) is one job, trained and evaluated once: :func:`table_job` is the job of a cell, and
gives Table III's cells (Table Ib's at 100 % of the data) the disturbance grid as well. A job's
cache key holds its settings, the content hashes of both demonstration files and of the robot
model (:func:`.job.job_inputs`) and :data:`CODE_VERSION`; a cached result is used only if it passes
:func:`.job.check_fetchpush_result`.

The settings and profiles: :mod:`.settings`; what one job does and the demonstration cache:
:mod:`.job`; what it measures besides clean success (the noise protocol, the disturbances):
:mod:`.protocol`; the notebooks' plots and statistics: :mod:`.figures`; the methods:
:mod:`latentpi_lite.experiments.methods`.
"""

from __future__ import annotations

import csv
import io
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Mapping

import numpy as np

from latentpi_lite.core import statistics
from latentpi_lite.experiments import methods
from latentpi_lite.experiments.fetchpush import figures as fetchpush_figures
from latentpi_lite.experiments.fetchpush import job as fj
from latentpi_lite.experiments.fetchpush import protocol
from latentpi_lite.experiments.fetchpush import settings as fs
from latentpi_lite.context import RunContext
from latentpi_lite.runner import code_versions, sweep
from latentpi_lite.runner.jobs import Job, job_key
from latentpi_lite.experiments import paper
from latentpi_lite.experiments.fetchpush import layout
from latentpi_lite.experiments.fetchpush.layout import (DATA_FRACTION_SKILLS, DATA_FRACTIONS, SKILL_COUNTS, TABLE_SPECS,
                                                       TABLES)
from latentpi_lite.experiments.stage import StageOutput
from latentpi_lite.tasks.fetchpush import (
    disturbances as fetchpush_disturbances, env as fetchpush_env, evaluation as fetchpush_eval
)

EXPERIMENT = "fetchpush"      # results sub-folder shared by all the tables (shared cells = one job)
TASK = "fetchpush"

CODE_VERSION = 2
"""Part of every job's key (:func:`make_job`) while the code is the registered one: bump it by hand
when :func:`.job.run_fetchpush_job` (or what it calls: training, the policy, the evaluation) changes what
it computes, then register it (:mod:`latentpi_lite.runner.code_versions`)."""
#: The modules whose code (and everything they import in the package) computes the jobs.
CODE_ROOTS = ("latentpi_lite.experiments.fetchpush.job",)

class _PaperValues(Mapping):
    """table -> :func:`latentpi_lite.experiments.paper.table_values` of it, read when first looked up."""

    def __getitem__(self, table: str) -> dict[tuple[str, str], dict[float, tuple[float, float]]]:
        if table not in TABLES:
            raise KeyError(table)
        return paper.table_values(table)

    def __iter__(self):
        return iter(TABLES)

    def __len__(self) -> int:
        return len(TABLES)


#: The paper's values (package data, :mod:`latentpi_lite.experiments.paper`): mean, std in %,
#: read from the file on first lookup. Keys: table -> (paper row label, our method) -> column -> (mean, std).
PAPER_VALUES: Mapping[str, dict[tuple[str, str], dict[float, tuple[float, float]]]] = _PaperValues()


# --------------------------------------------------------------------------------------------
# Jobs
# --------------------------------------------------------------------------------------------

def make_job(method: str, n_skills: int | None, data_fraction: float, seed: int,
             settings: fs.FetchPushSettings, inputs: dict[str, str | None],
             disturbances: Mapping[str, tuple[float, ...]] | None = None) -> Job:
    """The :class:`jobs.Job` of one trained model (``n_skills`` is None for BC).

    ``inputs``: the content hashes of the files it reads (:func:`.job.job_inputs`, looked up once
    for many jobs; or a record's, :func:`record_inputs`). ``disturbances``: ``{kind: levels}`` the
    job also evaluates (the param :data:`.protocol.DISTURBANCE_PARAM`); None or empty: none. The tables
    list their cells with :func:`table_job`, which sets it for Table III's cells.
    """
    if methods.get(method).has_skills == (n_skills is None):
        raise ValueError(f"method {method!r} with n_skills={n_skills!r}: BC has no skills (None), "
                         "the others need an int")
    params = settings.job_params(method)
    if disturbances:
        params[protocol.DISTURBANCE_PARAM] = protocol.disturbance_param(disturbances)
    return Job(experiment=EXPERIMENT, task=TASK, method=method, n_skills=n_skills,
                     data_fraction=float(data_fraction), seed=seed, profile=settings.profile,
                     params=params, inputs=inputs,
                     code_version=code_versions.code_version(EXPERIMENT, CODE_VERSION, CODE_ROOTS))


def is_disturbance_cell(method: str, n_skills: int | None, data_fraction: float) -> bool:
    """Whether a cell is in Table III: a Table Ib method at its reported C, on 100 % of the data."""
    return float(data_fraction) == 1.0 and DATA_FRACTION_SKILLS.get(method, -1) == n_skills


def table_job(method: str, n_skills: int | None, data_fraction: float, seed: int,
              settings: fs.FetchPushSettings, inputs: dict[str, str | None]) -> Job:
    """The job every table lists for this cell: :func:`make_job` with the method's budget
    (:meth:`.settings.FetchPushSettings.for_method`) and the disturbance grid
    :data:`fetchpush_disturbances.DISTURBANCE_LEVELS` for Table III's cells (:func:`is_disturbance_cell`), so
    those models are trained once for Tables I, II and III and no other job runs the grid."""
    disturbances = (fetchpush_disturbances.DISTURBANCE_LEVELS if is_disturbance_cell(method, n_skills, data_fraction)
                    else None)
    return make_job(method, n_skills, data_fraction, seed, settings.for_method(method), inputs, disturbances)


# --------------------------------------------------------------------------------------------
# Tables: which jobs, how they aggregate, how they are written
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Cell:
    """One cell of a table: a paper row, a column value, and the model settings behind it."""

    table: str
    row: str                   # the paper's row label
    method: str
    column: float              # C (Ia/IIa) or data fraction (Ib/IIb)
    n_skills: int | None
    data_fraction: float


def table_cells(table: str) -> list[Cell]:
    """The cells of a table, row by row, column by column (:func:`.layout.table_shape`)."""
    rows, columns = layout.table_shape(table)
    cells = []
    for row, method in rows:
        for column in columns:
            if TABLE_SPECS[table]["axis"] == "n_skills":
                n_skills, fraction = (int(column) if methods.get(method).has_skills else None), 1.0
            else:
                n_skills, fraction = DATA_FRACTION_SKILLS[method], float(column)
            cells.append(Cell(table, row, method, column, n_skills, fraction))
    return cells


def table_jobs(settings: fs.FetchPushSettings, results_dir: str | os.PathLike,
               tables: Iterable[str] = TABLES) -> list[Job]:
    """The distinct jobs behind ``tables`` (a cell shared by several tables is listed once), keyed
    by the demonstrations under ``results_dir``."""
    if isinstance(tables, str):
        tables = [tables]
    inputs = fj.job_inputs(settings, results_dir)
    jobs: dict[str, Job] = {}
    for table in tables:
        for cell in table_cells(table):
            for seed in range(settings.n_seeds):
                job = table_job(cell.method, cell.n_skills, cell.data_fraction, seed, settings, inputs)
                jobs.setdefault(job_key(job), job)
    return list(jobs.values())


def run_tables(settings: fs.FetchPushSettings, ctx: RunContext, tables: Iterable[str] = TABLES,
               progress: bool = True) -> sweep.SweepResults:
    """Collect the demonstrations if needed, then run (or read from ``ctx``'s results cache) every
    job of ``tables``."""
    fj.ensure_demonstrations(settings, ctx.results_dir)      # once, here: workers only read the files
    return sweep.run_jobs(table_jobs(settings, ctx.results_dir, tables), fj.job_function(ctx.results_dir),
                          progress=progress, check_result=fj.check_fetchpush_result, **ctx.sweep_args())


def record_inputs(records: Iterable[dict]) -> dict[str, str | None]:
    """The input hashes (:attr:`jobs.Job.inputs`) the ``records`` share: the demonstrations they
    were trained on. ValueError if they name different files (records of two caches mixed), or none."""
    found = {tuple(map(tuple, record["job"]["inputs"])) for record in records}
    if len(found) != 1:
        raise ValueError(f"the records must share one set of input files (demonstrations, robot model); "
                         f"they name {len(found)}")
    return dict(found.pop())


@dataclass
class TableData:
    """A table ready to render: per cell, our per-seed values and the paper's (mean, std)."""

    name: str
    title: str
    metric: str
    columns: list[float]
    rows: list[str]
    values: dict[tuple[str, float], dict[int, float]]       # (row, column) -> {seed: value}
    paper: dict[tuple[str, float], tuple[float, float]]     # (row, column) -> (mean, std)


def build_table(table: str, records: Iterable[dict], settings: fs.FetchPushSettings) -> TableData:
    """Aggregate sweep records into one table; ValueError names any cell with no or missing seeds."""
    spec = TABLE_SPECS[table] if table in TABLE_SPECS else None
    if spec is None:
        raise ValueError(f"table must be one of {TABLES}, got {table!r}")
    records = list(records)
    by_key = {record["key"]: record for record in records}
    inputs = record_inputs(records)
    values: dict[tuple[str, float], dict[int, float]] = {}
    paper = {}
    for cell in table_cells(table):
        per_seed = {}
        for seed in range(settings.n_seeds):
            key = job_key(table_job(cell.method, cell.n_skills, cell.data_fraction, seed, settings, inputs))
            if key not in by_key:
                raise ValueError(f"{table}: no result for {cell.row} at {cell.column} (seed {seed}); "
                                 "run the sweep (run_tables) first")
            per_seed[seed] = float(by_key[key]["result"][spec["metric"]])
        values[(cell.row, cell.column)] = per_seed
        paper[(cell.row, cell.column)] = PAPER_VALUES[table][(cell.row, cell.method)][cell.column]
    rows = list(dict.fromkeys(cell.row for cell in table_cells(table)))
    columns = list(dict.fromkeys(cell.column for cell in table_cells(table)))
    return TableData(table, spec["title"], spec["metric"], columns, rows, values, paper)


def column_label(table: str, column: float) -> str:
    """A table's column heading: ``"C = 20"`` (Ia, IIa) or ``"50 %"`` (Ib, IIb)."""
    return f"C = {int(column)}" if TABLE_SPECS[table]["axis"] == "n_skills" else f"{100 * column:.0f} %"


def render_markdown(table: TableData, settings: fs.FetchPushSettings) -> str:
    """A Markdown table, each cell ``ours mean ± std (paper mean ± std)``, and a note on the setup."""
    header = ["method", *(column_label(table.name, column) for column in table.columns)]
    lines = [f"# {table.title}", "",
             "Each cell: **ours** mean ± std over seeds (paper mean ± std). Std: sample std (ddof = 1).", "",
             "| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for row in table.rows:
        cells = []
        for column in table.columns:
            ours = statistics.format_mean_std(list(table.values[(row, column)].values()))
            paper_mean, paper_std = table.paper[(row, column)]
            cells.append(f"**{ours}** ({paper_mean:.2f} ± {paper_std:.2f})")
        lines.append(f"| {row} | " + " | ".join(cells) + " |")
    n_seeds = len(next(iter(table.values.values())))
    lines += ["", f"Ours: {n_seeds} seeds per cell, {settings.evaluation.n_test_episodes} test episodes per model "
              f"(env seeds from {fetchpush_env.DEFAULT_TEST_SEED}), {settings.data.n_train_demos} expert "
              f"demonstrations = 100 %, {settings.budget_text()}."]
    if table.metric == "robustness_auc":
        lines.append(f"Robustness: normalised area under success vs observation-noise level over "
                     f"{list(settings.evaluation.noise_levels)} (the noise std in units of each channel's std over "
                     f"the training demonstrations, on the channels whose training std exceeds "
                     f"{fetchpush_eval.NOISE_CHANNEL_FLOOR} raw units; none on the others).")
    return "\n".join(lines) + "\n"


def render_csv(table: TableData) -> str:
    """One line per cell: row, column, our mean and std, the paper's, and every seed's value."""
    seeds = sorted({seed for per_seed in table.values.values() for seed in per_seed})
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(["table", "metric", "row", "column", "our_mean", "our_std", "n_seeds",
                     "paper_mean", "paper_std", *(f"seed_{seed}" for seed in seeds)])
    for row in table.rows:
        for column in table.columns:
            per_seed = table.values[(row, column)]
            mean, std = statistics.mean_std(list(per_seed.values()))
            paper_mean, paper_std = table.paper[(row, column)]
            writer.writerow([table.name, table.metric, row, column, f"{mean:.4f}",
                             "" if np.isnan(std) else f"{std:.4f}", len(per_seed), paper_mean, paper_std,
                             *(f"{per_seed[seed]:.4f}" if seed in per_seed else "" for seed in seeds)])
    return buffer.getvalue()


def write_table(table: str, records: Iterable[dict], settings: fs.FetchPushSettings, ctx: RunContext,
                wall_time_s: float | None = None) -> list[Path]:
    """Write ``<table>.md`` and ``<table>.csv`` into ``ctx.figures_dir`` with provenance; return the paths."""
    data = build_table(table, records, settings)
    return [ctx.write_text(f"{table}{suffix}", text, wall_time_s=wall_time_s,
                           settings=settings.as_params() | {"n_seeds": settings.n_seeds})
            for suffix, text in ((".md", render_markdown(data, settings)), (".csv", render_csv(data)))]


def _table_stage(table: str, ctx: RunContext) -> StageOutput:
    started = time.perf_counter()
    settings = fs.sweep_settings(ctx.profile)
    records = run_tables(settings, ctx, [table])
    files = write_table(table, records, settings, ctx, wall_time_s=time.perf_counter() - started)
    return StageOutput(files, {EXPERIMENT: list(records)})


def table_1a(ctx: RunContext) -> StageOutput:
    """Table Ia: clean success vs C for MDN, latent P, latent PI (100 % of the data)."""
    return _table_stage("table_1a", ctx)


def table_1b(ctx: RunContext) -> StageOutput:
    """Table Ib: clean success vs data fraction for BC, MDN (10), latent P (20), latent PI (20)."""
    return _table_stage("table_1b", ctx)


def table_2a(ctx: RunContext) -> StageOutput:
    """Table IIa: robustness AUC vs C (BC as the constant row)."""
    return _table_stage("table_2a", ctx)


def table_2b(ctx: RunContext) -> StageOutput:
    """Table IIb: robustness AUC vs data fraction; also writes ``fetchpush_noise_curves.png`` and
    ``.csv`` (whose right panel needs Table Ia's latent PI models: computed here if not cached yet)."""
    output = _table_stage("table_2b", ctx)
    curve_files, curve_records = noise_curves_figure(fs.sweep_settings(ctx.profile), ctx)
    merged = {record["key"]: record for record in output.records[EXPERIMENT] + curve_records}
    return StageOutput(output.files + curve_files, {EXPERIMENT: list(merged.values())})


# --------------------------------------------------------------------------------------------
# Success-vs-noise curves
# --------------------------------------------------------------------------------------------

def noise_curves(records: Iterable[dict], settings: fs.FetchPushSettings
                 ) -> dict[str, dict[str, np.ndarray]]:
    """Per-seed success-vs-noise curves of the Table Ib models at 100 % data and of latent PI at
    every C: ``{label: {"levels": (L,), "success": (n_seeds, L)}}``."""
    records = list(records)
    by_key = {record["key"]: record for record in records}
    wanted = [(methods.LABELS[m] + (f" (C={c})" if c else ""), m, c) for m, c in DATA_FRACTION_SKILLS.items()]
    wanted += [(f"{methods.LABELS['latent_pi']} (C={c})", "latent_pi", c)
               for c in SKILL_COUNTS if c != DATA_FRACTION_SKILLS["latent_pi"]]
    inputs = record_inputs(records)
    curves = {}
    for label, method, n_skills in wanted:
        rows = []
        for seed in range(settings.n_seeds):
            key = job_key(table_job(method, n_skills, 1.0, seed, settings, inputs))
            if key not in by_key:
                raise ValueError(f"noise curves: no result for {label} seed {seed}; run the sweep first")
            rows.append(by_key[key]["result"]["success_percent_per_level"])
        curves[label] = {"levels": np.array(settings.evaluation.noise_levels), "success": np.array(rows)}
    return curves


RANDOM_POLICY_LABEL = "random policy"


def noise_curves_csv(curves: dict[str, dict[str, np.ndarray]]) -> str:
    """One line per (curve, noise level): label, level (training-std units), mean and sample std
    over seeds, the number of seeds and every seed's success (%)."""
    n_seeds = max(len(curve["success"]) for curve in curves.values())
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(["method", "noise_level", "mean", "std", "n_seeds", *(f"seed_{seed}" for seed in range(n_seeds))])
    for label, curve in curves.items():
        for index, level in enumerate(curve["levels"]):
            per_seed = [float(value) for value in curve["success"][:, index]]
            mean, std = statistics.mean_std(per_seed)
            writer.writerow([label, f"{level:g}", f"{mean:.4f}", "" if np.isnan(std) else f"{std:.4f}", len(per_seed),
                             *(f"{value:.4f}" for value in per_seed), *([""] * (n_seeds - len(per_seed)))])
    return buffer.getvalue()


def noise_curves_figure(settings: fs.FetchPushSettings, ctx: RunContext) -> tuple[list[Path], list[dict]]:
    """Run (or read) the jobs behind the curves, and roll out :class:`.figures.RandomPolicy` (one per seed,
    on the same test episodes); write ``fetchpush_noise_curves.png`` (with the random policy's
    line) and ``fetchpush_noise_curves.csv`` (every curve, the random policy's too). Returns the
    two paths and the jobs' records."""
    import matplotlib.pyplot as plt

    started = time.perf_counter()
    records = run_tables(settings, ctx, ("table_1a", "table_1b"), progress=False)
    curves = noise_curves(records, settings)
    random_curve = fetchpush_figures.random_policy_curve(settings.evaluation.noise_levels,
                                                         settings.evaluation.n_test_episodes, settings.n_seeds)
    figure = fetchpush_figures.plot_noise_curves(curves, random_curve)
    details = {"settings": settings.as_params() | {"n_seeds": settings.n_seeds},
               "noise_units": protocol.NOISE_UNITS, "noise_channel_floor": fetchpush_eval.NOISE_CHANNEL_FLOOR}
    path = ctx.save_figure(figure, "fetchpush_noise_curves.png", wall_time_s=time.perf_counter() - started, **details)
    plt.close(figure)
    table_path = ctx.write_text("fetchpush_noise_curves.csv", noise_curves_csv(curves | {RANDOM_POLICY_LABEL: random_curve}),
                                wall_time_s=time.perf_counter() - started, **details)
    return [path, table_path], list(records)
