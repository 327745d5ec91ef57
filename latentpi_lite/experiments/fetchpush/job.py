"""One FetchPush job: its settings, the demonstrations it reads, and what it computes.

:func:`run_fetchpush_job` trains one model (method, C, data fraction, seed) on the first
``round(fraction x n_train_demos)`` episodes of the cached training demonstrations (nested
subsets; the trainer holds out 10 % of them, seeded, for early stopping), measures its action
error on the separate validation demonstrations (:data:`fetchpush.VALIDATION_SEEDS`, never used
for selection), and rolls it out on the fixed test episodes (``fetchpush.DEFAULT_TEST_SEED``, the
same for every method) at every level of the noise grid. Table I reads the clean success rate,
Table II the robustness AUC (:func:`latentpi_lite.core.metrics.robustness_auc` over the grid).

The demonstrations are collected once per profile under ``config.results_dir() / "fetchpush_demos"``
(:func:`ensure_demonstrations`, written atomically); a job's key names them by content hash, with
the robot model (:func:`job_inputs`). Which jobs the tables list, and their keys, is
:mod:`latentpi_lite.experiments.fetchpush.tables`. Settings: :class:`FetchPushSettings`, picked per
profile by :func:`sweep_settings` (why each value: docs/decisions.md, 'Experiments').
"""

from __future__ import annotations

import dataclasses
import logging
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from latentpi_lite.core import schema
from latentpi_lite.core.model import ModelConfig
from latentpi_lite.core.train import TrainConfig
from latentpi_lite.experiments.fetchpush import protocol as protocol
from latentpi_lite.experiments import methods
from latentpi_lite.experiments.profiles import PROFILES, replace_fields, resolve
from latentpi_lite import config
from latentpi_lite.runner import sweep
from latentpi_lite.tasks import fetchpush

DEMOS_FOLDER = "fetchpush_demos"

logger = logging.getLogger(__name__)

#: The files a job reads, named in its ``inputs`` by content hash (:func:`job_inputs`).
INPUT_NAMES = ("train_demonstrations", "validation_demonstrations", "robot_model")



# --------------------------------------------------------------------------------------------
# Settings
# --------------------------------------------------------------------------------------------

def _count(value: Any) -> bool:
    return not isinstance(value, bool) and isinstance(value, (int, np.integer)) and value >= 1


@dataclass(frozen=True)
class FetchPushData:
    """The demonstrations a job trains on (successful scripted-expert episodes)."""

    n_train_demos: int = 3200              # episodes from TRAIN_SEEDS for training (= 100 % of the data)
    n_validation_demos: int = 50           # episodes from VALIDATION_SEEDS, for the held-out action error

    def __post_init__(self) -> None:
        for name in ("n_train_demos", "n_validation_demos"):
            if not _count(getattr(self, name)):
                raise ValueError(f"FetchPushData.{name} must be an int >= 1, got {getattr(self, name)!r}")


@dataclass(frozen=True)
class FetchPushEvaluation:
    """How a trained model is evaluated: test episodes at every level of an observation-noise grid.

    The noise at level ``s`` has std ``s x`` (the channel's std over the training demonstrations)
    on each channel whose training std exceeds :data:`fetchpush.NOISE_CHANNEL_FLOOR`, and none on
    the others (:func:`fetchpush.noise_channel_scale`; why: docs/decisions.md, 'FetchPush: the
    noise protocol'). Table III's cells also run a disturbance grid, which
    :func:`~.fetchpush_tables.table_job` puts in their params
    (:data:`.fetchpush_protocol.DISTURBANCE_PARAM`), not here, so the other cells' keys do not carry it.
    """

    n_test_episodes: int = 100                                  # per model and level (the paper's granularity)
    noise_levels: tuple[float, ...] = fetchpush.NOISE_LEVELS     # noise stds in training-std units, from 0

    def __post_init__(self) -> None:
        if not _count(self.n_test_episodes):
            raise ValueError(f"FetchPushEvaluation.n_test_episodes must be an int >= 1, got {self.n_test_episodes!r}")
        levels = tuple(float(level) for level in self.noise_levels)
        fetchpush._check_noise_levels(levels)                      # >= 2, increasing, from >= 0
        if levels[0] != 0.0:
            raise ValueError(f"noise_levels must start at 0 (the clean success of Table I), got {levels!r}")
        object.__setattr__(self, "noise_levels", levels)


def _full_model() -> ModelConfig:
    """The full profile's model: the head and C are set per job (:func:`model_config`)."""
    return ModelConfig(obs_dim=fetchpush.OBS_DIM, act_dim=fetchpush.ACTION_DIM, head="pi", n_skills=20,
                       latent_dim=16, integral_window=3, encoder_hidden=(256, 256), decoder_hidden=(256,),
                       action_std_floor=0.2, n_latent_samples=1, kl_latent_weight=1.0, action_weight=100.0,
                       window_reset_in_training=True, normalizer_std_floor=0.00316)


def _full_train() -> TrainConfig:
    """The full profile's optimiser and budget: the seed is set per job (:func:`train_config`)."""
    return TrainConfig(learning_rate=1e-3, batch_size=16, max_epochs=100_000, max_updates=FULL_UPDATES,
                       patience=100_000, select_by="action", ema_decay=0.999, device="auto")


#: Adam updates per model (training study: docs/decisions.md, 'Training study'): the full profile's
#: default, which each table job replaces by its method's budget (:data:`FULL_METHOD_UPDATES`);
#: the paper profile's is the studied plateau, the same for every method.
FULL_UPDATES = 6000
PAPER_UPDATES = 12000
#: The full profile's budget per method, by the training study's rule (the first checkpoint within
#: 3 points of the method's best seed mean over 1 k ... 12 k updates; figures/convergence.md).
FULL_METHOD_UPDATES: tuple[tuple[str, int], ...] = (("bc", 8000), ("mdn", 8000), ("latent_p", 6000),
                                                    ("latent_pi", 6000))


#: Model and training fields that are properties of a job, not of the settings (its method, C, seed)
#: or of where it runs (the device): left out of a job's params.
_PER_JOB = {"model": ("head", "n_skills"), "train": ("seed", "device")}


@dataclass(frozen=True)
class FetchPushSettings:
    """Everything besides (method, C, fraction, seed) that changes a job's result, in four parts.

    ``model``: a :class:`~latentpi_lite.core.model.ModelConfig` whose ``head`` and ``n_skills`` each
    job sets; ``train``: a :class:`~latentpi_lite.core.train.TrainConfig` whose ``seed`` each job
    sets; ``data``: the demonstrations; ``evaluation``: test episodes and the noise grid. A job's
    ``params`` are these parts flattened to dotted names (``"model.integral_window"``), less the
    fields its method does not read (:data:`latentpi_lite.experiments.methods.METHODS`), so changing
    one re-runs exactly the jobs that read it. Lengths in metres, actions in the env's [-1, 1]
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
    method_updates: tuple[tuple[str, int], ...] = FULL_METHOD_UPDATES

    def __post_init__(self) -> None:
        for name, kind in (("model", ModelConfig), ("train", TrainConfig), ("data", FetchPushData),
                           ("evaluation", FetchPushEvaluation)):
            if not isinstance(getattr(self, name), kind):
                raise ValueError(f"FetchPushSettings.{name} must be a {kind.__name__}, got {getattr(self, name)!r}")
        for name in ("n_seeds", "table_3_seeds"):
            if not _count(getattr(self, name)):
                raise ValueError(f"FetchPushSettings.{name} must be an int >= 1, got {getattr(self, name)!r}")
        if self.profile not in PROFILES:
            raise ValueError(f"FetchPushSettings.profile must be one of {PROFILES}, got {self.profile!r}")
        try:
            budgets = dict(self.method_updates)
        except (TypeError, ValueError):
            budgets = None
        if (budgets is None or len(budgets) != len(self.method_updates) or not set(budgets) <= set(methods.METHODS)
                or not all(_count(value) for value in budgets.values())):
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
        """The ``params`` of a ``method``'s jobs: :meth:`as_params` without the settings the method
        does not read (:attr:`methods.Method.unused_settings`), so changing e.g. the integral window
        re-runs the latent PI jobs only, and BC's cached results stay valid."""
        unused = set(methods.get(method).unused_settings)
        return {name: value for name, value in self.as_params().items() if name.split(".", 1)[1] not in unused}

    @classmethod
    def from_job(cls, job: sweep.Job) -> "FetchPushSettings":
        """The settings a job was made with (``n_seeds``: 1). Settings its method does not read are
        not in its params; they keep the class defaults (never read)."""
        values = dict(job.params)
        optional = {"train.threads"}               # a param only when not 1 (TrainConfig.to_dict)
        known = set(cls().as_params()) | optional
        unknown = set(values) - known
        unused = set(methods.METHODS[job.method].unused_settings) if job.method in methods.METHODS else set()
        missing = {name for name in known - set(values) - optional if name.split(".", 1)[1] not in unused}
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


def sweep_settings(profile: str, overrides: dict[str, Any] | None = None) -> FetchPushSettings:
    """The settings of ``profile`` ("quick", "full" or "paper"), with ``overrides`` (dotted names,
    e.g. ``{"model.integral_window": 5}``) on top.

    ``full``: 3 seeds per cell (75 jobs), each method at its budget in :data:`FULL_METHOD_UPDATES`,
    sized for about an hour on the project's 2-core machine with ``--jobs 2``; ``paper``: the
    paper's 5 seeds (125 jobs) at the training study's plateau, :data:`PAPER_UPDATES`. Why each value: docs/decisions.md,
    'Experiments' and 'Training study'.
    """
    return replace_fields(resolve(FetchPushSettings(), OVERRIDES, profile), overrides or {})


# --------------------------------------------------------------------------------------------
# Demonstrations (collected once per profile, cached as .npz)
# --------------------------------------------------------------------------------------------

def demonstrations_path(split: str, n_episodes: int) -> Path:
    """``<results_dir>/fetchpush_demos/<split>_<n>eps_v<format>.npz``; ``split`` is train or validation."""
    if split not in ("train", "validation"):
        raise ValueError(f"split must be 'train' or 'validation', got {split!r}")
    return config.results_dir() / DEMOS_FOLDER / f"{split}_{int(n_episodes)}eps_v{fetchpush.FORMAT_VERSION}.npz"


def _split_range(split: str) -> fetchpush.SeedRange:
    return fetchpush.TRAIN_SEEDS if split == "train" else fetchpush.VALIDATION_SEEDS


def ensure_demonstrations(settings: FetchPushSettings) -> dict[str, Path]:
    """Collect (first call) or check (later calls) the train and validation demonstration files.

    Train episodes come from env seeds ``TRAIN_SEEDS.start, ...``, validation ones from
    ``VALIDATION_SEEDS.start, ...`` (disjoint from each other and from the test seeds); collection is
    deterministic, so a deleted file comes back identical. A file that exists but cannot be read,
    or holds another number of episodes, is named in a warning and collected again. Returns
    ``{split: path}``.
    """
    paths = {}
    for split, n_episodes in (("train", settings.data.n_train_demos), ("validation", settings.data.n_validation_demos)):
        path = demonstrations_path(split, n_episodes)
        if path.exists():
            try:
                problem = None
                demos = fetchpush.load_demonstrations(path)
                if demos.n_episodes != n_episodes:
                    problem = f"{path}: holds {demos.n_episodes} episodes, expected {n_episodes}"
            except ValueError as error:
                problem = str(error)
            if problem is None:
                paths[split] = path
                continue
            logger.warning("collecting the %s demonstrations again: %s", split, problem)
        seed_range = _split_range(split)
        demos = fetchpush.collect_demonstrations(n_episodes, seed=seed_range.start, seed_range=seed_range)
        fetchpush.save_demonstrations(demos, path)
        paths[split] = path
    return paths


def demonstration_hash(path: Path) -> str:
    """:func:`fetchpush.demonstrations_sha256` of the file at ``path`` (ValueError naming it if unreadable)."""
    return fetchpush.demonstrations_sha256(fetchpush.load_demonstrations(path))


def job_inputs(settings: FetchPushSettings) -> dict[str, str | None]:
    """The content hashes of what the jobs of ``settings`` read (:data:`INPUT_NAMES`): the two
    demonstration files (``None`` for one not collected yet: such a job refuses to run) and the
    FetchPush robot model the evaluation simulates."""
    return {
        "train_demonstrations": sweep.input_hash(demonstrations_path("train", settings.data.n_train_demos),
                                                 demonstration_hash),
        "validation_demonstrations": sweep.input_hash(
            demonstrations_path("validation", settings.data.n_validation_demos), demonstration_hash),
        "robot_model": fetchpush.robot_model_sha256(),
    }


def check_job_inputs(job: sweep.Job, train: fetchpush.Demonstrations,
                     validation: fetchpush.Demonstrations) -> None:
    """ValueError unless the data a job is about to read is the data its key names."""
    found = {"train_demonstrations": fetchpush.demonstrations_sha256(train),
             "validation_demonstrations": fetchpush.demonstrations_sha256(validation),
             "robot_model": fetchpush.robot_model_sha256()}
    for name, digest in found.items():
        listed = job.input_hash(name)
        if listed != digest:
            raise ValueError(f"job {job!r}: its {name} changed since the job was listed (sha256 {listed} in "
                             f"its key, {digest} now); list the jobs again (table_jobs) after "
                             "ensure_demonstrations()")


def load_job_demonstrations(split: str, settings: FetchPushSettings) -> fetchpush.Demonstrations:
    """The cached demonstrations a job trains (``train``) or is checked (``validation``) on.

    Raises ValueError naming the file if it is missing (run :func:`ensure_demonstrations`) or
    unreadable, or if it holds another number of episodes than the settings say.
    """
    n_episodes = settings.data.n_train_demos if split == "train" else settings.data.n_validation_demos
    path = demonstrations_path(split, n_episodes)
    if not path.exists():
        raise ValueError(f"{path}: no such demonstration file; ensure_demonstrations() collects it")
    demos = fetchpush.load_demonstrations(path)
    if demos.n_episodes != n_episodes:
        raise ValueError(f"{path}: holds {demos.n_episodes} episodes, expected {n_episodes}")
    return demos


def n_episodes_for_fraction(data_fraction: float, n_train_demos: int) -> int:
    """``round(fraction x n)`` episodes, at least 1 (the first ones: fractions are nested)."""
    if not 0.0 < float(data_fraction) <= 1.0:
        raise ValueError(f"data_fraction must be in (0, 1], got {data_fraction!r}")
    return max(1, int(round(float(data_fraction) * n_train_demos)))


# --------------------------------------------------------------------------------------------
# One job: train, check, evaluate
# --------------------------------------------------------------------------------------------

def model_config(method: str, n_skills: int | None, settings: FetchPushSettings) -> ModelConfig:
    """The :class:`~latentpi_lite.core.model.ModelConfig` of a method's job: ``settings.model`` with
    the method's head and C (1 for BC, which has no skills); the action weight only for the heads
    that read it, the window restart in training only for latent PI."""
    method_entry = methods.get(method)
    return dataclasses.replace(
        settings.model, head=method_entry.head, n_skills=n_skills if n_skills is not None else 1,
        action_weight=settings.model.action_weight if method_entry.uses("action_weight") else 1.0,
        window_reset_in_training=settings.model.window_reset_in_training and method == "latent_pi")


def train_config(seed: int, settings: FetchPushSettings) -> TrainConfig:
    """The :class:`~latentpi_lite.core.train.TrainConfig` of a job: ``settings.train`` with its seed
    (device "auto": CUDA when available, else the CPU, one thread per job)."""
    return dataclasses.replace(settings.train, seed=seed)


def train_model(method: str, n_skills: int | None, data_fraction: float, seed: int,
                settings: FetchPushSettings, train: fetchpush.Demonstrations | None = None,
                snapshots: tuple[int, ...] = ()):
    """Train one model on the cached demonstrations (``train``: already loaded ones); returns the
    fitted :class:`Trainer` (with ``snapshots``: its parameters after those numbers of updates,
    :meth:`Trainer.fit`)."""
    from latentpi_lite.core.train import Trainer

    train = load_job_demonstrations("train", settings) if train is None else train
    demos = train.subset(np.arange(n_episodes_for_fraction(data_fraction, settings.data.n_train_demos)))
    obs, actions = demos.padded()                                  # (E, 50, 28), (E, 50, 3)
    mask = np.ones(obs.shape[:2], dtype=bool)
    config.set_seed(seed)
    trainer = Trainer(model_config(method, n_skills, settings), train_config(seed, settings))
    trainer.fit(obs, actions, mask, snapshots=snapshots)
    return trainer


def validation_action_error(trainer, validation: fetchpush.Demonstrations) -> float:
    """Mean squared action error per step (summed over dx, dy, dz) of the deployed policy's
    deterministic prediction (``model.predict``) on held-out expert episodes, actions clipped to
    [-1, 1] as the env clips them."""
    obs, actions = validation.padded()
    predicted = trainer.model.predict(obs)["action"].numpy()
    return float(np.mean(np.sum((np.clip(predicted, -1.0, 1.0) - actions) ** 2, axis=-1)))


def run_fetchpush_job(job: sweep.Job) -> dict:
    """Train, check and evaluate one model; the sweep runner caches what this returns.

    Returns (JSON-able): what :func:`.fetchpush_protocol.evaluate_policy` measures
    (``success_percent``, clean, Table I; ``robustness_auc``, Table II; the noise grid, its
    per-level success and the noise protocol's channels; ``disturbance_levels`` and
    ``disturbance_success_percent``, Table III, empty unless the job carries
    :data:`.fetchpush_protocol.DISTURBANCE_PARAM`; the clean episodes' outcomes), and
    ``validation_action_mse``, ``best_epoch``, ``n_epochs``, ``best_val_loss``,
    ``n_train_episodes``, ``train_wall_time_s``, ``eval_wall_time_s``, ``device`` and ``torch_threads``.
    """
    import torch

    if job.method not in methods.METHODS:
        raise ValueError(f"job.method must be one of {sorted(methods.METHODS)}, got {job.method!r}")
    settings_job, disturbance_grid = protocol.split_disturbances(job)
    settings = FetchPushSettings.from_job(settings_job)
    # jobs run one per core (--jobs N): one thread each, for the training's own count too
    with config.torch_threads(settings.train.threads):
        return _run_fetchpush_job(job, settings, disturbance_grid) | {"torch_threads": torch.get_num_threads()}


def _run_fetchpush_job(job: sweep.Job, settings: "FetchPushSettings", disturbance_grid: dict) -> dict:
    train = load_job_demonstrations("train", settings)
    validation = load_job_demonstrations("validation", settings)
    check_job_inputs(job, train, validation)
    started = time.perf_counter()
    trainer = train_model(job.method, job.n_skills, job.data_fraction, job.seed, settings, train)
    train_wall_time_s = time.perf_counter() - started
    trainer.model.cpu()        # the simulator steps on the CPU; B = 25 observations per call
    validation_mse = validation_action_error(trainer, validation)

    started = time.perf_counter()
    # the noise unit comes from all the training demonstrations: the same for every fraction
    evaluated = protocol.evaluate_policy(trainer.policy(), train.observations, settings.evaluation.noise_levels,
                                         settings.evaluation.n_test_episodes, disturbance_grid)
    eval_wall_time_s = time.perf_counter() - started
    history = trainer.history
    return evaluated | {
        "validation_action_mse": validation_mse,
        "best_epoch": history.best_epoch,
        "n_epochs": len(history.train_loss),
        "best_val_loss": history.best_val_loss,
        "n_train_episodes": history.n_train + history.n_val,
        "train_wall_time_s": train_wall_time_s,
        "eval_wall_time_s": eval_wall_time_s,
        "device": str(trainer.device),
    }


_COUNT = schema.Number(0, integer=True)
#: What :func:`run_fetchpush_job` returns (:mod:`latentpi_lite.core.schema`); checked on every read.
RESULT_SCHEMA = {
    "success_percent": schema.Number(0, 100),
    "robustness_auc": schema.Number(0, 100),
    "noise_levels": schema.Array(1, low=0),
    "success_percent_per_level": schema.Array(1, 0, 100),
    "clean_success": schema.ListOf(bool),
    "clean_final_distance_m": schema.Array(1, low=0),
    "test_seed": _COUNT,
    "validation_action_mse": schema.Number(0),
    "best_epoch": _COUNT,
    "n_epochs": schema.Number(1, integer=True),
    "best_val_loss": schema.Number(),
    "n_train_episodes": schema.Number(1, integer=True),
    "train_wall_time_s": schema.Number(0),
    "eval_wall_time_s": schema.Number(0),
    "device": str,
    "torch_threads": schema.Number(1, integer=True),
}


def check_fetchpush_result(fields: dict, result: dict) -> list[str]:
    """Problems of one job's result (a ``sweep.ResultCheck``): :data:`RESULT_SCHEMA`, then agreement
    with the job (its noise grid, test-episode count and training-set size) and within itself:
    every derived number recomputed from what the record holds (the clean success is the first
    level's and the per-episode outcomes' rate; ``robustness_auc`` is the area under the record's
    own per-level rates, :func:`.fetchpush_protocol.auc_problems`; every per-level and Table III
    rate is a whole number of successes in the job's test episodes; the kept epoch is one of the
    epochs run), then the noise protocol's and Table III's entries
    (:func:`.fetchpush_protocol.protocol_problems`)."""
    problems = schema.problems(result, RESULT_SCHEMA)
    if problems:
        return problems
    params = dict((name, value) for name, value in fields["params"])
    levels, per_level = result["noise_levels"], result["success_percent_per_level"]
    if levels != list(params["evaluation.noise_levels"]):
        problems.append(f"result.noise_levels {levels} differ from the job's {list(params['evaluation.noise_levels'])}")
    if len(per_level) != len(levels):
        problems.append(f"{len(per_level)} success rates for {len(levels)} noise levels")
    n_episodes = len(result["clean_success"])
    if n_episodes != params["evaluation.n_test_episodes"] or len(result["clean_final_distance_m"]) != n_episodes:
        problems.append(f"{n_episodes} clean episodes and {len(result['clean_final_distance_m'])} distances; "
                        f"the job runs {params['evaluation.n_test_episodes']}")
    elif abs(result["success_percent"] - 100 * sum(result["clean_success"]) / n_episodes) > 1e-6 or (
            per_level and per_level[0] != result["success_percent"]):
        problems.append(f"result.success_percent {result['success_percent']} is not the clean episodes' "
                        f"rate ({sum(result['clean_success'])} of {n_episodes}) or the first level's")
    if len(per_level) == len(levels):
        problems += protocol.auc_problems(result)
    n_test = params["evaluation.n_test_episodes"]
    problems += protocol.episode_rate_problems("result.success_percent_per_level", per_level, n_test)
    disturbed = result.get("disturbance_success_percent")
    if isinstance(disturbed, dict):
        for kind, rates in disturbed.items():
            if isinstance(rates, list) and all(isinstance(rate, (int, float)) for rate in rates):
                problems += protocol.episode_rate_problems(f"result.disturbance_success_percent.{kind}", rates, n_test)
    try:
        n_train = n_episodes_for_fraction(fields["data_fraction"], params["data.n_train_demos"])
    except (KeyError, TypeError, ValueError) as error:
        problems.append(f"the job's training-set size cannot be read from its fields ({error!r})")
        n_train = result["n_train_episodes"]
    if result["n_train_episodes"] != n_train:
        problems.append(f"result.n_train_episodes {result['n_train_episodes']} is not the job's "
                        f"{fields['data_fraction']:g} x {params['data.n_train_demos']} demonstrations ({n_train})")
    if result["best_epoch"] >= result["n_epochs"]:
        problems.append(f"result.best_epoch {result['best_epoch']} is not one of the {result['n_epochs']} epochs run")
    return problems + protocol.protocol_problems(params, result)
