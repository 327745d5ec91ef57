"""The observation-noise grid of Table II, calibrated on BC alone before any other method is evaluated.

The paper reused its predecessor's BC row in Table II, so the grid is fixed on BC: BC models
trained with the profile's settings (``n_seeds`` seeds, 100 % of the data) are rolled out on the
test episodes at every level of a dense candidate grid (:data:`CANDIDATE_NOISE_LEVELS`, in units of
each noised channel's training std), and :func:`calibrate_noise_grid` picks the grid from BC's
mean curve by a stated rule:

1. the grid has ``n_levels`` levels (:data:`N_GRID_LEVELS`), from 0 to a top level ``L`` taken
   from the candidates, the inner ones the candidates nearest to even spacing (every level is a
   measured candidate: nothing is interpolated, and Table IIb's BC reproduces the ratio below);
2. the first nonzero level must leave BC at least half its clean success
   (:data:`MIN_FIRST_LEVEL_FRACTION`);
3. among those grids, the one whose BC AUC / clean success is nearest the paper's BC ratio,
   55.26 / 83.25 = 0.664 (Table IIb / Table Ib at 100 %; :func:`paper_bc_ratio`).

:func:`noise_grid` is the stage (cached through the FetchPush sweep: the calibration jobs are BC
jobs whose grid is the candidates); it writes ``figures/fetchpush_noise_grid.md`` and ``.csv``
with provenance. ``python -m latentpi_lite.experiments.fetchpush.calibration --profile full`` runs
it alone. The chosen grid is package data, ``latentpi_lite/data/calibration.json`` (entry
``fetchpush.noise_levels``, read by :mod:`.calibrated`), so the tables evaluate every method on a
grid fixed beforehand (why: docs/decisions.md, 'FetchPush: the noise protocol'). Only
:func:`calibrate` (``--calibrate``) writes it there, refusing a changed grid unless told
(``--allow-change``): the stage itself never changes the data under the committed results.
"""

from __future__ import annotations

import argparse
import csv
import io
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from latentpi_lite import config
from latentpi_lite.context import RunContext
from latentpi_lite.core import metrics, statistics
from latentpi_lite.experiments.fetchpush import calibrated
from latentpi_lite.experiments.fetchpush import tables as ef
from latentpi_lite.experiments.fetchpush import settings as fs
from latentpi_lite.experiments.fetchpush import job as fj
from latentpi_lite.experiments.profiles import replace_fields
from latentpi_lite.experiments.stage import StageOutput
from latentpi_lite.runner import sweep
from latentpi_lite.runner.jobs import Job
from latentpi_lite.tasks.fetchpush import env as fetchpush_env, evaluation as fetchpush_eval
from latentpi_lite import validate

#: Dense candidate levels (training-std units): 0 to 1.2 in steps of 0.02. The scripted expert,
#: which reads positions only, falls from 100 % to 8 % between 0.03 and 0.12 of the positions' std.
CANDIDATE_NOISE_LEVELS: tuple[float, ...] = tuple(round(0.02 * step, 2) for step in range(61))
N_GRID_LEVELS = 5                  # levels of the calibrated grid, 0 included
MIN_FIRST_LEVEL_FRACTION = 0.5     # BC's success at the first nonzero level / its clean success, at least
RATIO_TOLERANCE = 0.05             # |AUC / clean - target| beyond this is reported as a problem
FILE_STEM = "fetchpush_noise_grid"


def paper_bc_ratio() -> float:
    """The paper's BC robustness AUC over its clean success, both at 100 % of the data (Table IIb /
    Table Ib): 55.26 / 83.25."""
    auc = ef.PAPER_VALUES["table_2b"][("BC", "bc")][1.0][0]
    clean = ef.PAPER_VALUES["table_1b"][("BC", "bc")][1.0][0]
    return auc / clean


@dataclass(frozen=True)
class NoiseGridChoice:
    """What :func:`calibrate_noise_grid` picked, and how near it came to the rule.

    ``levels``: the grid (0 first, a subset of ``candidates``); ``auc_ratio``: BC's mean AUC over it
    / BC's mean clean success (nan if that is 0); ``first_level_fraction``: BC's mean success at
    ``levels[1]`` / its clean success; ``bc_mean``: BC's mean success (%) per candidate;
    ``problems``: why the rule could not be met (empty when it was).
    """

    levels: tuple[float, ...]
    auc_ratio: float
    target_ratio: float
    first_level_fraction: float
    candidates: tuple[float, ...]
    bc_mean: tuple[float, ...]
    problems: tuple[str, ...] = ()

    @property
    def ok(self) -> bool:
        return not self.problems


def grid_indices(candidates: np.ndarray, top: int, n_levels: int) -> np.ndarray | None:
    """Indices into ``candidates`` of the ``n_levels`` candidates nearest to ``linspace(0,
    candidates[top], n_levels)`` (ties to the lower), or None if two of them coincide."""
    targets = np.linspace(0.0, candidates[top], n_levels)
    pool = candidates[: top + 1]
    indices = np.array([int(np.argmin(np.abs(pool - target) - 1e-12 * (pool <= target))) for target in targets])
    return indices if np.all(np.diff(indices) > 0) else None


def calibrate_noise_grid(candidate_levels, bc_success_percent, n_levels: int = N_GRID_LEVELS,
                         target_ratio: float | None = None, min_first_fraction: float = MIN_FIRST_LEVEL_FRACTION,
                         tolerance: float = RATIO_TOLERANCE) -> NoiseGridChoice:
    """The noise grid by the rule of this module, from BC's success on a dense candidate grid.

    ============================ ============== =====================================================
    argument                     shape          meaning
    ============================ ============== =====================================================
    candidate_levels             ``(D,)``       increasing, from 0 (training-std units)
    bc_success_percent           ``(S, D)``     BC's success (%) per seed and candidate (or ``(D,)``)
    n_levels                     int >= 2       levels of the grid, 0 included
    target_ratio                 float          BC's AUC / clean to aim at (default: the paper's)
    ============================ ============== =====================================================

    Among the grids whose first nonzero level leaves BC at least ``min_first_fraction`` of its
    clean success, the one whose ratio is nearest ``target_ratio`` (ties: the smaller top level).
    What the data does not allow (BC never succeeds; even the finest grid's first level halves it;
    no grid within ``tolerance`` of the target) is returned in ``problems`` beside the nearest
    grid, not raised, so a run on tiny settings still reports. Bad input raises ValueError.
    """
    candidates, success = _checked_inputs(candidate_levels, bc_success_percent, n_levels)
    target = paper_bc_ratio() if target_ratio is None else float(target_ratio)
    mean = success.mean(axis=0)
    options = _grid_options(candidates, mean, int(n_levels))
    chosen, problems = _choose_option(options, candidates, mean[0], target, min_first_fraction, tolerance)
    return NoiseGridChoice(levels=tuple(float(level) for level in candidates[chosen[1]]), auc_ratio=float(chosen[2]),
                           target_ratio=target, first_level_fraction=float(chosen[3]),
                           candidates=tuple(float(level) for level in candidates),
                           bc_mean=tuple(float(value) for value in mean), problems=tuple(problems))


def _checked_inputs(candidate_levels, bc_success_percent, n_levels) -> tuple[np.ndarray, np.ndarray]:
    """The candidates ``(D,)`` (increasing, from 0) and BC's success ``(S, D)`` in [0, 100], checked;
    ValueError naming the bad one (``n_levels`` too)."""
    candidates = fetchpush_eval.check_noise_levels(candidate_levels)
    if candidates[0] != 0.0:
        raise ValueError(f"candidate_levels must start at 0, got {candidate_levels!r}")
    success = np.atleast_2d(statistics.as_finite_array(bc_success_percent, "bc_success_percent"))
    if success.ndim != 2 or success.shape[1] != len(candidates) or np.any(success < 0) or np.any(success > 100):
        raise ValueError(f"bc_success_percent must be (n_seeds, {len(candidates)}) rates in [0, 100], "
                         f"got shape {success.shape}, values in [{success.min()}, {success.max()}]")
    if not validate.is_int(n_levels) or not 2 <= n_levels <= len(candidates):
        raise ValueError(f"n_levels must be an int in [2, {len(candidates)}], got {n_levels!r}")
    return candidates, success


def _grid_options(candidates: np.ndarray, mean: np.ndarray, n_levels: int) -> list[tuple]:
    """Every grid of ``n_levels`` levels up to each candidate top: ``(top, indices, BC's AUC / clean,
    BC's first-level success / clean)`` (NaN ratios when BC's clean success is 0)."""
    clean = mean[0]
    options = []
    for top in range(1, len(candidates)):
        indices = grid_indices(candidates, top, n_levels)
        if indices is None:
            continue
        ratio = metrics.robustness_auc(candidates[indices], mean[indices]) / clean if clean > 0 else float("nan")
        options.append((top, indices, ratio, mean[indices[1]] / clean if clean > 0 else float("nan")))
    if not options:
        raise ValueError(f"{len(candidates)} candidates cannot hold a grid of {n_levels} distinct levels")
    return options


def _choose_option(options: list[tuple], candidates: np.ndarray, clean: float, target: float,
                   min_first_fraction: float, tolerance: float) -> tuple[tuple, list[str]]:
    """The rule on :func:`_grid_options`: among the grids whose first level keeps at least
    ``min_first_fraction`` of BC's clean success, the ratio nearest ``target`` (ties: the smaller
    top); with what the data does not allow as problems (sentences), not errors."""
    problems = []
    feasible = [option for option in options if option[3] >= min_first_fraction]
    if clean <= 0:
        chosen = options[-1]
        problems.append("BC's clean success is 0 %: the ratio is undefined; the grid spans all the candidates")
    elif not feasible:
        chosen = options[0]
        problems.append(f"even the finest grid's first level ({candidates[chosen[1][1]]:g}) leaves BC "
                        f"{chosen[3]:.2f} of its clean success (< {min_first_fraction}): refine the candidates there")
    else:
        chosen = min(feasible, key=lambda option: (round(abs(option[2] - target), 9), option[0]))
        if abs(chosen[2] - target) > tolerance:
            where = ("BC stays above the target over all the candidates: extend them"
                     if options[-1][2] > target else "no grid comes nearer")
            problems.append(f"BC's AUC / clean is {chosen[2]:.3f}, more than {tolerance} from the target "
                            f"{target:.3f}: {where}")
    return chosen, problems


# --------------------------------------------------------------------------------------------
# The stage: BC on the candidates (cached sweep jobs), the rule, the files
# --------------------------------------------------------------------------------------------

def calibration_jobs(settings: fs.FetchPushSettings, results_dir: str | os.PathLike,
                     candidates=CANDIDATE_NOISE_LEVELS) -> list[Job]:
    """BC at 100 % of the data, one job per seed, with the profile's settings but the candidate
    grid (no disturbances): otherwise the models of Table Ib's BC row (demonstrations under
    ``results_dir``)."""
    calibration = replace_fields(settings, {"evaluation.noise_levels": tuple(candidates)})
    inputs = fj.job_inputs(calibration, results_dir)
    return [ef.make_job("bc", None, 1.0, seed, calibration.for_method("bc"), inputs) for seed in range(settings.n_seeds)]


def bc_candidate_success(records: Sequence[dict]) -> np.ndarray:
    """BC's success per seed and candidate ``(n_seeds, D)`` from the calibration jobs' records, by seed."""
    ordered = sorted(records, key=lambda record: record["job"]["seed"])
    return np.array([record["result"]["success_percent_per_level"] for record in ordered])


def render_markdown(choice: NoiseGridChoice, per_seed: np.ndarray, settings: fs.FetchPushSettings) -> str:
    """The rule, the chosen grid beside the profile's, any problem, and BC's curve on the candidates."""
    current = tuple(settings.evaluation.noise_levels)
    same = np.allclose(current, choice.levels) if len(current) == len(choice.levels) else False
    lines = ["# FetchPush: the observation-noise grid, calibrated on BC", "",
             f"BC at 100 % of the data, {len(per_seed)} seeds, the `{settings.profile}` profile's settings, "
             f"{settings.evaluation.n_test_episodes} test episodes per level (env seeds from "
             f"{fetchpush_env.DEFAULT_TEST_SEED}). Noise std in units of each channel's std over the training "
             f"demonstrations, on the channels whose training std exceeds {fetchpush_eval.NOISE_CHANNEL_FLOOR} "
             "(raw units), none on the others.", "",
             f"Rule: {len(choice.levels)} levels from 0, the inner ones the candidates nearest to even spacing; "
             f"the first nonzero level leaves BC at least {MIN_FIRST_LEVEL_FRACTION} of its clean success; of those "
             f"grids, the one whose BC AUC / clean is nearest {choice.target_ratio:.3f} (the paper's BC: "
             "Table IIb / Table Ib at 100 %).", "",
             f"* **Chosen grid: {list(choice.levels)}**",
             f"* BC's AUC / clean success over it: {choice.auc_ratio:.3f} (target {choice.target_ratio:.3f})",
             f"* BC at the first nonzero level: {choice.first_level_fraction:.2f} of its clean success "
             f"({choice.bc_mean[0]:.1f} % clean)",
             f"* The profile's grid now: {list(current)} ({'the same' if same else 'differs: `calibrate` writes it into the calibration data'})"]
    lines += [f"* Problem: {problem}" for problem in choice.problems]
    lines += ["", "| noise level | BC success (%) | in the grid |", "|---|---|---|"]
    for index, level in enumerate(choice.candidates):
        in_grid = "yes" if any(np.isclose(level, chosen) for chosen in choice.levels) else ""
        lines.append(f"| {level:g} | {statistics.format_mean_std(per_seed[:, index].tolist())} | {in_grid} |")
    return "\n".join(lines) + "\n"


def render_csv(choice: NoiseGridChoice, per_seed: np.ndarray) -> str:
    """One line per candidate: level, BC's mean and sample std, seeds, each seed's value, in the grid."""
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(["noise_level", "mean", "std", "n_seeds", *(f"seed_{seed}" for seed in range(len(per_seed))),
                     "in_grid"])
    for index, level in enumerate(choice.candidates):
        mean, std = statistics.mean_std(per_seed[:, index].tolist())
        writer.writerow([f"{level:g}", f"{mean:.4f}", "" if np.isnan(std) else f"{std:.4f}", len(per_seed),
                         *(f"{value:.4f}" for value in per_seed[:, index]),
                         int(any(np.isclose(level, chosen) for chosen in choice.levels))])
    return buffer.getvalue()


def write_noise_grid(choice: NoiseGridChoice, per_seed: np.ndarray, settings: fs.FetchPushSettings,
                     ctx: RunContext, wall_time_s: float | None = None) -> list[Path]:
    """Write ``fetchpush_noise_grid.md`` and ``.csv`` into ``ctx.figures_dir`` with provenance."""
    details = {"settings": settings.as_params() | {"n_seeds": settings.n_seeds},
               "calibrated_noise_levels": list(choice.levels), "auc_ratio": choice.auc_ratio,
               "target_ratio": choice.target_ratio, "first_level_fraction": choice.first_level_fraction,
               "candidate_noise_levels": list(choice.candidates), "problems": list(choice.problems),
               "noise_channel_floor": fetchpush_eval.NOISE_CHANNEL_FLOOR}
    return [ctx.write_text(f"{FILE_STEM}{suffix}", text, wall_time_s=wall_time_s, **details)
            for suffix, text in ((".md", render_markdown(choice, per_seed, settings)),
                                 (".csv", render_csv(choice, per_seed)))]


def run_calibration(settings: fs.FetchPushSettings, ctx: RunContext,
                    candidates: Sequence[float] = CANDIDATE_NOISE_LEVELS) -> sweep.SweepResults:
    """Run (or read from ``ctx``'s cache) BC's :func:`calibration_jobs` on ``candidates``."""
    fj.ensure_demonstrations(settings, ctx.results_dir)
    return sweep.run_jobs(calibration_jobs(settings, ctx.results_dir, candidates), fj.job_function(ctx.results_dir),
                          check_result=fj.check_fetchpush_result, **ctx.sweep_args())


def noise_grid(ctx: RunContext, candidates: Sequence[float] = CANDIDATE_NOISE_LEVELS) -> StageOutput:
    """The calibration stage: BC's jobs on ``candidates`` (cached), :func:`calibrate_noise_grid`,
    the two files. Trains and evaluates BC only."""
    started = time.perf_counter()
    settings = fs.sweep_settings(ctx.profile)
    records = run_calibration(settings, ctx, candidates)
    per_seed = bc_candidate_success(records)
    choice = calibrate_noise_grid(candidates, per_seed)
    files = write_noise_grid(choice, per_seed, settings, ctx, wall_time_s=time.perf_counter() - started)
    return StageOutput(files, {ef.EXPERIMENT: list(records)})


def calibrate(ctx: RunContext, path: str | Path | None = None, allow_change: bool = False,
              candidates: Sequence[float] = CANDIDATE_NOISE_LEVELS) -> Path:
    """Run the :func:`noise_grid` stage (cached) and write the grid it chose into the calibration
    file at ``path`` (default the package's, :data:`.calibrated.CALIBRATION_PATH`) with its
    provenance. Refuses (ValueError) a grid that differs from the file's, or one the rule could not
    meet, unless ``allow_change``. Returns the path."""
    profile = ctx.profile
    output = noise_grid(ctx, candidates=candidates)
    choice = calibrate_noise_grid(candidates, bc_candidate_success(output.records[ef.EXPERIMENT]))
    if choice.problems and not allow_change:
        raise ValueError(f"the noise grid's rule was not met ({'; '.join(choice.problems)}): not written "
                         "(allow_change=True writes it anyway)")
    settings = fs.sweep_settings(profile)
    stage = {"stage": "noise_grid (latentpi_lite.experiments.fetchpush.calibration)",
             "rule": f"{N_GRID_LEVELS} levels from 0, inner ones the candidates nearest even spacing; first nonzero "
                     f"level keeps >= {MIN_FIRST_LEVEL_FRACTION} of BC's clean success; of those, BC's AUC / clean "
                     "nearest the paper's (Table IIb / Table Ib at 100 %)",
             "profile": profile, "figure": f"figures/{FILE_STEM}.md",
             "records": f"results/{profile}/{ef.EXPERIMENT} (BC, 100 % of the data, {settings.n_seeds} seeds, "
                        f"{len(choice.candidates)} candidate levels)",
             "measured": {"bc_auc_over_clean": choice.auc_ratio, "target_ratio": choice.target_ratio,
                          "first_level_fraction": choice.first_level_fraction,
                          "bc_clean_success_percent": choice.bc_mean[0]},
             "problems": list(choice.problems),
             "units": "noise std in units of each noised channel's training std"}
    return calibrated.write_values({"fetchpush.noise_levels": choice.levels}, {"fetchpush.noise_levels": stage},
                                   path=path, allow_change=allow_change, command=ctx.command)


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m latentpi_lite.experiments.fetchpush.calibration [--profile P] [--jobs N]``."""
    parser = argparse.ArgumentParser(description="Calibrate FetchPush's observation-noise grid on BC.")
    parser.add_argument("--profile", choices=config.PROFILE_NAMES, default=None,
                        help="default: $LATENTPI_PROFILE / $LATENTPI_QUICK (quick unless set)")
    parser.add_argument("--jobs", type=int, default=1, help="parallel sweep jobs (default 1)")
    parser.add_argument("--calibrate", action="store_true",
                        help="also write the chosen grid into latentpi_lite/data/calibration.json")
    parser.add_argument("--allow-change", action="store_true",
                        help="with --calibrate: write a grid that differs from the file's (re-keys the tables' jobs)")
    args = parser.parse_args(argv)
    ctx = RunContext.from_environment(profile=args.profile, n_jobs=args.jobs,          # built once, here
                                      command="python -m latentpi_lite.experiments.fetchpush.calibration")
    if args.calibrate:
        print(calibrate(ctx, allow_change=args.allow_change))
        return 0
    output = noise_grid(ctx)
    print("\n".join(str(path) for path in output.files))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
