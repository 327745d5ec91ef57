"""Types are checked where they enter: non-numeric observations and actions, non-bool flags,
non-sequence layer sizes, unavailable or misspelt devices and mistyped training settings are
refused with a ValueError naming the value, not with a torch TypeError later."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from latentpi_lite.core.model import SwitchingSkillModel
from latentpi_lite.core.model_config import ModelConfig
from latentpi_lite.core.policy import SkillPolicy
from latentpi_lite.core.train import TrainConfig

from sweep_stand_ins import tiny_trainer  # noqa: E402  (tests/ is on sys.path under pytest)


def test_non_numeric_observations_raise_value_errors():
    """``str`` / ``object`` / ``bool`` observations are refused by name, not with a torch TypeError."""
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
    """Non-bool flags and non-sequence layer sizes are refused where they enter."""
    with pytest.raises(ValueError, match=match):
        ModelConfig(obs_dim=4, act_dim=2, **overrides)


def test_an_unavailable_device_names_itself_and_the_available_ones():
    """``device="cuda"`` without a GPU says which device and what is available."""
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
