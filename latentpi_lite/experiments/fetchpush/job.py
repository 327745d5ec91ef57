"""One FetchPush job: the demonstrations it reads, and what it computes.

:func:`run_fetchpush_job` trains one model (method, C, data fraction, seed) on the first
``round(fraction x n_train_demos)`` episodes of the cached training demonstrations (nested
subsets; the trainer holds out 10 % of them, seeded, for early stopping), measures its action
error on the separate validation demonstrations (:data:`fetchpush_env.VALIDATION_SEEDS`, never used
for selection), and rolls it out on the fixed test episodes (``fetchpush_env.DEFAULT_TEST_SEED``, the
same for every method) at every level of the noise grid. Table I reads the clean success rate,
Table II the robustness AUC (:func:`latentpi_lite.core.metrics.robustness_auc` over the grid).

The demonstrations are collected once per results cache, under ``<results_dir>/fetchpush_demos``
(:func:`ensure_demonstrations`, written atomically); a job's key names them by content hash, with
the robot model (:func:`job_inputs`). Which jobs the tables list, and their keys, is
:mod:`latentpi_lite.experiments.fetchpush.tables`. Its settings: a
:class:`~latentpi_lite.experiments.fetchpush.settings.FetchPushSettings`, picked per profile by
:func:`~latentpi_lite.experiments.fetchpush.settings.sweep_settings`.
"""

from __future__ import annotations

import functools
import logging
import os
import time
from pathlib import Path

import numpy as np

from latentpi_lite.core import schema
from latentpi_lite.core.model_config import ModelConfig
from latentpi_lite.core.train import TrainConfig
from latentpi_lite.experiments.fetchpush import protocol as protocol
from latentpi_lite.experiments.fetchpush import settings as fs
from latentpi_lite.experiments import methods
from latentpi_lite import config
from latentpi_lite.runner.jobs import Job, input_hash
from latentpi_lite.tasks.fetchpush import demonstrations as fetchpush_demos, env as fetchpush_env

DEMOS_FOLDER = "fetchpush_demos"

logger = logging.getLogger(__name__)

#: The files a job reads, named in its ``inputs`` by content hash (:func:`job_inputs`).
INPUT_NAMES = ("train_demonstrations", "validation_demonstrations", "robot_model")


# --------------------------------------------------------------------------------------------
# Demonstrations (collected once per profile, cached as .npz)
# --------------------------------------------------------------------------------------------

def demonstrations_path(split: str, n_episodes: int, results_dir: str | os.PathLike) -> Path:
    """``<results_dir>/fetchpush_demos/<split>_<n>eps_v<format>.npz``; ``split`` is train or validation."""
    if split not in ("train", "validation"):
        raise ValueError(f"split must be 'train' or 'validation', got {split!r}")
    return Path(results_dir) / DEMOS_FOLDER / f"{split}_{int(n_episodes)}eps_v{fetchpush_demos.FORMAT_VERSION}.npz"


def _split_range(split: str) -> fetchpush_env.SeedRange:
    return fetchpush_env.TRAIN_SEEDS if split == "train" else fetchpush_env.VALIDATION_SEEDS


def ensure_demonstrations(settings: fs.FetchPushSettings, results_dir: str | os.PathLike) -> dict[str, Path]:
    """Collect (first call) or check (later calls) the train and validation demonstration files.

    Train episodes come from env seeds ``TRAIN_SEEDS.start, ...``, validation ones from
    ``VALIDATION_SEEDS.start, ...`` (disjoint from each other and from the test seeds); collection is
    deterministic, so a deleted file comes back identical. A file that exists but cannot be read,
    or holds another number of episodes, is named in a warning and collected again. Returns
    ``{split: path}``.
    """
    paths = {}
    for split, n_episodes in (("train", settings.data.n_train_demos), ("validation", settings.data.n_validation_demos)):
        path = demonstrations_path(split, n_episodes, results_dir)
        if path.exists():
            try:
                problem = None
                demos = fetchpush_demos.load_demonstrations(path)
                if demos.n_episodes != n_episodes:
                    problem = f"{path}: holds {demos.n_episodes} episodes, expected {n_episodes}"
            except ValueError as error:
                problem = str(error)
            if problem is None:
                paths[split] = path
                continue
            logger.warning("collecting the %s demonstrations again: %s", split, problem)
        seed_range = _split_range(split)
        demos = fetchpush_demos.collect_demonstrations(n_episodes, seed=seed_range.start, seed_range=seed_range)
        fetchpush_demos.save_demonstrations(demos, path)
        paths[split] = path
    return paths


def demonstration_hash(path: Path) -> str:
    """:func:`fetchpush_demos.demonstrations_sha256` of the file at ``path`` (ValueError naming it if unreadable)."""
    return fetchpush_demos.demonstrations_sha256(fetchpush_demos.load_demonstrations(path))


def job_inputs(settings: fs.FetchPushSettings, results_dir: str | os.PathLike) -> dict[str, str | None]:
    """The content hashes of what the jobs of ``settings`` read (:data:`INPUT_NAMES`): the two
    demonstration files under ``results_dir`` (``None`` for one not collected yet: such a job
    refuses to run) and the FetchPush robot model the evaluation simulates."""
    return {
        "train_demonstrations": input_hash(demonstrations_path("train", settings.data.n_train_demos, results_dir),
                                                 demonstration_hash),
        "validation_demonstrations": input_hash(
            demonstrations_path("validation", settings.data.n_validation_demos, results_dir), demonstration_hash),
        "robot_model": fetchpush_env.robot_model_sha256(),
    }


def check_job_inputs(job: Job, train: fetchpush_demos.Demonstrations,
                     validation: fetchpush_demos.Demonstrations) -> None:
    """ValueError unless the data a job is about to read is the data its key names."""
    found = {"train_demonstrations": fetchpush_demos.demonstrations_sha256(train),
             "validation_demonstrations": fetchpush_demos.demonstrations_sha256(validation),
             "robot_model": fetchpush_env.robot_model_sha256()}
    for name, digest in found.items():
        listed = job.input_hash(name)
        if listed != digest:
            raise ValueError(f"job {job!r}: its {name} changed since the job was listed (sha256 {listed} in "
                             f"its key, {digest} now); list the jobs again (table_jobs) after "
                             "ensure_demonstrations()")


def load_job_demonstrations(split: str, settings: fs.FetchPushSettings,
                            results_dir: str | os.PathLike) -> fetchpush_demos.Demonstrations:
    """The cached demonstrations a job trains (``train``) or is checked (``validation``) on.

    Raises ValueError naming the file if it is missing (run :func:`ensure_demonstrations`) or
    unreadable, or if it holds another number of episodes than the settings say.
    """
    n_episodes = settings.data.n_train_demos if split == "train" else settings.data.n_validation_demos
    path = demonstrations_path(split, n_episodes, results_dir)
    if not path.exists():
        raise ValueError(f"{path}: no such demonstration file; ensure_demonstrations() collects it")
    demos = fetchpush_demos.load_demonstrations(path)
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

def model_config(method: str, n_skills: int | None, settings: fs.FetchPushSettings) -> ModelConfig:
    """The :class:`~latentpi_lite.core.model_config.ModelConfig` of a method's job, built by the
    method's registry entry from ``settings.model`` (:meth:`methods.Method.model_config`: its head
    and C, 1 for BC, which has no skills)."""
    return methods.get(method).model_config(settings.model, n_skills)


def train_config(method: str, seed: int, settings: fs.FetchPushSettings) -> TrainConfig:
    """The :class:`~latentpi_lite.core.train.TrainConfig` of a method's job, built by the method's
    registry entry from ``settings.train`` (:meth:`methods.Method.train_config`: with the job's
    seed; device "auto": CUDA when available, else the CPU, one thread per job)."""
    return methods.get(method).train_config(settings.train, seed)


def train_model(method: str, n_skills: int | None, data_fraction: float, seed: int,
                settings: fs.FetchPushSettings, train: fetchpush_demos.Demonstrations, snapshots: tuple[int, ...] = ()):
    """Train one model on the first episodes of the training demonstrations ``train``
    (:func:`load_job_demonstrations`); returns the fitted :class:`Trainer` (with ``snapshots``: its
    parameters after those numbers of updates, :meth:`Trainer.fit`)."""
    from latentpi_lite.core.train import Trainer

    demos = train.subset(np.arange(n_episodes_for_fraction(data_fraction, settings.data.n_train_demos)))
    obs, actions = demos.padded()                                  # (E, 50, 28), (E, 50, 3)
    mask = np.ones(obs.shape[:2], dtype=bool)
    config.set_seed(seed)
    trainer = Trainer(model_config(method, n_skills, settings), train_config(method, seed, settings))
    trainer.fit(obs, actions, mask, snapshots=snapshots)
    return trainer


def validation_action_error(trainer, validation: fetchpush_demos.Demonstrations) -> float:
    """Mean squared action error per step (summed over dx, dy, dz) of the deployed policy's
    deterministic prediction (``model.predict``) on held-out expert episodes, actions clipped to
    [-1, 1] as the env clips them."""
    obs, actions = validation.padded()
    predicted = trainer.model.predict(obs)["action"].numpy()
    return float(np.mean(np.sum((np.clip(predicted, -1.0, 1.0) - actions) ** 2, axis=-1)))


def run_fetchpush_job(job: Job, results_dir: str | os.PathLike) -> dict:
    """Train, check and evaluate one model on the demonstrations cached under ``results_dir``;
    the sweep runner caches what this returns (bind the folder:
    ``functools.partial(run_fetchpush_job, results_dir=...)``, :func:`job_function`).

    Returns (JSON-able): what :func:`~latentpi_lite.experiments.fetchpush.protocol.evaluate_policy` measures
    (``success_percent``, clean, Table I; ``robustness_auc``, Table II; the noise grid, its
    per-level success and the noise protocol's channels; ``disturbance_levels`` and
    ``disturbance_success_percent``, Table III, empty unless the job carries
    :data:`~latentpi_lite.experiments.fetchpush.protocol.DISTURBANCE_PARAM`; the clean episodes' outcomes), and
    ``validation_action_mse``, ``best_epoch``, ``n_epochs``, ``best_val_loss``,
    ``n_train_episodes``, ``train_wall_time_s``, ``eval_wall_time_s``, ``device`` and ``torch_threads``.
    """
    import torch

    if job.method not in methods.METHODS:
        raise ValueError(f"job.method must be one of {sorted(methods.METHODS)}, got {job.method!r}")
    settings_job, disturbance_grid = protocol.split_disturbances(job)
    settings = fs.FetchPushSettings.from_job(settings_job)
    # jobs run one per core (--jobs N): one thread each, for the training's own count too
    with config.torch_threads(settings.train.threads):
        return _run_fetchpush_job(job, settings, disturbance_grid, results_dir) | {"torch_threads": torch.get_num_threads()}


def _run_fetchpush_job(job: Job, settings: fs.FetchPushSettings, disturbance_grid: dict,
                       results_dir: str | os.PathLike) -> dict:
    train = load_job_demonstrations("train", settings, results_dir)
    validation = load_job_demonstrations("validation", settings, results_dir)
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


def job_function(results_dir: str | os.PathLike):
    """``run_fetchpush_job`` with its demonstrations folder bound: the picklable ``job_fn`` of
    :func:`latentpi_lite.runner.sweep.run_jobs` for the jobs listed under ``results_dir``."""
    return functools.partial(run_fetchpush_job, results_dir=Path(results_dir))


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
    """Problems of one job's result (a ``jobs.ResultCheck``): :data:`RESULT_SCHEMA`, then agreement
    with the job (its noise grid, test-episode count and training-set size) and within itself:
    every derived number recomputed from what the record holds (the clean success is the first
    level's and the per-episode outcomes' rate; ``robustness_auc`` is the area under the record's
    own per-level rates, :func:`~latentpi_lite.experiments.fetchpush.protocol.auc_problems`; every per-level and Table III
    rate is a whole number of successes in the job's test episodes; the kept epoch is one of the
    epochs run), then the noise protocol's and Table III's entries
    (:func:`~latentpi_lite.experiments.fetchpush.protocol.protocol_problems`)."""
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
