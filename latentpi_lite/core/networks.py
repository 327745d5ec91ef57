"""The model's networks: observation normaliser, Gaussian encoder and decoder, skill heads.

Each is a ``torch.nn.Module`` built from a :class:`~latentpi_lite.core.model_config.ModelConfig`;
:class:`~latentpi_lite.core.model.SwitchingSkillModel` composes them. Shapes as in
:mod:`latentpi_lite.core.model`: ``d`` latent dim, ``m`` action dim, ``C`` skills.
"""

from __future__ import annotations

import math

import torch
from torch import nn
from torch.nn import functional as F

from latentpi_lite.core.model_config import ModelConfig


def _mlp(sizes: list[int], activation: type[nn.Module] = nn.Tanh) -> nn.Sequential:
    layers: list[nn.Module] = []
    for n_in, n_out in zip(sizes[:-1], sizes[1:]):
        layers += [nn.Linear(n_in, n_out), activation()]
    return nn.Sequential(*layers)



def full_precision(tensor: torch.Tensor):
    """A context in which ``tensor``'s device computes in fp32 even inside a bf16 autocast region
    (a no-op outside one): for the controller heads and the likelihoods."""
    return torch.autocast(device_type=tensor.device.type, enabled=False)

class ObservationNormalizer(nn.Module):
    """``(obs - mean) / std`` with statistics of the training data (buffers: saved with the model).

    ``std_floor`` (raw units): a channel whose std is below it is divided by ``std_floor`` instead,
    so a near-constant channel (a locked gripper's fingers, a table height) stays near 0 rather
    than turning sub-millimetre jitter into unit-variance signal; 0 = no floor.
    """

    def __init__(self, obs_dim: int, std_floor: float = 0.0) -> None:
        super().__init__()
        self.std_floor = float(std_floor)
        self.register_buffer("mean", torch.zeros(obs_dim))
        self.register_buffer("std", torch.ones(obs_dim))
        self.register_buffer("fitted", torch.tensor(False))

    @torch.no_grad()
    def fit(self, obs: torch.Tensor, mask: torch.Tensor) -> None:
        """Statistics over the valid steps. ``obs (N, T, obs_dim)``, ``mask (N, T)`` bool."""
        flat = obs[mask]                                                   # (n_valid, obs_dim)
        mean = flat.mean(dim=0)
        std = flat.std(dim=0, unbiased=False)
        # A constant feature keeps std 1: centred, not blown up; others are floored at std_floor.
        self.mean.copy_(mean)
        self.std.copy_(torch.where(std > 1e-6, std.clamp(min=self.std_floor), torch.ones_like(std)))
        self.fitted.fill_(True)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return (obs - self.mean) / self.std

    def inverse(self, normalised: torch.Tensor) -> torch.Tensor:
        return normalised * self.std + self.mean


class GaussianEncoder(nn.Module):
    """``q(z_t | o_t)``: MLP (tanh) [-> LSTM over the sequence] -> mean and softplus std."""

    def __init__(self, cfg: ModelConfig) -> None:
        super().__init__()
        self.mlp = _mlp([cfg.obs_dim, *cfg.encoder_hidden])
        width = cfg.encoder_hidden[-1] if cfg.encoder_hidden else cfg.obs_dim
        self.lstm = nn.LSTM(width, cfg.lstm_hidden, batch_first=True) if cfg.use_lstm else None
        if self.lstm is not None:
            width = cfg.lstm_hidden
        self.out = nn.Linear(width, 2 * cfg.latent_dim)
        self.std_floor = cfg.latent_std_floor

    def forward(self, obs_normalised: torch.Tensor, lstm_state: tuple | None = None
                ) -> tuple[torch.Tensor, torch.Tensor, tuple | None]:
        """``obs_normalised (B, T, obs_dim)`` -> ``mean, std (B, T, d)``, LSTM state (or None).

        ``lstm_state`` is ``(h, c)``, each ``(1, B, lstm_hidden)``; None starts from zeros.
        """
        features = self.mlp(obs_normalised)
        if self.lstm is not None:
            features, lstm_state = self.lstm(features, lstm_state)
        mean, raw_std = self.out(features).float().chunk(2, dim=-1)     # fp32 from here (bf16 training)
        return mean, F.softplus(raw_std) + self.std_floor, lstm_state


class GaussianDecoder(nn.Module):
    """``p(o_t | z_t) = N(mlp(z_t), diag s^2)`` in normalised observation units, ``s`` learned.

    ``s = softplus(raw_std) + cfg.decoder_std_floor``. With ``cfg.categorical_obs_dims = k > 0``
    the last ``k`` outputs are the logits of a categorical over a one-hot block of the
    observation (their ``std`` entries are unused).
    """

    def __init__(self, cfg: ModelConfig) -> None:
        super().__init__()
        sizes = [cfg.latent_dim, *cfg.decoder_hidden]
        self.mlp = _mlp(sizes)
        self.out = nn.Linear(sizes[-1], cfg.obs_dim)
        self.raw_std = nn.Parameter(torch.zeros(cfg.obs_dim))
        self.std_floor = cfg.decoder_std_floor

    def forward(self, latent: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``latent (..., d)`` -> ``mean (..., obs_dim)``, ``std (obs_dim,)``."""
        return self.out(self.mlp(latent)).float(), F.softplus(self.raw_std) + self.std_floor


class LatentPIHead(nn.Module):
    """Per-skill goals ``G (C, d)``, gains ``K_P, K_I (C, m, d)``; ``K_I`` absent for the P head."""

    def __init__(self, cfg: ModelConfig, integral: bool) -> None:
        super().__init__()
        d, m, c = cfg.latent_dim, cfg.act_dim, cfg.n_skills
        self.window = cfg.integral_window
        self.goals = nn.Parameter(torch.randn(c, d))                      # spread like the prior N(0, I)
        self.gain_p = nn.Parameter(torch.randn(c, m, d) / math.sqrt(d))
        # Start the integral small, so a PI model begins near its P counterpart.
        self.gain_i = (nn.Parameter(0.1 * torch.randn(c, m, d) / (math.sqrt(d) * self.window))
                       if integral else None)

    def forward(self, latent: torch.Tensor, latent_sums: torch.Tensor, counts: torch.Tensor
                ) -> torch.Tensor:
        """Action means of every skill.

        ``latent (..., T, d)``, ``latent_sums (..., T, d)``, ``counts (..., T)`` -> ``(..., T, C, m)``::

            K_P (g - z_t) + K_I (count_t g - sum_w z_{t-w})   ( = K_P (g - z_t) + W K_I i_t )
        """
        with full_precision(latent):                     # the controllers stay fp32 under bf16 autocast
            proportional = (torch.einsum("cmd,cd->cm", self.gain_p, self.goals)
                            - torch.einsum("cmd,...d->...cm", self.gain_p, latent))
            if self.gain_i is None:
                return proportional
            integral = (counts[..., None, None] * torch.einsum("cmd,cd->cm", self.gain_i, self.goals)
                        - torch.einsum("cmd,...d->...cm", self.gain_i, latent_sums))
            return proportional + integral


class LinearMixtureHead(nn.Module):
    """MDN component means ``W_delta z + b_delta``: ``weight (C, m, d)``, ``bias (C, m)``."""

    def __init__(self, cfg: ModelConfig) -> None:
        super().__init__()
        d, m, c = cfg.latent_dim, cfg.act_dim, cfg.n_skills
        self.weight = nn.Parameter(torch.randn(c, m, d) / math.sqrt(d))
        self.bias = nn.Parameter(torch.zeros(c, m))

    def forward(self, latent: torch.Tensor, latent_sums: torch.Tensor | None = None,
                counts: torch.Tensor | None = None) -> torch.Tensor:
        """``latent (..., T, d)`` -> ``(..., T, C, m)`` (the window arguments are ignored)."""
        with full_precision(latent):
            return torch.einsum("cmd,...d->...cm", self.weight, latent) + self.bias

