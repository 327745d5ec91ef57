"""The FetchPush tables' settings: what a job trains and evaluates with, per profile.

:class:`FetchPushSettings` holds everything besides (method, C, data fraction, seed) that changes
a job's result, in four parts (model, training, data, evaluation); :data:`OVERRIDES` says how the
``quick`` and ``paper`` profiles differ from the full one, and :func:`sweep_settings` resolves a
profile. What a job does with them: :mod:`latentpi_lite.experiments.fetchpush.job`. Why each
value: docs/decisions.md, 'Experiments' and 'Training study'.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

from latentpi_lite import validate
from latentpi_lite.core.model_config import ModelConfig
from latentpi_lite.core.train import TrainConfig
from latentpi_lite.experiments import methods
from latentpi_lite.experiments.fetchpush import calibrated
from latentpi_lite.experiments.profiles import PROFILES, replace_fields, resolve
from latentpi_lite.runner.jobs import Job
from latentpi_lite.tasks.fetchpush import env as fetchpush_env, evaluation as fetchpush_eval


@dataclass(frozen=True)
class FetchPushData:
    """The demonstrations a job trains on (successful scripted-expert episodes)."""

    #: episodes from TRAIN_SEEDS for training (= 100 % of the data): the training study's N (calibration data)
    n_train_demos: int = dataclasses.field(default_factory=lambda: calibrated.load().n_train_demos)
    n_validation_demos: int = 50           # episodes from VALIDATION_SEEDS, for the held-out action error

    def __post_init__(self) -> None:
        for name in ("n_train_demos", "n_validation_demos"):
            if not validate.is_count(getattr(self, name)):
                raise ValueError(f"FetchPushData.{name} must be an int >= 1, got {getattr(self, name)!r}")


@dataclass(frozen=True)
class FetchPushEvaluation:
    """How a trained model is evaluated: test episodes at every level of an observation-noise grid.

    The noise at level ``s`` has std ``s x`` (the channel's std over the training demonstrations)
    on each channel whose training std exceeds :data:`fetchpush_eval.NOISE_CHANNEL_FLOOR`, and none on
    the others (:func:`fetchpush_eval.noise_channel_scale`; why: docs/decisions.md, 'FetchPush: the
    noise protocol'). Table III's cells also run a disturbance grid, which
    :func:`~latentpi_lite.experiments.fetchpush.tables.table_job` puts in their params
    (:data:`~latentpi_lite.experiments.fetchpush.protocol.DISTURBANCE_PARAM`), not here, so the other cells' keys do not carry it.
    """

    n_test_episodes: int = 100                                  # per model and level (the paper's granularity)
    #: noise stds in training-std units, from 0: the noise_grid stage's grid (calibration data,
    #: :mod:`.calibrated`; the rule: :mod:`.calibration`)
    noise_levels: tuple[float, ...] = dataclasses.field(default_factory=lambda: calibrated.load().noise_levels)

    def __post_init__(self) -> None:
        if not validate.is_count(self.n_test_episodes):
            raise ValueError(f"FetchPushEvaluation.n_test_episodes must be an int >= 1, got {self.n_test_episodes!r}")
        levels = tuple(float(level) for level in self.noise_levels)
        fetchpush_eval.check_noise_levels(levels)                      # >= 2, increasing, from >= 0
        if levels[0] != 0.0:
            raise ValueError(f"noise_levels must start at 0 (the clean success of Table I), got {levels!r}")
        object.__setattr__(self, "noise_levels", levels)


def _full_model() -> ModelConfig:
    """The full profile's model: the head and C are set per job (:func:`~latentpi_lite.experiments.fetchpush.job.model_config`)."""
    return ModelConfig(obs_dim=fetchpush_env.OBS_DIM, act_dim=fetchpush_env.ACTION_DIM, head="pi", n_skills=20,
                       latent_dim=16, integral_window=3, encoder_hidden=(256, 256), decoder_hidden=(256,),
                       action_std_floor=0.2, n_latent_samples=1, kl_latent_weight=1.0,
                       action_weight=calibrated.load().action_weight,     # the training study's lambda
                       window_reset_in_training=True, normalizer_std_floor=0.00316)


def _full_train() -> TrainConfig:
    """The full profile's optimiser and budget: the seed is set per job (:func:`~latentpi_lite.experiments.fetchpush.job.train_config`)."""
    return TrainConfig(learning_rate=1e-3, batch_size=16, max_epochs=100_000, max_updates=FULL_UPDATES,
                       patience=100_000, select_by="action", ema_decay=0.999, device="auto")


#: Adam updates per model (training study: docs/decisions.md, 'Training study'): the full profile's
#: default, which each table job replaces by its method's budget (:data:`FULL_METHOD_UPDATES`).
#: The paper profile's is a protocol choice, not a calibrated value: one budget for every method,
#: the last checkpoint of the training study's curves (at or past every method's measured plateau).
FULL_UPDATES = 6000
PAPER_UPDATES = 12000
#: The full profile's budget per method, by the training study's rule (the first checkpoint within
#: 3 points of the method's best seed mean over 1 k ... 12 k updates; figures/convergence.md): the
#: package's calibration data (:mod:`.calibrated`, entry ``fetchpush.method_updates``).
FULL_METHOD_UPDATES: tuple[tuple[str, int], ...] = calibrated.load().method_updates


#: The parts of the settings every job reads whatever its method (all their fields are in its
#: params); of the model and training parts, a job's params hold what its method reads.
EVERY_JOB_READS = ("data", "evaluation")
#: Model and training fields that are properties of a job, not of the settings (its method, C, seed)
#: or of where it runs (the device): left out of a job's params.
_PER_JOB = {"model": ("head", "n_skills"), "train": ("seed", "device")}


@dataclass(frozen=True)
class FetchPushSettings:
    """Everything besides (method, C, fraction, seed) that changes a job's result, in four parts.

    ``model``: a :class:`~latentpi_lite.core.model_config.ModelConfig` whose ``head`` and ``n_skills`` each
    job sets; ``train``: a :class:`~latentpi_lite.core.train.TrainConfig` whose ``seed`` each job
    sets; ``data``: the demonstrations; ``evaluation``: test episodes and the noise grid. A job's
    ``params`` are these parts flattened to dotted names (``"model.integral_window"``): all of
    ``data`` and ``evaluation``, and of ``model`` and ``train`` the fields its method reads
    (:attr:`latentpi_lite.experiments.methods.Method.reads`), so changing one re-runs exactly the
    jobs that read it. Lengths in metres, actions in the env's [-1, 1]
    displacement units. Why each value: docs/decisions.md, 'Experiments'.
    """

    model: ModelConfig = dataclasses.field(default_factory=_full_model)
    train: TrainConfig = dataclasses.field(default_factory=_full_train)
    data: FetchPushData = dataclasses.field(default_factory=FetchPushData)
    evaluation: FetchPushEvaluation = dataclasses.field(default_factory=FetchPushEvaluation)
    n_seeds: int = 3                       # trained models per cell (seeds 0 .. n_seeds - 1); paper profile: 5
    table_3_seeds: int = 5                 # Table III's models per cell (seeds 0 ..; the first n_seeds are Table Ib's)
    profile: str = "full"                  # the profile these settings were resolved for (names the jobs)
    #: ((method, Adam updates), ...): the table jobs' train.max_updates per method (:meth:`for_method`);
    #: a method not listed keeps train.max_updates. Not in any job's params: a job carries the value it got.
    method_updates: tuple[tuple[str, int], ...] = dataclasses.field(
        default_factory=lambda: calibrated.load().method_updates)

    def __post_init__(self) -> None:
        for name, kind in (("model", ModelConfig), ("train", TrainConfig), ("data", FetchPushData),
                           ("evaluation", FetchPushEvaluation)):
            if not isinstance(getattr(self, name), kind):
                raise ValueError(f"FetchPushSettings.{name} must be a {kind.__name__}, got {getattr(self, name)!r}")
        for name in ("n_seeds", "table_3_seeds"):
            if not validate.is_count(getattr(self, name)):
                raise ValueError(f"FetchPushSettings.{name} must be an int >= 1, got {getattr(self, name)!r}")
        if self.profile not in PROFILES:
            raise ValueError(f"FetchPushSettings.profile must be one of {PROFILES}, got {self.profile!r}")
        try:
            budgets = dict(self.method_updates)
        except (TypeError, ValueError):
            budgets = None
        if (budgets is None or len(budgets) != len(self.method_updates) or not set(budgets) <= set(methods.METHODS)
                or not all(validate.is_count(value) for value in budgets.values())):
            raise ValueError("FetchPushSettings.method_updates must be distinct (method, updates >= 1) pairs of "
                             f"methods {sorted(methods.METHODS)}, got {self.method_updates!r}")
        object.__setattr__(self, "method_updates", tuple((name, int(value)) for name, value in self.method_updates))

    def budget_text(self) -> str:
        """What the table jobs train for, in words: ``"Adam updates per method: BC 8000, ..."``,
        ``"12000 Adam updates per model"`` or ``"40 epochs per model"``."""
        if self.method_updates:
            listed = ", ".join(f"{methods.get(name).label} {updates}" for name, updates in self.method_updates)
            return f"Adam updates per method: {listed}"
        if self.train.max_updates:
            return f"{self.train.max_updates} Adam updates per model"
        return f"{self.train.max_epochs} epochs per model"

    def for_method(self, method: str) -> "FetchPushSettings":
        """These settings with ``train.max_updates`` set to ``method``'s budget in :attr:`method_updates`
        (unchanged if it has none): what a table job of ``method`` trains with."""
        budget = dict(self.method_updates).get(methods.get(method).name)
        return self if budget is None else replace_fields(self, {"train.max_updates": budget})

    def parts(self) -> dict[str, dict[str, Any]]:
        """``{part: {field: value}}`` of the four parts, without the per-job fields."""
        values = {"model": self.model.to_dict(), "train": self.train.to_dict(),
                  "data": dataclasses.asdict(self.data), "evaluation": dataclasses.asdict(self.evaluation)}
        for part, names in _PER_JOB.items():
            for name in names:
                values[part].pop(name)
        return values

    def as_params(self) -> dict[str, Any]:
        """Every setting as ``{"part.field": value}`` (provenance; without ``n_seeds`` and ``profile``)."""
        return {f"{part}.{name}": value for part, fields in self.parts().items() for name, value in fields.items()}

    def job_params(self, method: str) -> dict[str, Any]:
        """The ``params`` of a ``method``'s jobs: of :meth:`as_params`, every data and evaluation
        setting (:data:`EVERY_JOB_READS`) and the model and training settings the method reads
        (:attr:`methods.Method.reads`), so changing e.g. the integral window re-runs the latent PI
        jobs only, and BC's cached results stay valid."""
        reads = set(methods.get(method).reads)
        return {name: value for name, value in self.as_params().items()
                if name.split(".", 1)[0] in EVERY_JOB_READS or name in reads}

    @classmethod
    def from_job(cls, job: Job) -> "FetchPushSettings":
        """The settings a job was made with (``n_seeds``: 1): exactly :meth:`job_params` of its
        method is expected. Settings its method does not read keep the class defaults (never read)."""
        values = dict(job.params)
        optional = {"train.threads"}               # a param only when not 1 (TrainConfig.to_dict)
        expected = set(cls().job_params(job.method))
        unknown = set(values) - expected - optional
        missing = expected - set(values)
        if missing or unknown:
            raise ValueError(f"job params do not describe FetchPushSettings: missing {sorted(missing)}, "
                             f"unknown {sorted(unknown)} in {job!r}")
        return replace_fields(cls(n_seeds=1, profile=job.profile), values)


#: Per profile, the fields that differ from the defaults (the full profile). ``quick`` is tiny (CI:
#: about half a second per job) but runs every code path: every cell, two seeds (so the std is
#: defined), two noise levels (so the AUC is defined).
OVERRIDES = {
    "quick": {"profile": "quick", "data.n_train_demos": 8, "data.n_validation_demos": 2, "n_seeds": 2, "table_3_seeds": 2,
              "train.max_epochs": 1, "train.patience": 1, "evaluation.n_test_episodes": 2,
              "evaluation.noise_levels": (0.0, 0.002)},
    "full": {},
    "paper": {"profile": "paper", "n_seeds": 5, "train.max_updates": PAPER_UPDATES, "method_updates": ()},
}


def calibrated_fields(calibration: calibrated.Calibration) -> dict[str, Any]:
    """The full profile's calibrated fields (dotted names) as ``calibration`` gives them."""
    return {"evaluation.noise_levels": calibration.noise_levels, "data.n_train_demos": calibration.n_train_demos,
            "model.action_weight": calibration.action_weight, "method_updates": calibration.method_updates}


def sweep_settings(profile: str, overrides: dict[str, Any] | None = None,
                   calibration_path=None) -> FetchPushSettings:
    """The settings of ``profile`` ("quick", "full" or "paper"), with ``overrides`` (dotted names,
    e.g. ``{"model.integral_window": 5}``) on top.

    ``full``: 3 seeds per cell (75 jobs), each method at its budget in :data:`FULL_METHOD_UPDATES`,
    sized for about an hour on the project's 2-core machine with ``--jobs 2``; ``paper``: the
    paper's 5 seeds (125 jobs) at the training study's plateau, :data:`PAPER_UPDATES`. Why each value: docs/decisions.md,
    'Experiments' and 'Training study'. The calibrated defaults (grid, N, lambda, budgets) come
    from the package's calibration file, or from ``calibration_path`` (:mod:`.calibrated`).
    """
    base = FetchPushSettings()
    if calibration_path is not None:
        base = replace_fields(base, calibrated_fields(calibrated.load(calibration_path)))
    return replace_fields(resolve(base, OVERRIDES, profile), overrides or {})
