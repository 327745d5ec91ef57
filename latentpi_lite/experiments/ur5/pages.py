"""Notebook 06 and the ``reproduce`` stage ``ur5``: a UR5e writes a, m, o, q with the letter models.

The paper deploys its letter model on a UR5, computing "the immediate waypoint with the current
pose from the sensor and the predicted displacement from the model". Here (simulation, see
:mod:`latentpi_lite.tasks.ur5`):

1. :func:`trained_letter_models` loads Fig. 2's latent PI and latent P letter models (one model
   per head for all four letters, conditioned on the letter's one-hot) from where Fig. 2's jobs
   keep them; one that is not there yet comes from running that Fig. 2 job (cached like the
   others), so a model is never trained twice.
2. :func:`write_runs` lets the arm write one letter with each model through
   :func:`latentpi_lite.tasks.ur5.writing.write_letter`, both under the same joint noise draws (common random
   numbers), starting where the data starts.
3. :func:`ur5_pages` writes one page per letter, ``figures/06_ur5_<letter>.html``: **two arms side
   by side in one page**, latent PI on the left (blue trail) and latent P on the right (orange
   trail), each beside the training letter (grey: the sample closest to that letter's mean,
   :func:`latentpi_lite.tasks.ur5.writing.reference_letter`), animated;
   plus ``06_ur5_<letter>.png``, the finished letters seen from straight above, one panel per head
   (rendered in headless Chromium), each titled with its mean trail error beside the letter's
   size. Each file has its provenance, with the settings and those numbers (:func:`run_summary`).
"""

from __future__ import annotations

import dataclasses
import functools
import logging
import math
import time
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np


from latentpi_lite.context import RunContext
from latentpi_lite.experiments import methods
from latentpi_lite.experiments.letters import figures as fig2_letters
from latentpi_lite.experiments.letters import settings as letters_settings
from latentpi_lite.experiments.letters import job as letters_job
from latentpi_lite.experiments.profiles import PROFILES, replace_fields, resolve
from latentpi_lite.experiments.stage import StageOutput
from latentpi_lite.tasks.letters import preprocessing as letters_prep, reading as letters_reading
from latentpi_lite import validate
from latentpi_lite.tasks.ur5 import (
    browser as ur5_browser, kinematics as ur5_kinematics, pages as meshcat_pages, scene as ur5_scene,
    writing as ur5_writing
)

logger = logging.getLogger(__name__)

HEADS = ("pi", "p")                                       # model heads: latent PI, latent P
HEAD_LABELS = {head: methods.by_head(head).label for head in HEADS}   # "pi" -> "latent PI"
TRAIL_RGBA = {"pi": (0.12, 0.35, 0.85, 1.0), "p": (0.95, 0.5, 0.1, 1.0)}   # the paper: PI blue, P orange


@dataclass(frozen=True)
class Ur5Settings:
    """Settings of the UR5 pages. Sizes differ by profile (:func:`ur5_settings`)."""

    letters: tuple[str, ...] = letters_reading.PAPER_LETTERS  # one page per letter
    joint_noise_std: float = 0.0       # rad per step on every joint command; 0: the arm writes what
                                       # the model writes (5e-4, ~0.25 mm of pen per step, sends both
                                       # heads' letters off by 1-4 letter sizes: docs/decisions.md)
    noise_seed: int = 0                # seeds the joint noise (the same draws for PI and P)
    model_seed: int = 0                # seeds each model's training
    n_steps: int | None = None         # states per letter; None = the letter's length in the data
    arm_spacing_m: float = 0.5         # the P arm stands this far along -x from the PI arm
    profile: str = "full"              # the profile these settings (and Fig. 2's models) come from

    def __post_init__(self) -> None:
        if not self.letters or any(not isinstance(l, str) or len(l) != 1 for l in self.letters):
            raise ValueError(f"letters must be single letters, got {self.letters!r}")
        object.__setattr__(self, "letters", tuple(self.letters))
        if not (math.isfinite(self.joint_noise_std) and self.joint_noise_std >= 0):
            raise ValueError(f"joint_noise_std must be finite and >= 0 radians, got {self.joint_noise_std!r}")
        for name in ("noise_seed", "model_seed"):
            value = getattr(self, name)
            validate.check_count(value, f"{name}", 0)
        if self.n_steps is not None and (not validate.is_int(self.n_steps) or self.n_steps < 2):
            raise ValueError(f"n_steps must be None or an int >= 2, got {self.n_steps!r}")
        if not (math.isfinite(self.arm_spacing_m) and self.arm_spacing_m > 0.3):
            raise ValueError(f"arm_spacing_m must exceed 0.3 m (the arms would overlap), got {self.arm_spacing_m!r}")
        if self.profile not in PROFILES:
            raise ValueError(f"profile must be one of {PROFILES}, got {self.profile!r}")


#: Per profile, the fields that differ from the defaults (the full profile: all four letters, whole).
OVERRIDES = {"quick": {"profile": "quick", "letters": ("a",), "n_steps": 40}, "full": {}}


def ur5_settings(profile: str, **overrides: Any) -> Ur5Settings:
    """The settings of ``profile`` ("quick": one letter, a, its first 40 steps); ``overrides``
    replace single fields."""
    return replace_fields(resolve(Ur5Settings(), OVERRIDES, profile), overrides)


# ------------------------------------------------------------------------------------ the models

def letter_sequences(data_file: str | Path | None = None) -> letters_prep.LetterSequences:
    """The four letters of Fig. 2 as the models see them (one-hot over a, m, o, q), from ``data_file``
    (None: the known places of :func:`~latentpi_lite.tasks.letters.files.find_letters_file`)."""
    dataset = letters_reading.load_character_trajectories(data_file)
    return letters_prep.to_padded_sequences(dataset, letters_reading.PAPER_LETTERS)


def fig2_job(fig2: letters_settings.Fig2Settings, head: str, seed: int, data_file: str | Path | None = None):
    """Fig. 2's sweep job that trains ``head``'s model for ``seed`` on ``data_file``
    (:func:`~latentpi_lite.experiments.letters.figures.fig2_job`)."""
    return fig2_letters.fig2_job(fig2, methods.by_head(head).name, seed, data_file=data_file)


def trained_letter_models(fig2: letters_settings.Fig2Settings, results_dir: str | Path,
                          sequences: letters_prep.LetterSequences | None = None, seed: int = 0,
                          heads: tuple[str, ...] = HEADS, data_file: str | Path | None = None) -> dict[str, Any]:
    """``{head: Trainer}``: Fig. 2's models for ``seed``, loaded from where its jobs keep them
    (:func:`~latentpi_lite.experiments.letters.job.letter_model_path`). Where a model is missing
    or cannot be loaded (truncated, foreign; named in a warning), that Fig. 2 job is run
    (:func:`~latentpi_lite.experiments.letters.job.letter_job` through the sweep runner, one torch
    thread; its record is cached for Fig. 2 too) and its model loaded: a model is trained once.
    ``sequences`` is accepted for callers that hold them; the job reads the data itself.
    ``results_dir``: the results cache of the run (a run context's), where the jobs keep the models;
    ``data_file``: the letter data they are trained on (None: the known places)."""
    from latentpi_lite.core.train import Trainer
    from latentpi_lite.runner import sweep
    from latentpi_lite.runner.jobs import result_path

    unknown = [head for head in heads if head not in HEADS]
    if unknown:
        raise ValueError(f"heads must be among {HEADS}, got {unknown}")
    results_dir = Path(results_dir)
    trainers = {}
    for head in heads:
        job = fig2_job(fig2, head, seed, data_file)
        path = letters_job.letter_model_path(job, results_dir)
        if path.is_file():
            try:
                trainers[head] = Trainer.load(path, device="cpu")
                continue
            except ValueError as error:                      # Trainer.load names the path
                logger.warning("running Fig. 2's %s job again: %s", head, error)
        # The job's record without its model (or with a broken one) is stale: run the job again.
        result_path(job, results_dir).unlink(missing_ok=True)
        # the job saves its model beside its record
        sweep.run_jobs([job], functools.partial(letters_job.letter_job, results_dir=results_dir, data_file=data_file),
                       results_dir=results_dir,
                       n_jobs=1, progress=False, check_result=letters_job.check_letter_result)
        trainers[head] = Trainer.load(path, device="cpu")
    return trainers


# ----------------------------------------------------------------------------------- the writing

def deployed_policy(trainer, fig2: letters_settings.Fig2Settings):
    """The trainer's :class:`~latentpi_lite.core.policy.SkillPolicy` as Fig. 2 deploys it (its
    ``reset_window_on_switch`` setting)."""
    return trainer.policy(reset_window_on_switch=fig2.reset_window_on_switch)


def write_runs(letter: str, trainers: dict[str, Any], sequences: letters_prep.LetterSequences,
               settings: Ur5Settings, arm: ur5_kinematics.Ur5Arm | None = None) -> dict[str, ur5_writing.WritingRun]:
    """``{head: WritingRun}``: the arm writes ``letter`` with each trained model, the same joint
    noise draws for every head; the reference is :func:`latentpi_lite.tasks.ur5.writing.reference_letter`'s medoid."""
    arm = ur5_kinematics.load_ur5() if arm is None else arm
    fig2 = letters_settings.fig2_settings(settings.profile)
    reference = ur5_writing.reference_letter(sequences, letter)
    n_steps = len(reference) if settings.n_steps is None else min(settings.n_steps, len(reference))
    workspace = ur5_writing.LetterWorkspace.centred_on(sequences)
    return {head: ur5_writing.write_letter(arm, deployed_policy(trainer, fig2), sequences, letter, n_steps,
                                   workspace=workspace, joint_noise_std=settings.joint_noise_std,
                                   seed=settings.noise_seed, reference=reference[:n_steps])
            for head, trainer in trainers.items()}


def run_summary(runs: dict[str, ur5_writing.WritingRun]) -> dict[str, dict[str, float]]:
    """Per head: mean and final distance (mm) of the pen from the training letter at the same step,
    beside that letter's width and height on the table (mm) and the mean distance as a share of
    the larger of the two; and the largest IK residual (mm)."""
    summary = {}
    for head, run in runs.items():
        width, height = run.letter_size_m()
        mean_error = float(run.trail_error_m().mean())
        summary[head] = {"mean_distance_to_training_letter_mm": round(mean_error * 1e3, 3),
                         "final_distance_to_training_letter_mm": round(float(run.trail_error_m()[-1] * 1e3), 3),
                         "letter_width_mm": round(width * 1e3, 2), "letter_height_mm": round(height * 1e3, 2),
                         "mean_distance_over_letter_size": round(mean_error / max(width, height, 1e-9), 4),
                         "max_ik_residual_mm": float(run.ik_error_m.max() * 1e3),
                         "n_steps": int(len(run.qpos))}
    return summary


def still_titles(runs: dict[str, ur5_writing.WritingRun]) -> dict[str, str]:
    """Per head, the still panel's title: the head, then its mean trail error beside the letter's size."""
    summary = run_summary(runs)
    return {head: (f"{HEAD_LABELS[head]}: trail {row['mean_distance_to_training_letter_mm']:.1f} mm from the "
                   f"training letter (mean)\nletter {row['letter_width_mm']:.0f} x {row['letter_height_mm']:.0f} mm "
                   f"(error = {row['mean_distance_over_letter_size']:.0%} of its size)")
            for head, row in summary.items()}


def arm_drawings(settings: Ur5Settings, heads: tuple[str, ...] = HEADS) -> list[ur5_scene.ArmDrawing]:
    """PI at the origin, P ``arm_spacing_m`` along -x: seen from the front (the camera looks
    along -y, so +x is on the viewer's left), PI is on the left."""
    return [ur5_scene.ArmDrawing(head, (-index * settings.arm_spacing_m, 0.0, 0.0), TRAIL_RGBA[head],
                           HEAD_LABELS[head]) for index, head in enumerate(heads)]


def ur5_pages(ctx: RunContext, settings: Ur5Settings | None = None) -> StageOutput:
    """Write ``06_ur5_<letter>.html`` (PI and P arms in one animated page) and its ``.png`` still
    for every letter of ``settings``, with provenance; returns the written paths. Without a browser
    the pages are still written and the stills skipped with one :class:`~latentpi_lite.tasks.ur5.browser.MissingBrowserWarning`.
    The models are Fig. 2's (``ctx.profile``'s settings, seed ``settings.model_seed``, from
    ``ctx.results_dir``)."""
    started = time.perf_counter()
    settings = ur5_settings(ctx.profile) if settings is None else settings
    data_file = fig2_letters.letters_data_file(ctx)
    sequences = letter_sequences(data_file)
    trainers = trained_letter_models(letters_settings.fig2_settings(ctx.profile), ctx.results_dir, sequences,
                                     seed=settings.model_seed, data_file=data_file)
    arm = ur5_kinematics.load_ur5()
    still_png = ur5_browser.chromium_available(ctx.chromium)
    if not still_png:
        warnings.warn(ur5_browser.MissingBrowserWarning(
            f"no Chromium: wrote the UR5 pages without their PNG stills (06_ur5_<letter>.png; any "
            f"already there are from an earlier run); to get them, {ur5_browser.CHROMIUM_INSTALL_HINT}, then "
            f"run `python -m latentpi_lite reproduce --only ur5`"), stacklevel=2)
    written: list[Path] = []
    for letter in settings.letters:
        letter_started = time.perf_counter()
        runs = write_runs(letter, trainers, sequences, settings, arm)
        written += meshcat_pages.write_page(
            runs, arm_drawings(settings, tuple(runs)), f"06_ur5_{letter}.html", directory=ctx.figures_dir, arm=arm,
            command=ctx.command, profile=ctx.profile, still_png=still_png, chromium=ctx.chromium, letter=letter, settings=dataclasses.asdict(settings),
            summary=run_summary(runs), still_titles=still_titles(runs),
            models={head: {"model_config": trainer.model_config.to_dict(),
                           "best_epoch": trainer.history.best_epoch,
                           "best_val_loss": trainer.history.best_val_loss}
                    for head, trainer in trainers.items()},
            letter_wall_time_s=round(time.perf_counter() - letter_started, 3),
            total_wall_time_s=round(time.perf_counter() - started, 3))
    return StageOutput(written)
