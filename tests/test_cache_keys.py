"""Every input a job reads is in its cache key: the letter data, the FetchPush demonstrations, the
robot model and each experiment's CODE_VERSION, so that changing one recomputes exactly the jobs
that read it; a job run against other data than its key names raises; the letter model files the
UR5 pages load are named by their job key.

Job functions here are stand-ins (``sweep_stand_ins``) that return well-formed results instantly:
what is under test is the cache, not the training.
"""

from __future__ import annotations

import pytest

from latentpi_lite.runner import sweep
from latentpi_lite.tasks.fetchpush import demonstrations as fetchpush_demos, env as fetchpush_env
from latentpi_lite.experiments.fetchpush import tables as ef
from latentpi_lite.experiments.fetchpush import job as fj
from latentpi_lite.experiments.letters import figures as exl
from latentpi_lite.experiments.letters import settings as letters_settings
from latentpi_lite.experiments.letters import job as letters_job
from latentpi_lite.experiments.ur5 import pages as experiments_ur5

from fetchpush_tiny import TINY  # noqa: E402  (tests/ is on sys.path under pytest)
from sweep_stand_ins import echo_job, synthetic_demonstrations, write_scaled_letters
from sweep_stand_ins import workspace  # noqa: F401  (a fixture)


def test_each_input_recomputes_exactly_the_jobs_that_read_it(workspace, monkeypatch):
    """The letter data, the demonstrations, the robot model and each experiment's
    CODE_VERSION are in the key; changing one recomputes exactly the jobs that read it."""
    results, letters_copy = workspace
    fig2_settings = letters_settings.fig2_settings("quick")

    def run():
        jobs = exl.fig2_jobs(fig2_settings, letters_copy) + ef.table_jobs(TINY, results, ["table_1a"])
        return sweep.run_jobs(jobs, echo_job, results, progress=False)

    n_fig2, n_fetchpush = len(exl.fig2_jobs(fig2_settings, letters_copy)), len(ef.table_jobs(TINY, results, ["table_1a"]))
    assert (run().n_computed, run().n_computed) == (n_fig2 + n_fetchpush, 0)

    write_scaled_letters(letters_copy, 3.0)           # a valid file, velocities x 3
    again = run()
    assert (again.n_computed, again.n_cached) == (n_fig2, n_fetchpush)

    train_path = fj.demonstrations_path("train", TINY.data.n_train_demos, results)
    fetchpush_demos.save_demonstrations(synthetic_demonstrations(TINY.data.n_train_demos), train_path)
    assert run().n_computed == 0                      # the same episodes saved again: the same content
    fetchpush_demos.save_demonstrations(synthetic_demonstrations(TINY.data.n_train_demos, offset=1.0), train_path)
    again = run()
    assert (again.n_computed, again.n_cached) == (n_fetchpush, n_fig2)

    monkeypatch.setattr(fetchpush_env, "robot_model_sha256", lambda: "e" * 64)
    assert run().n_computed == n_fetchpush
    monkeypatch.setattr(exl, "CODE_VERSION", exl.CODE_VERSION + 1)
    assert run().n_computed == n_fig2
    monkeypatch.setattr(ef, "CODE_VERSION", ef.CODE_VERSION + 1)
    assert run().n_computed == n_fetchpush
    job = ef.table_jobs(TINY, results, ["table_1a"])[0]
    # a bumped, not yet registered version keys the jobs by the source (pipeline.code_versions)
    assert job.code_version.startswith(f"source-v{ef.CODE_VERSION}-") and job.input_hash("robot_model") == "e" * 64


def test_robot_model_hash_covers_the_simulated_files():
    """The FetchPush robot model's hash is over its scene, robot, meshes and textures."""
    digest = fetchpush_env.robot_model_sha256()
    assert len(digest) == 64 and digest == fetchpush_env.robot_model_sha256()
    assert {"fetch/push.xml", "fetch/robot.xml"} <= set(fetchpush_env.ROBOT_MODEL_FILES)


def test_jobs_refuse_data_other_than_their_key_names(workspace):
    """A job run against other data than it was listed with raises instead of caching."""
    results, letters_copy = workspace
    job = exl.fig2_jobs(letters_settings.fig2_settings("quick"), letters_copy)[0]
    write_scaled_letters(letters_copy, 3.0)
    with pytest.raises(ValueError, match="not the letter data this job was listed with"):
        letters_job.letter_job(job, results, letters_copy)
    job = ef.make_job("bc", None, 1.0, 0, TINY, fj.job_inputs(TINY, results))
    fetchpush_demos.save_demonstrations(synthetic_demonstrations(TINY.data.n_train_demos, offset=2.0),
                                  fj.demonstrations_path("train", TINY.data.n_train_demos, results))
    with pytest.raises(ValueError, match="train_demonstrations changed since the job was listed"):
        fj.run_fetchpush_job(job, results)


def test_the_letter_model_file_is_named_by_its_job_key(monkeypatch):
    """The letter models the UR5 pages load are named by Fig. 2's job key (settings, data hash, code version)."""
    settings = letters_settings.fig2_settings("quick")
    before = letters_job.letter_model_path(experiments_ur5.fig2_job(settings, "pi", 0), "/tmp")
    monkeypatch.setattr(exl, "CODE_VERSION", exl.CODE_VERSION + 1)
    assert letters_job.letter_model_path(experiments_ur5.fig2_job(settings, "pi", 0), "/tmp") != before
