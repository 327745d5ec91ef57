"""Table III (beyond the paper): FetchPush success under actuation bias, actuation drift and sensor offset.

The paper says the integral path "cancels slowly varying disturbances" but measures only noise;
Table III measures the disturbances themselves (:mod:`latentpi_lite.tasks.fetchpush.disturbances`:
kinds, units, :data:`fetchpush_disturbances.DISTURBANCE_LEVELS`). Its cells are exactly Table Ib's at 100 % of
the data (BC, MDN (10), latent P (20), latent PI (20); ``table_3_seeds`` seeds, of which Table Ib
shows the first ``n_seeds``), so the same jobs serve
both: :func:`~latentpi_lite.experiments.fetchpush.tables.table_job` gives those cells the disturbance grid, and their
results carry ``disturbance_success_percent`` and ``disturbance_levels`` (``{kind: [per level]}``).
The scripted expert (memoryless state feedback, nominal settings, :class:`fetchpush_eval.ExpertPolicy`)
is the reference row, one deterministic run, cached as its own job in :data:`REFERENCE_EXPERIMENT`.
Every row is rolled out on the same test episodes, each episode with the same disturbance
direction. :func:`table_3` is the stage: ``figures/table_3.md`` and ``table_3.csv``, with provenance.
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

from latentpi_lite.context import RunContext
from latentpi_lite.core import schema, statistics
from latentpi_lite.experiments.fetchpush import tables as ef
from latentpi_lite.experiments.fetchpush import layout
from latentpi_lite.experiments.fetchpush import settings as fs
from latentpi_lite.experiments.fetchpush import protocol as fetchpush_protocol
from latentpi_lite.experiments.fetchpush import job as fj
from latentpi_lite.experiments import methods
from latentpi_lite.experiments.stage import StageOutput
from latentpi_lite.runner import code_versions, sweep
from latentpi_lite.runner.jobs import Job, job_key
from latentpi_lite.tasks.fetchpush import (
    disturbances as fetchpush_disturbances, env as fetchpush_env, evaluation as fetchpush_eval
)

TABLE = "table_3"
REFERENCE_EXPERIMENT = "fetchpush_reference"     # results sub-folder of the scripted expert's job
#: The module whose code (and what it imports) computes the expert's job (:func:`run_expert_job`).
REFERENCE_CODE_ROOTS = ("latentpi_lite.experiments.fetchpush.table3",)
EXPERT_METHOD = "scripted_expert"
EXPERT_ROW = "scripted expert (reference)"

#: Per kind: the section title and how a level is written in a column heading.
KIND_TITLES = {
    "actuation_bias": "(a) Actuation bias: a constant b added to the commanded (dx, dy), action units "
                      "(1 = 5 cm per step)",
    "actuation_drift": "(b) Actuation drift: the bias grows linearly from 0 at the first step to b at the "
                       "last (step 50)",
    "sensor_offset": "(c) Sensor offset: the block and the goal seen shifted by d in the table plane, on "
                     "every channel that carries their position (block, block minus gripper, goal)",
}


def _level_label(kind: str, level: float) -> str:
    return f"d = {1000 * level:g} mm" if kind == "sensor_offset" else f"b = {level:g}"


# --------------------------------------------------------------------------------------------
# Jobs: Table Ib's 100 % cells, and the scripted expert
# --------------------------------------------------------------------------------------------

def rows() -> list[tuple[str, str, int | None]]:
    """``(row label, method, C)`` of the trained rows, in Table Ib's order."""
    return [(methods.LABELS[name] + (f" ({c})" if c else ""), name, c) for name, c in layout.DATA_FRACTION_SKILLS.items()]


def table_3_jobs(settings: fs.FetchPushSettings, results_dir: str | os.PathLike) -> list[Job]:
    """The trained models' jobs: Table Ib's at 100 % of the data (with the disturbance grid), keyed
    by the demonstrations under ``results_dir``."""
    inputs = fj.job_inputs(settings, results_dir)
    return [ef.table_job(method, c, 1.0, seed, settings, inputs)
            for _, method, c in rows() for seed in range(settings.table_3_seeds)]


def expert_job(settings: fs.FetchPushSettings,
               levels: Mapping[str, tuple[float, ...]] = fetchpush_disturbances.DISTURBANCE_LEVELS) -> Job:
    """The scripted expert's job: the test-episode count and the grid, the robot model's hash."""
    params = {"evaluation.n_test_episodes": settings.evaluation.n_test_episodes,
              fetchpush_protocol.DISTURBANCE_PARAM: fetchpush_protocol.disturbance_param(levels)}
    return Job(experiment=REFERENCE_EXPERIMENT, task=ef.TASK, method=EXPERT_METHOD, n_skills=None,
                     data_fraction=1.0, seed=0, profile=settings.profile, params=params,
                     inputs={"robot_model": fetchpush_env.robot_model_sha256()},
                     code_version=code_versions.code_version(REFERENCE_EXPERIMENT, ef.CODE_VERSION,
                                                             REFERENCE_CODE_ROOTS))


def run_expert_job(job: Job) -> dict:
    """The nominal scripted expert, clean and under the job's disturbance grid, on the test episodes:
    ``success_percent``, ``clean_success``, ``disturbance_levels``, ``disturbance_success_percent``,
    ``test_seed``, ``eval_wall_time_s``."""
    if job.input_hash("robot_model") != fetchpush_env.robot_model_sha256():
        raise ValueError(f"job {job!r}: the robot model changed since the job was listed")
    _, grid = fetchpush_protocol.split_disturbances(job)
    n_episodes = int(job.param("evaluation.n_test_episodes"))
    started = time.perf_counter()
    clean = fetchpush_eval.evaluate(fetchpush_eval.ExpertPolicy(), n_episodes, fetchpush_env.DEFAULT_TEST_SEED)
    disturbed = fetchpush_eval.evaluate_disturbances(fetchpush_eval.ExpertPolicy(), grid, n_episodes,
                                                fetchpush_env.DEFAULT_TEST_SEED)
    return {"success_percent": clean.success_percent, "clean_success": clean.success.tolist(),
            "disturbance_levels": {kind: list(levels) for kind, levels in grid.items()},
            "disturbance_success_percent": {kind: [result.success_percent for result in results]
                                            for kind, results in disturbed.items()},
            "test_seed": fetchpush_env.DEFAULT_TEST_SEED, "eval_wall_time_s": time.perf_counter() - started}


EXPERT_SCHEMA = {"success_percent": schema.Number(0, 100), "clean_success": schema.ListOf(bool),
                 "disturbance_levels": fetchpush_protocol.PROTOCOL_SCHEMA["disturbance_levels"],
                 "disturbance_success_percent": fetchpush_protocol.PROTOCOL_SCHEMA["disturbance_success_percent"],
                 "test_seed": schema.Number(0, integer=True), "eval_wall_time_s": schema.Number(0)}


def check_expert_result(fields: dict, result: dict) -> list[str]:
    """Problems of the expert job's result: :data:`EXPERT_SCHEMA`, the job's episode count and
    grid, and the clean rate agreeing with the per-episode outcomes."""
    problems = schema.problems(result, EXPERT_SCHEMA)
    if problems:
        return problems
    params = dict((name, value) for name, value in fields["params"])
    n_episodes = len(result["clean_success"])
    if n_episodes != params["evaluation.n_test_episodes"]:
        problems.append(f"{n_episodes} clean episodes; the job runs {params['evaluation.n_test_episodes']}")
    elif abs(result["success_percent"] - 100 * sum(result["clean_success"]) / n_episodes) > 1e-6:
        problems.append(f"result.success_percent {result['success_percent']} is not the clean episodes' rate")
    return problems + fetchpush_protocol.protocol_problems(params, result)


# --------------------------------------------------------------------------------------------
# The table
# --------------------------------------------------------------------------------------------

@dataclass
class Table3Data:
    """Table III ready to render: per row, per-seed clean success and per-seed success per level."""

    rows: list[str]
    levels: dict[str, tuple[float, ...]]                          # kind -> levels
    clean: dict[str, dict[int, float]]                            # row -> {seed: clean success %}
    values: dict[tuple[str, str], dict[int, list[float]]]         # (row, kind) -> {seed: [% per level]}


def build_table_3(records: Iterable[dict], expert_record: dict, settings: fs.FetchPushSettings,
                  levels: Mapping[str, tuple[float, ...]] = fetchpush_disturbances.DISTURBANCE_LEVELS) -> Table3Data:
    """Aggregate the trained rows' records and the expert's into Table III; ValueError names any
    missing seed or a result whose grid is not ``levels``."""
    levels = fetchpush_disturbances.check_disturbance_levels(levels)
    records = list(records)
    by_key = {record["key"]: record for record in records}
    inputs = ef.record_inputs(records)
    clean: dict[str, dict[int, float]] = {}
    values: dict[tuple[str, str], dict[int, list[float]]] = {}

    def add(row: str, seed: int, result: dict) -> None:
        found = {kind: tuple(result["disturbance_levels"].get(kind, ())) for kind in levels}
        if found != levels:
            raise ValueError(f"{TABLE}: {row} seed {seed} was evaluated on {result['disturbance_levels']}, "
                             f"not {levels}; run the sweep (table_3) again")
        clean.setdefault(row, {})[seed] = float(result["success_percent"])
        for kind in levels:
            values.setdefault((row, kind), {})[seed] = [float(v) for v in result["disturbance_success_percent"][kind]]

    for row, method, c in rows():
        for seed in range(settings.table_3_seeds):
            key = job_key(ef.table_job(method, c, 1.0, seed, settings, inputs))
            if key not in by_key:
                raise ValueError(f"{TABLE}: no result for {row} (seed {seed}); run the sweep (table_3) first")
            add(row, seed, by_key[key]["result"])
    add(EXPERT_ROW, 0, expert_record["result"])
    return Table3Data([label for label, _, _ in rows()] + [EXPERT_ROW], dict(levels), clean, values)


def render_markdown(table: Table3Data, settings: fs.FetchPushSettings) -> str:
    """One Markdown table per kind: each row's clean success and its success at every level."""
    lines = ["# Table III (beyond the paper): FetchPush success rate (%) under disturbances", "",
             f"Each cell: mean ± std over {settings.table_3_seeds} seeds (sample std, ddof = 1); the scripted expert "
             f"(memoryless state feedback, nominal settings) is one deterministic run. Trained rows: 100 % of the data "
             f"({settings.data.n_train_demos} expert demonstrations), each method at Table Ib's C; seeds "
             f"0-{min(settings.n_seeds, settings.table_3_seeds) - 1} are Table Ib's last column's models. {settings.evaluation.n_test_episodes} test episodes per model and level "
             f"(env seeds from {fetchpush_env.DEFAULT_TEST_SEED}), the same for every row; each episode's disturbance "
             "direction in the table plane is fixed by its env seed. No observation noise.", ""]
    for kind, kind_levels in table.levels.items():
        header = ["method", "clean", *(_level_label(kind, level) for level in kind_levels)]
        lines += [f"## {KIND_TITLES[kind]}", "", "| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
        for row in table.rows:
            per_seed = table.values[(row, kind)]
            cells = [statistics.format_mean_std(list(table.clean[row].values()))]
            cells += [statistics.format_mean_std([rates[index] for rates in per_seed.values()])
                      for index in range(len(kind_levels))]
            lines.append(f"| {row} | " + " | ".join(cells) + " |")
        lines.append("")
    lines.append("Levels fixed before any method was evaluated: 10, 20 and 40 % of the command limit (|action| <= 1) "
                 "for the actuation kinds, and of the 5 cm success radius for the sensor offset "
                 "(docs/decisions.md, 'Table III: disturbances').")
    return "\n".join(lines) + "\n"


def render_csv(table: Table3Data) -> str:
    """One line per (row, kind, level), kind ``clean`` at level 0 first: mean, std, seeds, each seed."""
    n_seeds = max(len(per_seed) for per_seed in table.clean.values())
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(["table", "row", "kind", "level", "unit", "our_mean", "our_std", "n_seeds",
                     *(f"seed_{seed}" for seed in range(n_seeds))])

    def line(row: str, kind: str, level: float, unit: str, per_seed: dict[int, float]) -> None:
        mean, std = statistics.mean_std(list(per_seed.values()))
        writer.writerow([TABLE, row, kind, f"{level:g}", unit, f"{mean:.4f}", "" if np.isnan(std) else f"{std:.4f}",
                         len(per_seed), *(f"{per_seed[seed]:.4f}" if seed in per_seed else "" for seed in range(n_seeds))])

    for row in table.rows:
        line(row, "clean", 0.0, "", table.clean[row])
        for kind, kind_levels in table.levels.items():
            for index, level in enumerate(kind_levels):
                line(row, kind, level, fetchpush_disturbances.DISTURBANCE_UNITS[kind],
                     {seed: rates[index] for seed, rates in table.values[(row, kind)].items()})
    return buffer.getvalue()


def write_table_3(records: Iterable[dict], expert_record: dict, settings: fs.FetchPushSettings, ctx: RunContext,
                  wall_time_s: float | None = None) -> list[Path]:
    """Write ``table_3.md`` and ``table_3.csv`` into ``ctx.figures_dir`` with provenance; return the paths."""
    data = build_table_3(records, expert_record, settings)
    details = {"settings": settings.as_params() | {"n_seeds": settings.table_3_seeds},
               "disturbance_levels": {kind: list(levels) for kind, levels in data.levels.items()},
               "disturbance_units": fetchpush_disturbances.DISTURBANCE_UNITS,
               "test_seed": fetchpush_env.DEFAULT_TEST_SEED}
    return [ctx.write_text(f"{TABLE}{suffix}", text, wall_time_s=wall_time_s, **details)
            for suffix, text in ((".md", render_markdown(data, settings)), (".csv", render_csv(data)))]


def run_table_3(settings: fs.FetchPushSettings, ctx: RunContext, progress: bool = True
                ) -> tuple[sweep.SweepResults, sweep.SweepResults]:
    """Run (or read from ``ctx``'s cache) Table Ib's 100 % cells with the disturbance grid and the
    scripted expert's job: ``(trained records, [expert record])``."""
    fj.ensure_demonstrations(settings, ctx.results_dir)
    records = sweep.run_jobs(table_3_jobs(settings, ctx.results_dir), fj.job_function(ctx.results_dir),
                             progress=progress, check_result=fj.check_fetchpush_result, **ctx.sweep_args())
    expert = sweep.run_jobs([expert_job(settings)], run_expert_job, progress=False,
                            check_result=check_expert_result, **ctx.sweep_args(n_jobs=1))
    return records, expert


def table_3(ctx: RunContext) -> StageOutput:
    """Table III: :func:`run_table_3`, then write ``table_3.md`` and ``.csv``."""
    started = time.perf_counter()
    settings = fs.sweep_settings(ctx.profile)
    records, expert = run_table_3(settings, ctx)
    files = write_table_3(records, expert[0], settings, ctx, wall_time_s=time.perf_counter() - started)
    return StageOutput(files, {ef.EXPERIMENT: list(records), REFERENCE_EXPERIMENT: list(expert)})
