"""The cache tells the truth: every input in a job's key, every record checked on read, files the
umask lets others read, nothing left running after SIGINT/SIGTERM/SIGKILL, types checked where
they enter, and concurrent runs that split the jobs.

Each test names the row of issue 18's table it covers. Job functions here are stand-ins that
return well-formed results instantly: what is under test is the cache, not the training.
"""

from __future__ import annotations

import io
import json
import logging
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import numpy as np
import psutil
import pytest
import torch

from latentpi_lite import config, provenance
from latentpi_lite.runner import sweep
from latentpi_lite.tasks import fetchpush, letters
from latentpi_lite.core import schema
from latentpi_lite.experiments.fetchpush import tables as ef
from latentpi_lite.experiments.fetchpush import job as fj
from latentpi_lite.experiments.letters import figures as exl
from latentpi_lite.experiments.letters import settings as letters_settings
from latentpi_lite.experiments.letters import job as letters_job
from latentpi_lite.experiments.ur5 import pages as experiments_ur5
from latentpi_lite.core.model import SwitchingSkillModel
from latentpi_lite.core.model_config import ModelConfig
from latentpi_lite.core.policy import SkillPolicy
from latentpi_lite.core.train import TrainConfig, Trainer

from fetchpush_tiny import TINY  # noqa: E402  (tests/ is on sys.path under pytest)


_REAL_LETTERS = letters.find_letters_file()      # the data file found before any test points elsewhere


def synthetic_demonstrations(n_episodes: int, offset: float = 0.0) -> fetchpush.Demonstrations:
    """Well-formed demonstrations of random numbers (no simulator): what the cache keys read."""
    rng = np.random.default_rng(n_episodes)
    n_steps = n_episodes * fetchpush.EPISODE_STEPS
    names = fetchpush.ExpertSettings.names()
    return fetchpush.Demonstrations(
        observations=(rng.normal(size=(n_steps, fetchpush.OBS_DIM)) + offset).astype(np.float32),
        actions=rng.uniform(-1, 1, size=(n_steps, fetchpush.ACTION_DIM)).astype(np.float32),
        episode_ids=np.repeat(np.arange(n_episodes), fetchpush.EPISODE_STEPS),
        episode_starts=np.arange(n_episodes + 1) * fetchpush.EPISODE_STEPS,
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
    return {"seed": job.seed, "experiment": job.experiment}


@pytest.fixture
def workspace(tmp_path, monkeypatch):
    """A results folder with tiny synthetic demonstrations, and a copy of the letter data."""
    results = tmp_path / "results"
    for split, n in (("train", TINY.data.n_train_demos), ("validation", TINY.data.n_validation_demos)):
        fetchpush.save_demonstrations(synthetic_demonstrations(n), fj.demonstrations_path(split, n, results))
    letters_copy = tmp_path / "letters" / "letters.mat"           # a name with no pinned hash
    write_scaled_letters(letters_copy, 1.0)
    monkeypatch.setenv(letters.LETTERS_PATH_ENV_VAR, str(letters_copy))
    return results, letters_copy


def write_scaled_letters(path: Path, factor: float) -> None:
    """A valid letter data file: the labelled half with every velocity times ``factor``."""
    import scipy.io

    contents = scipy.io.loadmat(_REAL_LETTERS)
    xtrain = contents["xtrain"].copy()
    for index in range(xtrain.shape[1]):
        xtrain[0, index] = xtrain[0, index] * factor
    path.parent.mkdir(parents=True, exist_ok=True)
    scipy.io.savemat(path, {"xtrain": xtrain, "ytrain": contents["ytrain"], "key": contents["key"]})


# ------------------------------------------------------------------ row 1: every input in the key

def test_each_input_recomputes_exactly_the_jobs_that_read_it(workspace, monkeypatch):
    """Row 1: the letter data, the demonstrations, the robot model and each experiment's
    CODE_VERSION are in the key; changing one recomputes exactly the jobs that read it."""
    results, letters_copy = workspace
    fig2_settings = letters_settings.fig2_settings("quick")

    def run():
        jobs = exl.fig2_jobs(fig2_settings) + ef.table_jobs(TINY, results, ["table_1a"])
        return sweep.run_jobs(jobs, echo_job, results, progress=False)

    n_fig2, n_fetchpush = len(exl.fig2_jobs(fig2_settings)), len(ef.table_jobs(TINY, results, ["table_1a"]))
    assert (run().n_computed, run().n_computed) == (n_fig2 + n_fetchpush, 0)

    write_scaled_letters(letters_copy, 3.0)           # a valid file, velocities x 3 (issue 18's probe)
    again = run()
    assert (again.n_computed, again.n_cached) == (n_fig2, n_fetchpush)

    train_path = fj.demonstrations_path("train", TINY.data.n_train_demos, results)
    fetchpush.save_demonstrations(synthetic_demonstrations(TINY.data.n_train_demos), train_path)
    assert run().n_computed == 0                      # the same episodes saved again: the same content
    fetchpush.save_demonstrations(synthetic_demonstrations(TINY.data.n_train_demos, offset=1.0), train_path)
    again = run()
    assert (again.n_computed, again.n_cached) == (n_fetchpush, n_fig2)

    monkeypatch.setattr(fetchpush, "robot_model_sha256", lambda: "e" * 64)
    assert run().n_computed == n_fetchpush
    monkeypatch.setattr(exl, "CODE_VERSION", exl.CODE_VERSION + 1)
    assert run().n_computed == n_fig2
    monkeypatch.setattr(ef, "CODE_VERSION", ef.CODE_VERSION + 1)
    assert run().n_computed == n_fetchpush
    job = ef.table_jobs(TINY, results, ["table_1a"])[0]
    # a bumped, not yet registered version keys the jobs by the source (pipeline.code_versions)
    assert job.code_version.startswith(f"source-v{ef.CODE_VERSION}-") and job.input_hash("robot_model") == "e" * 64


def test_robot_model_hash_covers_the_simulated_files():
    """Row 1: the FetchPush robot model's hash is over its scene, robot, meshes and textures."""
    digest = fetchpush.robot_model_sha256()
    assert len(digest) == 64 and digest == fetchpush.robot_model_sha256()
    assert {"fetch/push.xml", "fetch/robot.xml"} <= set(fetchpush.ROBOT_MODEL_FILES)


def test_jobs_refuse_data_other_than_their_key_names(workspace):
    """Row 1: a job run against other data than it was listed with raises instead of caching."""
    results, letters_copy = workspace
    job = exl.fig2_jobs(letters_settings.fig2_settings("quick"))[0]
    write_scaled_letters(letters_copy, 3.0)
    with pytest.raises(ValueError, match="not the letter data this job was listed with"):
        letters_job.letter_job(job, results)
    job = ef.make_job("bc", None, 1.0, 0, TINY, fj.job_inputs(TINY, results))
    fetchpush.save_demonstrations(synthetic_demonstrations(TINY.data.n_train_demos, offset=2.0),
                                  fj.demonstrations_path("train", TINY.data.n_train_demos, results))
    with pytest.raises(ValueError, match="train_demonstrations changed since the job was listed"):
        fj.run_fetchpush_job(job, results)


# ------------------------------------------------------------------ row 2: records checked on read

@pytest.mark.parametrize("bad_result, problem", [
    ({"foo": 1}, "lacks"), ("a string", "not a JSON object"),
    ("nan", "is nan, expected a number"), (999.0, r"outside \[0, 100\]"), (True, "expected a number"),
])
def test_a_bad_cached_result_is_logged_with_its_path_and_recomputed(workspace, caplog, bad_result, problem):
    """Row 2: a record with a valid wrapper and a bad result is named in the log and recomputed."""
    results, _ = workspace
    jobs = ef.table_jobs(TINY, results, ["table_1a"])[:2]
    first = sweep.run_jobs(jobs, fake_fetchpush_job, results, progress=False, check_result=fj.check_fetchpush_result)
    path = sweep.result_path(jobs[0], results)
    record = json.loads(path.read_text())
    if isinstance(bad_result, dict) or bad_result == "a string":
        record["result"] = bad_result
    else:
        record["result"]["success_percent"] = float(bad_result) if bad_result == "nan" else bad_result
    path.write_text(json.dumps(record))
    with caplog.at_level(logging.WARNING, logger=sweep.__name__):
        again = sweep.run_jobs(jobs, fake_fetchpush_job, results, progress=False, check_result=fj.check_fetchpush_result)
    assert (again.n_computed, again.n_cached) == (1, 1)
    assert str(path) in caplog.text and caplog.text.count("ignoring result file") == 1
    assert any(re.search(problem, message) for message in caplog.messages), caplog.text
    assert again[0]["result"] == first[0]["result"]
    path.write_text(json.dumps(record))
    with pytest.raises(ValueError, match=f"unreadable result file.*{path.name}"):
        sweep.load_results(results, ef.EXPERIMENT, check_result=fj.check_fetchpush_result)


def test_results_that_disagree_with_their_job_are_refused():
    """Row 2: beyond types and ranges: the job's noise grid and episode count, internal agreement."""
    job = ef.make_job("bc", None, 1.0, 0, TINY, inputs={name: None for name in fj.INPUT_NAMES})
    fields, good = sweep.job_fields(job), fake_fetchpush_job(job)
    assert fj.check_fetchpush_result(fields, good) == []
    cases = {"noise_levels": [0.0, 0.5], "clean_success": [True], "success_percent": 0.0,
             "success_percent_per_level": [50.0]}
    for name, value in cases.items():
        assert fj.check_fetchpush_result(fields, {**good, name: value}), name


def test_a_computed_result_that_fails_its_check_fails_the_job_and_is_not_cached(workspace):
    """Row 2: a job_fn returning an out-of-range result is a failed job, not a cached record."""
    results, _ = workspace
    jobs = ef.table_jobs(TINY, results, ["table_1a"])[:1]
    with pytest.raises(sweep.JobFailedError, match="fails its check.*outside"):
        sweep.run_jobs(jobs, out_of_range_job, results, progress=False, check_result=fj.check_fetchpush_result)
    assert not sweep.result_path(jobs[0], results).exists() and \
        not list(sweep.result_path(jobs[0], results).parent.glob("*.claim"))


def out_of_range_job(job):
    return {**fake_fetchpush_job(job), "success_percent": 499.5}


def letter_result(n_steps=4, letters_=("a",), sha="0" * 64, levels=(0.01,)):
    """A minimal well-formed Fig. 2 result (observation and plant levels both ``levels``)."""
    n_levels = 1 + len(levels)
    per_kind = lambda make: {kind: make() for kind in letters_settings.NOISE_KINDS}  # noqa: E731
    entry = {"n_steps": n_steps, "n_data_sequences": 5,
             "levels": per_kind(lambda: [0.0, *levels]),
             "curves": {space: per_kind(lambda: [[1.0] * n_steps] * n_levels) for space in letters_job.SPACES},
             "examples": per_kind(lambda: [[[[0.0, 0.0, 0.0]] * n_steps] * 2] * n_levels),
             "spread": per_kind(lambda: [0.5] * n_levels),
             "stress": {space: per_kind(lambda: 2.0) for space in letters_job.SPACES},
             "stress_levels": per_kind(lambda: 1.0), "data_spread": 1.0, "skills_used_zero_noise": [0, 2],
             "bias": {space: per_kind(lambda: [[0.5] * n_steps] * n_levels) for space in letters_job.SPACES}}
    return {"letters": {letter: entry for letter in letters_},
            "training": {"n_epochs": 3, "best_epoch": 2, "first_train_loss": 9.0, "last_train_loss": 3.0,
                         "best_val_loss": 3.5, "teacher_forced_action_mse": 0.1, "action_variance": 0.2,
                         "n_train": 9, "n_val": 1, "model_config": {}, "train_config": {},
                         "val_terms": {"elbo": [1.0, 2.0]},
                         "selection": {"rule": "rollout", "candidates": [{"n_misread": 0, "mean_shape_error": 1.0}]}},
            "window_ablation": {},
            "data": {"source": "test", "sha256": sha, "n_sequences": 10},
            "timings": {"train_s": 1.0}, "device": "cpu"}


def test_letter_results_are_checked_against_their_job():
    """Row 2: Fig. 2 records: letters, levels, data hash and array shapes must fit the job."""
    settings = letters_settings.fig2_settings("quick", {"letters": ("a",), "observation_levels": (0.01,), "plant_levels": (0.01,),
                                           "observation_stress_level": 1.0, "plant_stress_level": 1.0})
    job = sweep.Job(experiment=letters_job.EXPERIMENT, task="letters", method="latent_pi", n_skills=10,
                    data_fraction=1.0, seed=0, profile="quick", params=settings.job_params(),
                    inputs={"letters_data": "0" * 64})
    fields = json.loads(json.dumps(sweep.job_fields(job)))
    good = letter_result()
    assert letters_job.check_letter_result(fields, good) == []
    bad_curve = json.loads(json.dumps(good))
    bad_curve["letters"]["a"]["curves"]["latent"]["plant"][0] = [1.0]         # ragged
    bad_value = json.loads(json.dumps(good))
    bad_value["letters"]["a"]["curves"]["position"]["observation"][1][2] = "1.5"
    for bad, match in ((letter_result(letters_=("a", "m")), "letters"), (letter_result(sha="1" * 64), "sha256"),
                       (letter_result(levels=(0.02,)), "levels"), (bad_curve, "rectangular"),
                       (bad_value, "str where numbers belong"), ({**good, "letters": "a"}, "expected an object")):
        problems = letters_job.check_letter_result(fields, bad)
        assert problems and any(match in problem for problem in problems), (match, problems)


def test_schema_specs():
    """Row 2: the checker itself: bools are not numbers, NaN only where allowed, ragged lists caught."""
    assert schema.problems(True, schema.Number()) and schema.problems(1.5, schema.Number(integer=True))
    assert schema.problems(float("inf"), schema.Number()) and not schema.problems(None, schema.Number(none=True))
    assert not schema.problems([[1, 2.5], [None, 3]], schema.Array(2, none=True))
    assert schema.problems([[1, 2.5], [None, 3]], schema.Array(2))
    assert schema.problems([[1, 2], [3]], schema.Array(2)) and schema.problems([1, True], schema.Array(1))
    assert schema.problems([1, 2], schema.Array(1, shape=(3,)))
    assert schema.problems({"a": 1}, schema.MapOf(schema.Number(), keys=("a", "b")))
    assert schema.problems({"x": [1, "2"]}, {"x": schema.ListOf(schema.Number())}) == [
        "result.x[1] is str '2', expected a number"]


# ------------------------------------------------------------------ row 3: corrupt checkpoints

def tiny_trainer(**model_overrides) -> Trainer:
    cfg = ModelConfig(obs_dim=4, act_dim=2, head="pi", latent_dim=3, n_skills=2, integral_window=2,
                      encoder_hidden=(8,), decoder_hidden=(8,), **model_overrides)
    return Trainer(cfg, TrainConfig(max_epochs=1, patience=1, batch_size=4, seed=0))


@pytest.mark.parametrize("content", [b"", b"not a torch file", "truncate", "json"])
def test_unreadable_checkpoints_raise_naming_the_path(tmp_path, content):
    """Rows 3 and 9: Trainer.load of garbage or a truncated file names the path (a ValueError)."""
    path = tmp_path / "model.pt"
    if content == "truncate":
        tiny_trainer().save(path)
        path.write_bytes(path.read_bytes()[:200])
    elif content == "json":
        buffer = io.BytesIO()
        torch.save({"metadata_json": "{not json", "state_dict": {}}, buffer)
        path.write_bytes(buffer.getvalue())
    else:
        path.write_bytes(content)
    with pytest.raises(ValueError, match=str(path)):
        Trainer.load(path)


def test_a_truncated_letter_model_is_named_and_trained_again(tmp_path, caplog):
    """Row 3: a truncated Fig. 2 model (which the UR5 pages load) is reported with its path and retrained."""
    settings = letters_settings.fig2_settings("quick", {"train.max_epochs": 1, "train.patience": 1})
    sequences = experiments_ur5.letter_sequences()
    first = experiments_ur5.trained_letter_models(settings, tmp_path, sequences, heads=("p",))["p"]
    path = letters_job.letter_model_path(experiments_ur5.fig2_job(settings, "p", 0), tmp_path)
    assert path.is_file() and path.parent.parent == tmp_path / letters_job.EXPERIMENT
    path.write_bytes(path.read_bytes()[:1000])
    with caplog.at_level(logging.WARNING, logger=experiments_ur5.__name__):
        again = experiments_ur5.trained_letter_models(settings, tmp_path, sequences, heads=("p",))["p"]
    assert str(path) in caplog.text and "running Fig. 2's p job again" in caplog.text
    for name, value in first.model.state_dict().items():
        assert torch.equal(value, again.model.state_dict()[name]), name
    Trainer.load(path)                                              # the rebuilt file loads


def test_the_letter_model_file_is_named_by_its_job_key(monkeypatch):
    """Row 1 for the models the UR5 pages load: Fig. 2's job key (settings, data hash, code version)."""
    settings = letters_settings.fig2_settings("quick")
    before = letters_job.letter_model_path(experiments_ur5.fig2_job(settings, "pi", 0), "/tmp")
    monkeypatch.setattr(exl, "CODE_VERSION", exl.CODE_VERSION + 1)
    assert letters_job.letter_model_path(experiments_ur5.fig2_job(settings, "pi", 0), "/tmp") != before


# ------------------------------------------------------------------ row 4: file modes

@pytest.mark.parametrize("umask, mode", [(0o022, 0o644), (0o027, 0o640), (0o077, 0o600)])
def test_written_files_get_the_mode_the_umask_says(tmp_path, umask, mode):
    """Row 4: results, records, tables and models get ``0o666 & ~umask`` (not mkstemp's 0600)."""
    previous = os.umask(umask)
    try:
        assert provenance.current_umask() == umask
        written = [provenance.atomic_write_text(tmp_path / "table.md", "x"),
                   provenance.atomic_write_json(tmp_path / "table.md.provenance.json", {"a": 1}),
                   tiny_trainer().save(tmp_path / "model.pt"), tmp_path / "model.pt.json"]
        job = sweep.Job("modes", "toy", "m", None, 1.0, 0, "quick")
        sweep.run_jobs([job], echo_job, results_dir=tmp_path / "results", progress=False)
        written.append(sweep.result_path(job, tmp_path / "results"))
    finally:
        os.umask(previous)
    for path in written:
        assert path.stat().st_mode & 0o777 == mode, (path, oct(path.stat().st_mode))


# ------------------------------------------------------------------ row 5: nothing left running

INTERRUPTED_SWEEP = textwrap.dedent("""
    import os, signal, sys, time
    signal.signal(signal.SIGINT, signal.default_int_handler)   # as Python sets it, even if started with
    signal.signal(signal.SIGTERM, signal.SIG_DFL)              # these ignored (a background job's pytest)
    from pathlib import Path
    from latentpi_lite.runner import sweep

    def slow_job(job):
        (Path(sys.argv[1]) / f"started-{os.getpid()}").touch()
        time.sleep(300)
        return {"seed": job.seed}

    jobs = [sweep.Job("interrupted", "toy", "m", None, 1.0, seed, "quick") for seed in range(4)]
    with sweep.stop_workers_on_interrupt():
        sweep.run_jobs(jobs, slow_job, results_dir=Path(sys.argv[1]) / "results", n_jobs=2, progress=False)
""")


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT, signal.SIGKILL])
def test_no_worker_survives_a_signal_to_a_two_worker_run(tmp_path, signum):
    """Row 5: SIGTERM / SIGINT / SIGKILL of a 2-worker loky sweep leaves no process behind."""
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    run = subprocess.Popen([sys.executable, "-c", INTERRUPTED_SWEEP, str(tmp_path)], env=env,
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True)
    try:
        deadline = time.monotonic() + 120
        while len(list(tmp_path.glob("started-*"))) < 2:
            assert run.poll() is None, run.stderr.read().decode()[-3000:]
            assert time.monotonic() < deadline, "the two workers did not start"
            time.sleep(0.2)
        descendants = psutil.Process(run.pid).children(recursive=True)
        worker_pids = {int(path.name.split("-")[1]) for path in tmp_path.glob("started-*")}
        assert worker_pids <= {process.pid for process in descendants}
        run.send_signal(signum)
        run.wait(timeout=60)
        _, alive = psutil.wait_procs(descendants, timeout=30)
        assert not alive, f"still running after {signal.Signals(signum).name}: {alive}"
        assert run.returncode != 0
        if signum != signal.SIGKILL:
            assert "KeyboardInterrupt" in run.stderr.read().decode() or signum == signal.SIGTERM
    finally:
        if run.poll() is None:
            os.killpg(run.pid, signal.SIGKILL)
        for process in locals().get("descendants", []):
            if process.is_running():
                process.kill()


# ------------------------------------------------------------------ row 9: types at the edge

def test_non_numeric_observations_raise_value_errors():
    """Row 9: str / object / bool observations are refused by name, not with a torch TypeError."""
    trainer = tiny_trainer()
    actions, mask = np.zeros((2, 3, 2)), np.ones((2, 3), dtype=bool)
    for obs, match in ((np.full((2, 3, 4), "a"), "obs must hold numbers.*<U1"),
                       (np.empty((2, 3, 4), dtype=object), "obs must hold numbers.*object"),
                       (np.zeros((2, 3, 4), dtype=bool), "obs must hold numbers.*bool"),
                       ([[[1.0] * 4] * 3, [[1.0] * 4] * 2], "obs must be an array of numbers")):
        with pytest.raises(ValueError, match=match):
            trainer.fit(obs, actions, mask)
    with pytest.raises(ValueError, match="actions must hold numbers"):
        trainer.fit(np.zeros((2, 3, 4)), np.full((2, 3, 2), "x"), mask)
    policy = SkillPolicy(SwitchingSkillModel(trainer.model_config))
    policy.reset(2)
    with pytest.raises(ValueError, match="obs must hold numbers"):
        policy.act(np.array([["a"] * 4] * 2))
    with pytest.raises(ValueError, match="obs must hold numbers"):
        policy.model.predict(np.full((1, 3, 4), "a"))


@pytest.mark.parametrize("overrides, match", [
    (dict(use_lstm="no"), "use_lstm must be a bool, got 'no'"),
    (dict(use_lstm=1), "use_lstm must be a bool"),
    (dict(window_reset_in_training="yes"), "window_reset_in_training must be a bool"),
    (dict(encoder_hidden=8), r"encoder_hidden must be a tuple of layer widths .*got 8"),
    (dict(decoder_hidden="64"), "decoder_hidden must be a tuple"),
    (dict(action_std_floor=True), "action_std_floor"),
    (dict(head=3), "head must be one of"),
])
def test_model_config_checks_types(overrides, match):
    """Row 9: non-bool flags and non-sequence layer sizes are refused where they enter."""
    with pytest.raises(ValueError, match=match):
        ModelConfig(obs_dim=4, act_dim=2, **overrides)


def test_an_unavailable_device_names_itself_and_the_available_ones():
    """Row 9: device="cuda" without a GPU says which device and what is available."""
    missing = "cuda" if not torch.cuda.is_available() else f"cuda:{torch.cuda.device_count()}"
    with pytest.raises(ValueError, match=rf"device '{missing}' is not available.*available: cpu"):
        TrainConfig(device=missing)
    with pytest.raises(ValueError, match="not a torch device.*available: cpu"):
        TrainConfig(device="gpu")
    with pytest.raises(ValueError, match="device must be a string"):
        TrainConfig(device=0)
    with pytest.raises(ValueError, match="learning_rate"):
        TrainConfig(learning_rate="1e-3")
    with pytest.raises(ValueError, match="batch_size"):
        TrainConfig(batch_size=2.0)
    assert TrainConfig(device="cpu").resolved_device() == torch.device("cpu")


# ------------------------------------------------------------------ row 10: concurrent runs share work

CONCURRENT_SWEEP = textwrap.dedent("""
    import json, os, sys, time
    from pathlib import Path
    from latentpi_lite.runner import sweep

    def counted_job(job):
        with open(Path(sys.argv[1]) / "calls.log", "a") as log:
            log.write(f"{job.seed} {os.getpid()}\\n")
        time.sleep(0.4)
        return {"seed_squared": job.seed ** 2}

    folder = Path(sys.argv[1])
    (folder / f"ready-{sys.argv[2]}").touch()
    while not (folder / "go").exists():
        time.sleep(0.01)
    jobs = [sweep.Job("shared", "toy", "m", None, 1.0, seed, "quick") for seed in range(6)]
    records = sweep.run_jobs(jobs, counted_job, results_dir=folder / "results", n_jobs=1, progress=False)
    print(json.dumps({"computed": records.n_computed, "by_others": records.n_by_other_runs,
                      "results": [record["result"] for record in records]}))
""")


def test_two_runs_on_one_folder_split_the_jobs(tmp_path):
    """Row 10: two runs at once on one results folder compute each job once between them."""
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    runs = [subprocess.Popen([sys.executable, "-c", CONCURRENT_SWEEP, str(tmp_path), str(index)], env=env,
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for index in range(2)]
    deadline = time.monotonic() + 120
    while len(list(tmp_path.glob("ready-*"))) < 2 and time.monotonic() < deadline:
        time.sleep(0.05)
    (tmp_path / "go").touch()
    outputs = []
    for run in runs:
        stdout, stderr = run.communicate(timeout=180)
        assert run.returncode == 0, stderr[-3000:]
        outputs.append(json.loads(stdout.strip().splitlines()[-1]))
    calls = (tmp_path / "calls.log").read_text().split("\n")[:-1]
    assert sorted(int(line.split()[0]) for line in calls) == list(range(6))     # each job once
    assert sum(output["computed"] for output in outputs) == 6
    assert all(output["computed"] >= 1 for output in outputs), outputs          # both did some
    assert outputs[0]["results"] == outputs[1]["results"] == [{"seed_squared": s * s} for s in range(6)]
    assert not list((tmp_path / "results" / "shared").glob("*.claim"))


def write_claim(path: Path, pid: int, host: str, age_s: float = 0.0) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({"pid": pid, "host": host, "started_utc": "2026-01-01T00:00:00Z"}))
    if age_s:
        os.utime(path, (time.time() - age_s, time.time() - age_s))


def test_stale_claims_are_broken_and_live_ones_waited_for(tmp_path, caplog):
    """Row 10: a claim whose pid is gone on this host, or that is older than the timeout, is broken;
    a live one is waited for: its record is read, or the job computed here once the claim goes."""
    results = tmp_path / "results"
    jobs = [sweep.Job("claims", "toy", "m", None, 1.0, seed, "quick") for seed in range(4)]
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True,
                          text=True).stdout.strip()
    write_claim(sweep.claim_path(sweep.result_path(jobs[0], results)), int(dead), socket.gethostname())
    write_claim(sweep.claim_path(sweep.result_path(jobs[1], results)), 1, "another-host", age_s=120)
    with caplog.at_level(logging.WARNING, logger=sweep.__name__):
        first = sweep.run_jobs(jobs[:2], echo_job, results_dir=results, progress=False, claim_timeout_s=60)
    assert first.n_computed == 2 and caplog.text.count("breaking the stale claim") == 2
    assert "is not running" in caplog.text and "not refreshed for" in caplog.text

    # A live claim (this process, fresh): waited for; another "run" writes the record meanwhile.
    live = sweep.claim_path(sweep.result_path(jobs[2], results))
    write_claim(live, os.getpid(), socket.gethostname())
    elsewhere = tmp_path / "elsewhere"
    sweep.run_jobs([jobs[2]], echo_job, results_dir=elsewhere, progress=False)

    def finish_elsewhere():
        time.sleep(1.0)
        shutil.copyfile(sweep.result_path(jobs[2], elsewhere), sweep.result_path(jobs[2], results))
        live.unlink()

    threading.Thread(target=finish_elsewhere).start()
    waited = sweep.run_jobs([jobs[2]], echo_job, results_dir=results, progress=False)
    assert (waited.n_computed, waited.n_by_other_runs, waited.n_cached) == (0, 1, 1)
    assert "by another run" in waited.summary()

    # A live claim released without a record (that run failed): computed here.
    live = sweep.claim_path(sweep.result_path(jobs[3], results))
    write_claim(live, os.getpid(), socket.gethostname())
    threading.Timer(1.0, live.unlink).start()
    released = sweep.run_jobs([jobs[3]], echo_job, results_dir=results, progress=False)
    assert (released.n_computed, released.n_by_other_runs) == (1, 0)
    assert not list((results / "claims").glob("*.claim"))


def worker_pid(job):
    return {"pid": os.getpid()}


def test_sigterm_becomes_keyboard_interrupt_and_stops_the_loky_workers(tmp_path):
    """Row 5, the mechanism: inside stop_workers_on_interrupt (a reproduce stage) SIGTERM raises Terminated (a KeyboardInterrupt)
    instead of ending the process, and on it the loky workers are killed, not left idle."""
    jobs = [sweep.Job("workers", "toy", "m", None, 1.0, seed, "quick") for seed in range(4)]
    with pytest.raises(sweep.Terminated):
        with sweep.stop_workers_on_interrupt():
            records = sweep.run_jobs(jobs, worker_pid, results_dir=tmp_path, n_jobs=2, progress=False)
            workers = [psutil.Process(pid) for pid in {record["result"]["pid"] for record in records}]
            assert workers and all(worker.is_running() for worker in workers)   # idle, reusable
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(5)                                                     # the signal lands here
    _, alive = psutil.wait_procs(workers, timeout=20)
    assert not alive
    assert signal.getsignal(signal.SIGTERM) == signal.SIG_DFL                 # handler removed
