"""Closed-loop letter rollouts under observation and plant noise, and the per-step Frechet curves.

:func:`rollout_letter` writes a letter in closed loop with a trained policy, from the data's
start state (the origin), under observation noise (added to what the model sees) and plant noise
(added to the displacement the pen makes), both in normalised units (the dynamics
below). :func:`data_latents` encodes the data with the model being judged, and
:func:`frechet_curves` gives the per-step Frechet distance of rollouts to the data, in that
model's latent space and in the shared 3-D position space (Fig. 2). The experiment around them
(training, sweeps, the figure) is :mod:`latentpi_lite.experiments.letters.figures`.

The plant is the pen tip: a 3-D point (x, y, pen force) in the data's units that moves by the
commanded displacement each step. Rollouts start where every sample of the data starts, at the
origin (the first velocity samples are zero). Each step t, for every rollout b::

    seen_t     = position_scale.normalise(x_t) + sigma_obs[b] * eps_t        (what the model sees)
    a_t        = policy.act([seen_t, one_hot(letter)])                   (normalised displacement)
    x_{t+1}    = x_t + action_scale.denormalise(a_t + sigma_plant[b] * eta_t)       (the plant)

eps, eta ~ N(0, I) per step and channel. So both noise levels are in *normalised* units: a
fraction of each channel's half-range (positions span [-1, 1] for the observation noise; the
per-step displacements span [-1, 1] for the plant noise). Observation noise changes only what
the model sees; plant noise changes only where the pen goes (the model then sees that, clean).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from latentpi_lite.core import metrics
from latentpi_lite.tasks.letters.preprocessing import LetterSequences
from latentpi_lite import validate


@dataclass(frozen=True, eq=False)
class LetterRollouts:
    """Closed-loop rollouts of one letter (made by :func:`rollout_letter`).

    ================= ==================== ===============================================
    field             shape                meaning
    ================= ==================== ===============================================
    positions         ``(B, T, 3)``        plant states, data units; ``positions[:, 0]``
                                           is the start
    observations      ``(B, T, obs_dim)``  what the model saw (noisy normalised position
                                           [+ one-hot])
    actions           ``(B, T, 3)``        the model's outputs, normalised units; the last
                                           step's action is computed (for its latent) but
                                           never applied
    latents           ``(B, T, d)``        the encoder means at each step
                                           (``policy.last_latent``)
    skills            ``(B, T)`` int64     the active skill at each step
    obs_noise_std     ``(B,)``             sigma_obs of each rollout (normalised units)
    plant_noise_std   ``(B,)``             sigma_plant of each rollout (normalised units)
    letter            str                  the letter written
    ================= ==================== ===============================================
    """

    positions: np.ndarray
    observations: np.ndarray
    actions: np.ndarray
    latents: np.ndarray
    skills: np.ndarray
    obs_noise_std: np.ndarray
    plant_noise_std: np.ndarray
    letter: str

    def __len__(self) -> int:
        return self.positions.shape[0]

    def where(self, select: np.ndarray) -> LetterRollouts:
        """The rollouts where the bool ``select (B,)`` is True (e.g. one noise level)."""
        select = np.asarray(select)
        if select.dtype != bool or select.shape != (len(self),):
            raise ValueError(f"select must be a bool array of shape ({len(self)},), got "
                             f"{select.dtype} {select.shape}")
        fields = ("positions", "observations", "actions", "latents", "skills", "obs_noise_std",
                  "plant_noise_std")
        return replace(self, **{name: getattr(self, name)[select] for name in fields})


def rollout_noise(seed: int | Sequence[int], n_rollouts: int, n_steps: int
                  ) -> tuple[np.ndarray, np.ndarray]:
    """The standard normal draws ``(eps, eta)``, each ``(n_rollouts, n_steps, 3)``, of a rollout batch.

    From ``numpy.random.default_rng(seed)`` (``seed`` an int or a sequence of ints, e.g.
    ``(model_seed, letter_index)``): first the observation noise, then the plant noise. Both are
    always drawn, so a zero level of one kind leaves the other kind's draws unchanged, and two
    models rolled out with the same seed meet the same noise (common random numbers).
    """
    validate.check_count(n_rollouts, "n_rollouts", 1)
    validate.check_count(n_steps, "n_steps", 1)
    rng = np.random.default_rng(seed)
    observation_noise = rng.standard_normal((n_rollouts, n_steps, 3))
    plant_noise = rng.standard_normal((n_rollouts, n_steps, 3))
    return observation_noise, plant_noise


def _noise_levels(value, n_rollouts: int, name: str) -> np.ndarray:
    levels = np.asarray(value, dtype=np.float64)
    if levels.ndim == 0:
        levels = np.full(n_rollouts, float(levels))
    if levels.shape != (n_rollouts,):
        raise ValueError(f"{name} must be a number or shape ({n_rollouts},), got shape {levels.shape}")
    if not np.all(np.isfinite(levels)) or np.any(levels < 0):
        raise ValueError(f"{name} must be finite and >= 0, got {levels[~(np.isfinite(levels) & (levels >= 0))][:5]}")
    return levels


def rollout_letter(policy, sequences: LetterSequences, letter: str, n_steps: int, *,
                   obs_noise_std=0.0, plant_noise_std=0.0, n_rollouts: int | None = None,
                   seed: int | Sequence[int] = 0) -> LetterRollouts:
    """Write ``letter`` ``B`` times in closed loop, all rollouts in one policy batch.

    ================ ======================= ================================================
    argument         shape / type            meaning
    ================ ======================= ================================================
    policy           SkillPolicy             a trained model's policy (``reset`` is called)
    sequences        LetterSequences         supplies ``letter_key``, ``one_hot`` and the two
                                             scales the model was trained with
    letter           str                     one of ``sequences.letter_key``
    n_steps          int                     states per rollout ``T`` (the letter's length in
                                             the data: every sample of a letter has the same)
    obs_noise_std    float or ``(B,)``       sigma_obs per rollout, normalised units
    plant_noise_std  float or ``(B,)``       sigma_plant per rollout, normalised units
    n_rollouts       int or None             ``B``; needed when both stds are scalars
    seed             int or ints             seeds :func:`rollout_noise`
    returns          :class:`LetterRollouts`
    ================ ======================= ================================================

    One ``policy.act`` per step for the whole batch (the dynamics are in the module
    docstring). ``T`` states take ``T`` calls: the last is made for its latent only, so the
    rollouts' latents cover the same ``T`` steps as the data's. With both stds zero every
    rollout is the same (the policy is deterministic: argmax skill, mean action).
    """
    _check_policy_letter_and_steps(policy, sequences, letter, n_steps)
    n_rollouts = _n_rollouts(obs_noise_std, plant_noise_std, n_rollouts)
    obs_noise_std = _noise_levels(obs_noise_std, n_rollouts, "obs_noise_std")
    plant_noise_std = _noise_levels(plant_noise_std, n_rollouts, "plant_noise_std")
    eps, eta = rollout_noise(seed, n_rollouts, n_steps)
    one_hot = _letter_code(policy, sequences, letter, n_rollouts)
    return _closed_loop(policy, sequences, letter, one_hot, obs_noise_std, plant_noise_std, eps, eta)


def _check_policy_letter_and_steps(policy, sequences: LetterSequences, letter: str, n_steps: int) -> None:
    """ValueError unless ``policy`` is a SkillPolicy, ``letter`` one of the sequences' letters and
    ``n_steps`` an int >= 1."""
    from latentpi_lite.core.policy import SkillPolicy   # here: torch loads only when a rollout runs

    if not isinstance(policy, SkillPolicy):
        raise ValueError(f"policy must be a SkillPolicy, got {type(policy).__name__}")
    if letter not in sequences.letter_key:
        raise ValueError(f"letter {letter!r} is not one of the model's letters {sequences.letter_key}")
    validate.check_count(n_steps, "n_steps", 1)


def _n_rollouts(obs_noise_std, plant_noise_std, n_rollouts: int | None) -> int:
    """``B``: ``n_rollouts`` if given, else the length of the noise std given as an array."""
    sizes = {np.size(value) for value in (obs_noise_std, plant_noise_std) if np.ndim(value) > 0}
    if n_rollouts is None:
        if not sizes:
            raise ValueError("give n_rollouts, or the noise stds as (B,) arrays")
        n_rollouts = sizes.pop()
    return n_rollouts


def _letter_code(policy, sequences: LetterSequences, letter: str, n_rollouts: int) -> np.ndarray:
    """The one-hot of ``letter`` for every rollout, ``(B, K)`` (``(B, 0)`` when the sequences carry
    none); ValueError if the model does not take ``3 + K`` observation channels."""
    n_letters = len(sequences.letter_key)
    one_hot = np.zeros((n_rollouts, n_letters if sequences.one_hot else 0))
    if sequences.one_hot:
        one_hot[:, sequences.letter_key.index(letter)] = 1.0
    expected_obs_dim = 3 + one_hot.shape[1]
    if policy.model.cfg.obs_dim != expected_obs_dim:
        raise ValueError(f"the model takes obs_dim={policy.model.cfg.obs_dim}, the sequences give "
                         f"{expected_obs_dim} (3 positions + {one_hot.shape[1]} one-hot)")
    return one_hot


def _closed_loop(policy, sequences: LetterSequences, letter: str, one_hot: np.ndarray,
                 obs_noise_std: np.ndarray, plant_noise_std: np.ndarray, eps: np.ndarray,
                 eta: np.ndarray) -> LetterRollouts:
    """The rollout loop (the module docstring's dynamics), from the origin, for ``B`` rollouts of
    ``T`` states: ``one_hot (B, K)``, the stds ``(B,)`` (normalised units) and their standard
    normal draws ``eps, eta (B, T, 3)`` (:func:`rollout_noise`)."""
    n_rollouts, n_steps = eps.shape[:2]
    positions = np.zeros((n_rollouts, n_steps, 3))
    observations = np.zeros((n_rollouts, n_steps, 3 + one_hot.shape[1]))
    actions = np.zeros((n_rollouts, n_steps, 3))
    latents = np.zeros((n_rollouts, n_steps, policy.model.cfg.latent_dim))
    skills = np.zeros((n_rollouts, n_steps), dtype=np.int64)
    policy.reset(n_rollouts)
    # The plant is sequential by nature; each step handles the whole batch at once.
    for step in range(n_steps):
        seen = sequences.position_scale.normalise(positions[:, step]) + obs_noise_std[:, None] * eps[:, step]
        observations[:, step] = np.concatenate([seen, one_hot], axis=1)
        actions[:, step] = policy.act(observations[:, step])
        latents[:, step] = policy.last_latent
        skills[:, step] = policy.last_skill
        if step + 1 < n_steps:
            applied = actions[:, step] + plant_noise_std[:, None] * eta[:, step]
            positions[:, step + 1] = positions[:, step] + sequences.action_scale.denormalise(applied)
    return LetterRollouts(positions=positions, observations=observations, actions=actions,
                          latents=latents, skills=skills, obs_noise_std=obs_noise_std,
                          plant_noise_std=plant_noise_std, letter=letter)


def data_latents(model, sequences: LetterSequences) -> np.ndarray:
    """The model's latents of the data: ``(N, T_max, d)`` encoder means, zero on padding.

    Whole sequences through ``model.predict`` (the LSTM runs over each sequence from its start,
    as in a rollout), so step ``t`` of the data and step ``t`` of a rollout are encoded alike.
    """
    latent = model.predict(sequences.observations, sequences.mask)["latent"].cpu().numpy()
    return np.where(sequences.mask[..., None], latent, 0.0)


@dataclass(frozen=True, eq=False)
class LatentWhitening:
    """An affine map ``z -> (z - mean) @ matrix.T`` that gives a model's training latents zero mean
    and identity covariance (made by :func:`latent_whitening`).

    ``mean (d,)``, ``matrix (d, d)`` = ``Sigma^{-1/2}`` (symmetric) of the pooled training latents.
    After it, a Frechet distance is in units of the model's own latent spread, so two models'
    numbers compare, and it is unchanged by any invertible linear map of the latent (a rescaling,
    a rotation): both sets move alike and the whitening undoes it.
    """

    mean: np.ndarray
    matrix: np.ndarray
    n_samples: int = 0
    n_floored: int = 0                     # eigenvalues raised to the floor (near-dead directions)

    def apply(self, latents: np.ndarray) -> np.ndarray:
        """``latents (..., d)`` -> whitened ``(..., d)``."""
        latents = np.asarray(latents, dtype=np.float64)
        if latents.shape[-1:] != self.mean.shape:
            raise ValueError(f"latents have d = {latents.shape[-1]}, the whitening {self.mean.shape[0]}")
        return (latents - self.mean) @ self.matrix.T


def latent_whitening(latents_of_data: np.ndarray, mask: np.ndarray, rows=None, *,
                     relative_floor: float = 1e-6) -> LatentWhitening:
    """The :class:`LatentWhitening` of ``latents_of_data (N, T, d)`` over the valid steps
    (``mask (N, T)``) of ``rows`` (default all; pass the model's training sequences), pooled over
    time and letters. Eigenvalues below ``relative_floor`` times the largest are raised to it, so a
    direction the data never varies in cannot blow up (counted in ``n_floored``)."""
    latents_of_data = np.asarray(latents_of_data, dtype=np.float64)
    mask = np.asarray(mask, dtype=bool)
    if latents_of_data.ndim != 3 or mask.shape != latents_of_data.shape[:2]:
        raise ValueError(f"latents_of_data (N, T, d) = {latents_of_data.shape} and mask (N, T) = "
                         f"{mask.shape} do not match")
    rows = np.arange(len(mask)) if rows is None else np.asarray(rows, dtype=np.int64)
    samples = latents_of_data[rows][mask[rows]]                                   # (M, d)
    if len(samples) <= samples.shape[1]:
        raise ValueError(f"{len(samples)} latent samples cannot whiten d = {samples.shape[1]}")
    mean = samples.mean(axis=0)
    eigenvalues, eigenvectors = np.linalg.eigh(np.cov(samples, rowvar=False))
    floor = relative_floor * max(float(eigenvalues.max()), np.finfo(float).tiny)
    floored = eigenvalues < floor
    eigenvalues = np.where(floored, floor, eigenvalues)
    matrix = (eigenvectors / np.sqrt(eigenvalues)) @ eigenvectors.T
    return LatentWhitening(mean=mean, matrix=matrix, n_samples=len(samples), n_floored=int(floored.sum()))


def frechet_curves(rollouts: LetterRollouts, sequences: LetterSequences, latents_of_data: np.ndarray,
                   *, whitening: LatentWhitening | None = None, squared: bool = True,
                   min_samples: int = 2) -> dict[str, np.ndarray]:
    """Per-step Frechet distance of the rollouts to the data of the same letter, in two spaces.

    ================ ===================== ===========================================
    argument         shape                 meaning
    ================ ===================== ===========================================
    rollouts         ``B`` rollouts of T   one letter (any noise levels mixed as given)
    sequences        ``N`` sequences       the data (every letter; rows of the letter used)
    latents_of_data  ``(N, T_max, d)``     :func:`data_latents` of the same model
    whitening        LatentWhitening       the model's (:func:`latent_whitening`), applied
                                           to both latent sets; None = raw latents
    returns          dict                  ``latent``, ``position``, ``latent_bias``,
                                           ``position_bias``, each ``(T,)``
    ================ ===================== ===========================================

    ``latent``: between the rollouts' latents and the data's latents at each step, both
    encoded by the model being judged (whitened by its training latents: comparable across
    models). ``position``: the same in the 3-D data space (data units), shared by every model.
    Squared by default (the FID convention). ``*_bias``: the mean term alone,
    ``|mean_rollouts_t - mean_data_t|^2``; for rollouts with no spread (noise-free: one
    deterministic path) the squared distance is exactly this bias plus the data's covariance
    trace, so the bias is what says how far that path is. Steps beyond the data's valid length,
    or with fewer than ``min_samples`` valid sequences, are NaN (the bias needs 1 rollout).
    """
    if latents_of_data.shape[:2] != sequences.mask.shape:
        raise ValueError(f"latents_of_data (N, T_max, d) = {latents_of_data.shape} does not match the "
                         f"sequences' mask {sequences.mask.shape}")
    if latents_of_data.shape[2] != rollouts.latents.shape[2]:
        raise ValueError(f"latent dims differ: data {latents_of_data.shape[2]}, rollouts "
                         f"{rollouts.latents.shape[2]} (encode both with the same model)")
    rows = np.flatnonzero(sequences.labels == sequences.letter_key.index(rollouts.letter))
    n_steps = rollouts.positions.shape[1]
    if n_steps > sequences.max_length:
        raise ValueError(f"rollouts have {n_steps} steps, the data only {sequences.max_length}")
    data_mask = sequences.mask[rows, :n_steps]
    rollout_latents, data_latents_ = rollouts.latents, latents_of_data[rows, :n_steps]
    if whitening is not None:
        rollout_latents, data_latents_ = whitening.apply(rollout_latents), whitening.apply(data_latents_)
    curves = {}
    for space, generated, data in (("latent", rollout_latents, data_latents_),
                                   ("position", rollouts.positions, sequences.positions[rows, :n_steps])):
        curves[space] = metrics.frechet_distance_per_step(generated, data, y_mask=data_mask,
                                                          squared=squared, min_samples=min_samples)
        counts = data_mask.sum(axis=0)
        data_mean = np.where(data_mask[..., None], data, 0.0).sum(axis=0) / np.maximum(counts, 1)[:, None]
        bias = ((generated.mean(axis=0) - data_mean) ** 2).sum(axis=-1)
        curves[f"{space}_bias"] = np.where(counts >= min_samples, bias, np.nan)
    return curves
