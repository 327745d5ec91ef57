"""The switching latent skill model: encoder, decoder, switcher, P/PI/MDN/BC heads, ELBO, policy.

Read this file beside Section III of the paper. Per time step ``t`` of a demonstration:

* observation ``o_t`` -> encoder ``q(z_t | o_t) = N(mu(o_t), diag sigma(o_t)^2)`` (an MLP, optionally
  followed by an LSTM over the sequence, as the letter task needs); prior ``p(z_t) = N(0, I)``;
* decoder ``p(o_t | z_t) = N(decoder(z_t), diag s^2)``;
* switcher ``p(delta_t | z_t) = softmax(A z_t + a)`` over ``C`` skills;
* skill library: goals ``G`` (C, d), gains ``K_P``, ``K_I`` (C, m, d), and per-skill diagonal action
  covariance ``Sigma_delta(z) = diag(softplus(.) + floor)^2``;
* integrator feature (Eq. 1), the same convention as :func:`latentpi_lite.core.control.window_integral`::

      i_t(delta) = (1/W) sum_{w=0}^{W-1} (g_delta - z_{t-w})

  over the last ``W`` latents of the sequence; terms before the sequence start are dropped and the
  divisor stays ``W``;
* action likelihood (Eq. 6) ``p(u_t | z, delta) = N(u_t; mean_delta, Sigma_delta(z_t))`` with::

      mean_delta = K_P,delta (g_delta - z_t) + W K_I,delta i_t(delta)
                 = K_P,delta (g_delta - z_t) + K_I,delta sum_{w<W} (g_delta - z_{t-w})

  i.e. the ``W`` factor of Eq. 6 is kept literally, so ``K_I`` multiplies the windowed *sum* of
  errors. At a steady state (all ``W`` errors equal ``e``) the PI skill acts like a P skill with gain
  ``K_P + W K_I``.

  In training the skill of each step is latent, so every skill's window covers the last ``W``
  latents of the sequence, as Sec. III-C says (the current goal against past latents, no reset).
  At deployment the skill is picked, and :class:`SkillPolicy` restarts the window when it changes
  (``reset_window_on_switch=True``; ``False`` gives the training convention). With
  ``ModelConfig.window_reset_in_training`` the ELBO restarts each window where the switcher's
  argmax skill changes, the deployed policy's convention (a deviation from Sec. III-C).

The exact skill posterior ``q(delta_t | z_t, u_t, i_t)`` is ``p(delta|z) N(u; mean_delta, Sigma_delta)``
normalised over ``delta``; with it the decomposed ELBO of Eq. 5 (reconstruction + expected action
log-likelihood - KL(q(z|o) || p(z)) - E KL(q(delta|.) || p(delta|z))) equals reconstruction +
``log sum_delta p(delta|z) N(u; mean_delta, Sigma_delta)`` - KL(q(z|o) || p(z)) (tested). Two stated
deviations are settings (defaults 1: the paper's ELBO): ``ModelConfig.kl_latent_weight`` scales the
latent KL, ``ModelConfig.action_weight`` that action log-likelihood.

Heads (``ModelConfig.head``), all on the same encoder and switcher, as the paper's baselines are:

====== ======================================================================================
``pi`` the paper's latent PI controllers (above), trained on the ELBO
``p``  the predecessor's latent P controllers: ``K_I = 0``, so ``mean = K_P (g - z)``
``mdn`` a mixture density network, component means linear in ``z``: ``W_delta z + b_delta``,
       trained on the mixture likelihood with the deterministic encoder mean (no decoder, no KL)
``bc`` a plain MLP regressor ``obs -> encoder mean -> linear -> action``, trained on the MSE
====== ======================================================================================

Shapes used throughout: ``B`` sequences, ``T`` time steps, ``S`` latent samples, ``C`` skills,
``d`` latent dim, ``m`` action dim, ``obs_dim`` observation dim. ``obs (B, T, obs_dim)``,
``actions (B, T, m)``, ``mask (B, T)`` bool (True = a real step; padding comes after the real steps),
latents ``(..., B, T, d)``.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

HEADS = ("pi", "p", "mdn", "bc")
_LATENT_HEADS = ("pi", "p")          # trained on the ELBO (decoder + KL terms)
_MIXTURE_HEADS = ("pi", "p", "mdn")  # have a skill library and a switcher


@dataclass(frozen=True)
class ModelConfig:
    """Architecture of :class:`SwitchingSkillModel`. Defaults: the predecessor's FetchPush model."""

    obs_dim: int                                  # size of one observation (FetchPush: 28)
    act_dim: int                                  # size of one action (FetchPush: 3, gripper dropped)
    head: str = "pi"                              # "pi" | "p" | "mdn" | "bc" (see the module docstring)
    latent_dim: int = 16                          # d, the predecessor's FetchPush latent size
    n_skills: int = 20                            # C, the paper's best FetchPush library size
    integral_window: int = 5                      # W of Eq. 1; not published, a tenth of a 50-step episode
    encoder_hidden: tuple[int, ...] = (256, 256)  # widths of the encoder MLP layers (tanh)
    decoder_hidden: tuple[int, ...] = (256,)      # widths of the decoder MLP layers (tanh)
    use_lstm: bool = False                        # an LSTM after the encoder MLP (the letter task needs it)
    lstm_hidden: int = 256                        # LSTM state size when use_lstm
    action_std_floor: float = 0.01                # floor on each action std: 1% of the [-1, 1] action range
    latent_std_floor: float = 1e-4                # floor on the encoder std (the predecessor's +1e-4)
    n_latent_samples: int = 1                     # S, reparameterised samples of z per step in the ELBO
    decoder_std_floor: float = 1e-3               # floor on the decoder's std s (normalised obs units)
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
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
                raise ValueError(f"{name} must be an int >= 1, got {value!r}")
        if not isinstance(self.head, str) or self.head not in HEADS:
            raise ValueError(f"head must be one of {HEADS}, got {self.head!r}")
        for name in ("encoder_hidden", "decoder_hidden"):
            widths = getattr(self, name)
            # A bare int (encoder_hidden=8) or a string would otherwise fail deep inside tuple().
            if not isinstance(widths, (tuple, list)):
                raise ValueError(f"{name} must be a tuple of layer widths such as (256, 256), got {widths!r}")
            if any(isinstance(w, bool) or not isinstance(w, (int, np.integer)) or w < 1 for w in widths):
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
        k = self.categorical_obs_dims
        if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or not 0 <= k <= self.obs_dim:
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


# --------------------------------------------------------------------------- input checks

def _as_float_tensor(name: str, value: Any, device: torch.device | None = None) -> torch.Tensor:
    """``value`` (numpy, tensor or nested lists of numbers) as float32 on ``device``.

    Strings, objects, bools, complex numbers and ragged lists raise ``ValueError`` naming ``name``
    (torch itself would raise a ``TypeError`` about numpy dtypes).
    """
    if not isinstance(value, torch.Tensor):
        try:
            value = np.asarray(value)
        except ValueError as error:                                    # ragged nested lists
            raise ValueError(f"{name} must be an array of numbers, got {type(value).__name__}: {error}") from error
        if value.dtype.kind not in "iuf":
            raise ValueError(f"{name} must hold numbers (ints or floats), got dtype {value.dtype}")
    tensor = torch.as_tensor(value)
    if tensor.dtype == torch.bool or tensor.is_complex():
        raise ValueError(f"{name} must hold numbers (ints or floats), got dtype {tensor.dtype}")
    return tensor.to(dtype=torch.float32, device=device)


def check_sequences(obs: Any, actions: Any, mask: Any, obs_dim: int, act_dim: int,
                    device: torch.device | None = None
                    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Validate a batch of padded sequences and return float32/bool tensors on ``device``.

    ======= ================== ============================================================
    obs     ``(B, T, obs_dim)`` finite numbers on the real steps
    actions ``(B, T, act_dim)`` finite numbers on the real steps
    mask    ``(B, T)``          bool (or 0/1), True on real steps; every sequence has one
    ======= ================== ============================================================

    Raises ``ValueError`` naming the offending shape or value. Padded steps may hold anything
    (NaN included): they are zeroed here so they cannot leak into sums.
    """
    obs = _as_float_tensor("obs", obs, device)
    actions = _as_float_tensor("actions", actions, device)
    mask = torch.as_tensor(mask, device=device)
    if obs.ndim != 3 or obs.shape[-1] != obs_dim:
        raise ValueError(f"obs must have shape (B, T, obs_dim={obs_dim}), got {tuple(obs.shape)}")
    if actions.ndim != 3 or actions.shape[-1] != act_dim:
        raise ValueError(f"actions must have shape (B, T, act_dim={act_dim}), got {tuple(actions.shape)}")
    if actions.shape[:2] != obs.shape[:2]:
        raise ValueError(f"actions (B, T) = {tuple(actions.shape[:2])} does not match obs (B, T) = "
                         f"{tuple(obs.shape[:2])}")
    if mask.shape != obs.shape[:2]:
        raise ValueError(f"mask must have shape (B, T) = {tuple(obs.shape[:2])}, got {tuple(mask.shape)}")
    if mask.dtype != torch.bool:
        if mask.is_floating_point() or not bool(((mask == 0) | (mask == 1)).all()):
            raise ValueError(f"mask must be bool (or 0/1 ints), got dtype {mask.dtype}")
        mask = mask.bool()
    if obs.shape[0] == 0 or obs.shape[1] == 0:
        raise ValueError(f"need at least one sequence and one step, got obs shape {tuple(obs.shape)}")
    empty = (~mask.any(dim=1)).nonzero().flatten()
    if len(empty):
        raise ValueError(f"sequences {empty[:10].tolist()} have no valid step in mask")
    for name, tensor in (("obs", obs), ("actions", actions)):
        bad = ~torch.isfinite(tensor) & mask[..., None]
        if bool(bad.any()):
            b, t, k = bad.nonzero()[0].tolist()
            raise ValueError(f"{name} has a non-finite value {tensor[b, t, k].item()} at "
                             f"[sequence {b}, step {t}, dim {k}] (a valid step)")
    obs = torch.where(mask[..., None], obs, torch.zeros((), device=obs.device))
    actions = torch.where(mask[..., None], actions, torch.zeros((), device=actions.device))
    return obs, actions, mask


# --------------------------------------------------------------------------- the integrator

def window_sums(values: torch.Tensor, window: int, valid: torch.Tensor | None = None,
                starts: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
    """Sums and counts of the last ``window`` entries of every step, by cumulative sums.

    ====== ================ ==========================================================================
    values ``(..., T, d)``  e.g. latents ``z``
    valid  ``(..., T)``     optional bool; invalid steps contribute nothing (padding)
    starts ``(..., T)``     optional bool; True where the window restarts (a reset: nothing before
                            that step counts). The sequence start is always a start.
    sums   ``(..., T, d)``  ``sum_{s in window(t)} values_s``, ``window(t) = {s : max(t-W+1, last
                            start <= t) <= s <= t, valid_s}``
    counts ``(..., T)``     ``|window(t)|`` as float
    ====== ================ ==========================================================================

    ``valid`` and ``starts`` broadcast against ``values.shape[:-1]`` (e.g. ``(B, T)`` against latent
    samples ``(S, B, T, d)``). No Python loop over time: ``csum[t+1] - csum[lo_t]``.
    """
    if isinstance(window, bool) or not isinstance(window, (int, np.integer)) or window < 1:
        raise ValueError(f"window must be an int >= 1, got {window!r}")
    if values.ndim < 2:
        raise ValueError(f"values must have shape (..., T, d), got {tuple(values.shape)}")
    lead, n_steps = values.shape[:-1], values.shape[-2]
    ones = torch.ones(lead, dtype=values.dtype, device=values.device)
    if valid is not None:
        valid_f = valid.to(values.dtype).expand(lead)
        values = values * valid_f[..., None]
        ones = ones * valid_f
    zero = torch.zeros(*lead[:-1], 1, values.shape[-1], dtype=values.dtype, device=values.device)
    csum = torch.cat([zero, values.cumsum(dim=-2)], dim=-2)             # (..., T+1, d); csum[k] = sum_{s<k}
    ccount = torch.cat([zero[..., 0], ones.cumsum(dim=-1)], dim=-1)      # (..., T+1)
    steps = torch.arange(n_steps, device=values.device)
    first = (steps - window + 1).clamp(min=0).expand(lead)               # first step inside the window
    if starts is not None:
        start_index = torch.where(starts.expand(lead), steps, torch.zeros_like(steps))
        first = torch.maximum(first, start_index.cummax(dim=-1).values)
    first = first.contiguous()
    sums = csum[..., 1:, :] - torch.gather(csum, -2, first[..., None].expand(*lead, values.shape[-1]))
    counts = ccount[..., 1:] - torch.gather(ccount, -1, first)
    return sums, counts


def integral_feature(goals: torch.Tensor, latent_sums: torch.Tensor, counts: torch.Tensor,
                     window: int) -> torch.Tensor:
    """The paper's ``i_t(delta) = (1/W) sum_{w<W} (g_delta - z_{t-w})`` for every skill.

    ``goals (C, d)``, ``latent_sums (..., T, d)`` and ``counts (..., T)`` from :func:`window_sums`
    -> ``(..., T, C, d)``. (The heads use the algebraically equal ``(count g - sum z) / W`` without
    materialising this tensor.)
    """
    return (counts[..., None, None] * goals - latent_sums[..., None, :]) / window


# --------------------------------------------------------------------------- building blocks

def _mlp(sizes: list[int], activation: type[nn.Module] = nn.Tanh) -> nn.Sequential:
    layers: list[nn.Module] = []
    for n_in, n_out in zip(sizes[:-1], sizes[1:]):
        layers += [nn.Linear(n_in, n_out), activation()]
    return nn.Sequential(*layers)


class ObservationNormalizer(nn.Module):
    """``(obs - mean) / std`` with statistics of the training data (buffers: saved with the model)."""

    def __init__(self, obs_dim: int) -> None:
        super().__init__()
        self.register_buffer("mean", torch.zeros(obs_dim))
        self.register_buffer("std", torch.ones(obs_dim))
        self.register_buffer("fitted", torch.tensor(False))

    @torch.no_grad()
    def fit(self, obs: torch.Tensor, mask: torch.Tensor) -> None:
        """Statistics over the valid steps. ``obs (N, T, obs_dim)``, ``mask (N, T)`` bool."""
        flat = obs[mask]                                                   # (n_valid, obs_dim)
        mean = flat.mean(dim=0)
        std = flat.std(dim=0, unbiased=False)
        # A constant feature keeps std 1: centred, not blown up.
        self.mean.copy_(mean)
        self.std.copy_(torch.where(std > 1e-6, std, torch.ones_like(std)))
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
        mean, raw_std = self.out(features).chunk(2, dim=-1)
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
        return self.out(self.mlp(latent)), F.softplus(self.raw_std) + self.std_floor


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
        return torch.einsum("cmd,...d->...cm", self.weight, latent) + self.bias


# --------------------------------------------------------------------------- the model

class SwitchingSkillModel(nn.Module):
    """Encoder, decoder, switcher and one action head (``cfg.head``); see the module docstring."""

    def __init__(self, cfg: ModelConfig) -> None:
        super().__init__()
        self.cfg = cfg
        self.normalizer = ObservationNormalizer(cfg.obs_dim)
        self.encoder = GaussianEncoder(cfg)
        self.decoder = GaussianDecoder(cfg) if cfg.head in _LATENT_HEADS else None
        if cfg.head in _MIXTURE_HEADS:
            self.switcher = nn.Linear(cfg.latent_dim, cfg.n_skills)        # the predecessor's selector
            self.action_std_head = nn.Linear(cfg.latent_dim, cfg.n_skills * cfg.act_dim)
            self.skills: nn.Module = (LinearMixtureHead(cfg) if cfg.head == "mdn"
                                      else LatentPIHead(cfg, integral=cfg.head == "pi"))
        else:
            self.switcher = None
            self.action_std_head = None
            self.skills = nn.Linear(cfg.latent_dim, cfg.act_dim)           # BC: obs -> ... -> 16 -> 3

    # ---- pieces, each a line of the paper
    def encode(self, obs: torch.Tensor, lstm_state: tuple | None = None
               ) -> tuple[torch.Tensor, torch.Tensor, tuple | None]:
        """Raw ``obs (B, T, obs_dim)`` -> ``q(z|o)`` mean, std ``(B, T, d)`` and the LSTM state."""
        return self.encoder(self.normalizer(obs), lstm_state)

    def skill_log_prior(self, latent: torch.Tensor) -> torch.Tensor:
        """``log p(delta | z)``: ``latent (..., d)`` -> ``(..., C)``."""
        return F.log_softmax(self.switcher(latent), dim=-1)

    def action_means(self, latent: torch.Tensor, latent_sums: torch.Tensor | None = None,
                     counts: torch.Tensor | None = None) -> torch.Tensor:
        """Means of every skill ``(..., T, C, m)`` (``bc``: ``(..., T, m)``).

        ``latent (..., T, d)``; for ``pi`` also the window ``latent_sums (..., T, d)`` and
        ``counts (..., T)`` of :func:`window_sums`.
        """
        if self.cfg.head == "bc":
            return self.skills(latent)
        if self.cfg.head == "pi" and (latent_sums is None or counts is None):
            raise ValueError("the pi head needs latent_sums and counts (see window_sums)")
        return self.skills(latent, latent_sums, counts)

    def action_stds(self, latent: torch.Tensor) -> torch.Tensor:
        """``Sigma_delta(z)^(1/2)``: ``latent (..., d)`` -> ``(..., C, m)``, softplus + floor."""
        raw = self.action_std_head(latent).unflatten(-1, (self.cfg.n_skills, self.cfg.act_dim))
        return F.softplus(raw) + self.cfg.action_std_floor

    def action_distribution(self, latent: torch.Tensor, valid: torch.Tensor | None = None,
                            starts: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """Per-skill Gaussian of ``u_t`` along latent sequences.

        ``latent (..., T, d)``; ``valid``, ``starts`` ``(..., T)`` as in :func:`window_sums`.
        Returns ``means, stds`` of shape ``(..., T, C, m)``.
        """
        if self.cfg.head != "pi":                                          # no window needed
            return self.action_means(latent), self.action_stds(latent)
        latent_sums, counts = window_sums(latent, self.cfg.integral_window, valid, starts)
        return self.action_means(latent, latent_sums, counts), self.action_stds(latent)

    @staticmethod
    def skill_joint_log_prob(skill_log_prior: torch.Tensor, actions: torch.Tensor,
                             means: torch.Tensor, stds: torch.Tensor) -> torch.Tensor:
        """``log p(delta | z) + log N(u; mean_delta, Sigma_delta)``: ``(..., C)``.

        ``skill_log_prior (..., C)``, ``actions (..., m)``, ``means, stds (..., C, m)``.
        """
        log_normal = (-0.5 * ((actions[..., None, :] - means) / stds) ** 2 - stds.log()
                      - 0.5 * math.log(2 * math.pi)).sum(dim=-1)
        return skill_log_prior + log_normal

    @torch.no_grad()
    def skill_posterior(self, obs: torch.Tensor, actions: torch.Tensor, mask: torch.Tensor
                        ) -> torch.Tensor:
        """Exact ``q(delta_t | z_t, u_t, i_t)`` at the encoder mean: ``(B, T, C)`` probabilities.

        For segmenting demonstrations (``obs (B, T, obs_dim)``, ``actions (B, T, m)``, ``mask (B, T)``).
        """
        self._require_mixture()
        obs, actions, mask = check_sequences(obs, actions, mask, self.cfg.obs_dim, self.cfg.act_dim,
                                             self._device())
        latent, _, _ = self.encode(obs)
        means, stds = self.action_distribution(latent, mask)
        joint = self.skill_joint_log_prob(self.skill_log_prior(latent), actions, means, stds)
        return joint.softmax(dim=-1)

    # ---- the objective
    def elbo_terms(self, obs: torch.Tensor, actions: torch.Tensor, mask: torch.Tensor,
                   noise: torch.Tensor | None = None, generator: torch.Generator | None = None
                   ) -> dict[str, torch.Tensor]:
        """Per-step terms of the objective, zero on padded steps. Each ``(B, T)``.

        ======= ========================= ====================================================
        obs     ``(B, T, obs_dim)``       raw observations
        actions ``(B, T, m)``
        mask    ``(B, T)`` bool            True on real steps
        noise   ``(S, B, T, d)`` optional standard normal draws for ``z = mu + sigma noise``;
                                          drawn from ``generator`` when None
        ======= ========================= ====================================================

        ``pi``/``p``: ``reconstruction`` ``E_q log p(o_t|z_t)`` (raw observation units),
        ``action`` ``E_q sum_delta q(delta) log N(u_t; ...)``, ``kl_latent`` ``KL(q(z_t|o_t) || N(0,I))``,
        ``kl_skill`` ``E_q KL(q(delta_t|.) || p(delta_t|z_t))``, ``action_mixture``
        ``E_q log sum_delta p(delta|z) N(u; ...)`` (the identity's right side) and
        ``elbo = reconstruction + lambda (action - kl_skill) - kl_latent_weight * kl_latent`` with
        ``lambda = cfg.action_weight`` (Eq. 5 when both weights are 1, the defaults; a smaller KL
        weight is a beta-VAE-style deviation, a larger action weight makes the action likelihood
        count against the reconstruction, see :class:`ModelConfig`). With
        ``cfg.categorical_obs_dims = k`` the last ``k`` observation dims enter ``reconstruction`` as
        ``log softmax(decoder logits)[observed class]``.
        ``mdn``: ``action_mixture`` at the encoder mean and ``elbo = action_mixture`` (its log-lik).
        ``bc``: ``squared_error`` summed over action dims and ``elbo = -squared_error``.
        Expectations over ``z`` average the ``S`` samples.
        """
        cfg = self.cfg
        obs, actions, mask = check_sequences(obs, actions, mask, cfg.obs_dim, cfg.act_dim,
                                             self._device())
        valid = mask.to(obs.dtype)
        latent_mean, latent_std, _ = self.encode(obs)
        if cfg.head == "bc":
            squared_error = ((self.action_means(latent_mean) - actions) ** 2).sum(-1) * valid
            return {"squared_error": squared_error, "elbo": -squared_error}
        if cfg.head == "mdn":
            means, stds = self.action_distribution(latent_mean, mask)
            joint = self.skill_joint_log_prob(self.skill_log_prior(latent_mean), actions, means, stds)
            mixture = joint.logsumexp(dim=-1) * valid
            return {"action_mixture": mixture, "elbo": mixture}

        if noise is None:
            noise = torch.randn((cfg.n_latent_samples, *latent_mean.shape), generator=generator,
                                device=latent_mean.device, dtype=latent_mean.dtype)
        if noise.ndim != 4 or noise.shape[1:] != latent_mean.shape:
            raise ValueError(f"noise must have shape (S, B, T, d) = (S, {', '.join(map(str, latent_mean.shape))}),"
                             f" got {tuple(noise.shape)}")
        latent = latent_mean + latent_std * noise                          # (S, B, T, d)

        decoded_mean, decoded_std = self.decoder(latent)
        obs_normalised = self.normalizer(obs)
        # log density of the raw observation: the normalisation's Jacobian is -sum log(std).
        n_gaussian = cfg.obs_dim - cfg.categorical_obs_dims
        gaussian = slice(0, n_gaussian)
        reconstruction = (-0.5 * ((obs_normalised[..., gaussian] - decoded_mean[..., gaussian])
                                  / decoded_std[gaussian]) ** 2 - decoded_std[gaussian].log()
                          - 0.5 * math.log(2 * math.pi)
                          - self.normalizer.std[gaussian].log()).sum(-1).mean(0)
        if cfg.categorical_obs_dims:
            # log p(class | z) of the observed one-hot (raw 0/1 values): a probability, <= 0.
            log_class = F.log_softmax(decoded_mean[..., n_gaussian:], dim=-1)
            reconstruction = reconstruction + (obs[..., n_gaussian:] * log_class).sum(-1).mean(0)

        log_prior = self.skill_log_prior(latent)                           # (S, B, T, C)
        starts = None
        if cfg.window_reset_in_training:
            # The deployed policy's restarts: where argmax p(delta | z) changes (no gradient flows
            # through the choice; it only decides which latents each window sums).
            skill = log_prior.detach().argmax(dim=-1)                      # (S, B, T)
            starts = torch.zeros_like(skill, dtype=torch.bool)
            starts[..., 1:] = skill[..., 1:] != skill[..., :-1]
        means, stds = self.action_distribution(latent, mask, starts)      # (S, B, T, C, m)
        joint = self.skill_joint_log_prob(log_prior, actions, means, stds)
        log_mixture = joint.logsumexp(dim=-1, keepdim=True)
        log_posterior = joint - log_mixture                                # exact q(delta | z, u, i)
        posterior = log_posterior.exp()
        log_normal = joint - log_prior
        action = (posterior * log_normal).sum(-1).mean(0)
        kl_skill = (posterior * (log_posterior - log_prior)).sum(-1).mean(0)

        kl_latent = (0.5 * (latent_mean ** 2 + latent_std ** 2 - 1) - latent_std.log()).sum(-1)
        terms = {
            "reconstruction": reconstruction,
            "action": action,
            "kl_latent": kl_latent,
            "kl_skill": kl_skill,
            "action_mixture": log_mixture[..., 0].mean(0),
        }
        terms = {name: value * valid for name, value in terms.items()}
        if cfg.action_weight == 1:
            # Kept apart so the paper's ELBO keeps its exact floating-point graph (cached results).
            terms["elbo"] = (terms["reconstruction"] + terms["action"]
                             - cfg.kl_latent_weight * terms["kl_latent"] - terms["kl_skill"])
        else:
            terms["elbo"] = (terms["reconstruction"] + cfg.action_weight * (terms["action"] - terms["kl_skill"])
                             - cfg.kl_latent_weight * terms["kl_latent"])
        return terms

    def loss(self, obs: torch.Tensor, actions: torch.Tensor, mask: torch.Tensor,
             noise: torch.Tensor | None = None, generator: torch.Generator | None = None
             ) -> tuple[torch.Tensor, dict[str, float]]:
        """``-ELBO`` (or ``-log-lik`` / MSE) per valid step: a scalar, and each term's mean as floats.

        The ELBO is summed over valid steps and divided by their number, so the learning rate does
        not depend on sequence lengths or padding.
        """
        terms = self.elbo_terms(obs, actions, mask, noise=noise, generator=generator)
        n_valid = torch.as_tensor(mask, device=terms["elbo"].device).sum().clamp(min=1)
        means = {name: value.sum() / n_valid for name, value in terms.items()}
        loss = -means["elbo"]
        return loss, {name: float(value.detach()) for name, value in means.items()}

    # ---- deterministic use
    @torch.no_grad()
    def predict(self, obs: Any, mask: Any = None, reset_window_on_switch: bool = True
                ) -> dict[str, torch.Tensor]:
        """What :class:`SkillPolicy` does, for whole sequences at once (no loop over time).

        ``obs (B, T, obs_dim)``, ``mask (B, T)`` (default all True). Latents are the encoder means;
        the skill is ``argmax p(delta | z_t)``; with ``reset_window_on_switch`` the integrator window
        restarts at every step whose skill differs from the previous step's. Returns ``latent
        (B, T, d)``, ``skill (B, T)`` long (zeros for ``bc``), ``action (B, T, m)``.
        """
        obs_t = _as_float_tensor("obs", obs, self._device())
        if obs_t.ndim != 3:
            raise ValueError(f"obs must have shape (B, T, obs_dim={self.cfg.obs_dim}), got {tuple(obs_t.shape)}")
        if mask is None:
            mask = torch.ones(obs_t.shape[:2], dtype=torch.bool)
        no_actions = torch.zeros((*obs_t.shape[:2], self.cfg.act_dim))      # predict needs none
        obs_t, _, mask = check_sequences(obs_t, no_actions, mask, self.cfg.obs_dim, self.cfg.act_dim,
                                         self._device())
        latent, _, _ = self.encode(obs_t)
        if self.cfg.head == "bc":
            return {"latent": latent, "skill": torch.zeros(mask.shape, dtype=torch.long,
                                                           device=latent.device),
                    "action": self.action_means(latent)}
        skill = self.switcher(latent).argmax(dim=-1)                       # (B, T)
        starts = None
        if reset_window_on_switch:
            starts = torch.zeros_like(mask)
            starts[:, 1:] = skill[:, 1:] != skill[:, :-1]
        latent_sums, counts = window_sums(latent, self.cfg.integral_window, mask, starts)
        means = self.action_means(latent, latent_sums, counts)             # (B, T, C, m)
        action = torch.gather(means, -2, skill[..., None, None].expand(*skill.shape, 1,
                                                                        self.cfg.act_dim))[..., 0, :]
        return {"latent": latent, "skill": skill, "action": action}

    @torch.no_grad()
    def decode_goals(self) -> torch.Tensor:
        """The latent goals ``G`` decoded to raw observation units: ``(C, obs_dim)`` (``pi``/``p``).

        Categorical dims (``cfg.categorical_obs_dims``) come out as class probabilities.
        """
        if self.cfg.head not in _LATENT_HEADS:
            raise ValueError(f"head {self.cfg.head!r} has no latent goals or decoder (use 'pi' or 'p')")
        decoded_mean, _ = self.decoder(self.skills.goals)
        decoded = self.normalizer.inverse(decoded_mean)
        k = self.cfg.categorical_obs_dims
        if k:
            decoded = torch.cat([decoded[..., :-k], decoded_mean[..., -k:].softmax(dim=-1)], dim=-1)
        return decoded

    def _require_mixture(self) -> None:
        if self.cfg.head not in _MIXTURE_HEADS:
            raise ValueError(f"head {self.cfg.head!r} has no skills (use 'pi', 'p' or 'mdn')")

    def _device(self) -> torch.device:
        return next(self.parameters()).device


# --------------------------------------------------------------------------- deployment

class SkillPolicy:
    """A batched, stateful policy over ``B`` parallel rollouts of a trained model.

    Usage: ``policy.reset(B)`` before an episode, then ``action = policy.act(obs)`` every step.

    Each step, per rollout: encode ``o_t`` (the encoder mean; an LSTM encoder carries its state),
    pick the skill ``argmax p(delta | z_t)``; if it differs from the previous step's skill, empty
    that rollout's integrator window (``reset_window_on_switch``); push ``z_t`` into the window
    (only the last ``W`` latents are kept) and return the active skill's mean action (Eq. 6).
    ``mdn`` returns its component mean (robomimic's tiny-std evaluation); ``bc`` regresses.

    After each ``act``: ``last_latent (B, d)``, ``last_skill (B,)`` int64 (zeros for ``bc``) and
    ``last_skill_probs (B, C)`` (None for ``bc``) as numpy arrays, for analysis (e.g. Frechet
    distances in latent space). Same observations -> same actions (no sampling).
    """

    def __init__(self, model: SwitchingSkillModel, reset_window_on_switch: bool = True) -> None:
        if not isinstance(model, SwitchingSkillModel):
            raise ValueError(f"model must be a SwitchingSkillModel, got {type(model).__name__}")
        self.model = model.eval()
        self.reset_window_on_switch = reset_window_on_switch
        self.batch_size: int | None = None
        self.last_latent: np.ndarray | None = None
        self.last_skill: np.ndarray | None = None
        self.last_skill_probs: np.ndarray | None = None

    def reset(self, batch_size: int) -> None:
        """Start ``batch_size`` fresh rollouts: empty windows, no previous skill, zero LSTM state."""
        if isinstance(batch_size, bool) or not isinstance(batch_size, (int, np.integer)) or batch_size < 1:
            raise ValueError(f"batch_size must be an int >= 1, got {batch_size!r}")
        cfg, device = self.model.cfg, self.model._device()
        self.batch_size = int(batch_size)
        self._window = torch.zeros(batch_size, cfg.integral_window, cfg.latent_dim, device=device)
        self._count = torch.zeros(batch_size, device=device)
        self._previous_skill = torch.full((batch_size,), -1, dtype=torch.long, device=device)
        self._lstm_state = None
        self.last_latent = self.last_skill = self.last_skill_probs = None

    @torch.no_grad()
    def act(self, obs: Any) -> np.ndarray:
        """``obs (B, obs_dim)`` numpy or tensor -> actions ``(B, act_dim)`` numpy float32."""
        if self.batch_size is None:
            raise ValueError("call reset(batch_size) before act(obs)")
        cfg, device = self.model.cfg, self.model._device()
        obs_t = _as_float_tensor("obs", obs, device)
        if obs_t.shape != (self.batch_size, cfg.obs_dim):
            raise ValueError(f"obs must have shape (B={self.batch_size}, obs_dim={cfg.obs_dim}), "
                             f"got {tuple(obs_t.shape)}")
        if not bool(torch.isfinite(obs_t).all()):
            rollout, dim = (~torch.isfinite(obs_t)).nonzero()[0].tolist()
            raise ValueError(f"obs has a non-finite value {obs_t[rollout, dim].item()} at "
                             f"[rollout {rollout}, dim {dim}]")
        latent, _, self._lstm_state = self.model.encode(obs_t[:, None, :], self._lstm_state)
        latent = latent[:, 0]                                              # (B, d)
        self.last_latent = latent.cpu().numpy()
        if cfg.head == "bc":
            self.last_skill = np.zeros(self.batch_size, dtype=np.int64)
            return self.model.action_means(latent).cpu().numpy()

        skill_probs = self.model.skill_log_prior(latent).exp()             # (B, C)
        skill = skill_probs.argmax(dim=-1)
        if self.reset_window_on_switch:
            switched = (skill != self._previous_skill)[:, None, None]
            self._window = torch.where(switched, torch.zeros_like(self._window), self._window)
            self._count = torch.where(switched[:, 0, 0], torch.zeros_like(self._count), self._count)
        self._window = torch.cat([self._window[:, 1:], latent[:, None]], dim=1)
        self._count = (self._count + 1).clamp(max=cfg.integral_window)
        self._previous_skill = skill
        means = self.model.action_means(latent[:, None], self._window.sum(1)[:, None],
                                        self._count[:, None])[:, 0]       # (B, C, m)
        action = means[torch.arange(self.batch_size, device=device), skill]
        self.last_skill = skill.cpu().numpy()
        self.last_skill_probs = skill_probs.cpu().numpy()
        return action.cpu().numpy()
