"""The FetchPush training study: how much data, which action weight, how many updates.

Three parts, run in this order by :func:`run_study` (each part's choice is made by a rule stated
here, in code, before the next part trains anything):

1. ``size`` -- BC alone (the paper reused [1]'s BC and MDN rows, so the unpublished data size is
   calibrated on a baseline, before any latent model is trained): BC trained on nested subsets of
   the first ``size_pool`` demonstrations; its plateau at each size (:func:`plateau`: the test
   success of the parameters early stopping keeps, by validation loss, over a long run) gives, for
   each candidate N, a BC row at 25 / 50 / 75 / 100 % of N. :func:`choose_n_demos` picks the N
   whose row is closest (root mean square) to the paper's Table Ib BC row.
2. ``weight`` -- latent P and latent PI (C = 20) at that N for each action weight lambda of
   ``action_weights``; :func:`choose_action_weight` picks the lambda with the highest mean success
   on *validation* rollouts (env seeds disjoint from the test episodes) over both heads and all
   seeds. Each job also measures how strongly each ELBO term pulls on the encoder
   (:func:`encoder_gradient_norms`), which is what the action weight rebalances.
3. ``curve`` -- BC, MDN (10), latent P (20), latent PI (20) at that N and lambda, success against
   Adam updates.

Every job trains one model for ``max(checkpoints)`` updates (no early stopping) and evaluates the
parameters after each checkpoint's number of updates on the test episodes (clean, the tables'
episodes) and on validation rollouts, with the held-out action error; it also evaluates the
parameters the trainer keeps (``TrainConfig.select_by``), so the selection rules can be compared
(:mod:`latentpi_lite.experiments.fetchpush.study_report`). Records are ordinary sweep records (cached, resumable, small JSON).
"""

from __future__ import annotations

import dataclasses
import functools
import math
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from latentpi_lite import config
from latentpi_lite.context import RunContext
from latentpi_lite.core import schema
from latentpi_lite.experiments.fetchpush import job as fj
from latentpi_lite.experiments.fetchpush import settings as fs
from latentpi_lite.experiments.fetchpush import study_settings as tss
from latentpi_lite.experiments import methods
from latentpi_lite.experiments import paper
from latentpi_lite.experiments.profiles import replace_fields
from latentpi_lite.runner import code_versions, sweep
from latentpi_lite.runner.jobs import Job, job_key
from latentpi_lite.tasks.fetchpush import env as fetchpush_env, evaluation as fetchpush_eval

EXPERIMENT = "training_study"
TASK = "fetchpush"
CODE_VERSION = 1
"""Part of every study job's key while the code is the registered one; bump by hand when
:func:`run_study_job` changes what it computes (:mod:`latentpi_lite.runner.code_versions`)."""
#: The module whose code (and what it imports) computes the study's jobs.
CODE_ROOTS = ("latentpi_lite.experiments.fetchpush.study",)

VARIANT_METHODS = (("latent_pi", 20),)
#: Validation rollouts start here: inside VALIDATION_SEEDS, past the validation demonstrations'
#: first seeds, disjoint from the test episodes (TEST_SEEDS).
VALIDATION_ROLLOUT_SEED = fetchpush_env.VALIDATION_SEEDS.start + 50_000
#: The curve part's methods and C (the paper's reported C).
CURVE_METHODS = tuple((name, method.reported_n_skills) for name, method in methods.METHODS.items())
WEIGHT_METHODS = (("latent_p", 20), ("latent_pi", 20))
#: The weight part's second arm (the cause test, :data:`~.study_settings.CAUSE_CHANGES`): latent P.
CAUSE_METHODS = (("latent_p", 20),)
#: The prefix of the study's own params in a job (``study.part``, ``study.checkpoints``, ...).
STUDY_PREFIX = "study."


# --------------------------------------------------------------------------------------------
# Jobs
# --------------------------------------------------------------------------------------------

def make_job(part: str, method: str, n_skills: int | None, data_fraction: float, seed: int,
             recipe: fs.FetchPushSettings, study: tss.StudySettings, inputs: dict,
             variant: str | None = None) -> Job:
    """One study job: ``recipe``'s job params plus the study's (``study.part``, checkpoints, rollouts)."""
    params = recipe.job_params(method) | {
        f"{STUDY_PREFIX}part": part, f"{STUDY_PREFIX}checkpoints": study.checkpoints_of(part, variant),
        f"{STUDY_PREFIX}n_validation_rollouts": study.n_validation_rollouts}
    return Job(experiment=EXPERIMENT, task=TASK, method=method, n_skills=n_skills,
                     data_fraction=float(data_fraction), seed=seed, profile=study.profile, params=params,
                     inputs=inputs,
                     code_version=code_versions.code_version(EXPERIMENT, CODE_VERSION, CODE_ROOTS))


def size_jobs(study: tss.StudySettings, results_dir: str | os.PathLike) -> list[Job]:
    """The size part's jobs (BC on nested fractions of the size pool), keyed by the demonstrations
    under ``results_dir``; so are the other parts'."""
    recipe = study.part_recipe("size")
    inputs = fj.job_inputs(recipe, results_dir)
    return [make_job("size", "bc", None, size / study.size_pool, seed, recipe, study, inputs)
            for size in study.sizes() for seed in range(study.size_seeds)]


def weight_jobs(study: tss.StudySettings, n_demos: int, results_dir: str | os.PathLike) -> list[Job]:
    jobs = []
    for weight in study.action_weights:
        recipe = study.part_recipe("weight", n_demos, weight)
        inputs = fj.job_inputs(recipe, results_dir)
        jobs += [make_job("weight", method, c, 1.0, seed, recipe, study, inputs)
                 for method, c in WEIGHT_METHODS for seed in range(study.n_seeds)]
    for weight in study.cause_action_weights:
        recipe = study.part_recipe("weight", n_demos, weight, cause=True)
        jobs += [make_job("weight", method, c, 1.0, seed, recipe, study, fj.job_inputs(recipe, results_dir))
                 for method, c in CAUSE_METHODS for seed in range(study.n_seeds)]
    return jobs


def curve_jobs(study: tss.StudySettings, n_demos: int, action_weight: float,
               results_dir: str | os.PathLike) -> list[Job]:
    recipe = study.part_recipe("curve", n_demos, action_weight)
    inputs = fj.job_inputs(recipe, results_dir)
    return [make_job("curve", method, c, 1.0, seed, recipe, study, inputs)
            for method, c in CURVE_METHODS for seed in range(study.n_seeds)]


def variant_jobs(study: tss.StudySettings, n_demos: int, action_weight: float,
                 results_dir: str | os.PathLike) -> list[Job]:
    jobs = []
    for variant in tss.VARIANTS:
        recipe = study.part_recipe("variant", n_demos, action_weight, variant)
        inputs = fj.job_inputs(recipe, results_dir)
        jobs += [make_job("variant", method, c, 1.0, seed, recipe, study, inputs, variant)
                 for method, c in VARIANT_METHODS for seed in range(study.n_seeds)]
    return jobs


def split_job(job: Job) -> tuple[fs.FetchPushSettings, dict[str, Any]]:
    """A study job's FetchPush settings and its study params (without the prefix)."""
    params = dict(job.params)
    study = {name[len(STUDY_PREFIX):]: value for name, value in params.items() if name.startswith(STUDY_PREFIX)}
    if set(study) != {"part", "checkpoints", "n_validation_rollouts"}:
        raise ValueError(f"job {job!r} is not a training-study job (study params {sorted(study)})")
    rest = tuple((n, v) for n, v in job.params if not n.startswith(STUDY_PREFIX))
    return fs.FetchPushSettings.from_job(dataclasses.replace(job, params=rest)), study


def encoder_gradient_norms(model, obs, actions, mask) -> dict[str, float]:
    """L2 norm of the gradient of each unweighted ELBO term (mean per valid step) with respect to
    the encoder's parameters, at the model's current parameters: ``{"reconstruction", "action",
    "kl_latent", "kl_skill"}`` (latent heads only). The action weight multiplies the action
    term's pull; their ratio says which term shapes the latent. Fixed noise seed 0."""
    import torch

    model.train()
    obs_t, actions_t, mask_t = (torch.as_tensor(a) for a in (obs, actions, mask))
    terms = model.elbo_terms(obs_t.float(), actions_t.float(), mask_t, generator=torch.Generator().manual_seed(0))
    n_valid = mask_t.sum().clamp(min=1)
    parameters = [p for p in model.encoder.parameters() if p.requires_grad]
    norms = {}
    for name in ("reconstruction", "action", "kl_latent", "kl_skill"):
        grads = torch.autograd.grad(terms[name].sum() / n_valid, parameters, retain_graph=True, allow_unused=True)
        norms[name] = float(torch.sqrt(sum((g.float() ** 2).sum() for g in grads if g is not None)))
    model.eval()
    return norms


def _evaluate(trainer, n_test: int, n_rollouts: int, validation) -> dict[str, float]:
    policy = trainer.policy()
    return {"test": fetchpush_eval.evaluate(policy, n_test, fetchpush_env.DEFAULT_TEST_SEED).success_percent,
            "rollout": fetchpush_eval.evaluate(policy, n_rollouts, VALIDATION_ROLLOUT_SEED).success_percent,
            "mse": fj.validation_action_error(trainer, validation)}


def _for_updates(settings: fs.FetchPushSettings, n_episodes: int, updates: int) -> tuple[fs.FetchPushSettings, int]:
    """``settings`` trained for at least ``updates`` Adam updates on ``n_episodes`` episodes (the
    epochs that take, no early stop before them), and the updates per epoch."""
    n_fit = n_episodes - (max(1, round(settings.train.val_fraction * n_episodes)) if n_episodes >= 2 else 0)
    per_epoch = math.ceil(n_fit / settings.train.batch_size)
    epochs = math.ceil(updates / per_epoch)
    return replace_fields(settings, {"train.max_epochs": epochs, "train.patience": epochs}), per_epoch


def _initial_gradient_norms(job: Job, settings: fs.FetchPushSettings, demos, probe, probe_mask) -> dict[str, float]:
    """:func:`encoder_gradient_norms` of the parameters ``train_model`` starts from (same seed), its
    observation normaliser fitted on ``demos`` as training fits it, on the validation ``probe``."""
    import torch

    from latentpi_lite.core.train import Trainer

    config.set_seed(job.seed)
    initial = Trainer(fj.model_config(job.method, job.n_skills, settings),
                      fj.train_config(job.method, job.seed, settings))
    demo_obs = torch.as_tensor(demos.padded()[0]).float()
    initial.model.normalizer.fit(demo_obs, torch.ones(demo_obs.shape[:2], dtype=torch.bool))
    return encoder_gradient_norms(initial.model, *probe, probe_mask)


def _evaluate_checkpoints(trainer, checkpoints: list[int], n_test: int, n_rollouts: int, validation):
    """Evaluate the kept parameters, then each checkpoint's raw and averaged snapshot
    (:func:`_evaluate`); returns ``({"numbers": kept's, "state": the kept state}, per_checkpoint,
    per_average)``. The model is left at the last snapshot evaluated."""
    kept_state = {name: tensor.clone() for name, tensor in trainer.model.state_dict().items()}
    kept = _evaluate(trainer, n_test, n_rollouts, validation)
    per_checkpoint, per_average = [], []
    for count in checkpoints:
        for states, out in ((trainer.snapshots, per_checkpoint), (trainer.ema_snapshots, per_average)):
            if count in states:
                trainer.model.load_state_dict(states[count])
                trainer.model.eval()
                out.append(_evaluate(trainer, n_test, n_rollouts, validation))
    return {"numbers": kept, "state": kept_state}, per_checkpoint, per_average


def run_study_job(job: Job, results_dir: str | os.PathLike) -> dict:
    """Train one model for ``max(checkpoints)`` updates and evaluate it at each checkpoint and at
    the trainer's kept epoch. Returns (JSON-able) per checkpoint ``test_success_percent``,
    ``validation_rollout_success_percent``, ``validation_action_mse``; the same three as
    ``kept_*`` with ``kept_update``; ``encoder_gradient_norms`` (``{"initial": ..., "final": ...}``,
    latent heads; empty otherwise); sizes and timings."""
    import torch

    settings, study = split_job(job)
    checkpoints = list(study["checkpoints"])
    torch.set_num_threads(settings.train.threads)   # the jobs train and evaluate on this count
    train = fj.load_job_demonstrations("train", settings, results_dir)
    validation = fj.load_job_demonstrations("validation", settings, results_dir)
    fj.check_job_inputs(job, train, validation)
    n_episodes = fj.n_episodes_for_fraction(job.data_fraction, settings.data.n_train_demos)
    settings, per_epoch = _for_updates(settings, n_episodes, checkpoints[-1])
    latent = methods.get(job.method).has_encoder
    probe = validation.subset(np.arange(min(32, validation.n_episodes))).padded()
    probe_mask = np.ones(probe[0].shape[:2], dtype=bool)
    gradient_norms: dict[str, dict[str, float]] = {}
    if latent:
        gradient_norms["initial"] = _initial_gradient_norms(job, settings, train.subset(np.arange(n_episodes)),
                                                            probe, probe_mask)

    started = time.perf_counter()
    trainer = fj.train_model(job.method, job.n_skills, job.data_fraction, job.seed, settings, train,
                             snapshots=checkpoints)
    train_wall_time_s = time.perf_counter() - started
    trainer.model.cpu()
    n_test, n_rollouts = settings.evaluation.n_test_episodes, int(study["n_validation_rollouts"])

    started = time.perf_counter()
    kept, per_checkpoint, per_average = _evaluate_checkpoints(trainer, checkpoints, n_test, n_rollouts, validation)
    if latent:
        gradient_norms["final"] = encoder_gradient_norms(trainer.model, *probe, probe_mask)
    trainer.model.load_state_dict(kept["state"])
    kept = kept["numbers"]
    history = trainer.history
    return {
        "part": study["part"],
        "checkpoints": checkpoints,
        "test_success_percent": [p["test"] for p in per_checkpoint],
        "validation_rollout_success_percent": [p["rollout"] for p in per_checkpoint],
        "validation_action_mse": [p["mse"] for p in per_checkpoint],
        # the parameter average's at each checkpoint (empty without train.ema_decay)
        "ema_test_success_percent": [p["test"] for p in per_average],
        "ema_validation_rollout_success_percent": [p["rollout"] for p in per_average],
        "ema_validation_action_mse": [p["mse"] for p in per_average],
        "kept_update": (history.best_epoch + 1) * per_epoch,
        "kept_test_success_percent": kept["test"],
        "kept_validation_rollout_success_percent": kept["rollout"],
        "kept_validation_action_mse": kept["mse"],
        "encoder_gradient_norms": gradient_norms,
        "n_train_episodes": n_episodes,
        "updates_per_epoch": per_epoch,
        "n_epochs": len(history.train_loss),
        "train_wall_time_s": train_wall_time_s,
        "seconds_per_update": train_wall_time_s / max(checkpoints[-1], 1),
        "eval_wall_time_s": time.perf_counter() - started,
        "precision": history.precision,
        "device": str(trainer.device),
    }


_PERCENTS = schema.Array(1, 0, 100)
RESULT_SCHEMA = {
    "part": str, "checkpoints": schema.Array(1, low=1), "test_success_percent": _PERCENTS,
    "validation_rollout_success_percent": _PERCENTS, "validation_action_mse": schema.Array(1, low=0),
    "ema_test_success_percent": schema.Array(1, 0, 100), "ema_validation_rollout_success_percent": schema.Array(1, 0, 100),
    "ema_validation_action_mse": schema.Array(1, low=0),
    "kept_update": schema.Number(0, integer=True), "kept_test_success_percent": schema.Number(0, 100),
    "kept_validation_rollout_success_percent": schema.Number(0, 100),
    "kept_validation_action_mse": schema.Number(0),
    "encoder_gradient_norms": schema.MapOf(schema.MapOf(schema.Number(0))),
    "n_train_episodes": schema.Number(1, integer=True), "updates_per_epoch": schema.Number(1, integer=True),
    "n_epochs": schema.Number(1, integer=True), "train_wall_time_s": schema.Number(0),
    "seconds_per_update": schema.Number(0), "eval_wall_time_s": schema.Number(0), "precision": str,
    "device": str,
}


def check_study_result(fields: dict, result: dict) -> list[str]:
    """Problems of one study result: the schema, one value per checkpoint the job lists, then the
    derived numbers recomputed (:func:`_derived_problems`)."""
    problems = schema.problems(result, RESULT_SCHEMA)
    if problems:
        return problems
    params = dict(fields["params"])
    wanted = list(params[f"{STUDY_PREFIX}checkpoints"])
    if result["checkpoints"] != wanted:
        problems.append(f"result.checkpoints {result['checkpoints']} differ from the job's {wanted}")
    for name in ("test_success_percent", "validation_rollout_success_percent", "validation_action_mse"):
        if len(result[name]) != len(wanted):
            problems.append(f"result.{name} has {len(result[name])} values for {len(wanted)} checkpoints")
    n_average = len(wanted) if params.get("train.ema_decay") else 0
    for name in ("ema_test_success_percent", "ema_validation_rollout_success_percent", "ema_validation_action_mse"):
        if len(result[name]) != n_average:
            problems.append(f"result.{name} has {len(result[name])} values; the job's average gives {n_average}")
    if result["part"] != params[f"{STUDY_PREFIX}part"]:
        problems.append(f"result.part {result['part']!r} is not the job's {params[f'{STUDY_PREFIX}part']!r}")
    return problems + _derived_problems(fields, params, result)


def _derived_problems(fields: dict, params: dict, result: dict) -> list[str]:
    """The numbers :func:`run_study_job` derives, recomputed from the job and the record:
    ``n_train_episodes`` (the job's fraction of its demonstrations), ``updates_per_epoch`` (the
    episodes left after the trainer's validation hold-out, per batch), ``seconds_per_update``
    (``train_wall_time_s`` over the last checkpoint), and ``kept_update`` (the end of one of the
    ``n_epochs`` epochs run)."""
    problems = []
    try:
        n_episodes = fj.n_episodes_for_fraction(fields["data_fraction"], params["data.n_train_demos"])
        n_fit = n_episodes - (max(1, round(params["train.val_fraction"] * n_episodes)) if n_episodes >= 2 else 0)
        per_epoch = math.ceil(n_fit / params["train.batch_size"])
    except (KeyError, TypeError, ValueError, ZeroDivisionError) as error:
        return [f"the job's training-set size and batch cannot be read from its fields ({error!r})"]
    if result["n_train_episodes"] != n_episodes:
        problems.append(f"result.n_train_episodes {result['n_train_episodes']} is not the job's {n_episodes}")
    if result["updates_per_epoch"] != per_epoch:
        problems.append(f"result.updates_per_epoch {result['updates_per_epoch']} is not the job's {per_epoch} "
                        f"({n_fit} training episodes in batches of {params['train.batch_size']})")
    seconds = result["train_wall_time_s"] / max(result["checkpoints"][-1], 1) if result["checkpoints"] else None
    if seconds is not None and not math.isclose(result["seconds_per_update"], seconds, rel_tol=1e-9, abs_tol=1e-12):
        problems.append(f"result.seconds_per_update {result['seconds_per_update']!r} is not train_wall_time_s / "
                        f"the last checkpoint ({seconds!r})")
    kept, step = result["kept_update"], result["updates_per_epoch"]
    if kept % step or not step <= kept <= result["n_epochs"] * step:
        problems.append(f"result.kept_update {kept} is not the end of one of the {result['n_epochs']} epochs "
                        f"of {step} updates")
    return problems


# --------------------------------------------------------------------------------------------
# The rules
# --------------------------------------------------------------------------------------------

def _result(records: list[dict], job: Job) -> dict:
    by_key = {record["key"]: record for record in records}
    key = job_key(job)
    if key not in by_key:
        raise ValueError(f"training study: no result for {job.method} seed {job.seed} "
                         f"({dict(job.params)[STUDY_PREFIX + 'part']} part); run it first")
    return by_key[key]["result"]


def plateau(result: dict) -> float:
    """A size-part run's plateau: the test success of the parameters the trainer keeps (the epoch
    of best validation loss over the whole run). Not the last checkpoints: at small sizes BC
    overfits, and its success falls again after a few thousand updates."""
    return float(result["kept_test_success_percent"])


def bc_sizes(study: tss.StudySettings, records: list[dict], results_dir: str | os.PathLike) -> dict[int, list[float]]:
    """``{size: [plateau per seed]}`` of the size part (its jobs listed under ``results_dir``)."""
    out: dict[int, list[float]] = {}
    for job in size_jobs(study, results_dir):
        size = fj.n_episodes_for_fraction(job.data_fraction, study.size_pool)
        out.setdefault(size, []).append(plateau(_result(records, job)))
    return out


def paper_bc_row() -> tuple[float, ...]:
    """The paper's Table Ib BC row (25, 50, 75, 100 % of the data), in %: the size rule's target,
    read from the paper's file (:mod:`latentpi_lite.experiments.paper`) when asked for."""
    row = paper.method_values("table_1b", "bc")
    return tuple(row[fraction][0] for fraction in tss.DATA_FRACTIONS)


def choose_n_demos(study: tss.StudySettings, records: list[dict],
                   results_dir: str | os.PathLike) -> tuple[int, dict[int, float]]:
    """The candidate N whose BC row (plateaus at 25 / 50 / 75 / 100 % of N, seed means) is closest
    to :func:`paper_bc_row` by root mean square; ties go to the smaller N. Returns N and
    ``{candidate: rms}``."""
    means = {size: float(np.mean(values)) for size, values in bc_sizes(study, records, results_dir).items()}
    distances = {}
    target = np.array(paper_bc_row())
    for n in study.n_demos_candidates:
        row = [means[fj.n_episodes_for_fraction(f, n)] for f in tss.DATA_FRACTIONS]
        distances[n] = float(np.sqrt(np.mean((np.array(row) - target) ** 2)))
    return min(distances, key=lambda n: (distances[n], n)), distances


def choose_action_weight(study: tss.StudySettings, records: list[dict], n_demos: int,
                         results_dir: str | os.PathLike) -> tuple[float, dict[float, float]]:
    """The lambda with the highest mean validation-rollout success at the last weight checkpoint,
    over latent P and latent PI and every seed; ties go to the smaller lambda. Returns it and
    ``{lambda: mean validation success}``."""
    scores: dict[float, list[float]] = {}
    floor = study.recipe.model.normalizer_std_floor
    for job in weight_jobs(study, n_demos, results_dir):
        if dict(job.params)["model.normalizer_std_floor"] != floor:
            continue                                         # the cause arm does not choose
        weight = float(dict(job.params)["model.action_weight"])
        scores.setdefault(weight, []).append(_result(records, job)["validation_rollout_success_percent"][-1])
    means = {weight: float(np.mean(values)) for weight, values in scores.items()}
    return max(means, key=lambda w: (means[w], -w)), means


@dataclass
class StudyResults:
    """What :func:`run_study` found: the choices and every record, by part."""

    n_demos: int
    n_demos_distances: dict[int, float]
    action_weight: float
    action_weight_scores: dict[float, float]
    records: dict[str, list[dict]]
    results_dir: Path                 # the cache the jobs were listed (keyed) and run under

    def all_records(self) -> list[dict]:
        return [record for part in tss.PARTS for record in self.records.get(part, [])]


def run_study(study: tss.StudySettings, ctx: RunContext, progress: bool = True,
              with_variants: bool = True) -> StudyResults:
    """The parts in order, each rule applied to the part before (cached in ``ctx``'s results
    folder, resumable). The jobs carry the study's own profile (``study.profile``: the full
    profile's study when the paper profile calls it)."""
    root = ctx.results_dir
    job_fn = functools.partial(run_study_job, results_dir=root)

    def run(recipe: fs.FetchPushSettings, make_jobs) -> list[dict]:
        fj.ensure_demonstrations(recipe, root)        # first: the jobs' keys name the files' hashes
        return list(sweep.run_jobs(make_jobs(), job_fn, progress=progress, check_result=check_study_result,
                                   **ctx.sweep_args()))

    records = {"size": run(study.part_recipe("size"), lambda: size_jobs(study, root))}
    n_demos, distances = choose_n_demos(study, records["size"], root)
    records["weight"] = run(study.part_recipe("weight", n_demos), lambda: weight_jobs(study, n_demos, root))
    weight, scores = choose_action_weight(study, records["weight"], n_demos, root)
    records["curve"] = run(study.part_recipe("curve", n_demos, weight),
                           lambda: curve_jobs(study, n_demos, weight, root))
    if with_variants:
        records["variant"] = run(study.part_recipe("curve", n_demos, weight),
                                 lambda: variant_jobs(study, n_demos, weight, root))
    return StudyResults(n_demos, distances, weight, scores, records, Path(root))
