"""One seed, one model: the thread count is a training setting, whoever starts the training.

A table job trains on one torch thread; a notebook calls the same ``train_model`` from a kernel
with the machine's default count. Both must give the same parameters, so the trainer sets the
count from its configuration (and restores the caller's), and the job records it.
"""

from __future__ import annotations

import dataclasses

import pytest
import torch

from latentpi_lite.core.train import TrainConfig
from latentpi_lite.experiments.fetchpush import job as fetchpush_job
from latentpi_lite.experiments.fetchpush import settings as fs
from latentpi_lite.experiments.fetchpush import tables as fetchpush_tables


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    return tmp_path_factory.mktemp("seeding_results")


@pytest.fixture(scope="module")
def quick_settings(results):
    settings = fs.sweep_settings("quick", {"train.max_epochs": 3, "train.patience": 3})
    fetchpush_job.ensure_demonstrations(settings, results)
    return settings


def _parameters(trainer) -> dict[str, torch.Tensor]:
    return {name: tensor.detach().clone() for name, tensor in trainer.model.state_dict().items()}


def test_the_notebook_path_and_the_job_path_train_the_same_model(quick_settings, results):
    train = fetchpush_job.load_job_demonstrations("train", quick_settings, results)
    before = torch.get_num_threads()
    try:
        torch.set_num_threads(2)                               # a notebook kernel on a 2-core machine
        notebook = fetchpush_job.train_model("latent_pi", 5, 1.0, 0, quick_settings, train)
        assert torch.get_num_threads() == 2                    # the caller's count is restored
        assert notebook.history.threads == 1                   # ... and the training ran on the config's
        job = fetchpush_tables.table_job("latent_pi", 5, 1.0, 0, quick_settings,
                                         fetchpush_job.job_inputs(quick_settings, results))
        record = fetchpush_job.run_fetchpush_job(job, results)  # what a sweep worker runs
        assert torch.get_num_threads() == 2
        torch.set_num_threads(1)
        job_path = fetchpush_job.train_model("latent_pi", 5, 1.0, 0, quick_settings, train)
    finally:
        torch.set_num_threads(before)
    assert record["torch_threads"] == 1
    assert record["best_val_loss"] == notebook.history.best_val_loss
    notebook_params, job_params = _parameters(notebook), _parameters(job_path)
    assert notebook_params.keys() == job_params.keys()
    for name in notebook_params:
        assert torch.equal(notebook_params[name], job_params[name]), name


def test_the_thread_count_is_checked_recorded_and_keyed_only_when_not_one(quick_settings):
    with pytest.raises(ValueError, match="threads"):
        TrainConfig(threads=0)
    assert "threads" not in TrainConfig().to_dict()            # the committed keys predate the setting
    assert TrainConfig(threads=2).to_dict()["threads"] == 2
    assert TrainConfig.from_dict(TrainConfig(threads=2).to_dict()).threads == 2
    one = fetchpush_tables.make_job("bc", None, 0.5, 0, quick_settings, {})
    two_settings = dataclasses.replace(quick_settings, train=dataclasses.replace(quick_settings.train, threads=2))
    two = fetchpush_tables.make_job("bc", None, 0.5, 0, two_settings, {})
    assert "train.threads" not in dict(one.params) and dict(two.params)["train.threads"] == 2
    assert fs.FetchPushSettings.from_job(two).train.threads == 2
    assert fs.FetchPushSettings.from_job(one).train.threads == 1
