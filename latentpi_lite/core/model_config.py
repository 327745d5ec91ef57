"""The settings of :class:`~latentpi_lite.core.model.SwitchingSkillModel`: :class:`ModelConfig` and the heads.

A frozen dataclass checked where it is built, read by the networks
(:mod:`latentpi_lite.core.networks`), the model (:mod:`latentpi_lite.core.model`) and the trainer
(:mod:`latentpi_lite.core.train`); the heads are described in :mod:`latentpi_lite.core.model`.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from latentpi_lite import validate

HEADS = ("pi", "p", "mdn", "bc")
LATENT_HEADS = ("pi", "p")           # trained on the ELBO (decoder + KL terms)
MIXTURE_HEADS = ("pi", "p", "mdn")   # have a skill library and a switcher


@dataclass(frozen=True)
class ModelConfig:
    """Architecture of :class:`~latentpi_lite.core.model.SwitchingSkillModel`.

    Defaults: the predecessor's FetchPush model.
    """

    obs_dim: int                                  # size of one observation (FetchPush: 28)
    act_dim: int                                  # size of one action (FetchPush: 3, gripper dropped)
    head: str = "pi"                              # "pi" | "p" | "mdn" | "bc" (see core.model's docstring)
    latent_dim: int = 16                          # d, the predecessor's FetchPush latent size
    n_skills: int = 20                            # C, the paper's best FetchPush library size
    integral_window: int = 5                      # W of i_t (Sec. III-A); not published, a tenth of a 50-step episode
    encoder_hidden: tuple[int, ...] = (256, 256)  # widths of the encoder MLP layers (tanh)
    decoder_hidden: tuple[int, ...] = (256,)      # widths of the decoder MLP layers (tanh)
    use_lstm: bool = False                        # an LSTM after the encoder MLP (the letter task needs it)
    lstm_hidden: int = 256                        # LSTM state size when use_lstm
    action_std_floor: float = 0.01                # floor on each action std: 1% of the [-1, 1] action range
    latent_std_floor: float = 1e-4                # floor on the encoder std (the predecessor's +1e-4)
    n_latent_samples: int = 1                     # S, reparameterised samples of z per step in the ELBO
    decoder_std_floor: float = 1e-3               # floor on the decoder's std s (normalised obs units)
    normalizer_std_floor: float = 0.0             # floor on the observation normaliser's std (raw units);
                                                  # 0: none (see ObservationNormalizer)
    categorical_obs_dims: int = 0                 # k: the last k obs dims are a one-hot, decoded as a
                                                  # categorical (the predecessor's "predicts the letter")
    kl_latent_weight: float = 1.0                 # beta on KL(q(z|o) || p(z)); 1 = the paper's ELBO
    window_reset_in_training: bool = False        # restart the window at the switcher's skill changes
                                                  # in the ELBO too (False: Sec. III-C, no reset)
    action_weight: float = 1.0                    # lambda on the action likelihood (action - kl_skill);
                                                  # 1 = the paper's ELBO

    def __post_init__(self) -> None:
        for name in ("obs_dim", "act_dim", "latent_dim", "n_skills", "integral_window",
                     "lstm_hidden", "n_latent_samples"):
            value = getattr(self, name)
            validate.check_count(value, f"{name}", 1)
        if not isinstance(self.head, str) or self.head not in HEADS:
            raise ValueError(f"head must be one of {HEADS}, got {self.head!r}")
        for name in ("encoder_hidden", "decoder_hidden"):
            widths = getattr(self, name)
            # A bare int (encoder_hidden=8) or a string would otherwise fail deep inside tuple().
            if not isinstance(widths, (tuple, list)):
                raise ValueError(f"{name} must be a tuple of layer widths such as (256, 256), got {widths!r}")
            if any(not validate.is_int(w) or w < 1 for w in widths):
                raise ValueError(f"{name} must be positive ints, got {tuple(widths)!r}")
            object.__setattr__(self, name, tuple(int(w) for w in widths))
        for name in ("use_lstm", "window_reset_in_training"):
            if not isinstance(getattr(self, name), (bool, np.bool_)):
                raise ValueError(f"{name} must be a bool, got {getattr(self, name)!r}")
            object.__setattr__(self, name, bool(getattr(self, name)))
        for name in ("action_std_floor", "latent_std_floor", "decoder_std_floor"):
            value = getattr(self, name)
            if isinstance(value, bool) or not (isinstance(value, (int, float)) and math.isfinite(value)
                                               and value > 0):
                raise ValueError(f"{name} must be a positive float, got {value!r}")
        floor = self.normalizer_std_floor
        if isinstance(floor, bool) or not (isinstance(floor, (int, float)) and math.isfinite(floor) and floor >= 0):
            raise ValueError(f"normalizer_std_floor must be a float >= 0, got {floor!r}")
        k = self.categorical_obs_dims
        if not validate.is_int(k) or not 0 <= k <= self.obs_dim:
            raise ValueError(f"categorical_obs_dims must be an int in 0..obs_dim={self.obs_dim}, got {k!r}")
        if k == 1:
            raise ValueError("categorical_obs_dims=1 is a one-class categorical; use 0 or >= 2")
        weight = self.kl_latent_weight
        if isinstance(weight, bool) or not (isinstance(weight, (int, float)) and math.isfinite(weight)
                                            and weight >= 0):
            raise ValueError(f"kl_latent_weight must be a finite float >= 0, got {weight!r}")
        weight = self.action_weight
        if isinstance(weight, bool) or not (isinstance(weight, (int, float)) and math.isfinite(weight)
                                            and weight > 0):
            raise ValueError(f"action_weight must be a finite float > 0, got {weight!r}")

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> "ModelConfig":
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = set(values) - known
        if unknown:
            raise ValueError(f"unknown ModelConfig fields {sorted(unknown)}")
        values = dict(values)
        for name in ("encoder_hidden", "decoder_hidden"):
            if name in values:
                values[name] = tuple(values[name])
        return cls(**values)
