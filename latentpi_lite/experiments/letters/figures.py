"""Fig. 2: letter writing with latent P and PI controllers under observation and plant noise.

What the paper reports (Sec. IV-C, Fig. 2): for the letters a, m, o, q, the Frechet distance
over time between the distribution of generated trajectories and that of the training
trajectories, the top row sweeping observation noise and the bottom row plant (actuation) noise,
latent PI (blue) against latent P (orange). Settings not published (noise levels, numbers of
rollouts and models, the latent size for the letters, the integral window) are ours
(:class:`.settings.Fig2Settings`). One is a deviation from the paper: the latent KL term is weighted by
``kl_latent_weight = 0.1`` (the paper weights every ELBO term 1); why: docs/decisions.md,
'Experiments'.

The pipeline, one sweep job per (head, model seed) through :func:`latentpi_lite.runner.sweep.run_jobs`:

1. :func:`fig2_jobs` lists the jobs; :func:`.job.letter_job` trains one model and
   measures its Frechet curves for every letter and noise level.
2. :func:`.stats.collect_fig2` stacks the cached records into arrays
   ``(n_seeds, n_levels, T)``; the statistics read those.
3. :func:`write_fig2_files` draws ``fig2_frechet.png`` (latent, whitened per model) and
   ``fig2_frechet_position.png`` (the paper's 2 x 4 layout) and their companions
   ``fig2_frechet_difference.png`` / ``fig2_frechet_position_difference.png`` (P - PI per noise
   level with the verdicts' 95 % intervals), writes the CSV behind each figure, a summary CSV (PI vs P
   per letter, noise kind and level, with those intervals over seeds), the legibility table
   ``fig2_legibility.{csv,md}`` and the noise-free letters ``fig2_generated.npz``
   (:mod:`.legibility`), each with provenance.

:func:`fig2` does all three (the ``reproduce`` stage ``fig2``); notebook 05 calls the same steps.
"""

from __future__ import annotations

import functools
import io
import time
from pathlib import Path
from typing import Any

import numpy as np

from latentpi_lite.experiments import methods
from latentpi_lite.experiments.letters import legibility as fig2_legibility
from latentpi_lite.experiments.letters import job as letters_job
from latentpi_lite.experiments.letters import settings as letters_settings
from latentpi_lite.experiments.letters import stats as letters_stats
from latentpi_lite.context import RunContext
from latentpi_lite.runner import code_versions, sweep
from latentpi_lite.runner.jobs import Job, input_hash
from latentpi_lite.tasks.letters import (
    files as letters_files, preprocessing as letters_prep, reading as letters_reading
)
from latentpi_lite.tasks.letters.reading import check_letters_file
from latentpi_lite.experiments.stage import StageOutput

#: The figures' (and notebook 05's) labels; a view of :data:`latentpi_lite.experiments.methods.METHODS`.
METHOD_LABELS = methods.labels(letters_job.COMPARED_METHODS)
METHOD_COLOURS = {"latent_pi": "Blues", "latent_p": "Oranges"}  # the paper: PI blue, P orange
FIGURE_NAMES = {"latent": "fig2_frechet.png", "position": "fig2_frechet_position.png"}
DIFFERENCE_NAMES = {"latent": "fig2_frechet_difference.png", "position": "fig2_frechet_position_difference.png"}

CODE_VERSION = 2
"""Part of every Fig. 2 job's key (and of the UR5 model cache's) while the code is the registered
one: bump it by hand when :func:`.job.letter_job` (or what it calls: the letter preprocessing, training,
rollouts, the Frechet distance) changes what it computes (:mod:`latentpi_lite.runner.code_versions`)."""
#: The module whose code (and what it imports) computes the Fig. 2 jobs.
CODE_ROOTS = ("latentpi_lite.experiments.letters.job",)


def letters_data_file(ctx: RunContext) -> Path:
    """The letter data file of a run: ``ctx.letters_file`` (``$LATENTPI_LETTERS_PATH``), else the
    first of the known places under ``ctx.cache_home`` (:func:`latentpi_lite.tasks.letters.files.find_letters_file`)."""
    return letters_files.find_letters_file(ctx.letters_file, cache_home=ctx.cache_home)


def letters_data_sha256(data_file: str | Path | None = None) -> str:
    """sha256 of the letter data file the jobs read (``data_file``; None: the known places of
    :func:`latentpi_lite.tasks.letters.files.find_letters_file`).

    The file is checked first (:func:`~latentpi_lite.tasks.letters.reading.check_letters_file`:
    it exists, matches its pinned hash, reads), so a missing or damaged file fails the listing of
    the jobs with one error naming it, before any job runs.
    """
    path = check_letters_file(data_file)
    return input_hash(path, letters_files.sha256_of_file)


def fig2_job(settings: letters_settings.Fig2Settings, method: str, seed: int,
             inputs: dict[str, str] | None = None, data_file: str | Path | None = None) -> Job:
    """The :class:`~latentpi_lite.runner.jobs.Job` that trains ``method``'s model (one of
    :data:`.job.COMPARED_METHODS`) for ``seed`` (one of ``settings.seeds``); ValueError for another.

    Its key holds the settings, the letter data file's sha256 (``inputs``, default
    :func:`letters_data_sha256` of ``data_file``) and :data:`CODE_VERSION`.
    """
    if method not in letters_job.COMPARED_METHODS or seed not in settings.seeds:
        raise ValueError(f"Fig. 2's settings train no {method!r} model for seed {seed!r} (methods "
                         f"{letters_job.COMPARED_METHODS}, seeds {settings.seeds})")
    inputs = {"letters_data": letters_data_sha256(data_file)} if inputs is None else inputs
    return Job(experiment=letters_job.EXPERIMENT, task="letters", method=method,
                     n_skills=settings.model.n_skills, data_fraction=1.0, seed=seed, profile=settings.profile,
                     params=settings.job_params(), inputs=inputs,
                     code_version=code_versions.code_version(letters_job.EXPERIMENT, CODE_VERSION, CODE_ROOTS))


def fig2_jobs(settings: letters_settings.Fig2Settings, data_file: str | Path | None = None) -> list[Job]:
    """Every Fig. 2 job (:func:`fig2_job`), one per (head, seed): P first, then PI, seeds in order;
    keyed by ``data_file`` (None: the known places)."""
    inputs = {"letters_data": letters_data_sha256(data_file)}
    return [fig2_job(settings, method, seed, inputs) for method in ("latent_p", "latent_pi") for seed in settings.seeds]


def run_fig2_jobs(settings: letters_settings.Fig2Settings, ctx: RunContext, progress: bool = True
                  ) -> sweep.SweepResults:
    """Run (or read from ``ctx``'s results cache) every job of :func:`fig2_jobs`; cached results
    are checked with :func:`.job.check_letter_result`."""
    data_file = letters_data_file(ctx)
    job_fn = functools.partial(letters_job.letter_job, results_dir=ctx.results_dir, data_file=data_file)
    return sweep.run_jobs(fig2_jobs(settings, data_file), job_fn, progress=progress, check_result=letters_job.check_letter_result,
                          **ctx.sweep_args())


# --------------------------------------------------------------------------------- writing


def rows_to_csv(rows: list[dict[str, Any]]) -> str:
    """CSV text with a header from the first row's keys; floats with 6 significant digits."""
    if not rows:
        raise ValueError("no rows to write")
    columns = list(rows[0])
    buffer = io.StringIO()
    buffer.write(",".join(columns) + "\n")
    for row in rows:
        cells = []
        for column in columns:
            value = row[column]
            if isinstance(value, (float, np.floating)):
                cells.append("nan" if not np.isfinite(value) else f"{value:.6g}")
            else:
                cells.append(str(value))
        buffer.write(",".join(cells) + "\n")
    return buffer.getvalue()


def plot_fig2(results: letters_stats.Fig2Results, space: str = "latent"):
    """The figure: rows = noise kinds, columns = letters, one line per head and level.

    Lines are the geometric mean over model seeds, shading its geometric spread
    (``exp(mean log d +- std log d)``: always positive, so the log axis never dives); darker =
    more noise; sigma = 0 dashed (one deterministic path per model: its distance is the path's
    squared bias plus the data's own spread). Latent space: each model's latents whitened by its
    training latents. The first steps are near 0 by construction (rollouts and data all start at
    the origin), so the axis starts below the smallest value after step 5 instead of at those.
    """
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D

    letters_stats.check_space(space)
    figure, axes = plt.subplots(len(letters_settings.NOISE_KINDS), len(results.letters),
                                figsize=(3.4 * len(results.letters), 5.6), squeeze=False,
                                sharex="col", sharey="row")
    for row, kind in enumerate(letters_settings.NOISE_KINDS):
        levels = results.levels[kind]
        shades = np.linspace(0.35, 0.95, len(levels))
        lowest = np.inf
        for column, letter in enumerate(results.letters):
            axis = axes[row, column]
            for method in results.methods:
                values = results.curves[(space, letter, kind, method)]       # (S, L, T)
                colour_map = plt.get_cmap(METHOD_COLOURS[method])
                steps = np.arange(values.shape[2])
                logs = np.log(np.maximum(values, 1e-12))
                mean = np.exp(logs.mean(axis=0))                              # geometric mean (L, T)
                later = mean[:, 5:]
                if np.any(later > 0):
                    lowest = min(lowest, float(np.min(later[later > 0])))
                for level_index in range(len(levels)):
                    colour = colour_map(shades[level_index])
                    axis.plot(steps, mean[level_index], color=colour, lw=1.2,
                              ls="--" if level_index == 0 else "-")
                    if values.shape[0] > 1:
                        spread = np.exp(logs[:, level_index].std(axis=0, ddof=1))
                        axis.fill_between(steps, mean[level_index] / spread, mean[level_index] * spread,
                                          color=colour, alpha=0.18, lw=0)
            axis.set_yscale("log")
            axis.grid(alpha=0.3, which="both", lw=0.4)
            _label_panel(axis, row, column, letter, "time step", f"{kind} noise\nsquared Fréchet distance")
        if np.isfinite(lowest):
            axes[row, 0].set_ylim(bottom=lowest / 3)
        handles = [Line2D([], [], color=plt.get_cmap(METHOD_COLOURS[method])(0.8), lw=2,
                          label=METHOD_LABELS[method]) for method in results.methods]
        handles += [Line2D([], [], color=str(0.85 - 0.75 * shade), lw=1.5, label=f"σ = {level:g}")
                    for level, shade in zip(levels, shades)]
        axes[row, -1].legend(handles=handles, fontsize=7, loc="upper left", bbox_to_anchor=(1.02, 1.0),
                             title=f"{kind} noise", title_fontsize=7)
    n_seeds = ", ".join(f"{METHOD_LABELS[m]}: {len(s)}" for m, s in results.seeds.items())
    where = ("each model's latent space, whitened by its training latents" if space == "latent"
             else "the shared 3-D position space (data units$^2$)")
    figure.suptitle(f"Fréchet distance of generated to training trajectories per step, in {where}\n"
                    f"(geometric mean ×/÷ geometric std over model seeds; {n_seeds}; σ = 0 dashed)", fontsize=10)
    figure.tight_layout()
    return figure


def _label_panel(axis, row: int, column: int, letter: str, xlabel: str, ylabel: str) -> None:
    """Title the top row by letter, the bottom row's x axis and the first column's y axis of a
    (noise kind x letter) grid."""
    if row == 0:
        axis.set_title(f"letter '{letter}'")
    if row == len(letters_settings.NOISE_KINDS) - 1:
        axis.set_xlabel(xlabel)
    if column == 0:
        axis.set_ylabel(ylabel)


def plot_difference(results: letters_stats.Fig2Results, space: str = "latent"):
    """The companion of :func:`plot_fig2`: per letter (columns) and noise kind (rows), P - PI of the
    mean-over-time distance against the noise level, mean over seeds with the verdicts' 95 %
    interval (:func:`.stats.compare_heads`); above 0 = PI closer to the data (the paper's claim)."""
    import matplotlib.pyplot as plt

    rows = letters_stats.compare_heads(results, space)
    figure, axes = plt.subplots(len(letters_settings.NOISE_KINDS), len(results.letters),
                                figsize=(3.0 * len(results.letters), 5.0), squeeze=False, sharey="row")
    for row_index, kind in enumerate(letters_settings.NOISE_KINDS):
        for column, letter in enumerate(results.letters):
            axis = axes[row_index, column]
            cells = [row for row in rows if row["letter"] == letter and row["noise_kind"] == kind]
            x = np.arange(len(cells))
            diff = np.array([row["p_minus_pi"] for row in cells])
            low = np.array([row["ci_low"] for row in cells])
            high = np.array([row["ci_high"] for row in cells])
            colours = ["tab:blue" if lo > 0 else "tab:orange" if hi < 0 else "0.4" for lo, hi in zip(low, high)]
            axis.axhline(0.0, color="black", lw=0.8)
            axis.vlines(x, low, high, colors=colours, lw=2.5, alpha=0.6)
            axis.scatter(x, diff, c=colours, s=22, zorder=3)
            axis.set_xticks(x, [f"{row['noise_level']:g}" for row in cells], fontsize=7)
            axis.grid(alpha=0.3, lw=0.4)
            _label_panel(axis, row_index, column, letter, "noise σ (normalised units)",
                         f"{kind} noise\nP − PI, mean over time")
    where = "latent space (whitened per model)" if space == "latent" else "position space (data units²)"
    n_seeds = ", ".join(f"{METHOD_LABELS[m]}: {len(s)}" for m, s in results.seeds.items())
    figure.suptitle(f"P − PI of the squared Fréchet distance, {where}: mean over seeds, 95 % Welch "
                    f"interval ({n_seeds})\nblue: PI closer (interval above 0), orange: P closer, grey: "
                    f"inconclusive", fontsize=9)
    figure.tight_layout()
    return figure


def plot_validation_curves(results: letters_stats.Fig2Results):
    """Each model's validation curves (the trainer's held-out sequences, per epoch): -ELBO per step
    and the action log-likelihood ``action_mixture``, one line per seed, PI blue and P orange; a
    dot marks the epoch of the copy the rollout selection kept (none where it kept the trainer's
    own pick, whose epoch is the best validation -ELBO: a cross)."""
    import matplotlib.pyplot as plt

    figure, axes = plt.subplots(1, 2, figsize=(10, 3.6), squeeze=False)
    for record in sorted(results.records, key=lambda r: (r["job"]["method"], r["job"]["seed"])):
        method, training = record["job"]["method"], record["result"]["training"]
        colour = plt.get_cmap(METHOD_COLOURS[method])(0.75)
        selection = training["selection"]
        kept = selection["kept_updates"]
        for axis, (name, sign, label) in zip(axes[0], (("elbo", -1, "validation −ELBO per step"),
                                                       ("action_mixture", 1, "validation action log-likelihood"))):
            values = sign * np.asarray(training["val_terms"][name], dtype=float)
            epochs = np.arange(1, len(values) + 1)
            axis.plot(epochs, values, color=colour, lw=0.9, alpha=0.8)
            if kept == "trainer":
                epoch = int(training["best_epoch"]) + 1
                axis.plot(epoch, values[epoch - 1], "x", color=colour, ms=6)
            else:
                epoch = int(kept) // int(selection["updates_per_epoch"])
                axis.plot(epoch, values[epoch - 1], "o", color=colour, ms=4)
            axis.set_xlabel("epoch")
            axis.set_ylabel(label)
            axis.grid(alpha=0.3, lw=0.4)
    for method in results.methods:
        axes[0, 0].plot([], [], color=plt.get_cmap(METHOD_COLOURS[method])(0.75), label=METHOD_LABELS[method])
    axes[0, 0].plot([], [], "ko", ms=4, label="kept copy (rollout selection)")
    axes[0, 0].plot([], [], "kx", ms=6, label="kept: the trainer's pick")
    axes[0, 0].legend(fontsize=7)
    figure.suptitle("Letter models' validation curves (one line per seed)", fontsize=10)
    figure.tight_layout()
    return figure


def _letter_windows(paths_by_letter: dict[str, list[np.ndarray]], pad: float = 0.08
                    ) -> dict[str, tuple[tuple[float, float], tuple[float, float]]]:
    """Per letter, the x-y window ``((x0, x1), (y0, y1))`` (data units) that holds its paths
    ``(T, >= 2)`` with a margin of ``pad`` times the tallest letter's height. Every window has the
    same height, so panels drawn at their windows' width ratios share one scale."""
    boxes = {}
    for letter, paths in paths_by_letter.items():
        points = np.concatenate([np.asarray(path)[:, :2] for path in paths])
        points = points[np.all(np.isfinite(points), axis=1)]
        boxes[letter] = points.min(axis=0), points.max(axis=0)
    margin = pad * max(float(high[1] - low[1]) for low, high in boxes.values())
    height = max(float(high[1] - low[1]) for low, high in boxes.values()) + 2 * margin
    windows = {}
    for letter, (low, high) in boxes.items():
        middle = 0.5 * float(low[1] + high[1])
        windows[letter] = ((float(low[0]) - margin, float(high[0]) + margin),
                           (middle - height / 2, middle + height / 2))
    return windows


def _letter_axes(n_rows: int, windows: dict, width_in: float = 12.0, title_in: float = 0.75):
    """A figure of ``n_rows`` x letters panels, each sized to its window (one scale for all)."""
    import matplotlib.pyplot as plt

    widths = [x1 - x0 for (x0, x1), _ in windows.values()]
    height = next(iter(windows.values()))[1][1] - next(iter(windows.values()))[1][0]
    inch_per_unit = (width_in - 0.9 - 0.35 * len(widths)) / sum(widths)
    figure, axes = plt.subplots(n_rows, len(widths), squeeze=False,
                                figsize=(width_in, n_rows * (height * inch_per_unit + title_in) + 0.9),
                                gridspec_kw={"width_ratios": widths})
    for row in axes:
        for axis, ((x0, x1), (y0, y1)) in zip(row, windows.values()):
            axis.set_xlim(x0, x1)
            axis.set_ylim(y0, y1)
            axis.set_aspect("equal", adjustable="box")
            axis.tick_params(labelsize=7)
            axis.grid(alpha=0.25, lw=0.4)
        row[0].set_ylabel("y (data units)", fontsize=8)
    for axis in axes[-1]:
        axis.set_xlabel("x (data units)", fontsize=8)
    return figure, axes


def plot_data_letters(sequences: letters_prep.LetterSequences, letter_names: tuple[str, ...] | None = None,
                      n_per_letter: int = 5):
    """x-y pen paths of the first ``n_per_letter`` samples of each letter, with the per-step mean.

    Data units (the cumulative sum of the file's velocities), one scale and equal aspect in every
    panel, so the letters are drawn to size. Only the x and y channels are drawn; the third state
    channel (pen force) is in the models' state and in the position-space Frechet distance but
    not in these pictures.
    """
    letter_names = tuple(letter_names) if letter_names is not None else sequences.letter_key
    members = {letter: np.flatnonzero(sequences.labels == sequences.letter_key.index(letter))
               for letter in letter_names}
    drawn = {letter: [sequences.positions[m, :sequences.lengths[m]] for m in rows[:n_per_letter]]
             for letter, rows in members.items()}
    figure, axes = _letter_axes(1, _letter_windows(drawn))
    for axis, letter in zip(axes[0], letter_names):
        for path in drawn[letter]:
            axis.plot(*path[:, :2].T, color="0.45", lw=0.8)
        length = int(sequences.lengths[members[letter]].max())
        mean_path = sequences.positions[members[letter], :length, :2].mean(axis=0)
        axis.plot(*mean_path.T, color="tab:red", lw=1.5, ls="--")
        axis.plot(0, 0, "o", color="black", ms=3)
        axis.set_title(f"'{letter}': {len(members[letter])} samples, {length} steps", fontsize=9)
    figure.legend(handles=[_line("0.45", f"first {n_per_letter} samples"), _line("tab:red", "mean of all", "--"),
                           _line("black", "start (every sample)", "", "o")],
                  loc="lower center", ncol=3, fontsize=8, frameon=False)
    figure.suptitle("Training letters, x-y pen path (one scale in every panel)", fontsize=10)
    figure.tight_layout(rect=(0, 0.08, 1, 1))
    return figure


def _line(colour: str, label: str, style: str = "-", marker: str = ""):
    """A legend entry: a line (``style``, "" for none) and/or a ``marker``."""
    from matplotlib.lines import Line2D

    return Line2D([], [], color=colour, ls=style if style else "none", marker=marker, lw=1.5, label=label)


def _leaves(path: np.ndarray, window) -> bool:
    """Whether ``path (T, >= 2)`` leaves the x-y ``window ((x0, x1), (y0, y1))`` anywhere."""
    (x0, x1), (y0, y1) = window
    return bool(np.any((path[:, 0] < x0) | (path[:, 0] > x1) | (path[:, 1] < y0) | (path[:, 1] > y1)))


def plot_letter_examples(results: letters_stats.Fig2Results, sequences: letters_prep.LetterSequences,
                         n_data: int = 5, level_index: int = -1):
    """x-y pen paths: a few data samples per letter, then each head's rollouts (first seed).

    Columns: letters; rows: the data, then per head the zero-noise rollout (black) with
    ``N_EXAMPLE_ROLLOUTS`` rollouts at ``levels[kind][level_index]`` of each kind. Data units,
    one scale and equal aspect in every panel; each column's window is the data samples' (so a
    badly written letter cannot shrink the data to a dot). A model's path may leave it: the
    panel's title then says so, and for noisy paths how far from the start the farthest one ends.
    """
    members = {letter: np.flatnonzero(sequences.labels == sequences.letter_key.index(letter))[:n_data]
               for letter in results.letters}
    data = {letter: [sequences.positions[m, :sequences.lengths[m]] for m in rows] for letter, rows in members.items()}
    noise_free = {(letter, method): results.examples[(letter, letters_settings.NOISE_KINDS[0], method)][0, 0]
                  for letter in results.letters for method in results.methods}
    windows = _letter_windows(data, pad=0.15)
    figure, axes = _letter_axes(1 + len(results.methods), windows, title_in=1.0)   # room for 3-line titles
    colours = dict(zip(letters_settings.NOISE_KINDS, ("tab:green", "tab:red")))
    for column, letter in enumerate(results.letters):
        axis = axes[0, column]
        for path in data[letter]:
            axis.plot(*path[:, :2].T, color="0.45", lw=0.9)
        axis.set_title(f"'{letter}': {len(data[letter])} data samples", fontsize=9)
        for row, method in enumerate(results.methods, start=1):
            axis = axes[row, column]
            farthest, outside = 0.0, False
            for kind in letters_settings.NOISE_KINDS:
                for path in results.examples[(letter, kind, method)][level_index]:      # (T, 3) each
                    axis.plot(path[:, 0], path[:, 1], color=colours[kind], lw=0.8, alpha=0.7)
                    outside |= _leaves(path, windows[letter])
                    farthest = max(farthest, float(np.linalg.norm(path[-1, :2] - path[0, :2])))
            axis.plot(*noise_free[(letter, method)][:, :2].T, color="black", lw=1.4)
            notes = ["no noise: off the frame"] if _leaves(noise_free[(letter, method)], windows[letter]) else []
            notes += [f"noisy: up to {farthest:.0f} units away"] if outside else []
            axis.set_title("\n".join([f"{METHOD_LABELS[method]} (seed {results.seeds[method][0]})"] + notes),
                           fontsize=8)
    levels = {kind: results.levels[kind][level_index] for kind in letters_settings.NOISE_KINDS}
    handles = [_line("0.45", "data samples"), _line("black", "model, no noise")]
    handles += [_line(colours[kind], f"model, {kind} noise σ = {levels[kind]:g}") for kind in letters_settings.NOISE_KINDS]
    figure.legend(handles=handles, loc="lower center", ncol=len(handles), fontsize=8, frameon=False)
    figure.suptitle("Letters written by the models in closed loop (x-y pen path, one scale in every panel)\n"
                    "paths may leave the frame: 'up to N units away' is where the farthest noisy one ends, from the start",
                    fontsize=9)
    figure.tight_layout(rect=(0, 0.04, 1, 1))
    return figure


def write_fig2_files(results: letters_stats.Fig2Results, ctx: RunContext,
                     wall_time_s: float | None = None) -> list[Path]:
    """Both figures, the CSV behind each, a summary CSV (PI vs P) and ``fig2_writing_extent.csv``
    (:func:`.stats.writing_extent`: how well the noise-free rollouts write), all with provenance."""
    import matplotlib.pyplot as plt

    written = []
    extra = {"experiment": letters_job.EXPERIMENT, "seeds": {m: list(s) for m, s in results.seeds.items()},
             "levels": {kind: results.levels[kind].tolist() for kind in letters_settings.NOISE_KINDS},
             "job_keys": sorted(record["key"] for record in results.records),
             "jobs_wall_time_s": round(results.wall_time_s, 3)}
    for space in letters_job.SPACES:
        figure = plot_fig2(results, space)
        written.append(ctx.save_figure(figure, FIGURE_NAMES[space], wall_time_s=wall_time_s, **extra))
        plt.close(figure)
        if all(len(results.seeds.get(method, ())) >= 2 for method in ("latent_pi", "latent_p")):
            figure = plot_difference(results, space)
            written.append(ctx.save_figure(figure, DIFFERENCE_NAMES[space], wall_time_s=wall_time_s, **extra))
            plt.close(figure)
        written.append(ctx.write_text(FIGURE_NAMES[space].replace(".png", ".csv"),
                                      rows_to_csv(letters_stats.curve_table(results, space)),
                                      wall_time_s=wall_time_s, **extra))
    if all(len(results.seeds.get(method, ())) >= 2 for method in ("latent_pi", "latent_p")):
        summary = [row for space in letters_job.SPACES for row in letters_stats.compare_heads(results, space)]
        written.append(ctx.write_text("fig2_frechet_summary.csv", rows_to_csv(summary), wall_time_s=wall_time_s,
                                      **extra))
    # Judged against the data the models were trained on (the same file, letters and scales).
    sequences = letters_prep.to_padded_sequences(letters_reading.load_character_trajectories(letters_data_file(ctx)),
                                            results.letters)
    trained_on = sorted({record["result"]["data"]["sha256"] for record in results.records})
    if trained_on != [sequences.sha256]:
        raise ValueError(f"the letter data ({sequences.source}, sha256 {sequences.sha256}) is not what the "
                         f"models were trained on ({trained_on}); run the jobs again (run_fig2_jobs)")
    written.append(ctx.write_text("fig2_writing_extent.csv", rows_to_csv(letters_stats.writing_extent(results, sequences)),
                                  wall_time_s=wall_time_s, **extra))
    written += fig2_legibility.write_legibility_files(results, sequences, rows_to_csv, ctx,
                                                      wall_time_s=wall_time_s, **extra)
    # The validation curves; notebook 05's two figures: the training letters, and letters the
    # models wrote under noise.
    for name, figure in (("fig2_validation.png", plot_validation_curves(results)),
                         ("05_data_letters.png", plot_data_letters(sequences)),
                         ("05_letter_examples.png", plot_letter_examples(results, sequences))):
        written.append(ctx.save_figure(figure, name, wall_time_s=wall_time_s, **extra))
        plt.close(figure)
    return written


def fig2(ctx: RunContext, progress: bool = True, settings: letters_settings.Fig2Settings | None = None) -> StageOutput:
    """The ``reproduce`` stage: run (or read) the jobs of ``ctx.profile``'s settings (or of ``settings``),
    write Fig. 2's files (and notebook 05's two figures); returns their paths and the jobs' records."""
    started = time.perf_counter()
    settings = letters_settings.fig2_settings(ctx.profile) if settings is None else settings
    records = run_fig2_jobs(settings, ctx, progress=progress)
    results = letters_stats.collect_fig2(list(records))
    files = write_fig2_files(results, ctx, wall_time_s=time.perf_counter() - started)
    return StageOutput(files, {letters_job.EXPERIMENT: list(records)})
