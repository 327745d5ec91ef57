"""Fig. 2's settings: the letters, noise levels, rollouts, seeds and the letter model, per profile.

:class:`Fig2Settings` holds every setting of the Fig. 2 sweep; :data:`OVERRIDES` says how the
``quick`` profile differs from the full one, and :func:`fig2_settings` resolves a profile. What a
job does with them: :mod:`latentpi_lite.experiments.letters.job`. Why each value:
docs/decisions.md, 'Experiments' and 'Letters: training and legibility'.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

from latentpi_lite import validate
from latentpi_lite.core.model_config import ModelConfig
from latentpi_lite.core.train import TrainConfig
from latentpi_lite.experiments.letters import training as letters_training
from latentpi_lite.experiments.profiles import PROFILES, replace_fields, resolve
from latentpi_lite.runner.jobs import Job
from latentpi_lite.tasks.letters import reading as letters_reading

NOISE_KINDS = ("observation", "plant")


def _letter_model() -> ModelConfig:
    """The full profile's letter model (MLP + LSTM encoder); each job sets the head and the data's
    dimensions (:func:`~latentpi_lite.experiments.letters.job.letter_model_configs`)."""
    n_letters = len(letters_reading.PAPER_LETTERS)
    return ModelConfig(obs_dim=3 + n_letters, act_dim=3, head="pi",
                       latent_dim=16,              # d; the predecessor's 128 exceeds the 57-83 samples per letter
                       n_skills=10,                # C, the predecessor's letter model
                       integral_window=10,         # W (unpublished): 50 ms at 200 Hz, ~1/20 of a letter
                       encoder_hidden=(64, 64),    # MLP widths (predecessor: 256, 256)
                       decoder_hidden=(64,), use_lstm=True, lstm_hidden=64,
                       decoder_std_floor=0.01,     # floor on the decoder's position std (normalised units)
                       kl_latent_weight=0.1,       # beta on KL(q(z|o) || N(0, I)); 1 = the paper (a deviation)
                       window_reset_in_training=True,  # the window restarts at skill switches in the ELBO,
                                                       # as at deployment (a deviation from Sec. III-C)
                       categorical_obs_dims=n_letters)


def _letter_train() -> TrainConfig:
    """The full profile's optimiser and budget; each job sets its seed (why these: docs/decisions.md,
    'Letters: training and legibility')."""
    return TrainConfig(learning_rate=3e-3, batch_size=16,
                       max_epochs=200, patience=200,    # 3200 Adam updates, the whole cosine (no early stop)
                       schedule="cosine", warmup_fraction=0.05,
                       precision="fp32",                # bf16 gained 1.11x at batch 16 on this CPU
                       device="auto")


#: Fields each job sets itself (or derives from the data): left out of a job's params.
_PER_JOB = {"model": ("head", "obs_dim", "act_dim", "categorical_obs_dims"), "train": ("seed", "device")}


@dataclass(frozen=True)
class Fig2Settings:
    """Every setting of the Fig. 2 sweep. Sizes differ by profile (:func:`fig2_settings`).

    Noise levels are standard deviations in normalised units: a fraction of each channel's
    half-range (positions for observation noise, per-step displacements for plant noise; see
    :mod:`latentpi_lite.tasks.letters`). Level 0 is run once and is the first point of both rows.
    In data units (the four letters' scales): a pen step is ~1.1 units long and a letter spans ~40
    units; sigma_obs = 0.01 is (0.9, 0.58, 0.36) units on (x, y, force), about one pen step;
    sigma_plant = 0.1 adds (0.30, 0.32, 0.27) units per step.

    Each job also runs one *stress* level per kind (``observation_stress_level``,
    ``plant_stress_level``), where the noise must dominate any model's own bias. It is not drawn
    in Fig. 2; it checks that the distances grow with noise even where the grid's moderate levels
    first lower them (see :func:`latentpi_lite.experiments.letters.stats.stress_growth`).

    ``kl_latent_weight``, ``decoder_std_floor`` and the categorical letter code are the model
    settings that make the letters trainable on this budget; the first is a deviation from the
    paper's ELBO (all weights 1). At deployment the PI window restarts at every skill switch, as
    the paper says (``reset_window_on_switch``; each PI job also writes its noise-free letters the
    other way, a labelled ablation). Why these, the budget, schedule and selection rule, and the
    noise levels: docs/decisions.md, 'Experiments' and 'Letters: training and legibility'.
    """

    letters: tuple[str, ...] = letters_reading.PAPER_LETTERS
    observation_levels: tuple[float, ...] = (0.01, 0.03, 0.1)    # sigma_obs > 0, ~x3 apart
    plant_levels: tuple[float, ...] = (0.02, 0.05, 0.1)          # sigma_plant > 0, ~x2 apart
    n_rollouts: int = 64                      # N rollouts per letter and level (one batch per letter)
    seeds: tuple[int, ...] = (0, 1, 2, 3, 4)  # model seeds per head (also seed the rollout noise)
    model: ModelConfig = dataclasses.field(default_factory=_letter_model)   # head, obs dims: set per job
    train: TrainConfig = dataclasses.field(default_factory=_letter_train)   # seed: set per job
    letter_as_categorical: bool = True        # decode the letter one-hot as a categorical (predecessor)
    reset_window_on_switch: bool = True       # deployment: restart the PI window at skill switches (the
                                              # paper, Sec. I); False: the no-reset ablation
    selection: str = "rollout"                # which parameters are kept (experiments.letters.training)
    snapshot_every_epochs: int = 10           # candidates for selection="rollout": a copy every 10 epochs
    observation_stress_level: float = 1.0     # one more level per kind, off the figure: 10x the grid's
    plant_stress_level: float = 1.0           # largest (see the class docstring)
    profile: str = "full"                     # the profile these settings were resolved for (names the jobs)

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
        if not validate.is_count(self.n_rollouts, 2):
            raise ValueError(f"n_rollouts must be an int >= 2 (a covariance needs 2 samples), got {self.n_rollouts!r}")
        if not self.seeds or len(set(self.seeds)) != len(self.seeds) or any(
                not validate.is_count(s, 0) for s in self.seeds):
            raise ValueError(f"seeds must be distinct ints >= 0, got {self.seeds!r}")
        object.__setattr__(self, "letters", tuple(self.letters))
        object.__setattr__(self, "seeds", tuple(int(s) for s in self.seeds))
        if not isinstance(self.model, ModelConfig) or not self.model.use_lstm:
            raise ValueError(f"model must be a ModelConfig with use_lstm=True (the letter encoder), got {self.model!r}")
        if not isinstance(self.train, TrainConfig):
            raise ValueError(f"train must be a TrainConfig, got {self.train!r}")
        for name in ("letter_as_categorical", "reset_window_on_switch"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"{name} must be a bool, got {getattr(self, name)!r}")
        if self.selection not in letters_training.SELECTIONS:
            raise ValueError(f"selection must be one of {letters_training.SELECTIONS}, got {self.selection!r}")
        every = self.snapshot_every_epochs
        if not validate.is_count(every):
            raise ValueError(f"snapshot_every_epochs must be an int >= 1, got {every!r}")
        for kind in NOISE_KINDS:
            stress = getattr(self, f"{kind}_stress_level")
            largest = self.levels(kind)[-1]
            if not (isinstance(stress, (int, float)) and math.isfinite(stress) and stress > largest):
                raise ValueError(f"{kind}_stress_level must be a finite float above the grid's largest "
                                 f"level {largest}, got {stress!r}")
        if self.profile not in PROFILES:
            raise ValueError(f"Fig2Settings.profile must be one of {PROFILES}, got {self.profile!r}")

    def levels(self, kind: str) -> tuple[float, ...]:
        """The levels of one noise kind, zero first: ``(0.0, *observation_levels)``."""
        if kind not in NOISE_KINDS:
            raise ValueError(f"noise kind must be one of {NOISE_KINDS}, got {kind!r}")
        return (0.0, *(self.observation_levels if kind == "observation" else self.plant_levels))

    def job_params(self) -> dict[str, Any]:
        """What a job needs besides head and seed (all of it enters the cache key): this class's own
        fields and the model and training parts as dotted names (``"model.integral_window"``), less
        what each job sets itself (head, seed, the data's dimensions, the device)."""
        own = {name: getattr(self, name) for name in (
            "letters", "observation_levels", "plant_levels", "n_rollouts", "letter_as_categorical",
            "reset_window_on_switch", "observation_stress_level", "plant_stress_level", "selection",
            "snapshot_every_epochs")}
        parts = {"model": self.model.to_dict(), "train": self.train.to_dict()}
        for part, names in _PER_JOB.items():
            for name in names:
                parts[part].pop(name)
        return own | {f"{part}.{name}": value for part, fields in parts.items() for name, value in fields.items()}

    @classmethod
    def from_job(cls, job: Job) -> "Fig2Settings":
        """The settings one job was made with (its seed only)."""
        return replace_fields(cls(seeds=(job.seed,), profile=job.profile), dict(job.params))

    def stress_level(self, kind: str) -> float:
        """The off-figure stress level of one noise kind."""
        if kind not in NOISE_KINDS:
            raise ValueError(f"noise kind must be one of {NOISE_KINDS}, got {kind!r}")
        return float(getattr(self, f"{kind}_stress_level"))


#: Per profile, the fields that differ from the defaults (the full profile: 5 seeds per head, 64
#: rollouts per letter and level, 200 epochs of a 64-wide MLP + LSTM encoder). Quick: 16-wide
#: networks, 3 epochs, 2 seeds, 24 rollouts; the noise levels, model settings and every code path
#: are the same.
OVERRIDES = {
    "quick": {"profile": "quick", "n_rollouts": 24, "seeds": (0, 1), "model.encoder_hidden": (16, 16),
              "model.lstm_hidden": 16, "model.decoder_hidden": (16,), "train.max_epochs": 3, "train.patience": 3},
    "full": {},
}


def fig2_settings(profile: str, overrides: dict[str, Any] | None = None) -> Fig2Settings:
    """The settings of ``profile`` ("quick" or "full"); ``overrides`` replace single fields, dotted
    names for the parts (``{"train.max_epochs": 200}``)."""
    return replace_fields(resolve(Fig2Settings(), OVERRIDES, profile), overrides or {})
