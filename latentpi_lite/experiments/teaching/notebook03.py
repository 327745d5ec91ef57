"""Notebook 03 and the ``reproduce`` stage ``notebook03``: the FetchPush expert's demonstrations.

The figures are drawn from the sweep's cached training demonstrations (``<results>/fetchpush_demos/``,
collected once per profile by :func:`~latentpi_lite.experiments.fetchpush.job.ensure_demonstrations`;
in the full profile that is ``results/full/fetchpush_demos/train_3200eps_v1.npz``), so nothing is
simulated when the cache holds them. :data:`FIGURES` (``03_demonstration_paths.png``,
``03_demonstration_actions.png``) draw the first :data:`N_PLOTTED` episodes; the notebook calls
the same functions cell by cell, and :func:`save_figure` records in each figure's provenance which
demonstration file it shows (:func:`demonstrations_record`: path and content hash).
"""

from __future__ import annotations

import os
import time
from pathlib import Path

from latentpi_lite import config
from latentpi_lite.context import RunContext
from latentpi_lite.experiments.fetchpush import job as fetchpush_job
from latentpi_lite.experiments.fetchpush import settings as fs
from latentpi_lite.experiments.fetchpush import figures as fetchpush_notebook
from latentpi_lite.experiments.stage import StageOutput
from latentpi_lite.tasks.fetchpush import demonstrations as fetchpush_demos

N_PLOTTED = 8            # demonstrations drawn in each figure (the first ones of the training file)


def train_demonstrations(settings: fs.FetchPushSettings, results_dir: str | os.PathLike
                         ) -> tuple[fetchpush_demos.Demonstrations, Path]:
    """The training demonstrations of ``settings`` under ``results_dir`` and their file (collected on
    the first call, afterwards only checked: :func:`~latentpi_lite.experiments.fetchpush.job.ensure_demonstrations`)."""
    path = fetchpush_job.ensure_demonstrations(settings, results_dir)["train"]
    return fetchpush_demos.load_demonstrations(path), path


def paths_figure(demos: fetchpush_demos.Demonstrations, n_episodes: int = N_PLOTTED):
    """``03_demonstration_paths.png``: gripper and block paths (top view) and the gripper's height."""
    return fetchpush_notebook.plot_demonstration_paths(demos, n_episodes=n_episodes)


def actions_figure(demos: fetchpush_demos.Demonstrations, n_episodes: int = N_PLOTTED):
    """``03_demonstration_actions.png``: the actions over time and the histogram of all steps."""
    return fetchpush_notebook.plot_demonstration_actions(demos, n_episodes=n_episodes)


#: File name -> the function drawing it, in the notebook's order.
FIGURES = {"03_demonstration_paths.png": paths_figure, "03_demonstration_actions.png": actions_figure}


def demonstrations_record(demos_path: Path) -> dict[str, str]:
    """What a figure's provenance says about the demonstrations it shows: ``file`` (relative to the
    repository when inside it) and ``sha256`` (the content hash the FetchPush jobs key on)."""
    demos_path = Path(demos_path).resolve()
    shown = demos_path.relative_to(config.REPO_ROOT) if demos_path.is_relative_to(config.REPO_ROOT) else demos_path
    return {"file": str(shown), "sha256": fetchpush_job.demonstration_hash(demos_path)}


def write_figure(ctx: RunContext, name: str, demos: fetchpush_demos.Demonstrations, demos_path: Path,
                 n_plotted: int = N_PLOTTED):
    """Draw figure ``name`` (one of :data:`FIGURES`) of the first ``n_plotted`` of ``demos`` and write
    it into ``ctx.figures_dir`` with provenance naming the file they come from
    (:func:`demonstrations_record`) and ``n_plotted``: the one writer of each ``03_*.png`` (the stage
    and the notebook call it). Returns ``(figure, path)``."""
    if name not in FIGURES:
        raise ValueError(f"figure must be one of {list(FIGURES)}, got {name!r}")
    started = time.perf_counter()
    figure = FIGURES[name](demos, n_plotted)
    return figure, ctx.save_figure(figure, name, wall_time_s=time.perf_counter() - started, n_plotted=n_plotted,
                                   demonstrations=demonstrations_record(demos_path))


def notebook03_figures(ctx: RunContext) -> StageOutput:
    """The ``reproduce`` stage: both ``03_*.png`` with provenance (:func:`write_figure`), from the
    profile's cached training demonstrations (collected first if absent; no sweep)."""
    import matplotlib.pyplot as plt

    demos, demos_path = train_demonstrations(fs.sweep_settings(ctx.profile), ctx.results_dir)
    written = []
    for name in FIGURES:
        figure, path = write_figure(ctx, name, demos, demos_path)
        written.append(path)
        plt.close(figure)
    return StageOutput(written)
