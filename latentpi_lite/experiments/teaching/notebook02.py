"""Notebook 02 and the ``reproduce`` stage ``notebook02``: the switching latent skill model on a
2-D point mass with three known PI skills.

:func:`run_notebook02` trains a latent P and a latent PI model on the task's demonstrations,
matches the learned skills to the true ones, decodes the goals and measures the steady-state
offset under a constant disturbance; :func:`notebook02_figures` draws :data:`FIGURES`
(``02_elbo_curves.png``, ``02_segmentation.png``, ``02_goals.png``, ``02_offsets.png``) from it and
stores the numbers they show (:func:`summary`) in each figure's provenance. The notebook runs the
same functions step by step.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from latentpi_lite.core.model_config import ModelConfig
from latentpi_lite.core.train import Trainer, TrainConfig
from latentpi_lite.experiments import methods
from latentpi_lite.experiments.profiles import resolve
from latentpi_lite.experiments.stage import StageOutput
from latentpi_lite.experiments.teaching import synthetic_plots
from latentpi_lite import config
from latentpi_lite.context import RunContext
from latentpi_lite.tasks import synthetic

HEADS = (methods.METHODS["latent_p"].head, methods.METHODS["latent_pi"].head)   # "p", "pi"


@dataclass(frozen=True)
class Notebook02Config:
    """Settings of notebook 02 (defaults: the full profile)."""

    seed: int = 0
    n_demos: int = 256                 # expert episodes (24-36 steps each, padded)
    n_epochs: int = 400                # training epochs (early stopping may end sooner)
    learning_rate: float = 3e-3
    batch_size: int = 16
    encoder_hidden: tuple[int, ...] = (64, 64)
    decoder_hidden: tuple[int, ...] = (64,)
    n_rollouts: int = 32               # disturbed closed-loop episodes per controller
    rollout_steps: int = 150
    task: synthetic.PointMassTask = field(default_factory=synthetic.PointMassTask)


#: The quick profile's overrides (the full profile is the defaults).
OVERRIDES = {"quick": {"n_demos": 64, "n_epochs": 150}, "full": {}}


def notebook02_config(profile: str) -> Notebook02Config:
    """The config of ``profile`` ("quick" or "full")."""
    return resolve(Notebook02Config(), OVERRIDES, profile)


def train_models(settings: Notebook02Config, demos: synthetic.Rollouts) -> dict[str, Trainer]:
    """``{head: fitted Trainer}`` for the P and PI heads, same data and seed."""
    trainers = {}
    for head in HEADS:
        model_config = ModelConfig(obs_dim=2, act_dim=2, head=head, latent_dim=2, n_skills=3,
                                   integral_window=settings.task.window,
                                   encoder_hidden=settings.encoder_hidden, decoder_hidden=settings.decoder_hidden)
        train_config = TrainConfig(learning_rate=settings.learning_rate, batch_size=settings.batch_size,
                                   max_epochs=settings.n_epochs, patience=settings.n_epochs, seed=settings.seed)
        trainers[head] = Trainer(model_config, train_config)
        trainers[head].fit(demos.obs, demos.actions, demos.mask)
    return trainers


def segment(trainers: dict[str, Trainer], demos: synthetic.Rollouts, seed: int) -> dict[str, dict[str, Any]]:
    """Per head: the posterior's argmax skills matched to the true ones (Hungarian): ``accuracy``,
    ``chance`` (the same labels shuffled), ``mapping`` (true -> learned) and ``labels`` ``(N, T)``
    in true-skill numbering."""
    valid = demos.mask
    out = {}
    for head, trainer in trainers.items():
        posterior = trainer.model.skill_posterior(demos.obs, demos.actions, demos.mask).numpy()   # (N, T, C)
        labels = posterior.argmax(-1)
        accuracy, mapping = synthetic.match_skills(labels[valid], demos.skills[valid], 3, 3)
        chance = synthetic.chance_accuracy(labels[valid], demos.skills[valid], 3, 3, seed=seed)
        out[head] = {"accuracy": accuracy, "chance": chance, "mapping": mapping,
                     "labels": np.argsort(mapping)[labels]}
    return out


def decoded_goals(trainers: dict[str, Trainer], segmentation: dict[str, dict[str, Any]]) -> dict[str, np.ndarray]:
    """Per head, the decoded skill goals ``(3, 2)`` in true-skill order (via the matching)."""
    return {head: trainer.model.decode_goals().numpy()[segmentation[head]["mapping"]]
            for head, trainer in trainers.items()}


def disturbed_runs(settings: Notebook02Config, trainers: dict[str, Trainer]) -> dict[str, synthetic.Rollouts]:
    """Closed loops under the task's largest constant disturbance: the PI expert, the same expert
    with ``K_I = 0``, and each trained model (which sees only its observations)."""
    task = settings.task
    disturbance = np.array([task.disturbance_max, 0.0])
    proportional_expert = synthetic.PIExpert(dataclasses.replace(task, gain_i=np.zeros(3)))
    common = dict(n_episodes=settings.n_rollouts, n_steps=settings.rollout_steps, seed=settings.seed + 1,
                  disturbance=disturbance)
    runs = {"expert": synthetic.rollout(task, synthetic.PIExpert(task), controller_sees_state=True, **common),
            "expert, K_I = 0": synthetic.rollout(task, proportional_expert, controller_sees_state=True, **common)}
    for head, trainer in trainers.items():
        runs[head] = synthetic.rollout(task, trainer.policy(), **common)
    return runs


def run_notebook02(settings: Notebook02Config) -> dict[str, Any]:
    """Everything notebook 02 shows: ``demos``, ``trainers``, ``segmentation``, ``goals``
    (per head, decoded goals in true-skill order, ``(3, 2)``) and ``runs`` (disturbed loops)."""
    config.set_seed(settings.seed)
    demos = synthetic.demonstrations(settings.task, n_episodes=settings.n_demos, seed=settings.seed)
    trainers = train_models(settings, demos)
    segmentation = segment(trainers, demos, settings.seed)
    return {"demos": demos, "trainers": trainers, "segmentation": segmentation,
            "goals": decoded_goals(trainers, segmentation),
            "runs": disturbed_runs(settings, trainers)}


def offsets(settings: Notebook02Config, results: dict[str, Any]) -> dict[str, np.ndarray]:
    """Per closed loop of ``results["runs"]``, each episode's final distance to skill 2's goal ``(N,)``."""
    return {name: synthetic.steady_state_offset(run, settings.task.goals[2]) for name, run in results["runs"].items()}


def closed_form_offsets(task: synthetic.PointMassTask) -> dict[str, float]:
    """Skill 2's rest offset under the largest disturbance: with ``K_I = 0`` (``|d| / k_P``) and
    with the full window (``|d| / (k_P + W k_I)``), in position units."""
    k_p, k_i = float(task.gain_p[2]), float(task.gain_i[2])
    return {"expert, K_I = 0": task.disturbance_max / k_p,
            "expert": task.disturbance_max / (k_p + task.window * k_i)}


def summary(settings: Notebook02Config, results: dict[str, Any]) -> dict[str, Any]:
    """The numbers the figures show, as plain floats (the stage stores them in each figure's
    provenance): per head the -ELBO (nats per step: first and last train epoch, the kept epoch's
    validation), the segmentation accuracy and its chance level, each decoded goal's distance to
    its true goal; per closed loop the mean and sd of the final offset, and the closed forms."""
    task = settings.task
    out: dict[str, Any] = {"heads": {}, "offsets": {}, "closed_form_offsets": closed_form_offsets(task)}
    for head, trainer in results["trainers"].items():
        history, seg = trainer.history, results["segmentation"][head]
        out["heads"][head] = {
            "neg_elbo_first_train": float(history.train_loss[0]), "neg_elbo_last_train": float(history.train_loss[-1]),
            "neg_elbo_best_validation": float(history.best_val_loss), "best_epoch": int(history.best_epoch),
            "segmentation_accuracy": float(seg["accuracy"]), "segmentation_chance": float(seg["chance"]),
            "goal_errors": np.linalg.norm(results["goals"][head] - task.goals, axis=1).round(4).tolist()}
    for name, offset in offsets(settings, results).items():
        out["offsets"][name] = {"mean": float(offset.mean()), "sd": float(offset.std())}
    return out


def elbo_figure(settings: Notebook02Config, results: dict[str, Any]):
    """``02_elbo_curves.png``: the negative ELBO (nats per demonstrated step) over epochs, train and
    validation, with the kept epoch marked."""
    return synthetic_plots.plot_training_curves({head: trainer.history
                                                 for head, trainer in results["trainers"].items()})


def segmentation_figure(settings: Notebook02Config, results: dict[str, Any]):
    """``02_segmentation.png``: true skills against each head's matched posterior argmax, with the
    matched accuracy over all demonstrations and its chance level."""
    demos, segmentation = results["demos"], results["segmentation"]
    labels = {head: seg["labels"] for head, seg in segmentation.items()}
    accuracy = {head: seg["accuracy"] for head, seg in segmentation.items()}
    chance = max(seg["chance"] for seg in segmentation.values())     # the larger of the heads' chance levels
    return synthetic_plots.plot_segmentation(demos.skills, labels, demos.mask, accuracy=accuracy, chance=chance)


def goals_figure(settings: Notebook02Config, results: dict[str, Any]):
    """``02_goals.png``: the decoded goals beside the true ones and the demonstrations."""
    return synthetic_plots.plot_goals(settings.task, results["demos"], results["goals"])


def offsets_figure(settings: Notebook02Config, results: dict[str, Any]):
    """``02_offsets.png``: distance to skill 2's goal under the constant disturbance, per controller,
    with the closed-form rest offsets."""
    return synthetic_plots.plot_offsets(settings.task, results["runs"], settings.task.goals[2],
                                        final_offsets=offsets(settings, results))


#: File name -> the function drawing it, in the notebook's order.
FIGURES = {"02_elbo_curves.png": elbo_figure, "02_segmentation.png": segmentation_figure,
           "02_goals.png": goals_figure, "02_offsets.png": offsets_figure}


def notebook02_figures(ctx: RunContext, settings: Notebook02Config | None = None) -> StageOutput:
    """The ``reproduce`` stage: train, evaluate and write notebook 02's four figures, each with its
    provenance and the numbers it shows (:func:`summary`, under ``"results"``)."""
    settings = notebook02_config(ctx.profile) if settings is None else settings
    started = time.perf_counter()
    results = run_notebook02(settings)
    return StageOutput(write_figures(ctx, settings, results, started))


def write_figures(ctx: RunContext, settings: Notebook02Config, results: dict[str, Any],
                  started: float | None = None) -> list[Path]:
    """Draw notebook 02's four figures from ``results`` (:func:`run_notebook02`'s, or the notebook's
    built cell by cell) and write them into ``ctx.figures_dir``, each with its provenance and the
    numbers it shows (:func:`summary`, under ``"results"``): the one writer of each ``02_*.png``
    (the stage and the notebook call it). ``started``: a ``time.perf_counter()`` value for the wall time."""
    import matplotlib.pyplot as plt

    numbers = summary(settings, results)
    written = []
    for name, draw in FIGURES.items():
        figure = draw(settings, results)
        written.append(ctx.save_figure(figure, name,
                                       wall_time_s=None if started is None else time.perf_counter() - started,
                                       settings=dataclasses.asdict(settings) | {"task": repr(settings.task)},
                                       results=numbers))
        plt.close(figure)
    return written
