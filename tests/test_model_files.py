"""Model files that cannot be read are named, not trusted: Trainer.load of garbage, a truncated file
or bad metadata raises a ValueError naming the path, and a truncated Fig. 2 model (which the UR5
pages load) is reported with its path and trained again to the same weights."""

from __future__ import annotations

import io
import logging

import pytest
import torch

from latentpi_lite.experiments.letters import settings as letters_settings
from latentpi_lite.experiments.letters import job as letters_job
from latentpi_lite.experiments.ur5 import pages as experiments_ur5
from latentpi_lite.core.train import Trainer

from sweep_stand_ins import tiny_trainer  # noqa: E402  (tests/ is on sys.path under pytest)


@pytest.mark.parametrize("content", [b"", b"not a torch file", "truncate", "json"])
def test_unreadable_checkpoints_raise_naming_the_path(tmp_path, content):
    """Trainer.load of garbage or a truncated file names the path (a ValueError)."""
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
    """A truncated Fig. 2 model (which the UR5 pages load) is reported with its path and retrained."""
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
