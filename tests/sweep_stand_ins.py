"""Stand-ins shared by the cache, record, model-file, interrupt and claim tests: job functions and
data that are well formed and instant (what is under test is the cache, not the training), the
``workspace`` fixture, a tiny trainer, and ``CHILD_SWEEP``, the sweep those tests run in a child.

Imported as ``from sweep_stand_ins import ...`` (tests/ is on sys.path under pytest); a test module
that uses the ``workspace`` fixture imports it too.
"""

from __future__ import annotations

import textwrap
from pathlib import Path

import numpy as np
import pytest

from latentpi_lite.core.model_config import ModelConfig
from latentpi_lite.core.train import TrainConfig, Trainer
from latentpi_lite.experiments.fetchpush import job as fj
from latentpi_lite.tasks.fetchpush import (
    demonstrations as fetchpush_demos, env as fetchpush_env, expert as fetchpush_expert
)
from latentpi_lite.tasks.letters import files as letters_files

from fetchpush_tiny import TINY  # noqa: E402  (tests/ is on sys.path under pytest)

_REAL_LETTERS = letters_files.find_letters_file()      # the data file found before any test points elsewhere


def synthetic_demonstrations(n_episodes: int, offset: float = 0.0) -> fetchpush_demos.Demonstrations:
    """Well-formed demonstrations of random numbers (no simulator): what the cache keys read."""
    rng = np.random.default_rng(n_episodes)
    n_steps = n_episodes * fetchpush_env.EPISODE_STEPS
    names = fetchpush_expert.ExpertSettings.names()
    return fetchpush_demos.Demonstrations(
        observations=(rng.normal(size=(n_steps, fetchpush_env.OBS_DIM)) + offset).astype(np.float32),
        actions=rng.uniform(-1, 1, size=(n_steps, fetchpush_env.ACTION_DIM)).astype(np.float32),
        episode_ids=np.repeat(np.arange(n_episodes), fetchpush_env.EPISODE_STEPS),
        episode_starts=np.arange(n_episodes + 1) * fetchpush_env.EPISODE_STEPS,
        seeds=np.arange(n_episodes, dtype=np.int64), expert_settings=np.zeros((n_episodes, len(names))),
    )


def fake_fetchpush_job(job):
    """A well-formed FetchPush result for ``job`` (passes :func:`fj.check_fetchpush_result`)."""
    params = dict(job.params)
    n_episodes, levels = params["evaluation.n_test_episodes"], list(params["evaluation.noise_levels"])
    clean = [episode % 2 == 0 for episode in range(n_episodes)]
    success = 100.0 * sum(clean) / n_episodes
    return {"success_percent": success, "robustness_auc": success / 2, "noise_levels": levels,
            "success_percent_per_level": [success] + [0.0] * (len(levels) - 1), "clean_success": clean,
            "clean_final_distance_m": [0.01] * n_episodes, "test_seed": 0, "validation_action_mse": 0.5,
            "best_epoch": 0, "n_epochs": 1, "best_val_loss": 1.0, "n_train_episodes": 3,
            "train_wall_time_s": 0.1, "eval_wall_time_s": 0.1, "device": "cpu", "torch_threads": 1}


def echo_job(job):
    """The smallest well-formed result: ``{"seed": job.seed}``."""
    return {"seed": job.seed}


def write_scaled_letters(path: Path, factor: float) -> None:
    """A valid letter data file: the labelled half with every velocity times ``factor``."""
    import scipy.io

    contents = scipy.io.loadmat(_REAL_LETTERS)
    xtrain = contents["xtrain"].copy()
    for index in range(xtrain.shape[1]):
        xtrain[0, index] = xtrain[0, index] * factor
    path.parent.mkdir(parents=True, exist_ok=True)
    scipy.io.savemat(path, {"xtrain": xtrain, "ytrain": contents["ytrain"], "key": contents["key"]})


@pytest.fixture
def workspace(tmp_path, monkeypatch):
    """A results folder with tiny synthetic demonstrations, and a copy of the letter data."""
    results = tmp_path / "results"
    for split, n in (("train", TINY.data.n_train_demos), ("validation", TINY.data.n_validation_demos)):
        fetchpush_demos.save_demonstrations(synthetic_demonstrations(n), fj.demonstrations_path(split, n, results))
    letters_copy = tmp_path / "letters" / "letters.mat"           # a name with no pinned hash
    write_scaled_letters(letters_copy, 1.0)
    return results, letters_copy


def tiny_trainer(**model_overrides) -> Trainer:
    """A one-epoch trainer of a 4-in, 2-out model with 8-unit layers (seconds to fit or save)."""
    cfg = ModelConfig(obs_dim=4, act_dim=2, head="pi", latent_dim=3, n_skills=2, integral_window=2,
                      encoder_hidden=(8,), decoder_hidden=(8,), **model_overrides)
    return Trainer(cfg, TrainConfig(max_epochs=1, patience=1, batch_size=4, seed=0))


CHILD_SWEEP = textwrap.dedent("""
    import signal
    signal.signal(signal.SIGINT, signal.default_int_handler)   # as Python sets it, even if started with
    signal.signal(signal.SIGTERM, signal.SIG_DFL)              # these ignored (a background job's pytest)
    import argparse, contextlib, json, os, sys, time
    from pathlib import Path
    from latentpi_lite.runner import sweep
    from latentpi_lite.runner.backends import stop_workers_on_interrupt
    from latentpi_lite.runner.jobs import Job

    parser = argparse.ArgumentParser()
    parser.add_argument("folder", type=Path)                   # results in folder/results, marks in folder
    parser.add_argument("--experiment", required=True)
    parser.add_argument("--n-jobs", type=int, required=True)   # loky workers; 1: in this process
    parser.add_argument("--count", type=int, required=True)    # jobs of seeds 0 .. count - 1
    parser.add_argument("--sleep-s", type=float, required=True)  # each job's duration
    parser.add_argument("--started", choices=["pid", "seed"])  # a job touches started-<its pid or seed>
    parser.add_argument("--log-calls", action="store_true")    # a job appends "<seed> <pid>" to calls.log
    parser.add_argument("--ready")                             # touch ready-<READY>, then wait for the file go
    parser.add_argument("--stop-workers-on-interrupt", action="store_true")  # run inside that context
    args = parser.parse_args()

    def child_job(job):
        if args.started:
            (args.folder / f"started-{os.getpid() if args.started == 'pid' else job.seed}").touch()
        if args.log_calls:
            with open(args.folder / "calls.log", "a") as log:
                log.write(f"{job.seed} {os.getpid()}\\n")
        time.sleep(args.sleep_s)
        return {"seed_squared": job.seed ** 2}

    if args.ready is not None:
        (args.folder / f"ready-{args.ready}").touch()
        while not (args.folder / "go").exists():
            time.sleep(0.01)
    jobs = [Job(args.experiment, "toy", "m", None, 1.0, seed, "quick") for seed in range(args.count)]
    with stop_workers_on_interrupt() if args.stop_workers_on_interrupt else contextlib.nullcontext():
        records = sweep.run_jobs(jobs, child_job, results_dir=args.folder / "results", n_jobs=args.n_jobs,
                                 progress=False)
    print(json.dumps({"computed": records.n_computed, "by_others": records.n_by_other_runs,
                      "results": [record["result"] for record in records]}))
""")
"""``python -c CHILD_SWEEP FOLDER --experiment E --n-jobs N --count C --sleep-s S [options]``: a
sweep of C toy jobs, each sleeping S seconds and returning ``{"seed_squared": seed ** 2}``, that
prints ``{"computed", "by_others", "results"}`` as JSON when done. It restores the default SIGINT
and SIGTERM handlers first, so that it can be signalled even when started with them ignored."""
