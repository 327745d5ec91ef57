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
from latentpi_lite.tasks import fetchpush

N_PLOTTED = 8            # demonstrations drawn in each figure (the first ones of the training file)


def train_demonstrations(settings: fs.FetchPushSettings, results_dir: str | os.PathLike
                         ) -> tuple[fetchpush.Demonstrations, Path]:
    """The training demonstrations of ``settings`` under ``results_dir`` and their file (collected on
    the first call, afterwards only checked: :func:`~latentpi_lite.experiments.fetchpush.job.ensure_demonstrations`)."""
    path = fetchpush_job.ensure_demonstrations(settings, results_dir)["train"]
    return fetchpush.load_demonstrations(path), path


def paths_figure(demos: fetchpush.Demonstrations, n_episodes: int = N_PLOTTED):
    """``03_demonstration_paths.png``: gripper and block paths (top view) and the gripper's height."""
    return fetchpush_notebook.plot_demonstration_paths(demos, n_episodes=n_episodes)


def actions_figure(demos: fetchpush.Demonstrations, n_episodes: int = N_PLOTTED):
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


def save_figure(figure, name: str, demonstrations: dict[str, str], ctx: RunContext,
                wall_time_s: float | None = None, n_plotted: int = N_PLOTTED) -> Path:
    """:meth:`RunContext.save_figure` with the :func:`demonstrations_record` and ``n_plotted``."""
    return ctx.save_figure(figure, name, wall_time_s=wall_time_s, n_plotted=n_plotted, demonstrations=demonstrations)


def notebook03_figures(ctx: RunContext) -> StageOutput:
    """The ``reproduce`` stage: both ``03_*.png`` with provenance, from the profile's cached
    training demonstrations (collected first if absent; no sweep)."""
    import matplotlib.pyplot as plt

    started = time.perf_counter()
    demos, demos_path = train_demonstrations(fs.sweep_settings(ctx.profile), ctx.results_dir)
    shown = demonstrations_record(demos_path)
    written = []
    for name, draw in FIGURES.items():
        figure = draw(demos)
        written.append(save_figure(figure, name, shown, ctx, wall_time_s=time.perf_counter() - started))
        plt.close(figure)
    return StageOutput(written)
