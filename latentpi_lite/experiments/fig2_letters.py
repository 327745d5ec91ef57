"""Fig. 2: letter writing with latent P and PI controllers under observation and plant noise.

What the paper reports (Sec. IV-C, Fig. 2): for the letters a, m, o, q, the Frechet distance
over time between the distribution of generated trajectories and that of the training
trajectories, the top row sweeping observation noise and the bottom row plant (actuation) noise,
latent PI (blue) against latent P (orange). Settings not published (noise levels, numbers of
rollouts and models, the latent size for the letters, the integral window) are ours and listed in
:func:`fig2_settings`. One is a deviation from the paper: the latent KL term is weighted by
``kl_latent_weight = 0.1`` (the paper weights every ELBO term 1); with weight 1 the models did
not learn to write the letters (the diagnosis is in :func:`fig2_settings`).

The pipeline, one sweep job per (head, model seed) through :func:`latentpi_lite.pipeline.sweep.run_jobs`:

1. :func:`letter_job` trains one model (MLP + LSTM encoder shared by all heads; head ``pi`` or
   ``p``) on all demonstrations of the four letters, one model for all of them conditioned on the
   letter's one-hot (the predecessor's setup: the skills are shared across letters and every
   skill sees ~270 sequences instead of 57-83), then, per letter, rolls out ``n_rollouts``
   closed-loop letters at every noise level in one policy batch
   (:func:`latentpi_lite.tasks.letters.rollout_letter`) and computes the per-step Frechet curves in the
   model's latent space and in the 3-D position space (:func:`latentpi_lite.tasks.letters.frechet_curves`).
2. :func:`collect_fig2` stacks the cached records into arrays ``(n_seeds, n_levels, T)``.
3. :func:`write_fig2_files` draws ``fig2_frechet.png`` (latent) and ``fig2_frechet_position.png``
   and writes the CSV behind each and a summary CSV (PI vs P per letter, noise kind and level,
   with bootstrap CIs over seeds), each with provenance.

:func:`fig2` does all three (the ``reproduce`` stage ``fig2``); notebook 05 calls the same steps.
"""

from __future__ import annotations

import io
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from latentpi_lite.pipeline import config, provenance, sweep
from latentpi_lite.tasks import letters
from latentpi_lite.core import metrics, schema

if TYPE_CHECKING:  # imported where used: torch stays out of a plain import of this module
    from latentpi_lite.core.model import ModelConfig
    from latentpi_lite.core.train import TrainConfig

EXPERIMENT = "fig2_letters"
METHOD_HEADS = {"latent_pi": "pi", "latent_p": "p"}          # sweep method name -> model head
METHOD_LABELS = {"latent_pi": "latent PI", "latent_p": "latent P"}
METHOD_COLOURS = {"latent_pi": "Blues", "latent_p": "Oranges"}  # the paper: PI blue, P orange
NOISE_KINDS = ("observation", "plant")
SPACES = ("latent", "position")
FIGURE_NAMES = {"latent": "fig2_frechet.png", "position": "fig2_frechet_position.png"}
N_EXAMPLE_ROLLOUTS = 3                                        # rollouts kept per level for drawing

CODE_VERSION = 1
"""Part of every Fig. 2 job's key (and of the UR5 model cache's): bump it by hand when
:func:`letter_job` (or what it calls: the letter preprocessing, training, rollouts, the Frechet
distance) changes what it computes, so cached results are recomputed."""


@dataclass(frozen=True)
class Fig2Settings:
    """Every setting of the Fig. 2 sweep. Sizes differ by profile (:func:`fig2_settings`).

    Noise levels are standard deviations in normalised units: a fraction of each channel's
    half-range (positions for observation noise, per-step displacements for plant noise; see
    :mod:`latentpi_lite.tasks.letters`). Level 0 is run once and is the first point of both rows.
    In data units (the four letters' scales): a pen step is ~1.1 units long (path lengths
    175-227 over 178-205 steps) and a letter spans ~40 units. Observation noise sigma_obs = 0.01
    is (0.9, 0.58, 0.36) units on (x, y, force) -- about one pen step; plant noise sigma_plant =
    0.1 adds (0.30, 0.32, 0.27) units per step, an uncorrected random walk of ~4 units over a
    letter. Chosen on two trained models (one P, one PI; mean distance of 16 rollouts per letter
    from the data's mean path, noise-free 11-32 units, the data's own spread 7-13): sigma_obs
    0.003 / 0.01 / 0.03 / 0.1 added 0-1 / 0-2 / 1-8 / 5-17 units; sigma_plant 0.03 / 0.1 / 0.3 /
    1 added 0-3 / 1-15 / 23-38 / 64-100 units, and a full run with sigma_plant = 0.2 sent some
    rollouts 100+ units off. So the levels are 0.01, 0.03, 0.1 (observation) and 0.02, 0.05, 0.1
    (plant): the largest perturbs the letters clearly without turning them into random walks,
    which the previous levels (up to 0.3 and 1.0) did.

    Each job also runs one *stress* level per kind (``observation_stress_level``,
    ``plant_stress_level``: 1.0, ten times the grid's largest), where the noise must dominate
    any model's own bias. It is not drawn in Fig. 2; it checks that the distances grow with
    noise even where the grid's moderate levels first lower them (see :func:`stress_growth`).

    ``kl_latent_weight``, ``decoder_std_floor`` and the categorical letter code are the model
    settings that make the letters trainable on this budget; see :func:`fig2_settings`. The
    first is a deviation from the paper's ELBO (all weights 1).
    """

    letters: tuple[str, ...] = letters.PAPER_LETTERS
    observation_levels: tuple[float, ...] = (0.01, 0.03, 0.1)    # sigma_obs > 0, ~x3 apart
    plant_levels: tuple[float, ...] = (0.02, 0.05, 0.1)          # sigma_plant > 0, ~x2 apart
    n_rollouts: int = 64                      # N rollouts per letter and level (one batch per letter)
    seeds: tuple[int, ...] = (0, 1, 2)        # model seeds per head (also seed the rollout noise)
    latent_dim: int = 16                      # d; the predecessor's 128 exceeds the 57-83 samples per
                                              # letter, so the data's covariance would be singular
    n_skills: int = 10                        # C, the predecessor's letter model
    integral_window: int = 10                 # W (unpublished): 50 ms at 200 Hz, ~1/20 of a letter
    encoder_hidden: tuple[int, ...] = (64, 64)  # MLP widths (predecessor: 256, 256; see fig2_settings)
    lstm_hidden: int = 64                     # LSTM state size after the MLP
    decoder_hidden: tuple[int, ...] = (64,)   # decoder MLP widths
    max_epochs: int = 80                      # full passes over the data (early stopping may end sooner)
    patience: int = 20                        # epochs without validation gain before stopping
    learning_rate: float = 3e-3               # Adam; see fig2_settings
    batch_size: int = 16                      # sequences per minibatch (predecessor: 32)
    kl_latent_weight: float = 0.1             # beta on KL(q(z|o) || N(0, I)); 1 = the paper (deviation)
    decoder_std_floor: float = 0.01           # floor on the decoder's position std (normalised units)
    letter_as_categorical: bool = True        # decode the letter one-hot as a categorical (predecessor)
    reset_window_on_switch: bool = False      # deployment: keep the training convention (Sec. III-C)
    observation_stress_level: float = 1.0     # one more level per kind, off the figure: 10x the grid's
    plant_stress_level: float = 1.0           # largest (see the class docstring)

    def __post_init__(self) -> None:
        for name in ("observation_levels", "plant_levels"):
            levels = tuple(float(level) for level in getattr(self, name))
            if not levels or any(not math.isfinite(level) or level <= 0 for level in levels):
                raise ValueError(f"{name} must be positive finite noise stds (0 is added), got {levels!r}")
            if list(levels) != sorted(set(levels)):
                raise ValueError(f"{name} must be strictly increasing, got {levels!r}")
            object.__setattr__(self, name, levels)
        unknown = [letter for letter in self.letters if not isinstance(letter, str) or len(letter) != 1]
        if not self.letters or unknown:
            raise ValueError(f"letters must be single letters, got {self.letters!r}")
        for name in ("n_rollouts", "latent_dim", "n_skills", "integral_window", "lstm_hidden",
                     "max_epochs", "patience", "batch_size"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
                raise ValueError(f"{name} must be an int >= 1, got {value!r}")
        if self.n_rollouts < 2:
            raise ValueError(f"n_rollouts must be >= 2 (a covariance needs 2 samples), got {self.n_rollouts}")
        if not self.seeds or len(set(self.seeds)) != len(self.seeds) or any(
                isinstance(s, bool) or not isinstance(s, (int, np.integer)) or s < 0 for s in self.seeds):
            raise ValueError(f"seeds must be distinct ints >= 0, got {self.seeds!r}")
        object.__setattr__(self, "letters", tuple(self.letters))
        object.__setattr__(self, "seeds", tuple(int(s) for s in self.seeds))
        object.__setattr__(self, "encoder_hidden", tuple(int(w) for w in self.encoder_hidden))
        object.__setattr__(self, "decoder_hidden", tuple(int(w) for w in self.decoder_hidden))
        if not (isinstance(self.learning_rate, (int, float)) and self.learning_rate > 0):
            raise ValueError(f"learning_rate must be > 0, got {self.learning_rate!r}")
        if not (isinstance(self.kl_latent_weight, (int, float)) and math.isfinite(self.kl_latent_weight)
                and self.kl_latent_weight >= 0):
            raise ValueError(f"kl_latent_weight must be a finite float >= 0, got {self.kl_latent_weight!r}")
        if not (isinstance(self.decoder_std_floor, (int, float)) and math.isfinite(self.decoder_std_floor)
                and self.decoder_std_floor > 0):
            raise ValueError(f"decoder_std_floor must be a positive float, got {self.decoder_std_floor!r}")
        for name in ("letter_as_categorical", "reset_window_on_switch"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"{name} must be a bool, got {getattr(self, name)!r}")
        for kind in NOISE_KINDS:
            stress = getattr(self, f"{kind}_stress_level")
            largest = self.levels(kind)[-1]
            if not (isinstance(stress, (int, float)) and math.isfinite(stress) and stress > largest):
                raise ValueError(f"{kind}_stress_level must be a finite float above the grid's largest "
                                 f"level {largest}, got {stress!r}")

    def levels(self, kind: str) -> tuple[float, ...]:
        """The levels of one noise kind, zero first: ``(0.0, *observation_levels)``."""
        if kind not in NOISE_KINDS:
            raise ValueError(f"noise kind must be one of {NOISE_KINDS}, got {kind!r}")
        return (0.0, *(self.observation_levels if kind == "observation" else self.plant_levels))

    def job_params(self) -> dict[str, Any]:
        """What a job needs besides head and seed (all of it enters the cache key)."""
        return {name: getattr(self, name) for name in (
            "letters", "observation_levels", "plant_levels", "n_rollouts", "latent_dim",
            "integral_window", "encoder_hidden", "lstm_hidden", "decoder_hidden", "max_epochs",
            "patience", "learning_rate", "batch_size", "kl_latent_weight", "decoder_std_floor",
            "letter_as_categorical", "reset_window_on_switch", "observation_stress_level",
            "plant_stress_level")}

    def stress_level(self, kind: str) -> float:
        """The off-figure stress level of one noise kind."""
        if kind not in NOISE_KINDS:
            raise ValueError(f"noise kind must be one of {NOISE_KINDS}, got {kind!r}")
        return float(getattr(self, f"{kind}_stress_level"))


def fig2_settings(**overrides: Any) -> Fig2Settings:
    """The active profile's settings; ``overrides`` replace single fields (e.g. for tests).

    Full: 5 seeds per head (as the FetchPush tables; the report's bootstrap needs them), 64 rollouts per letter and level, 80 epochs of a 64-wide MLP + LSTM
    encoder (lr 3e-3, batch 16). Quick: 16-wide networks, 3 epochs, 2 seeds, 24 rollouts; the
    noise levels, model settings and every code path are the same.

    Why the model settings (diagnosed on this machine, PI head unless said, 1 torch thread;
    teacher-forced action MSE summed over the 3 normalised channels, whose variance is 0.22;
    repeating the previous displacement scores 0.0048). With the paper's ELBO as first coded
    (KL weight 1, the one-hot letter reconstructed as Gaussians with std floor 1e-3, the
    integrator window restarted at every skill switch in deployment) the models did not write:
    MSE 0.117 after 30 epochs and noise-free letters at 29-75 % of the data's path length, while
    a BC head on the same encoder reached 0.0065 -- so the encoder was able, the objective was
    not. Measured levers, 30 epochs each: KL weight 0.1 -> 0.078; plus the letter decoded as a
    categorical (its Gaussian dims were near-deterministic, worth up to -log(1e-3) = 6.9 nats
    each) and a position std floor of 0.01 -> 0.049; KL weight 0.01 was unstable (0.096); the
    one-hot removal with weight 1 -> 0.094. Giving the encoder the pen's velocity as an input
    lowered the MSE (0.028) but the rollouts stalled (exposure bias), so it is not used. At 80
    epochs with these settings (seed 1): P 0.0127; PI 0.0754 with the window restarted at skill
    switches but 0.0129 with the training convention (the window over the last W latents
    whatever the skill, as Sec. III-C says) -- the restart alone cost PI a factor 6, hence
    ``reset_window_on_switch=False``. Those two models' noise-free rollouts wrote 48-125 % of the
    data's path length. Timing: 80 epochs took 176-187 s per job with the machine's 2 cores
    shared by ~7 processes; the previous settings took 109-138 s per job, 6.2 min for the 6
    jobs with 2 at a time on a quieter machine. With 5 seeds and the stress levels, alone on the
    machine: 35-48 s per job, 3.7 min for the 10 jobs, 2 at a time.
    """
    sizes = config.pick(
        quick=dict(n_rollouts=24, seeds=(0, 1), encoder_hidden=(16, 16), lstm_hidden=16,
                   decoder_hidden=(16,), max_epochs=3, patience=3),
        full=dict(n_rollouts=64, seeds=(0, 1, 2, 3, 4), encoder_hidden=(64, 64), lstm_hidden=64,
                  decoder_hidden=(64,), max_epochs=80, patience=20),
    )
    sizes.update(overrides)
    return Fig2Settings(**sizes)


def letters_data_sha256() -> str:
    """sha256 of the letter data file the jobs read (:func:`latentpi_lite.tasks.letters.find_letters_file`)."""
    path = letters.find_letters_file()
    return sweep.input_hash(path, letters.sha256_of_file)


def fig2_jobs(settings: Fig2Settings | None = None) -> list[sweep.Job]:
    """One :class:`~latentpi_lite.pipeline.sweep.Job` per (head, seed): P first, then PI, seeds in order.

    Each job's key holds the settings, the letter data file's sha256 and :data:`CODE_VERSION`.
    """
    settings = settings if settings is not None else fig2_settings()
    inputs = {"letters_data": letters_data_sha256()}
    return [
        sweep.Job(experiment=EXPERIMENT, task="letters", method=method, n_skills=settings.n_skills,
                  data_fraction=1.0, seed=seed, params=settings.job_params(), inputs=inputs,
                  code_version=CODE_VERSION)
        for method in ("latent_p", "latent_pi") for seed in settings.seeds
    ]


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


def letter_model_configs(settings: "Fig2Settings", sequences: letters.LetterSequences, head: str,
                         seed: int) -> tuple["ModelConfig", "TrainConfig"]:
    """The letter model (MLP + LSTM encoder) and optimiser of Fig. 2 for ``head`` and ``seed``.

    The one place these are built: Fig. 2's jobs and the UR5 pages train the same models.
    """
    from latentpi_lite.core.model import ModelConfig
    from latentpi_lite.core.train import TrainConfig

    model_config = ModelConfig(
        obs_dim=sequences.obs_dim, act_dim=3, head=head,
        latent_dim=settings.latent_dim, n_skills=settings.n_skills,
        integral_window=settings.integral_window, encoder_hidden=settings.encoder_hidden,
        decoder_hidden=settings.decoder_hidden, use_lstm=True, lstm_hidden=settings.lstm_hidden,
        decoder_std_floor=settings.decoder_std_floor, kl_latent_weight=settings.kl_latent_weight,
        categorical_obs_dims=len(sequences.letter_key) if settings.letter_as_categorical else 0)
    train_config = TrainConfig(learning_rate=settings.learning_rate, batch_size=settings.batch_size,
                               max_epochs=settings.max_epochs, patience=settings.patience,
                               seed=seed, device="auto")      # CUDA when available
    return model_config, train_config


def letter_job(job: sweep.Job) -> dict[str, Any]:
    """Train one model and measure Fig. 2's curves for all its letters and noise levels.

    ``job.method`` is ``latent_pi`` or ``latent_p``; ``job.params`` are
    :meth:`Fig2Settings.job_params`. Uses one torch thread (jobs run in parallel processes).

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
    ``training`` (losses, epochs, the teacher-forced
    action MSE summed over the 3 normalised channels beside the actions' variance); ``timings``.
    """
    import torch

    from latentpi_lite.core.train import Trainer

    if job.method not in METHOD_HEADS:
        raise ValueError(f"job.method must be one of {sorted(METHOD_HEADS)}, got {job.method!r}")
    params = dict(job.params)
    settings = Fig2Settings(n_skills=job.n_skills, seeds=(job.seed,), **params)
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        started = time.perf_counter()
        dataset = letters.load_character_trajectories()
        if dataset.sha256 != job.input_hash("letters_data"):
            raise ValueError(f"{dataset.path}: sha256 {dataset.sha256} is not the letter data this job was "
                             f"listed with ({job.input_hash('letters_data')}); list the jobs again (fig2_jobs)")
        sequences = letters.to_padded_sequences(dataset, settings.letters)
        model_config, train_config = letter_model_configs(settings, sequences, METHOD_HEADS[job.method], job.seed)
        trainer = Trainer(model_config, train_config)
        history = trainer.fit(sequences.observations, sequences.actions, sequences.action_mask)
        trained = time.perf_counter()
        trainer.model.cpu()        # rollouts step one batch at a time: the CPU is the faster place

        latents_of_data = letters.data_latents(trainer.model, sequences)
        # How well the model fits the demonstrated actions when fed the data (teacher forcing).
        predicted = trainer.model.predict(sequences.observations, sequences.mask,
                                          settings.reset_window_on_switch)["action"].cpu().numpy()
        squared_error = ((predicted - sequences.actions) ** 2).sum(-1)[sequences.action_mask]
        action_variance = sequences.actions[sequences.action_mask].var(axis=0).sum()
        policy = trainer.policy(reset_window_on_switch=settings.reset_window_on_switch)
        # One batch per letter: level 0, then each kind's positive levels, N rollouts each.
        groups = [("zero", 0.0, 0.0)]
        groups += [("observation", level, 0.0) for level in settings.observation_levels]
        groups += [("plant", 0.0, level) for level in settings.plant_levels]
        groups += [("observation_stress", settings.observation_stress_level, 0.0),
                   ("plant_stress", 0.0, settings.plant_stress_level)]
        group_index = {name: g for g, (name, _, _) in enumerate(groups)}
        group_of_rollout = np.repeat(np.arange(len(groups)), settings.n_rollouts)
        obs_std = np.array([groups[g][1] for g in group_of_rollout])
        plant_std = np.array([groups[g][2] for g in group_of_rollout])
        per_letter = {}
        for letter_index, letter in enumerate(settings.letters):
            rows = sequences.labels == letter_index
            n_steps = int(sequences.lengths[rows].max())
            rollouts = letters.rollout_letter(policy, sequences, letter, n_steps,
                                              obs_noise_std=obs_std, plant_noise_std=plant_std,
                                              seed=(job.seed, letter_index))
            curves_by_group, examples_by_group, spread_by_group = [], [], []
            for group in range(len(groups)):
                subset = rollouts.where(group_of_rollout == group)
                curves_by_group.append(letters.frechet_curves(subset, sequences, latents_of_data))
                examples_by_group.append(subset.positions[:N_EXAMPLE_ROLLOUTS])
                spread_by_group.append(positional_spread(subset.positions))
            curves = {space: {} for space in SPACES}
            examples, spread = {}, {}
            stress = {space: {kind: float(np.nanmean(curves_by_group[group_index[f"{kind}_stress"]][space]))
                              for kind in NOISE_KINDS} for space in SPACES}
            for kind in NOISE_KINDS:
                members = [0] + [g for g, (name, _, _) in enumerate(groups) if name == kind]
                for space in SPACES:
                    curves[space][kind] = _rounded(np.stack([curves_by_group[g][space] for g in members]))
                examples[kind] = _rounded(np.stack([examples_by_group[g] for g in members]), 5)
                spread[kind] = [float(spread_by_group[g]) for g in members]
            per_letter[letter] = {
                "n_steps": n_steps,
                "n_data_sequences": int(rows.sum()),
                "levels": {kind: list(settings.levels(kind)) for kind in NOISE_KINDS},
                "curves": curves,
                "examples": examples,
                "spread": spread,
                "stress": stress,                      # mean-over-time distance at the stress level
                "stress_levels": {kind: settings.stress_level(kind) for kind in NOISE_KINDS},
                "data_spread": float(positional_spread(sequences.positions[rows, :n_steps])),
                "skills_used_zero_noise": sorted(set(rollouts.skills[group_of_rollout == 0][0].tolist())),
            }
        finished = time.perf_counter()
    finally:
        torch.set_num_threads(threads)
    return {
        "letters": per_letter,
        "training": {
            "n_epochs": len(history.train_loss),
            "best_epoch": history.best_epoch,
            "first_train_loss": history.train_loss[0],
            "last_train_loss": history.train_loss[-1],
            "best_val_loss": history.best_val_loss,
            "teacher_forced_action_mse": float(squared_error.mean()),
            "action_variance": float(action_variance),
            "n_train": history.n_train,
            "n_val": history.n_val,
            "model_config": model_config.to_dict(),
        },
        "data": {"source": sequences.source, "sha256": sequences.sha256, "n_sequences": len(sequences)},
        "timings": {"train_s": trained - started, "rollouts_and_metrics_s": finished - trained,
                    "total_s": finished - started},
        "device": str(trainer.device),          # where it trained (rollouts: CPU)
    }


_FINITE = schema.Number()
_POSITIVE_INT = schema.Number(1, integer=True)


def _per_kind(spec: Any) -> schema.MapOf:
    return schema.MapOf(spec, keys=NOISE_KINDS)


def _per_space(spec: Any) -> schema.MapOf:
    return schema.MapOf(spec, keys=SPACES)


#: What :func:`letter_job` returns for one letter (:mod:`latentpi_lite.core.schema`); NaN is stored as
#: null where a distance can be undefined (a step no rollout reached).
LETTER_RESULT_SCHEMA = {
    "n_steps": _POSITIVE_INT,
    "n_data_sequences": _POSITIVE_INT,
    "levels": _per_kind(schema.Array(1, low=0)),
    "curves": _per_space(_per_kind(schema.Array(2, none=True))),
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
                 "n_train": _POSITIVE_INT, "n_val": schema.Number(0, integer=True), "model_config": {}},
    "data": {"source": str, "sha256": str, "n_sequences": _POSITIVE_INT},
    "timings": schema.MapOf(schema.Number(0)),
    "device": str,
}


def check_letter_result(fields: dict, result: dict) -> list[str]:
    """Problems of one Fig. 2 job's result (a ``sweep.ResultCheck``): :data:`RESULT_SCHEMA`, then
    agreement with the job: its letters, noise levels and data hash, and each curve ``(n_levels,
    n_steps)`` and example ``(n_levels, k, n_steps, 3)`` array sized for its letter."""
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
    levels = {kind: [0.0, *params[f"{kind}_levels"]] for kind in NOISE_KINDS}
    for letter, entry in result["letters"].items():
        where = f"result.letters.{letter}"
        if entry["levels"] != levels:
            problems.append(f"{where}.levels {entry['levels']} differ from the job's {levels}")
            continue
        for kind in NOISE_KINDS:
            n_levels, n_steps = len(levels[kind]), entry["n_steps"]
            for space in SPACES:
                shape = np.shape(entry["curves"][space][kind])
                if shape != (n_levels, n_steps):
                    problems.append(f"{where}.curves.{space}.{kind} has shape {shape}, expected "
                                    f"({n_levels}, {n_steps})")
            shape = np.shape(entry["examples"][kind])
            if shape[:1] + shape[2:] != (n_levels, n_steps, 3) or not 1 <= shape[1] <= N_EXAMPLE_ROLLOUTS:
                problems.append(f"{where}.examples.{kind} has shape {shape}, expected ({n_levels}, "
                                f"1..{N_EXAMPLE_ROLLOUTS}, {n_steps}, 3)")
            if len(entry["spread"][kind]) != n_levels:
                problems.append(f"{where}.spread.{kind} has {len(entry['spread'][kind])} levels, expected {n_levels}")
    return problems[:schema.MAX_PROBLEMS]


def run_fig2_jobs(settings: Fig2Settings | None = None, n_jobs: int | None = None, progress: bool = True,
                  results_dir: str | Path | None = None) -> sweep.SweepResults:
    """Run (or read from the cache) every job of :func:`fig2_jobs`; cached results are checked
    with :func:`check_letter_result`."""
    return sweep.run_jobs(fig2_jobs(settings), letter_job, results_dir=results_dir, n_jobs=n_jobs,
                          progress=progress, check_result=check_letter_result)


# --------------------------------------------------------------------------------- aggregation


@dataclass
class Fig2Results:
    """The sweep's curves stacked over seeds.

    ================= ============================================= ==================================
    field             shape                                         meaning
    ================= ============================================= ==================================
    curves            ``{(space, letter, kind, method):``           Frechet distance per model seed,
                      ``(n_seeds, n_levels, T_letter)}``            noise level (zero first) and step
    levels            ``{kind: (n_levels,)}``                       noise stds, normalised units
    examples          ``{(letter, kind, method):``                  rollout positions of the first
                      ``(n_levels, N_EXAMPLE_ROLLOUTS, T, 3)}``     seed, data units
    noise_free_paths  ``{(letter, method): (n_seeds, T, 3)}``       each seed's noise-free rollout
    spreads           ``{(letter, kind, method):``                  :func:`positional_spread` of
                      ``(n_seeds, n_levels)}``                      each level's rollouts
    stress            ``{(space, letter, kind, method):``           mean-over-time distance at the
                      ``(n_seeds,)}``                               kind's stress level
    stress_levels     ``{kind: float}``                             the stress levels
    data_spreads      ``{letter: float}``                           the same for the data
    seeds             ``{method: tuple}``                           the seeds stacked, in order
    ================= ============================================= ==================================
    """

    letters: tuple[str, ...]
    methods: tuple[str, ...]
    levels: dict[str, np.ndarray]
    seeds: dict[str, tuple[int, ...]]
    curves: dict[tuple[str, str, str, str], np.ndarray]
    examples: dict[tuple[str, str, str], np.ndarray]
    noise_free_paths: dict[tuple[str, str], np.ndarray] = field(default_factory=dict)
    spreads: dict[tuple[str, str, str], np.ndarray] = field(default_factory=dict)
    data_spreads: dict[str, float] = field(default_factory=dict)
    stress: dict[tuple[str, str, str, str], np.ndarray] = field(default_factory=dict)
    stress_levels: dict[str, float] = field(default_factory=dict)
    wall_time_s: float = 0.0                                  # summed job times
    records: list[dict] = field(default_factory=list, repr=False)


def _as_array(values: Any) -> np.ndarray:
    return np.array(values, dtype=np.float64)                # None (NaN in the job) -> nan


def collect_fig2(records: list[dict]) -> Fig2Results:
    """Stack the records of :func:`run_fig2_jobs` (any order) into :class:`Fig2Results`."""
    if not records:
        raise ValueError("no records to collect")
    first = records[0]["job"]
    params = dict((name, value) for name, value in first["params"])
    letter_names = tuple(params["letters"])
    by_method: dict[str, list[dict]] = {}
    for record in records:
        job = record["job"]
        if job["experiment"] != EXPERIMENT or job["method"] not in METHOD_HEADS:
            raise ValueError(f"record {record.get('key')} is not a {EXPERIMENT} job: {job}")
        if job["params"] != first["params"] or job["n_skills"] != first["n_skills"]:
            raise ValueError(f"records mix settings: {job['params']} vs {first['params']}")
        by_method.setdefault(job["method"], []).append(record)
    methods = tuple(method for method in METHOD_HEADS if method in by_method)
    levels = {kind: _as_array(records[0]["result"]["letters"][letter_names[0]]["levels"][kind])
              for kind in NOISE_KINDS}
    curves, examples, seeds, noise_free_paths, spreads, stress = {}, {}, {}, {}, {}, {}
    for method in methods:
        method_records = sorted(by_method[method], key=lambda record: record["job"]["seed"])
        seeds[method] = tuple(record["job"]["seed"] for record in method_records)
        if len(set(seeds[method])) != len(seeds[method]):
            raise ValueError(f"{method}: seeds repeated in the records: {seeds[method]}")
        for letter in letter_names:
            for kind in NOISE_KINDS:
                for space in SPACES:
                    curves[(space, letter, kind, method)] = np.stack(
                        [_as_array(record["result"]["letters"][letter]["curves"][space][kind])
                         for record in method_records])
                examples[(letter, kind, method)] = _as_array(
                    method_records[0]["result"]["letters"][letter]["examples"][kind])
                spreads[(letter, kind, method)] = np.stack(
                    [_as_array(record["result"]["letters"][letter]["spread"][kind])
                     for record in method_records])
                for space in SPACES:
                    stress[(space, letter, kind, method)] = _as_array(
                        [record["result"]["letters"][letter]["stress"][space][kind] for record in method_records])
            noise_free_paths[(letter, method)] = np.stack([      # level 0, first kept rollout
                _as_array(record["result"]["letters"][letter]["examples"][NOISE_KINDS[0]])[0, 0]
                for record in method_records])
    return Fig2Results(letters=letter_names, methods=methods, levels=levels, seeds=seeds,
                       curves=curves, examples=examples, noise_free_paths=noise_free_paths,
                       spreads=spreads, stress=stress,
                       stress_levels={kind: float(level) for kind, level in records[0]["result"]["letters"][
                           letter_names[0]]["stress_levels"].items()},
                       data_spreads={letter: float(records[0]["result"]["letters"][letter]["data_spread"])
                                     for letter in letter_names},
                       wall_time_s=float(sum(record.get("wall_time_s", 0.0) for record in records)),
                       records=list(records))


def path_length(positions: np.ndarray) -> np.ndarray:
    """Length of 3-D paths ``positions (..., T, 3)`` -> ``(...)``: the sum of step lengths."""
    positions = np.asarray(positions, dtype=np.float64)
    if positions.ndim < 2 or positions.shape[-1] != 3:
        raise ValueError(f"positions must have shape (..., T, 3), got {positions.shape}")
    return np.linalg.norm(np.diff(positions, axis=-2), axis=-1).sum(axis=-1)


def writing_extent(results: Fig2Results, sequences: letters.LetterSequences) -> list[dict[str, Any]]:
    """How well the noise-free rollouts write each letter, against the data (data units, 3-D).

    Per letter and head, over the model seeds' noise-free rollouts ``paths (S, T, 3)``:

    ====================== ==========================================================================
    column                 meaning
    ====================== ==========================================================================
    rollout_path_length    path length (sum of step lengths), mean over seeds; ``_min``/``_max``
    data_path_length       the data's mean path length
    path_length_ratio      ``rollout_path_length / data_path_length`` (mean over seeds of each ratio)
    position_error         mean over steps of ``|path_t - mean_data_t|``, mean over seeds (``_max``:
                           the worst seed), where ``mean_data_t`` is the data's per-step mean path
    data_spread            the same for the data's own samples: mean over samples and steps of
                           ``|x_t - mean_data_t|``; a rollout with ``position_error`` near it is
                           as close to the mean letter as a typical demonstration
    end_point_error        distance of the last state from the data's mean end point, mean over seeds
    ====================== ==========================================================================
    """
    rows = []
    for letter in results.letters:
        members = np.flatnonzero(sequences.labels == sequences.letter_key.index(letter))
        length = int(sequences.lengths[members].max())
        data_paths = sequences.positions[members, :length]
        data_length = float(path_length(data_paths).mean())
        mean_path = data_paths.mean(axis=0)                                  # (T, 3)
        data_spread = float(np.linalg.norm(data_paths - mean_path, axis=-1).mean())
        for method in results.methods:
            paths = results.noise_free_paths[(letter, method)]               # (S, T, 3)
            if paths.shape[1:] != mean_path.shape:
                raise ValueError(f"'{letter}' {method}: noise-free paths {paths.shape} do not cover the "
                                 f"data's {length} steps")
            lengths = path_length(paths)
            errors = np.linalg.norm(paths - mean_path, axis=-1).mean(axis=1)  # (S,)
            rows.append({"letter": letter, "method": method,
                         "rollout_path_length": float(lengths.mean()),
                         "rollout_path_length_min": float(lengths.min()),
                         "rollout_path_length_max": float(lengths.max()),
                         "data_path_length": data_length,
                         "path_length_ratio": float((lengths / data_length).mean()),
                         "position_error": float(errors.mean()),
                         "position_error_max": float(errors.max()),
                         "data_spread": data_spread,
                         "end_point_error": float(np.linalg.norm(paths[:, -1] - mean_path[-1], axis=-1).mean())})
    return rows


def _check_space(space: str) -> None:
    if space not in SPACES:
        raise ValueError(f"space must be one of {SPACES}, got {space!r}")


def curve_table(results: Fig2Results, space: str) -> list[dict[str, Any]]:
    """Long-form rows behind one figure: mean, std (ddof=1) and count over seeds, per step."""
    _check_space(space)
    rows = []
    for letter in results.letters:
        for kind in NOISE_KINDS:
            for method in results.methods:
                values = results.curves[(space, letter, kind, method)]      # (S, L, T)
                n_seeds = values.shape[0]
                mean = values.mean(axis=0)
                std = values.std(axis=0, ddof=1) if n_seeds > 1 else np.full_like(mean, np.nan)
                for level_index, level in enumerate(results.levels[kind]):
                    for step in range(values.shape[2]):
                        rows.append({
                            "space": space, "letter": letter, "noise_kind": kind,
                            "noise_level": float(level), "method": method, "step": step,
                            "mean": mean[level_index, step], "std": std[level_index, step],
                            "n_seeds": n_seeds})
    return rows


def mean_over_time(results: Fig2Results, space: str, letter: str, kind: str, method: str) -> np.ndarray:
    """``(n_seeds, n_levels)``: each model's Frechet distance averaged over the letter's steps."""
    return np.nanmean(results.curves[(space, letter, kind, method)], axis=2)


def compare_heads(results: Fig2Results, space: str, n_resamples: int = 10_000,
                  seed: int = 0) -> list[dict[str, Any]]:
    """PI against P per letter, noise kind and level (the paper's claim: PI lies below P).

    Per row: the mean-over-time distance of each head (mean over seeds), ``p_minus_pi``
    with a percentile bootstrap CI over seeds (:func:`latentpi_lite.core.metrics.bootstrap_difference`;
    positive = PI closer to the data), ``fraction_steps_pi_below`` (steps where PI's seed-mean
    curve is below P's) and ``verdict`` of the claim "P - PI > 0"
    (:func:`latentpi_lite.core.metrics.claim_verdict`). Needs >= 2 seeds per head.
    """
    _check_space(space)
    missing = [method for method in ("latent_pi", "latent_p") if method not in results.methods]
    if missing:
        raise ValueError(f"compare_heads needs both heads; missing {missing}")
    rows = []
    for letter in results.letters:
        for kind in NOISE_KINDS:
            pi_over_time = mean_over_time(results, space, letter, kind, "latent_pi")   # (S, L)
            p_over_time = mean_over_time(results, space, letter, kind, "latent_p")
            pi_curve = results.curves[(space, letter, kind, "latent_pi")].mean(axis=0)  # (L, T)
            p_curve = results.curves[(space, letter, kind, "latent_p")].mean(axis=0)
            for level_index, level in enumerate(results.levels[kind]):
                difference = metrics.bootstrap_difference(
                    p_over_time[:, level_index], pi_over_time[:, level_index],
                    n_resamples=n_resamples, seed=seed)
                valid = np.isfinite(pi_curve[level_index]) & np.isfinite(p_curve[level_index])
                rows.append({
                    "space": space, "letter": letter, "noise_kind": kind, "noise_level": float(level),
                    "pi_mean_over_time": float(pi_over_time[:, level_index].mean()),
                    "p_mean_over_time": float(p_over_time[:, level_index].mean()),
                    "p_minus_pi": difference["mean_diff"],
                    "ci_low": difference["ci_low"], "ci_high": difference["ci_high"],
                    "fraction_steps_pi_below": float(np.mean(
                        pi_curve[level_index][valid] < p_curve[level_index][valid])),
                    "verdict": metrics.claim_verdict(difference, direction="greater"),
                })
    return rows


def noise_growth(results: Fig2Results, space: str) -> list[dict[str, Any]]:
    """Per letter, kind and head: mean-over-time distance (mean over seeds) at each level.

    ``largest_over_zero`` is the ratio of the largest level's value to the zero level's.
    """
    rows = []
    for letter in results.letters:
        for kind in NOISE_KINDS:
            for method in results.methods:
                per_level = mean_over_time(results, space, letter, kind, method).mean(axis=0)
                rows.append({"space": space, "letter": letter, "noise_kind": kind, "method": method,
                             "by_level": per_level.tolist(),
                             "largest_over_zero": float(per_level[-1] / per_level[0])})
    return rows


def stress_growth(results: Fig2Results, space: str) -> list[dict[str, Any]]:
    """Per letter, kind and head: the mean-over-time distance (mean over seeds) without noise, at
    the grid's largest level and at the stress level, and ``stress_over_zero``, their ratio."""
    _check_space(space)
    rows = []
    for letter in results.letters:
        for kind in NOISE_KINDS:
            for method in results.methods:
                per_level = mean_over_time(results, space, letter, kind, method).mean(axis=0)
                stress = float(results.stress[(space, letter, kind, method)].mean())
                rows.append({"space": space, "letter": letter, "noise_kind": kind, "method": method,
                             "zero": float(per_level[0]), "largest_level": float(per_level[-1]),
                             "stress_level": results.stress_levels[kind], "stress": stress,
                             "stress_over_zero": stress / float(per_level[0])})
    return rows


def spread_growth(results: Fig2Results) -> list[dict[str, Any]]:
    """Per letter, kind and head: the rollouts' :func:`positional_spread` at each level (mean over
    seeds), beside the data's. Noise must raise it; the Frechet distance need not rise with it
    (its covariance term falls while the rollouts' spread is below the data's)."""
    rows = []
    for letter in results.letters:
        for kind in NOISE_KINDS:
            for method in results.methods:
                rows.append({"letter": letter, "noise_kind": kind, "method": method,
                             "by_level": results.spreads[(letter, kind, method)].mean(axis=0).tolist(),
                             "data_spread": results.data_spreads[letter]})
    return rows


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


def plot_fig2(results: Fig2Results, space: str = "latent"):
    """The figure: rows = noise kinds, columns = letters, one line per head and level.

    Lines are the mean over model seeds, shading mean +- std over seeds; darker = more noise.
    Log y axis: the levels span orders of magnitude. The first steps are near 0 by construction
    (rollouts and data all start at the origin), so the axis starts below the smallest value
    after step 5 instead of at those.
    """
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D

    _check_space(space)
    figure, axes = plt.subplots(len(NOISE_KINDS), len(results.letters),
                                figsize=(3.4 * len(results.letters), 5.6), squeeze=False,
                                sharex="col", sharey="row")
    for row, kind in enumerate(NOISE_KINDS):
        levels = results.levels[kind]
        shades = np.linspace(0.35, 0.95, len(levels))
        lowest = np.inf
        for column, letter in enumerate(results.letters):
            axis = axes[row, column]
            for method in results.methods:
                values = results.curves[(space, letter, kind, method)]       # (S, L, T)
                colour_map = plt.get_cmap(METHOD_COLOURS[method])
                steps = np.arange(values.shape[2])
                mean = values.mean(axis=0)
                later = mean[:, 5:]
                if np.any(later > 0):
                    lowest = min(lowest, float(np.min(later[later > 0])))
                for level_index in range(len(levels)):
                    colour = colour_map(shades[level_index])
                    axis.plot(steps, mean[level_index], color=colour, lw=1.2)
                    if values.shape[0] > 1:
                        std = values[:, level_index].std(axis=0, ddof=1)
                        low = np.maximum(mean[level_index] - std, mean[level_index] * 0.05)
                        axis.fill_between(steps, low, mean[level_index] + std, color=colour,
                                          alpha=0.18, lw=0)
            axis.set_yscale("log")
            axis.grid(alpha=0.3, which="both", lw=0.4)
            if row == 0:
                axis.set_title(f"letter '{letter}'")
            if row == len(NOISE_KINDS) - 1:
                axis.set_xlabel("time step")
            if column == 0:
                axis.set_ylabel(f"{kind} noise\nsquared Fréchet distance")
        if np.isfinite(lowest):
            axes[row, 0].set_ylim(bottom=lowest / 3)
        handles = [Line2D([], [], color=plt.get_cmap(METHOD_COLOURS[method])(0.8), lw=2,
                          label=METHOD_LABELS[method]) for method in results.methods]
        handles += [Line2D([], [], color=str(0.85 - 0.75 * shade), lw=1.5, label=f"σ = {level:g}")
                    for level, shade in zip(levels, shades)]
        axes[row, -1].legend(handles=handles, fontsize=7, loc="upper left", bbox_to_anchor=(1.02, 1.0),
                             title=f"{kind} noise", title_fontsize=7)
    n_seeds = ", ".join(f"{METHOD_LABELS[m]}: {len(s)}" for m, s in results.seeds.items())
    where = ("each model's latent space" if space == "latent"
             else "the shared 3-D position space (data units$^2$)")
    figure.suptitle(f"Fréchet distance of generated to training trajectories per step, in {where} "
                    f"(mean ± std over model seeds; {n_seeds})", fontsize=10)
    figure.tight_layout()
    return figure


def plot_data_letters(sequences: letters.LetterSequences, letter_names: tuple[str, ...] | None = None,
                      n_per_letter: int = 5):
    """x-y pen paths of the first ``n_per_letter`` samples of each letter, with the per-step mean.

    Only the x and y channels are drawn; the third state channel (pen force) is in the models'
    state and in the position-space Frechet distance but not in these pictures.
    """
    import matplotlib.pyplot as plt

    letter_names = tuple(letter_names) if letter_names is not None else sequences.letter_key
    figure, axes = plt.subplots(1, len(letter_names), figsize=(2.8 * len(letter_names), 2.8), squeeze=False)
    for axis, letter in zip(axes[0], letter_names):
        members = np.flatnonzero(sequences.labels == sequences.letter_key.index(letter))
        for member in members[:n_per_letter]:
            axis.plot(*sequences.positions[member, :sequences.lengths[member], :2].T, color="0.4", lw=0.8)
        length = int(sequences.lengths[members].max())
        mean_path = sequences.positions[members, :length, :2].mean(axis=0)
        axis.plot(*mean_path.T, color="tab:red", lw=1.4, ls="--", label="mean of all")
        axis.set_title(f"'{letter}': {len(members)} samples, {length} steps", fontsize=9)
        axis.set_aspect("equal", adjustable="datalim")
        axis.tick_params(labelsize=7)
    axes[0, 0].legend(fontsize=7)
    figure.tight_layout()
    return figure


def plot_letter_examples(results: Fig2Results, sequences: letters.LetterSequences,
                         n_data: int = 5, level_index: int = -1):
    """x-y pen paths: a few data samples per letter, then each head's rollouts.

    Columns: letters; rows: the data, then per head the zero-noise rollout (black) with
    ``N_EXAMPLE_ROLLOUTS`` rollouts at ``levels[kind][level_index]`` of each kind.
    """
    import matplotlib.pyplot as plt

    rows = 1 + len(results.methods)
    figure, axes = plt.subplots(rows, len(results.letters), figsize=(2.8 * len(results.letters), 2.6 * rows),
                                squeeze=False)
    for column, letter in enumerate(results.letters):
        label = sequences.letter_key.index(letter)
        members = np.flatnonzero(sequences.labels == label)[:n_data]
        axis = axes[0, column]
        for member in members:
            length = sequences.lengths[member]
            axis.plot(*sequences.positions[member, :length, :2].T, color="0.3", lw=1)
        axis.set_title(f"'{letter}': {len(members)} data samples", fontsize=9)
        for row, method in enumerate(results.methods, start=1):
            axis = axes[row, column]
            for kind, colour in zip(NOISE_KINDS, ("tab:green", "tab:red")):
                paths = results.examples[(letter, kind, method)]            # (L, K, T, 3)
                level = results.levels[kind][level_index]
                for k, path in enumerate(paths[level_index]):
                    axis.plot(path[:, 0], path[:, 1], color=colour, lw=0.8, alpha=0.7,
                              label=f"{kind} σ={level:g}" if k == 0 else None)
            zero = results.examples[(letter, NOISE_KINDS[0], method)][0, 0]
            axis.plot(zero[:, 0], zero[:, 1], color="black", lw=1.4, label="no noise")
            axis.set_title(f"{METHOD_LABELS[method]} (seed {results.seeds[method][0]})", fontsize=9)
            if column == 0:
                axis.legend(fontsize=6, loc="best")
    for axis in axes.flat:
        axis.set_aspect("equal", adjustable="datalim")
        axis.tick_params(labelsize=7)
    figure.tight_layout()
    return figure


def write_fig2_files(results: Fig2Results, command: str | None = None,
                     wall_time_s: float | None = None) -> list[Path]:
    """Both figures, the CSV behind each, a summary CSV (PI vs P) and ``fig2_writing_extent.csv``
    (:func:`writing_extent`: how well the noise-free rollouts write), all with provenance."""
    import matplotlib.pyplot as plt

    written = []
    extra = {"experiment": EXPERIMENT, "seeds": {m: list(s) for m, s in results.seeds.items()},
             "levels": {kind: results.levels[kind].tolist() for kind in NOISE_KINDS},
             "job_keys": sorted(record["key"] for record in results.records),
             "jobs_wall_time_s": round(results.wall_time_s, 3)}
    for space in SPACES:
        figure = plot_fig2(results, space)
        written.append(provenance.save_figure(figure, FIGURE_NAMES[space], command=command,
                                              wall_time_s=wall_time_s, **extra))
        plt.close(figure)
        csv_path = config.figures_dir() / FIGURE_NAMES[space].replace(".png", ".csv")
        provenance.atomic_write_text(csv_path, rows_to_csv(curve_table(results, space)))
        provenance.write_provenance(csv_path, command=command, wall_time_s=wall_time_s, **extra)
        written.append(csv_path)
    if all(len(results.seeds.get(method, ())) >= 2 for method in ("latent_pi", "latent_p")):
        summary = [row for space in SPACES for row in compare_heads(results, space)]
        summary_path = config.figures_dir() / "fig2_frechet_summary.csv"
        provenance.atomic_write_text(summary_path, rows_to_csv(summary))
        provenance.write_provenance(summary_path, command=command, wall_time_s=wall_time_s, **extra)
        written.append(summary_path)
    # Judged against the data the models were trained on (the same file, letters and scales).
    sequences = letters.to_padded_sequences(letters.load_character_trajectories(), results.letters)
    trained_on = sorted({record["result"]["data"]["sha256"] for record in results.records})
    if trained_on != [sequences.sha256]:
        raise ValueError(f"the letter data ({sequences.source}, sha256 {sequences.sha256}) is not what the "
                         f"models were trained on ({trained_on}); run the jobs again (run_fig2_jobs)")
    extent_path = config.figures_dir() / "fig2_writing_extent.csv"
    provenance.atomic_write_text(extent_path, rows_to_csv(writing_extent(results, sequences)))
    provenance.write_provenance(extent_path, command=command, wall_time_s=wall_time_s, **extra)
    written.append(extent_path)
    return written


def fig2(command: str | None = None, n_jobs: int | None = None, settings: Fig2Settings | None = None,
         progress: bool = True) -> list[Path]:
    """The ``reproduce`` stage: run (or read) the jobs, write Fig. 2's files, return their paths."""
    started = time.perf_counter()
    records = run_fig2_jobs(settings, n_jobs=n_jobs, progress=progress)
    results = collect_fig2(list(records))
    return write_fig2_files(results, command=command, wall_time_s=time.perf_counter() - started)
