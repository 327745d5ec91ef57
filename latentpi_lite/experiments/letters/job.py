"""One Fig. 2 job: the letter model it trains, and the curves it measures.

:func:`letter_job` trains one model (MLP + LSTM encoder shared by all heads; head ``pi`` or
``p``) on all demonstrations of the four letters, one model for all of them conditioned on the
letter's one-hot (the predecessor's setup: the skills are shared across letters and every skill
sees ~270 sequences instead of 57-83), keeping the parameters that write closest to its
validation letters (:mod:`latentpi_lite.experiments.letters.training`), then, per letter, rolls out ``n_rollouts``
closed-loop letters at every noise level in one policy batch
(:func:`latentpi_lite.tasks.letters.rollouts.rollout_letter`) and computes the per-step Frechet curves in
the model's latent space, whitened by its own training latents so that two models' numbers
compare (:func:`latentpi_lite.tasks.letters.rollouts.latent_whitening`), and in the 3-D position space
(:func:`latentpi_lite.tasks.letters.rollouts.frechet_curves`). :func:`check_letter_result` checks a
cached result. Which jobs Fig. 2 lists, and their keys: :mod:`latentpi_lite.experiments.letters.figures`.

Its settings: :class:`~latentpi_lite.experiments.letters.settings.Fig2Settings`, sizes per profile
from :func:`~latentpi_lite.experiments.letters.settings.fig2_settings`.
"""

from __future__ import annotations

import dataclasses
import math
import time
from pathlib import Path
from typing import Any

import numpy as np

from latentpi_lite.core import schema
from latentpi_lite.core.model_config import ModelConfig
from latentpi_lite.core.train import TrainConfig
from latentpi_lite.experiments import methods
from latentpi_lite.experiments.letters import training as letters_training
from latentpi_lite.experiments.letters import settings as letters_settings
from latentpi_lite.runner.jobs import Job, job_key, result_path
from latentpi_lite.tasks.letters import (
    preprocessing as letters_prep, reading as letters_reading, rollouts as letters_rollouts
)


EXPERIMENT = "fig2_letters"
#: The compared methods (:data:`latentpi_lite.experiments.methods.METHODS`), in the figures' and
#: CSVs' order: latent PI, then latent P.
COMPARED_METHODS = ("latent_pi", "latent_p")
SPACES = ("latent", "position")
N_EXAMPLE_ROLLOUTS = 3                                        # rollouts kept per level for drawing


# --------------------------------------------------------------------------------- the job

def _rounded(values: np.ndarray, digits: int = 6) -> list:
    """Floats with ``digits`` significant digits for compact JSON; NaN -> None."""
    flat = np.asarray(values, dtype=np.float64)
    out = np.vectorize(lambda v: None if not np.isfinite(v) else float(f"{v:.{digits}g}"),
                       otypes=[object])(flat) if flat.size else flat
    return out.tolist()


def positional_spread(positions: np.ndarray) -> float:
    """How spread out a set of paths is: ``positions (N, T, 3)`` -> the per-step trace of the
    positions' covariance over the ``N`` paths (ddof 1, data units^2), averaged over the ``T`` steps.

    Zero for identical paths (e.g. noise-free rollouts); the data's value is the scale noise
    has to reach before the Frechet distance's covariance term stops shrinking.
    """
    positions = np.asarray(positions, dtype=np.float64)
    if positions.ndim != 3 or positions.shape[2] != 3 or positions.shape[0] < 2:
        raise ValueError(f"positions must have shape (N >= 2, T, 3), got {positions.shape}")
    return float(positions.var(axis=0, ddof=1).sum(axis=-1).mean())


def letter_model_configs(settings: letters_settings.Fig2Settings, sequences: letters_prep.LetterSequences, head: str,
                         seed: int) -> tuple[ModelConfig, TrainConfig]:
    """The letter model (MLP + LSTM encoder) and optimiser of Fig. 2 for ``head`` and ``seed``.

    The one place these are built: Fig. 2's jobs and the UR5 pages train the same models.
    """
    model_config = dataclasses.replace(
        settings.model, obs_dim=sequences.obs_dim, head=head,
        categorical_obs_dims=len(sequences.letter_key) if settings.letter_as_categorical else 0)
    train_config = dataclasses.replace(settings.train, seed=seed)
    return model_config, train_config


def letter_model_path(job: Job, results_dir: str | Path) -> Path:
    """Where a Fig. 2 job keeps its trained model: ``<results>/fig2_letters/models/<key>.pt``
    (the UR5 pages load it from there)."""
    return result_path(job, results_dir).parent / "models" / f"{job_key(job)}.pt"


def train_letter_model(settings: letters_settings.Fig2Settings, sequences: letters_prep.LetterSequences, head: str,
                       seed: int):
    """Fit Fig. 2's ``head`` model for ``seed`` on every sequence and keep the parameters
    ``settings.selection`` picks (:func:`~latentpi_lite.experiments.letters.training.fit_letter_model`);
    returns the :class:`~latentpi_lite.core.train.Trainer` (``trainer.selection`` says what was kept)."""
    model_config, train_config = letter_model_configs(settings, sequences, head, seed)
    return letters_training.fit_letter_model(
        model_config, train_config, sequences, selection=settings.selection,
        snapshot_every_epochs=settings.snapshot_every_epochs,
        reset_window_on_switch=settings.reset_window_on_switch)


def letter_job(job: Job, results_dir: str | Path, data_file: str | Path | None = None) -> dict[str, Any]:
    """Train one model and measure Fig. 2's curves for all its letters and noise levels; the model
    is saved under ``results_dir`` (:func:`letter_model_path`; the sweep binds it with
    ``functools.partial(letter_job, results_dir=..., data_file=...)``). ``data_file``: the letter
    data the job was listed with (None: :func:`~latentpi_lite.tasks.letters.files.find_letters_file`'s
    known places).

    ``job.method`` is ``latent_pi`` or ``latent_p``; ``job.params`` are
    :meth:`letters_settings.Fig2Settings.job_params`. Uses one torch thread (jobs run in parallel processes).

    Training: ``Trainer.fit(observations, actions, action_mask)``. The trainer's mask weights
    every loss term and marks the steps the encoder sees; ``action_mask`` (valid states minus the
    last one) is right because the last state has no action: under ``mask`` its padded action
    (0 in normalised units, which is *not* "no motion") would be fitted. The encoder is causal
    (MLP + forward LSTM), so dropping the last state changes no other step's latent; only that
    state's reconstruction and KL terms go (1 step of ~190).

    Returns (JSON-able) ``letters``: per letter ``n_steps``, ``levels`` per noise kind,
    ``curves[space][kind]`` as ``(n_levels, T)`` lists and ``examples[kind]`` (positions
    ``(n_levels, N_EXAMPLE_ROLLOUTS, T, 3)``), ``spread[kind]`` (:func:`positional_spread` of
    the ``n_rollouts`` rollouts per level) and ``data_spread`` (the same for the letter's data);
    ``bias[space][kind]`` (the curves' squared mean term, :func:`~latentpi_lite.tasks.letters.rollouts.frechet_curves`);
    ``training`` (losses, epochs, the teacher-forced action MSE summed over the 3 normalised
    channels beside the actions' variance, the per-epoch validation terms ``val_terms``, the
    ``selection`` made); ``window_ablation`` (PI: the noise-free letters under the other window
    convention); ``timings``.
    """
    import torch

    if job.method not in COMPARED_METHODS:
        raise ValueError(f"job.method must be one of {sorted(COMPARED_METHODS)}, got {job.method!r}")
    settings = letters_settings.Fig2Settings.from_job(job)
    threads = torch.get_num_threads()
    torch.set_num_threads(settings.train.threads)   # the jobs train and evaluate on this count
    try:
        started = time.perf_counter()
        sequences = _job_sequences(job, settings, data_file)
        trainer = train_letter_model(settings, sequences, methods.get(job.method).head, job.seed)
        trainer.save(letter_model_path(job, results_dir))           # the UR5 pages deploy these models
        trained = time.perf_counter()
        trainer.model.cpu()        # rollouts step one batch at a time: the CPU is the faster place

        latents_of_data = letters_rollouts.data_latents(trainer.model, sequences)
        whitening = _training_whitening(latents_of_data, sequences, trainer.history.val_indices)
        action_fit = _teacher_forced_fit(trainer.model, sequences, settings.reset_window_on_switch)
        policy = trainer.policy(reset_window_on_switch=settings.reset_window_on_switch)
        per_letter = {letter: _letter_entry(policy, sequences, settings, letter_index, latents_of_data,
                                            whitening, job.seed)
                      for letter_index, letter in enumerate(settings.letters)}
        ablation = _window_ablation(trainer, sequences, settings)
        finished = time.perf_counter()
    finally:
        torch.set_num_threads(threads)
    return {
        "letters": per_letter,
        "training": _training_summary(trainer, *action_fit),
        "window_ablation": ablation,
        "data": {"source": sequences.source, "sha256": sequences.sha256, "n_sequences": len(sequences)},
        "timings": {"train_s": trained - started, "rollouts_and_metrics_s": finished - trained,
                    "total_s": finished - started},
        "device": str(trainer.device),          # where it trained (rollouts: CPU)
    }


def _job_sequences(job: Job, settings: letters_settings.Fig2Settings,
                   data_file: str | Path | None) -> letters_prep.LetterSequences:
    """The job's padded sequences of ``settings.letters`` (:func:`~latentpi_lite.tasks.letters.preprocessing.to_padded_sequences`)
    from ``data_file``, after checking that the file's sha256 is the one the job was listed with
    (ValueError if not)."""
    dataset = letters_reading.load_character_trajectories(data_file)
    if dataset.sha256 != job.input_hash("letters_data"):
        raise ValueError(f"{dataset.path}: sha256 {dataset.sha256} is not the letter data this job was "
                         f"listed with ({job.input_hash('letters_data')}); list the jobs again (fig2_jobs)")
    return letters_prep.to_padded_sequences(dataset, settings.letters)


def _training_whitening(latents_of_data: np.ndarray, sequences: letters_prep.LetterSequences,
                        val_indices) -> letters_rollouts.LatentWhitening:
    """The whitening of the model's own training latents (every sequence not in ``val_indices``;
    ``latents_of_data (N, T, d)``): puts each model's latent distances in units of its own spread,
    so two models' numbers compare."""
    training_rows = np.setdiff1d(np.arange(len(sequences)), val_indices)
    return letters_rollouts.latent_whitening(latents_of_data, sequences.mask, training_rows)


def _teacher_forced_fit(model, sequences: letters_prep.LetterSequences, reset_window_on_switch: bool
                        ) -> tuple[float, float]:
    """How well ``model`` fits the demonstrated actions when fed the data (teacher forcing):
    ``(mse, variance)``, the squared error summed over the 3 normalised action channels and
    averaged over the action steps (``sequences.action_mask``), and the actions' variance summed
    over the channels (the scale to read it against)."""
    predicted = model.predict(sequences.observations, sequences.mask,
                              reset_window_on_switch)["action"].cpu().numpy()
    squared_error = ((predicted - sequences.actions) ** 2).sum(-1)[sequences.action_mask]
    action_variance = sequences.actions[sequences.action_mask].var(axis=0).sum()
    return float(squared_error.mean()), float(action_variance)


def _noise_groups(settings: letters_settings.Fig2Settings) -> list[tuple[str, float, float]]:
    """The groups of one letter's rollout batch, ``(name, obs_noise_std, plant_noise_std)`` in
    normalised units: ``zero`` (shared by both noise kinds), each kind's positive levels (named
    after the kind), then ``observation_stress`` and ``plant_stress``."""
    groups = [("zero", 0.0, 0.0)]
    groups += [("observation", level, 0.0) for level in settings.observation_levels]
    groups += [("plant", 0.0, level) for level in settings.plant_levels]
    groups += [("observation_stress", settings.observation_stress_level, 0.0),
               ("plant_stress", 0.0, settings.plant_stress_level)]
    return groups


def _rollout_plan(groups: list[tuple[str, float, float]], n_rollouts: int
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The batch of ``B = len(groups) * n_rollouts`` rollouts, ``n_rollouts`` consecutive ones per
    group: each rollout's group index, observation noise std and plant noise std, each ``(B,)``."""
    group_of_rollout = np.repeat(np.arange(len(groups)), n_rollouts)
    obs_std = np.array([groups[g][1] for g in group_of_rollout])
    plant_std = np.array([groups[g][2] for g in group_of_rollout])
    return group_of_rollout, obs_std, plant_std


def _measure_groups(rollouts: letters_rollouts.LetterRollouts, group_of_rollout: np.ndarray, n_groups: int,
                    sequences: letters_prep.LetterSequences, latents_of_data: np.ndarray,
                    whitening: letters_rollouts.LatentWhitening) -> tuple[list, list, list]:
    """Per group of one letter's rollouts (``group_of_rollout (B,)``): its Frechet curves
    (:func:`~latentpi_lite.tasks.letters.rollouts.frechet_curves`, a dict of ``(T,)`` arrays), its first
    :data:`N_EXAMPLE_ROLLOUTS` paths ``(k, T, 3)`` (data units) and its :func:`positional_spread`;
    three lists with one entry per group."""
    curves_by_group, examples_by_group, spread_by_group = [], [], []
    for group in range(n_groups):
        subset = rollouts.where(group_of_rollout == group)
        curves_by_group.append(letters_rollouts.frechet_curves(subset, sequences, latents_of_data, whitening=whitening))
        examples_by_group.append(subset.positions[:N_EXAMPLE_ROLLOUTS])
        spread_by_group.append(positional_spread(subset.positions))
    return curves_by_group, examples_by_group, spread_by_group


def _stress_distances(groups: list[tuple[str, float, float]], curves_by_group: list[dict]) -> dict:
    """``{space: {kind: distance}}``: the mean over time (NaN steps skipped) of each kind's
    stress-level curve."""
    group_index = {name: g for g, (name, _, _) in enumerate(groups)}
    return {space: {kind: float(np.nanmean(curves_by_group[group_index[f"{kind}_stress"]][space]))
                    for kind in letters_settings.NOISE_KINDS} for space in SPACES}


def _rows_per_kind(groups: list[tuple[str, float, float]], curves_by_group: list[dict],
                   examples_by_group: list[np.ndarray], spread_by_group: list[float]
                   ) -> tuple[dict, dict, dict, dict]:
    """The groups' measures arranged by noise kind, one row per level (the ``zero`` group first,
    in both kinds), rounded for JSON (:func:`_rounded`): ``curves[space][kind]`` and
    ``bias[space][kind]`` ``(n_levels, T)``, ``examples[kind]`` ``(n_levels, k, T, 3)`` (5 digits)
    and ``spread[kind]`` ``(n_levels,)``."""
    curves = {space: {} for space in SPACES}
    bias = {space: {} for space in SPACES}
    examples, spread = {}, {}
    for kind in letters_settings.NOISE_KINDS:
        members = [0] + [g for g, (name, _, _) in enumerate(groups) if name == kind]
        for space in SPACES:
            curves[space][kind] = _rounded(np.stack([curves_by_group[g][space] for g in members]))
            bias[space][kind] = _rounded(np.stack([curves_by_group[g][f"{space}_bias"] for g in members]))
        examples[kind] = _rounded(np.stack([examples_by_group[g] for g in members]), 5)
        spread[kind] = [float(spread_by_group[g]) for g in members]
    return curves, bias, examples, spread


def _letter_entry(policy, sequences: letters_prep.LetterSequences, settings: letters_settings.Fig2Settings,
                  letter_index: int, latents_of_data: np.ndarray, whitening: letters_rollouts.LatentWhitening,
                  seed: int) -> dict[str, Any]:
    """One letter's entry of :func:`letter_job`'s ``letters`` (:data:`LETTER_RESULT_SCHEMA`): the
    letter's rollouts at every noise group in one policy batch (noise seeded by
    ``(seed, letter_index)``), measured per group, arranged by noise kind."""
    letter = settings.letters[letter_index]
    groups = _noise_groups(settings)
    group_of_rollout, obs_std, plant_std = _rollout_plan(groups, settings.n_rollouts)
    rows = sequences.labels == letter_index
    n_steps = int(sequences.lengths[rows].max())
    rollouts = letters_rollouts.rollout_letter(policy, sequences, letter, n_steps, obs_noise_std=obs_std,
                                      plant_noise_std=plant_std, seed=(seed, letter_index))
    curves_by_group, examples_by_group, spread_by_group = _measure_groups(
        rollouts, group_of_rollout, len(groups), sequences, latents_of_data, whitening)
    curves, bias, examples, spread = _rows_per_kind(groups, curves_by_group, examples_by_group, spread_by_group)
    return {
        "n_steps": n_steps,
        "n_data_sequences": int(rows.sum()),
        "levels": {kind: list(settings.levels(kind)) for kind in letters_settings.NOISE_KINDS},
        "curves": curves,
        "bias": bias,                          # the squared mean term of each curve
        "examples": examples,
        "spread": spread,
        "stress": _stress_distances(groups, curves_by_group),   # mean-over-time distance at the stress level
        "stress_levels": {kind: settings.stress_level(kind) for kind in letters_settings.NOISE_KINDS},
        "data_spread": float(positional_spread(sequences.positions[rows, :n_steps])),
        "skills_used_zero_noise": sorted(set(rollouts.skills[group_of_rollout == 0][0].tolist())),
    }


def _window_ablation(trainer, sequences: letters_prep.LetterSequences,
                     settings: letters_settings.Fig2Settings) -> dict[str, Any]:
    """The labelled ablation (PI only; ``{}`` for P): the same model's noise-free letters under the
    other window convention, ``noise_free[letter]`` positions ``(T_letter, 3)`` (5 digits)."""
    if trainer.model_config.head != "pi":
        return {}
    other = trainer.policy(reset_window_on_switch=not settings.reset_window_on_switch)
    return {"reset_window_on_switch": not settings.reset_window_on_switch,
            "noise_free": {letter: _rounded(path, 5) for letter, path in
                           letters_training.noise_free_letters(other, sequences, settings.letters).items()}}


def _training_summary(trainer, action_mse: float, action_variance: float) -> dict[str, Any]:
    """:func:`letter_job`'s ``training``: the trainer's history (losses, epochs, the per-epoch
    validation terms), its configs and ``selection``, and the teacher-forced action fit
    (:func:`_teacher_forced_fit`)."""
    history = trainer.history
    return {
        "n_epochs": len(history.train_loss),
        "best_epoch": history.best_epoch,
        "first_train_loss": history.train_loss[0],
        "last_train_loss": history.train_loss[-1],
        "best_val_loss": history.best_val_loss,
        "teacher_forced_action_mse": action_mse,
        "action_variance": action_variance,
        "n_train": history.n_train,
        "n_val": history.n_val,
        "model_config": trainer.model_config.to_dict(),
        "train_config": trainer.train_config.to_dict(),
        # The validation curves (every ELBO term per epoch, on the trainer's held-out sequences).
        "val_terms": {name: [round(terms[name], 6) for terms in history.val_terms]
                      for name in history.val_terms[0]},
        "train_loss": _rounded(np.array(history.train_loss)),
        "learning_rates": _rounded(np.array(history.learning_rates)),
        "val_indices": list(history.val_indices),
        "selection": trainer.selection,
    }


_FINITE = schema.Number()
_POSITIVE_INT = schema.Number(1, integer=True)


def _per_kind(spec: Any) -> schema.MapOf:
    return schema.MapOf(spec, keys=letters_settings.NOISE_KINDS)


def _per_space(spec: Any) -> schema.MapOf:
    return schema.MapOf(spec, keys=SPACES)


#: What :func:`letter_job` returns for one letter (:mod:`latentpi_lite.core.schema`); NaN is stored as
#: null where a distance can be undefined (a step no rollout reached).
LETTER_RESULT_SCHEMA = {
    "n_steps": _POSITIVE_INT,
    "n_data_sequences": _POSITIVE_INT,
    "levels": _per_kind(schema.Array(1, low=0)),
    "curves": _per_space(_per_kind(schema.Array(2, none=True))),
    "bias": _per_space(_per_kind(schema.Array(2, none=True))),
    "examples": _per_kind(schema.Array(4, none=True)),
    "spread": _per_kind(schema.Array(1, low=0, none=True)),
    "stress": _per_space(_per_kind(schema.Number(none=True))),
    "stress_levels": _per_kind(schema.Number(0)),
    "data_spread": schema.Number(0),
    "skills_used_zero_noise": schema.Array(1, low=0),
}
#: What :func:`letter_job` returns; checked on every read of a cached record.
RESULT_SCHEMA = {
    "letters": schema.MapOf(LETTER_RESULT_SCHEMA),
    "training": {"n_epochs": _POSITIVE_INT, "best_epoch": schema.Number(0, integer=True),
                 "first_train_loss": _FINITE, "last_train_loss": _FINITE, "best_val_loss": _FINITE,
                 "teacher_forced_action_mse": schema.Number(0), "action_variance": schema.Number(0),
                 "n_train": _POSITIVE_INT, "n_val": schema.Number(0, integer=True), "model_config": {},
                 "train_config": {}, "val_terms": schema.MapOf(schema.Array(1, none=True)),
                 "selection": {"rule": str, "candidates": schema.ListOf({"n_misread": schema.Number(0),
                                                                         "mean_shape_error": schema.Number(0)})}},
    "window_ablation": {},
    "data": {"source": str, "sha256": str, "n_sequences": _POSITIVE_INT},
    "timings": schema.MapOf(schema.Number(0)),
    "device": str,
}


def check_letter_result(fields: dict, result: dict) -> list[str]:
    """Problems of one Fig. 2 job's result (a ``jobs.ResultCheck``): :data:`RESULT_SCHEMA`, then
    agreement with the job: its letters, noise levels, stress levels and data hash, and each curve
    ``(n_levels, n_steps)`` and example ``(n_levels, k, n_steps, 3)`` array sized for its letter;
    then within itself (:func:`_letter_consistency_problems`)."""
    problems = schema.problems(result, RESULT_SCHEMA)
    if problems:
        return problems
    params = dict((name, value) for name, value in fields["params"])
    inputs = dict((name, value) for name, value in fields.get("inputs", []))
    if sorted(result["letters"]) != sorted(params["letters"]):
        problems.append(f"result.letters has {sorted(result['letters'])}, the job writes {sorted(params['letters'])}")
    if result["data"]["sha256"] != inputs.get("letters_data"):
        problems.append(f"result.data.sha256 {result['data']['sha256']} is not the job's letter data "
                        f"{inputs.get('letters_data')}")
    levels = {kind: [0.0, *params[f"{kind}_levels"]] for kind in letters_settings.NOISE_KINDS}
    for letter, entry in result["letters"].items():
        where = f"result.letters.{letter}"
        if entry["levels"] != levels:
            problems.append(f"{where}.levels {entry['levels']} differ from the job's {levels}")
            continue
        for kind in letters_settings.NOISE_KINDS:
            n_levels, n_steps = len(levels[kind]), entry["n_steps"]
            for space in SPACES:
                for part in ("curves", "bias"):
                    shape = np.shape(entry[part][space][kind])
                    if shape != (n_levels, n_steps):
                        problems.append(f"{where}.{part}.{space}.{kind} has shape {shape}, expected "
                                        f"({n_levels}, {n_steps})")
            shape = np.shape(entry["examples"][kind])
            if shape[:1] + shape[2:] != (n_levels, n_steps, 3) or not 1 <= shape[1] <= N_EXAMPLE_ROLLOUTS:
                problems.append(f"{where}.examples.{kind} has shape {shape}, expected ({n_levels}, "
                                f"1..{N_EXAMPLE_ROLLOUTS}, {n_steps}, 3)")
            if len(entry["spread"][kind]) != n_levels:
                problems.append(f"{where}.spread.{kind} has {len(entry['spread'][kind])} levels, expected {n_levels}")
            stress_level = params.get(f"{kind}_stress_level")
            if stress_level is not None and entry["stress_levels"][kind] != float(stress_level):
                problems.append(f"{where}.stress_levels.{kind} {entry['stress_levels'][kind]} is not the job's "
                                f"{kind}_stress_level {stress_level}")
    problems += _letter_consistency_problems(result)
    return problems[:schema.MAX_PROBLEMS]


def _letter_consistency_problems(result: dict) -> list[str]:
    """Where a Fig. 2 result disagrees with itself: the zero-noise row (one measurement, shared
    by both noise kinds) must be the same in each kind's curves, bias, examples and spread; the
    training summary must fit its own history (the kept epoch among those run; ``first_`` and
    ``last_train_loss`` the ends of ``train_loss`` as :func:`_rounded` stores it; one
    ``train_loss`` and ``learning_rates`` entry per epoch; ``n_val`` held-out ``val_indices``;
    ``n_train + n_val`` the data's ``n_sequences``); ``timings.total_s`` the sum of its parts."""
    problems = []
    for letter, entry in result["letters"].items():
        where = f"result.letters.{letter}"
        per_kind = {f"{part}.{space}": entry[part][space] for part in ("curves", "bias") for space in SPACES}
        per_kind |= {part: entry[part] for part in ("examples", "spread")}
        first, *others = letters_settings.NOISE_KINDS
        for name, rows in per_kind.items():
            problems += [f"{where}.{name}: the zero-noise row differs between {first} and {kind}"
                         for kind in others if rows[first][:1] != rows[kind][:1]]
    training = result["training"]
    if training["best_epoch"] >= training["n_epochs"]:
        problems.append(f"result.training.best_epoch {training['best_epoch']} is not one of the "
                        f"{training['n_epochs']} epochs run")
    for name in ("train_loss", "learning_rates"):
        if name in training and (not isinstance(training[name], list) or len(training[name]) != training["n_epochs"]):
            problems.append(f"result.training.{name} does not hold one value per epoch ({training['n_epochs']})")
    losses = training.get("train_loss")
    if isinstance(losses, list) and losses:
        for name, stored in (("first_train_loss", losses[0]), ("last_train_loss", losses[-1])):
            if _rounded(np.array([training[name]]))[0] != stored:
                problems.append(f"result.training.{name} {training[name]!r} is not train_loss's "
                                f"{'first' if name.startswith('first') else 'last'} value {stored!r}")
    if "val_indices" in training and (not isinstance(training["val_indices"], list)
                                      or len(training["val_indices"]) != training["n_val"]):
        problems.append(f"result.training.val_indices does not list the n_val = {training['n_val']} held-out sequences")
    if training["n_train"] + training["n_val"] != result["data"]["n_sequences"]:
        problems.append(f"result.training.n_train + n_val = {training['n_train'] + training['n_val']} is not "
                        f"result.data.n_sequences {result['data']['n_sequences']}")
    timings = result["timings"]
    if {"train_s", "rollouts_and_metrics_s", "total_s"} <= set(timings) and not math.isclose(
            timings["total_s"], timings["train_s"] + timings["rollouts_and_metrics_s"], rel_tol=1e-9, abs_tol=1e-6):
        problems.append(f"result.timings.total_s {timings['total_s']!r} is not train_s + rollouts_and_metrics_s")
    return problems
