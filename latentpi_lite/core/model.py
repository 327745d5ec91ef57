"""The switching latent skill model: encoder, decoder, switcher, P/PI/MDN/BC heads, ELBO.

Read this file beside Section III of the paper. Per time step ``t`` of a demonstration:

* observation ``o_t`` -> encoder ``q(z_t | o_t) = N(mu(o_t), diag sigma(o_t)^2)`` (an MLP, optionally
  followed by an LSTM over the sequence, as the letter task needs); prior ``p(z_t) = N(0, I)``;
* decoder ``p(o_t | z_t) = N(decoder(z_t), diag s^2)``;
* switcher ``p(delta_t | z_t) = softmax(A z_t + a)`` over ``C`` skills;
* skill library: goals ``G`` (C, d), gains ``K_P``, ``K_I`` (C, m, d), and per-skill diagonal action
  covariance ``Sigma_delta(z) = diag(softplus(.) + floor)^2``;
* integrator feature (Sec. III-A, unnumbered; the paper's Eq. 1 is the MDN mixture), computed by
  :mod:`latentpi_lite.core.integrator` (the same code behind :class:`SkillPolicy` and
  :func:`latentpi_lite.core.control_algebra.window_integral`)::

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

This file holds :class:`SwitchingSkillModel`; its settings are
:class:`~latentpi_lite.core.model_config.ModelConfig` (:mod:`latentpi_lite.core.model_config`), its
networks are in :mod:`latentpi_lite.core.networks`, the input checks in
:mod:`latentpi_lite.core.inputs`, the integrator in :mod:`latentpi_lite.core.integrator` and the
deployed policy in :mod:`latentpi_lite.core.policy`.
"""

from __future__ import annotations

import math
from typing import Any

import torch
from torch import nn
from torch.nn import functional as F

from latentpi_lite.core.inputs import as_float_tensor, check_sequences
from latentpi_lite.core.integrator import switch_starts, window_sums
from latentpi_lite.core.model_config import LATENT_HEADS, MIXTURE_HEADS, ModelConfig
from latentpi_lite.core.networks import (GaussianDecoder, GaussianEncoder, LatentPIHead,
                                         LinearMixtureHead, ObservationNormalizer)


# --------------------------------------------------------------------------- the model

class SwitchingSkillModel(nn.Module):
    """Encoder, decoder, switcher and one action head (``cfg.head``); see the module docstring."""

    def __init__(self, cfg: ModelConfig) -> None:
        super().__init__()
        self.cfg = cfg
        self.normalizer = ObservationNormalizer(cfg.obs_dim, cfg.normalizer_std_floor)
        self.encoder = GaussianEncoder(cfg)
        self.decoder = GaussianDecoder(cfg) if cfg.head in LATENT_HEADS else None
        if cfg.head in MIXTURE_HEADS:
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
        return F.log_softmax(self.switcher(latent).float(), dim=-1)

    def action_means(self, latent: torch.Tensor, latent_sums: torch.Tensor | None = None,
                     counts: torch.Tensor | None = None) -> torch.Tensor:
        """Means of every skill ``(..., T, C, m)`` (``bc``: ``(..., T, m)``).

        ``latent (..., T, d)``; for ``pi`` also the window ``latent_sums (..., T, d)`` and
        ``counts (..., T)`` of :func:`window_sums`.
        """
        if self.cfg.head == "bc":
            return self.skills(latent).float()
        if self.cfg.head == "pi" and (latent_sums is None or counts is None):
            raise ValueError("the pi head needs latent_sums and counts (see window_sums)")
        return self.skills(latent, latent_sums, counts)

    def action_stds(self, latent: torch.Tensor) -> torch.Tensor:
        """``Sigma_delta(z)^(1/2)``: ``latent (..., d)`` -> ``(..., C, m)``, softplus + floor."""
        raw = self.action_std_head(latent).float().unflatten(-1, (self.cfg.n_skills, self.cfg.act_dim))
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
            return self._regression_terms(latent_mean, actions, valid)
        if cfg.head == "mdn":
            return self._mixture_terms(latent_mean, actions, mask, valid)
        return self._latent_terms(obs, actions, mask, valid, latent_mean, latent_std, noise, generator)

    # The helpers below build the graph in one fixed order (samples, reconstruction, skill terms, KL):
    # backward sums gradients in that order, so it fixes the trained numbers (docs/decisions.md, 'Core').
    def _regression_terms(self, latent_mean: torch.Tensor, actions: torch.Tensor, valid: torch.Tensor
                          ) -> dict[str, torch.Tensor]:
        """``bc``: ``squared_error (B, T)`` of the regressed action and ``elbo = -squared_error``."""
        squared_error = ((self.action_means(latent_mean) - actions) ** 2).sum(-1) * valid
        return {"squared_error": squared_error, "elbo": -squared_error}

    def _mixture_terms(self, latent_mean: torch.Tensor, actions: torch.Tensor, mask: torch.Tensor,
                       valid: torch.Tensor) -> dict[str, torch.Tensor]:
        """``mdn``: the mixture log-likelihood ``action_mixture (B, T)`` at the encoder mean, and
        ``elbo = action_mixture``."""
        means, stds = self.action_distribution(latent_mean, mask)
        joint = self.skill_joint_log_prob(self.skill_log_prior(latent_mean), actions, means, stds)
        mixture = joint.logsumexp(dim=-1) * valid
        return {"action_mixture": mixture, "elbo": mixture}

    def _latent_terms(self, obs: torch.Tensor, actions: torch.Tensor, mask: torch.Tensor,
                      valid: torch.Tensor, latent_mean: torch.Tensor, latent_std: torch.Tensor,
                      noise: torch.Tensor | None, generator: torch.Generator | None
                      ) -> dict[str, torch.Tensor]:
        """``pi``/``p``: the ELBO's terms (see :meth:`elbo_terms`), each ``(B, T)``."""
        latent = self._sample_latents(latent_mean, latent_std, noise, generator)    # (S, B, T, d)
        reconstruction = self._reconstruction(obs, latent)
        action, kl_skill, log_mixture = self._skill_terms(latent, actions, mask)
        kl_latent = (0.5 * (latent_mean ** 2 + latent_std ** 2 - 1) - latent_std.log()).sum(-1)
        terms = {
            "reconstruction": reconstruction,
            "action": action,
            "kl_latent": kl_latent,
            "kl_skill": kl_skill,
            "action_mixture": log_mixture[..., 0].mean(0),
        }
        terms = {name: value * valid for name, value in terms.items()}
        terms["elbo"] = self._weighted_elbo(terms)
        return terms

    def _sample_latents(self, latent_mean: torch.Tensor, latent_std: torch.Tensor,
                        noise: torch.Tensor | None, generator: torch.Generator | None) -> torch.Tensor:
        """``z = mu + sigma noise``: ``(S, B, T, d)``, ``noise`` drawn from ``generator`` when None."""
        if noise is None:
            noise = torch.randn((self.cfg.n_latent_samples, *latent_mean.shape), generator=generator,
                                device=latent_mean.device, dtype=latent_mean.dtype)
        if noise.ndim != 4 or noise.shape[1:] != latent_mean.shape:
            raise ValueError(f"noise must have shape (S, B, T, d) = (S, {', '.join(map(str, latent_mean.shape))}),"
                             f" got {tuple(noise.shape)}")
        return latent_mean + latent_std * noise

    def _reconstruction(self, obs: torch.Tensor, latent: torch.Tensor) -> torch.Tensor:
        """``E_q log p(o_t | z_t)`` of the raw observations ``obs (B, T, obs_dim)`` over the samples
        ``latent (S, B, T, d)``: ``(B, T)``; categorical dims as ``log softmax(logits)[class]``."""
        cfg = self.cfg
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
        return reconstruction

    def _skill_terms(self, latent: torch.Tensor, actions: torch.Tensor, mask: torch.Tensor
                     ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Over the samples ``latent (S, B, T, d)``, with the exact posterior ``q``: ``action``
        ``E_q sum_delta q(delta) log N(u; ...)`` and ``kl_skill`` ``E_q KL(q(delta|.) || p(delta|z))``,
        each ``(B, T)``, and ``log sum_delta p(delta|z) N(u; ...)`` per sample ``(S, B, T, 1)``."""
        log_prior = self.skill_log_prior(latent)                           # (S, B, T, C)
        starts = None
        if self.cfg.window_reset_in_training:
            # The deployed policy's restarts: where argmax p(delta | z) changes (no gradient flows
            # through the choice; it only decides which latents each window sums).
            starts = switch_starts(log_prior.detach().argmax(dim=-1))      # (S, B, T)
        means, stds = self.action_distribution(latent, mask, starts)      # (S, B, T, C, m)
        joint = self.skill_joint_log_prob(log_prior, actions, means, stds)
        log_mixture = joint.logsumexp(dim=-1, keepdim=True)
        log_posterior = joint - log_mixture                                # exact q(delta | z, u, i)
        posterior = log_posterior.exp()
        log_normal = joint - log_prior
        action = (posterior * log_normal).sum(-1).mean(0)
        kl_skill = (posterior * (log_posterior - log_prior)).sum(-1).mean(0)
        return action, kl_skill, log_mixture

    def _weighted_elbo(self, terms: dict[str, torch.Tensor]) -> torch.Tensor:
        """``reconstruction + lambda (action - kl_skill) - kl_latent_weight * kl_latent`` (Eq. 5 at
        weights 1)."""
        cfg = self.cfg
        if cfg.action_weight == 1:
            # Kept apart: the paper's ELBO keeps its floating-point graph (why: docs/decisions.md, 'Core').
            return (terms["reconstruction"] + terms["action"]
                    - cfg.kl_latent_weight * terms["kl_latent"] - terms["kl_skill"])
        return (terms["reconstruction"] + cfg.action_weight * (terms["action"] - terms["kl_skill"])
                - cfg.kl_latent_weight * terms["kl_latent"])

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
        obs_t = as_float_tensor("obs", obs, self._device())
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
        starts = switch_starts(skill) if reset_window_on_switch else None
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
        if self.cfg.head not in LATENT_HEADS:
            raise ValueError(f"head {self.cfg.head!r} has no latent goals or decoder (use 'pi' or 'p')")
        decoded_mean, _ = self.decoder(self.skills.goals)
        decoded = self.normalizer.inverse(decoded_mean)
        k = self.cfg.categorical_obs_dims
        if k:
            decoded = torch.cat([decoded[..., :-k], decoded_mean[..., -k:].softmax(dim=-1)], dim=-1)
        return decoded

    def _require_mixture(self) -> None:
        if self.cfg.head not in MIXTURE_HEADS:
            raise ValueError(f"head {self.cfg.head!r} has no skills (use 'pi', 'p' or 'mdn')")

    def _device(self) -> torch.device:
        return next(self.parameters()).device

