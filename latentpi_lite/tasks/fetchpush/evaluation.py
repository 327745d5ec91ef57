"""Batched FetchPush evaluation under observation noise and disturbances.

:func:`evaluate` rolls ``B`` environments in lockstep, one batched policy call per step, episode
``k`` on env seed ``seed + k``. Observation noise for robustness is zero-mean Gaussian, added to
the 28-D vector the policy sees and never to the simulator; it is drawn per episode from
``(seed + k, noise stream)`` so it does not depend on the batch size, and the same
standard-normal draws are scaled for every noise level (common random numbers make the curve
smooth). ``noise_scale`` sets the per-channel unit of the noise: the robustness protocol
(:func:`noise_channel_scale`) puts it on the channels whose training std exceeds
:data:`NOISE_CHANNEL_FLOOR`, in units of that std, and the caller passes the levels (the experiments' grid is calibration
data: :mod:`latentpi_lite.experiments.fetchpush.calibrated`).
:func:`evaluate_noise_curve` runs :func:`evaluate` at each level, :func:`evaluate_disturbances` at
each level of each disturbance kind (:mod:`.disturbances`). Policies follow :class:`BatchPolicy`;
:class:`ExpertPolicy` and :class:`ZeroPolicy` are two reference ones.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np

from latentpi_lite import validate
from latentpi_lite.tasks.fetchpush.disturbances import (
    DISTURBANCE_LEVELS, Disturbance, check_disturbance_levels, episode_directions,
)
from latentpi_lite.tasks.fetchpush.env import (
    ACTION_DIM, DEFAULT_TEST_SEED, EPISODE_STEPS, OBS_DIM, FetchPushBatch, check_seed,
    N_TEST_EPISODES, shared_batch,
)
from latentpi_lite.tasks.fetchpush.expert import ExpertSettings, stack_settings, expert_actions

#: Channels whose std over the training demonstrations is at most this (raw units: metres,
#: metres per step, radians) get no observation noise: they carry no information to perturb
#: (the blocked fingers, the block's and the goal's height). sqrt(1e-5): the predecessor's
#: BatchNorm eps as a std, and the FetchPush recipe's ``ModelConfig.normalizer_std_floor``.
NOISE_CHANNEL_FLOOR = 0.00316

_NOISE_STREAM = 0x0B5E           # second word of the per-episode noise seed: (env seed, stream)


@runtime_checkable
class BatchPolicy(Protocol):
    """What :func:`evaluate` needs: ``reset(batch_size)`` then ``act(obs (B, 28) float32) -> (B, 3)``."""

    def reset(self, batch_size: int) -> None: ...

    def act(self, obs: np.ndarray) -> np.ndarray: ...


class ExpertPolicy:
    """The scripted expert as a :class:`BatchPolicy` that reads the 28-D vector (one settings set
    for every row). It sees exactly what a learnt policy sees, noise included."""

    def __init__(self, settings: ExpertSettings | None = None):
        self.settings = settings if settings is not None else ExpertSettings()
        self._stacked: dict[str, np.ndarray] = {}

    def reset(self, batch_size: int) -> None:
        self._stacked = stack_settings([self.settings] * batch_size)

    def act(self, obs: np.ndarray) -> np.ndarray:
        obs = np.asarray(obs, dtype=np.float64)
        return expert_actions(obs[:, 0:3], obs[:, 3:6], obs[:, 25:28], self._stacked)


class ZeroPolicy:
    """Sends no motion (a baseline with a known outcome: the block never moves)."""

    def reset(self, batch_size: int) -> None:
        pass

    def act(self, obs: np.ndarray) -> np.ndarray:
        return np.zeros((len(obs), ACTION_DIM))


@dataclass
class EvaluationResult:
    """Per-episode outcomes of :func:`evaluate` (so later code can bootstrap).

    ====================== =================== ===============================================
    field                  shape               meaning
    ====================== =================== ===============================================
    seeds                  ``(n,)``            env seed of each episode (``seed + k``)
    success                ``(n,)`` bool       ``is_success`` at the last (50th) step
    final_distance         ``(n,)``            block-goal distance at the last step, m
    obs_noise_std          float               the noise level (times ``noise_scale``: the std)
    disturbance            ``Disturbance``     the disturbance applied, or None
    observations           ``(n, 51, 28)``     clean observations (only if recorded)
    policy_observations    ``(n, 50, 28)``     what the policy saw (only if recorded)
    actions                ``(n, 50, 3)``      the policy's actions, before any actuation
                                               disturbance (only if recorded)
    ====================== =================== ===============================================
    """

    seeds: np.ndarray
    success: np.ndarray
    final_distance: np.ndarray
    obs_noise_std: float
    wall_time_s: float = 0.0
    disturbance: Disturbance | None = None
    observations: np.ndarray | None = field(default=None, repr=False)
    policy_observations: np.ndarray | None = field(default=None, repr=False)
    actions: np.ndarray | None = field(default=None, repr=False)

    @property
    def n_episodes(self) -> int:
        return len(self.success)

    @property
    def success_rate(self) -> float:
        """Fraction of successful episodes, in [0, 1]."""
        return float(np.mean(self.success))

    @property
    def success_percent(self) -> float:
        """Success rate in percent, as the paper reports it."""
        return 100.0 * self.success_rate


def episode_noise(seed: int, n_episodes: int, obs_noise_std: float) -> np.ndarray:
    """The observation noise of episodes ``seed .. seed + n - 1``: ``(n, 50, 28)``.

    Episode ``k``'s draws come from ``default_rng((seed + k, stream))``: independent of the batch
    size and of the policy, and the same standard normals for every ``obs_noise_std``.
    """
    noise = np.empty((n_episodes, EPISODE_STEPS, OBS_DIM))
    for k in range(n_episodes):
        rng = np.random.default_rng([seed + k, _NOISE_STREAM])
        noise[k] = rng.standard_normal((EPISODE_STEPS, OBS_DIM))
    return noise * obs_noise_std


def noise_channel_scale(train_observations: np.ndarray, floor: float = NOISE_CHANNEL_FLOOR) -> np.ndarray:
    """The robustness protocol's per-channel noise unit ``(28,)``: each channel's std over
    ``train_observations`` (``(N, 28)``, every step of the training demonstrations) where it
    exceeds ``floor``, else 0 (no noise). Times a noise level (e.g. of the experiments' calibrated
    grid), the std of the noise on that channel."""
    observations = np.asarray(train_observations, dtype=np.float64)
    if observations.ndim != 2 or observations.shape[1] != OBS_DIM or len(observations) < 2:
        raise ValueError(f"train_observations must have shape (N >= 2, {OBS_DIM}), got {observations.shape}")
    floor = float(floor)
    if not np.isfinite(floor) or floor < 0:
        raise ValueError(f"floor must be a finite number >= 0, got {floor!r}")
    std = observations.std(axis=0)
    return np.where(std > floor, std, 0.0)


def _check_noise_scale(noise_scale) -> np.ndarray | None:
    if noise_scale is None:
        return None
    scale = np.asarray(noise_scale, dtype=np.float64)
    if scale.shape != (OBS_DIM,) or not np.all(np.isfinite(scale)) or np.any(scale < 0):
        raise ValueError(f"noise_scale must be {OBS_DIM} finite numbers >= 0, got {noise_scale!r}")
    return scale


def evaluate(policy: BatchPolicy, n_episodes: int | None = None, seed: int = DEFAULT_TEST_SEED,
             obs_noise_std: float = 0.0, batch_size: int = 25, record: bool = False,
             envs: FetchPushBatch | None = None, noise_scale=None,
             disturbance: Disturbance | None = None) -> EvaluationResult:
    """Success of ``policy`` over ``n_episodes`` FetchPush episodes (env seeds ``seed + k``).

    ``n_episodes`` defaults to :data:`N_TEST_EPISODES` (100). Episodes run
    ``batch_size`` at a time in lockstep, one ``policy.reset(B)`` per batch and one
    ``policy.act(obs (B, 28) float32)`` per step; ``obs`` is the clean observation plus Gaussian
    noise of std ``obs_noise_std x noise_scale`` per channel (``noise_scale (28,)``: default 1 on
    every channel, i.e. raw units; the protocol's is :func:`noise_channel_scale`), plus a sensor
    offset if ``disturbance`` is one; an actuation ``disturbance`` is added to the policy's action
    before the simulator steps. The simulator never sees the noise or a sensor offset.
    ``record=True`` keeps the trajectories (see :class:`EvaluationResult`). ``envs`` reuses a
    :class:`FetchPushBatch` (default: :func:`shared_batch`).
    """
    import time

    n_episodes, seed, batch_size, obs_noise_std, scale = _checked_arguments(
        policy, n_episodes, seed, obs_noise_std, batch_size, noise_scale, disturbance)
    batch_size = min(batch_size, n_episodes)
    envs = _batch_of_envs(envs, batch_size)

    start_time = time.perf_counter()
    seeds = seed + np.arange(n_episodes)
    success = np.zeros(n_episodes, dtype=bool)
    final_distance = np.zeros(n_episodes)
    trajectories = _Trajectories.empty(n_episodes) if record else None
    for first in range(0, n_episodes, batch_size):
        rows = slice(first, min(first + batch_size, n_episodes))
        noise = _batch_noise(seeds[rows], obs_noise_std, scale)
        _run_batch(policy, envs, seeds[rows], noise, disturbance, trajectories, rows)
        success[rows] = envs.success()
        final_distance[rows] = envs.goal_distance()
    return EvaluationResult(
        seeds=seeds, success=success, final_distance=final_distance, obs_noise_std=obs_noise_std,
        wall_time_s=time.perf_counter() - start_time, disturbance=disturbance,
        observations=trajectories.observations if record else None,
        policy_observations=trajectories.policy_observations if record else None,
        actions=trajectories.actions if record else None,
    )


def _checked_arguments(policy, n_episodes, seed, obs_noise_std, batch_size, noise_scale, disturbance
                       ) -> tuple[int, int, int, float, np.ndarray | None]:
    """:func:`evaluate`'s arguments checked (ValueError naming the bad one):
    ``(n_episodes, seed, batch_size, obs_noise_std, noise_scale (28,) or None)``."""
    if not isinstance(policy, BatchPolicy):
        raise ValueError(f"policy must have reset(batch_size) and act(obs), got {type(policy).__name__}")
    n_episodes = N_TEST_EPISODES if n_episodes is None else validate.check_count(n_episodes, "n_episodes")
    seed = check_seed(seed)
    batch_size = validate.check_count(batch_size, "batch_size")
    obs_noise_std = float(obs_noise_std)
    if not np.isfinite(obs_noise_std) or obs_noise_std < 0:
        raise ValueError(f"obs_noise_std must be a finite number >= 0, got {obs_noise_std!r}")
    scale = _check_noise_scale(noise_scale)
    if disturbance is not None and not isinstance(disturbance, Disturbance):
        raise ValueError(f"disturbance must be a Disturbance or None, got {disturbance!r}")
    return n_episodes, seed, batch_size, obs_noise_std, scale


def _batch_of_envs(envs: FetchPushBatch | None, batch_size: int) -> FetchPushBatch:
    """``envs`` if it holds at least ``batch_size`` envs (ValueError if fewer), else
    :func:`shared_batch` of ``batch_size`` when ``envs`` is None."""
    if envs is None:
        return shared_batch(batch_size)
    if envs.n_envs < batch_size:
        raise ValueError(f"envs holds {envs.n_envs} envs, fewer than batch_size={batch_size}")
    return envs


@dataclass
class _Trajectories:
    """What :func:`evaluate` records of ``n`` episodes: clean ``observations (n, 51, 28)``,
    ``policy_observations (n, 50, 28)`` float32 and the policy's ``actions (n, 50, 3)``."""

    observations: np.ndarray
    policy_observations: np.ndarray
    actions: np.ndarray

    @classmethod
    def empty(cls, n_episodes: int) -> _Trajectories:
        return cls(observations=np.zeros((n_episodes, EPISODE_STEPS + 1, OBS_DIM)),
                   policy_observations=np.zeros((n_episodes, EPISODE_STEPS, OBS_DIM), dtype=np.float32),
                   actions=np.zeros((n_episodes, EPISODE_STEPS, ACTION_DIM)))


def _batch_noise(batch_seeds: np.ndarray, obs_noise_std: float, scale: np.ndarray | None) -> np.ndarray | None:
    """The observation noise of one batch of episodes ``(n, 50, 28)`` (:func:`episode_noise` of
    its first seed, times the per-channel ``scale (28,)`` if given), or None at ``obs_noise_std`` 0."""
    noise = episode_noise(int(batch_seeds[0]), len(batch_seeds), obs_noise_std) if obs_noise_std > 0 else None
    if noise is not None and scale is not None:
        noise = noise * scale
    return noise


def _run_batch(policy: BatchPolicy, envs: FetchPushBatch, batch_seeds: np.ndarray, noise: np.ndarray | None,
               disturbance: Disturbance | None, trajectories: _Trajectories | None, rows: slice) -> None:
    """Run one batch of episodes (env seeds ``batch_seeds (n,)``) to the end in lockstep: reset
    the envs and the policy, then each of the 50 steps the policy acts on what it sees
    (:func:`_policy_view`) and the envs step on its command (:func:`_simulator_command`). Writes
    ``trajectories``' ``rows`` when recording; the outcome stays in ``envs``."""
    n_batch = len(batch_seeds)
    directions = episode_directions(batch_seeds) if disturbance is not None else None
    obs_offset = disturbance.observation_offset(directions) if disturbance is not None else None
    obs = envs.reset(batch_seeds)
    policy.reset(n_batch)
    for t in range(EPISODE_STEPS):
        seen = _policy_view(obs, noise[:, t] if noise is not None else None, obs_offset)
        actions = _checked_actions(policy.act(seen), n_batch)
        if trajectories is not None:
            trajectories.observations[rows, t] = obs
            trajectories.policy_observations[rows, t] = seen
            trajectories.actions[rows, t] = actions
        obs = envs.step(_simulator_command(actions, disturbance, directions, t))
    if trajectories is not None:
        trajectories.observations[rows, EPISODE_STEPS] = obs


def _policy_view(obs: np.ndarray, noise: np.ndarray | None, obs_offset: np.ndarray | None) -> np.ndarray:
    """What the policy sees at one step: the clean ``obs (B, 28)`` plus this step's ``noise
    (B, 28)`` and a sensor ``obs_offset (B, 28)`` (each if not None), as float32."""
    seen = (obs + noise) if noise is not None else obs
    if obs_offset is not None:
        seen = seen + obs_offset
    return seen.astype(np.float32)


def _checked_actions(actions, n_batch: int) -> np.ndarray:
    """``policy.act``'s output as an array, if it is finite and ``(n_batch, 3)`` (else ValueError)."""
    actions = np.asarray(actions)
    if actions.shape != (n_batch, ACTION_DIM) or not np.all(np.isfinite(actions)):
        raise ValueError(
            f"policy.act returned {actions.shape} (finite: {bool(np.all(np.isfinite(actions)))}); "
            f"expected finite ({n_batch}, {ACTION_DIM})"
        )
    return actions


def _simulator_command(actions: np.ndarray, disturbance: Disturbance | None, directions: np.ndarray | None,
                       t: int) -> np.ndarray:
    """The command the envs step on at step ``t``: the policy's ``actions (B, 3)`` as float64, plus
    an actuation ``disturbance``'s offset (along the episodes' ``directions``) if it is one."""
    command = actions.astype(np.float64)
    action_offset = disturbance.action_offset(directions, t) if disturbance is not None else None
    if action_offset is not None:
        command = command + action_offset
    return command


def evaluate_noise_curve(policy: BatchPolicy, noise_levels, n_episodes: int | None = None,
                         seed: int = DEFAULT_TEST_SEED, batch_size: int = 25,
                         noise_scale=None) -> list[EvaluationResult]:
    """:func:`evaluate` at each noise level of ``noise_levels`` (same episodes for every level;
    ``noise_scale``: the per-channel unit, as in :func:`evaluate`)."""
    levels = check_noise_levels(noise_levels)
    n_episodes = N_TEST_EPISODES if n_episodes is None else validate.check_count(n_episodes, "n_episodes")
    envs = shared_batch(min(validate.check_count(batch_size, "batch_size"), n_episodes))
    return [evaluate(policy, n_episodes, seed, float(std), batch_size, envs=envs, noise_scale=noise_scale)
            for std in levels]


def evaluate_disturbances(policy: BatchPolicy, levels=DISTURBANCE_LEVELS, n_episodes: int | None = None,
                          seed: int = DEFAULT_TEST_SEED, batch_size: int = 25
                          ) -> dict[str, list[EvaluationResult]]:
    """:func:`evaluate` under each disturbance kind at each of its levels, no observation noise:
    ``{kind: [result per level]}`` (``levels``: ``{kind: (level, ...)}``, default
    :data:`DISTURBANCE_LEVELS`; the same episodes and directions for every kind and level)."""
    levels = check_disturbance_levels(levels)
    n_episodes = N_TEST_EPISODES if n_episodes is None else validate.check_count(n_episodes, "n_episodes")
    envs = shared_batch(min(validate.check_count(batch_size, "batch_size"), n_episodes))
    return {kind: [evaluate(policy, n_episodes, seed, 0.0, batch_size, envs=envs,
                            disturbance=Disturbance(kind, level)) for level in kind_levels]
            for kind, kind_levels in levels.items()}


def check_noise_levels(noise_levels) -> np.ndarray:
    """``noise_levels`` as a float array ``(L,)`` if they are >= 2 finite, non-negative, strictly
    increasing stds, else ValueError naming them."""
    levels = np.asarray(noise_levels, dtype=float)
    if levels.ndim != 1 or len(levels) < 2 or not np.all(np.isfinite(levels)) or np.any(levels < 0) \
            or np.any(np.diff(levels) <= 0):
        raise ValueError(f"noise_levels must be >= 2 finite, non-negative, increasing stds, got {noise_levels!r}")
    return levels
