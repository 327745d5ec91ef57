"""Deployment: a batched, stateful policy over a trained :class:`~latentpi_lite.core.model.SwitchingSkillModel`.

The policy knows the model by what it uses (:class:`SkillModel`), so it imports nothing of the model.
"""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np
import torch

from latentpi_lite.core.inputs import as_float_tensor
from latentpi_lite.core.integrator import RollingWindow
from latentpi_lite.core.model_config import ModelConfig
from latentpi_lite import validate


class SkillModel(Protocol):
    """What :class:`SkillPolicy` uses of a :class:`~latentpi_lite.core.model.SwitchingSkillModel`
    (a ``torch.nn.Module``); shapes as in :mod:`latentpi_lite.core.model`."""

    cfg: ModelConfig

    def encode(self, obs: torch.Tensor, lstm_state: tuple | None = None
               ) -> tuple[torch.Tensor, torch.Tensor, tuple | None]: ...

    def skill_log_prior(self, latent: torch.Tensor) -> torch.Tensor: ...

    def action_means(self, latent: torch.Tensor, latent_sums: torch.Tensor | None = None,
                     counts: torch.Tensor | None = None) -> torch.Tensor: ...


#: The attributes of :class:`SkillModel`, checked when a policy is built.
_MODEL_INTERFACE = ("cfg", "encode", "skill_log_prior", "action_means")


class SkillPolicy:
    """A batched, stateful policy over ``B`` parallel rollouts of a trained model.

    Usage: ``policy.reset(B)`` before an episode, then ``action = policy.act(obs)`` every step.

    Each step, per rollout: encode ``o_t`` (the encoder mean; an LSTM encoder carries its state),
    pick the skill ``argmax p(delta | z_t)``; if it differs from the previous step's skill, empty
    that rollout's integrator window (``reset_window_on_switch``); push ``z_t`` into the window
    (only the last ``W`` latents are kept) and return the active skill's mean action (Eq. 6).
    ``mdn`` returns its component mean (robomimic's tiny-std evaluation); ``bc`` regresses.

    The window is an :class:`~latentpi_lite.core.integrator.RollingWindow`, the step-wise form of
    the integrator the model trains with;
    :meth:`~latentpi_lite.core.model.SwitchingSkillModel.predict` is the same policy for whole
    sequences.

    After each ``act``: ``last_latent (B, d)``, ``last_skill (B,)`` int64 (zeros for ``bc``) and
    ``last_skill_probs (B, C)`` (None for ``bc``) as numpy arrays, for analysis (e.g. Frechet
    distances in latent space). Same observations -> same actions (no sampling).
    """

    def __init__(self, model: SkillModel, reset_window_on_switch: bool = True) -> None:
        if not isinstance(model, torch.nn.Module) or not all(hasattr(model, name) for name in _MODEL_INTERFACE):
            raise ValueError(f"model must be a SwitchingSkillModel, got {type(model).__name__}")
        self.model = model.eval()
        self.reset_window_on_switch = reset_window_on_switch
        self.batch_size: int | None = None
        self.last_latent: np.ndarray | None = None
        self.last_skill: np.ndarray | None = None
        self.last_skill_probs: np.ndarray | None = None

    def reset(self, batch_size: int) -> None:
        """Start ``batch_size`` fresh rollouts: empty windows, no previous skill, zero LSTM state."""
        validate.check_count(batch_size, "batch_size", 1)
        cfg, device = self.model.cfg, self._device()
        self.batch_size = int(batch_size)
        self._window = RollingWindow(self.batch_size, cfg.integral_window, cfg.latent_dim, device)
        self._previous_skill = torch.full((batch_size,), -1, dtype=torch.long, device=device)
        self._lstm_state = None
        self.last_latent = self.last_skill = self.last_skill_probs = None

    @torch.no_grad()
    def act(self, obs: Any) -> np.ndarray:
        """``obs (B, obs_dim)`` numpy or tensor -> actions ``(B, act_dim)`` numpy float32."""
        if self.batch_size is None:
            raise ValueError("call reset(batch_size) before act(obs)")
        cfg, device = self.model.cfg, self._device()
        obs_t = as_float_tensor("obs", obs, device)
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
            self._window.restart(skill != self._previous_skill)
        latent_sums, counts = self._window.push(latent)                    # (B, d), (B,)
        self._previous_skill = skill
        means = self.model.action_means(latent[:, None], latent_sums[:, None], counts[:, None])[:, 0]  # (B, C, m)
        action = means[torch.arange(self.batch_size, device=device), skill]
        self.last_skill = skill.cpu().numpy()
        self.last_skill_probs = skill_probs.cpu().numpy()
        return action.cpu().numpy()

    def _device(self) -> torch.device:
        return next(self.model.parameters()).device
