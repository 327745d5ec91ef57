"""FetchPush demonstrations: collect scripted-expert episodes, save and load a versioned ``.npz``, hash.

:func:`collect_demonstrations` keeps only successful episodes and is deterministic given its seed
(each episode's expert settings come from its env seed); :func:`save_demonstrations` /
:func:`load_demonstrations` write and validate a versioned ``.npz`` (no pickles);
:func:`demonstrations_sha256` hashes what a model is trained on (the content, not the file's bytes).
"""

from __future__ import annotations

import hashlib
import io
import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from latentpi_lite import validate
from latentpi_lite.provenance import atomic_write_bytes, package_versions
from latentpi_lite.tasks.fetchpush.env import (
    ACTION_DIM, ENV_ID, EPISODE_STEPS, OBS_DIM, TRAIN_SEEDS, FetchPushBatch, SeedRange,
    check_seed, shared_batch,
)
from latentpi_lite.tasks.fetchpush.expert import ExpertSettings, stack_settings, expert_actions

FORMAT_VERSION = 1               # of the demonstration .npz; bump when its fields change

_DEMO_ARRAYS = ("observations", "actions", "episode_ids", "episode_starts", "seeds", "expert_settings")


@dataclass
class Demonstrations:
    """Successful scripted-expert episodes, concatenated.

    ================ ================ ==================================================
    field            shape            meaning
    ================ ================ ==================================================
    observations     ``(N, 28)``      policy observation before each action (float32)
    actions          ``(N, 3)``       the expert's action, [-1, 1] units (float32)
    episode_ids      ``(N,)``         which episode (0..E-1) each step belongs to
    episode_starts   ``(E + 1,)``     episode ``e`` is rows ``starts[e]:starts[e+1]``
    seeds            ``(E,)``         env seed of each kept episode
    expert_settings  ``(E, S)``       the expert's settings, columns ``settings_names``
    ================ ================ ==================================================

    ``N = 50 E`` (every episode has 50 steps). ``rejected_seeds`` were tried and failed.
    """

    observations: np.ndarray
    actions: np.ndarray
    episode_ids: np.ndarray
    episode_starts: np.ndarray
    seeds: np.ndarray
    expert_settings: np.ndarray
    settings_names: tuple[str, ...] = ExpertSettings.names()
    rejected_seeds: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    collection_seed: int = 0
    env_id: str = ENV_ID
    versions: dict = field(default_factory=dict)
    format_version: int = FORMAT_VERSION

    @property
    def n_episodes(self) -> int:
        return len(self.seeds)

    def padded(self) -> tuple[np.ndarray, np.ndarray]:
        """``(observations (E, 50, 28), actions (E, 50, 3))`` (all episodes have 50 steps)."""
        return (self.observations.reshape(self.n_episodes, EPISODE_STEPS, OBS_DIM),
                self.actions.reshape(self.n_episodes, EPISODE_STEPS, ACTION_DIM))

    def subset(self, episodes) -> "Demonstrations":
        """The demonstrations of the given episode indices (e.g. a data fraction), renumbered."""
        episodes = np.asarray(episodes, dtype=int)
        if episodes.ndim != 1 or np.any(episodes < 0) or np.any(episodes >= self.n_episodes):
            raise ValueError(f"episode indices must be in [0, {self.n_episodes}), got {episodes!r}")
        obs, act = self.padded()
        n = len(episodes)
        return Demonstrations(
            observations=obs[episodes].reshape(-1, OBS_DIM), actions=act[episodes].reshape(-1, ACTION_DIM),
            episode_ids=np.repeat(np.arange(n), EPISODE_STEPS),
            episode_starts=np.arange(n + 1) * EPISODE_STEPS, seeds=self.seeds[episodes],
            expert_settings=self.expert_settings[episodes], settings_names=self.settings_names,
            rejected_seeds=self.rejected_seeds, collection_seed=self.collection_seed,
            env_id=self.env_id, versions=dict(self.versions), format_version=self.format_version,
        )


def run_expert_episodes(seeds, envs: FetchPushBatch | None = None):
    """Run the randomised expert (settings from :meth:`ExpertSettings.for_episode`) on env seeds
    ``seeds (B,)`` in lockstep.

    Returns ``observations (B, 50, 28)``, ``actions (B, 50, 3)``, ``success (B,)`` and the list of
    the B :class:`ExpertSettings`.
    """
    seeds = np.asarray(seeds, dtype=np.int64)
    envs = shared_batch(len(seeds)) if envs is None else envs
    settings = [ExpertSettings.for_episode(int(s)) for s in seeds]
    stacked = stack_settings(settings)
    observations = np.zeros((len(seeds), EPISODE_STEPS, OBS_DIM))
    actions = np.zeros((len(seeds), EPISODE_STEPS, ACTION_DIM))
    obs = envs.reset(seeds)
    for t in range(EPISODE_STEPS):
        observations[:, t] = obs
        actions[:, t] = expert_actions(obs[:, 0:3], obs[:, 3:6], obs[:, 25:28], stacked)
        obs = envs.step(actions[:, t])
    return observations, actions, envs.success().copy(), settings


def collect_demonstrations(n_episodes: int, seed: int = TRAIN_SEEDS.start,
                           seed_range: SeedRange = TRAIN_SEEDS, batch_size: int = 25,
                           max_attempts: int | None = None) -> Demonstrations:
    """``n_episodes`` successful scripted-expert episodes, trying env seeds ``seed, seed + 1, ...``.

    Each episode's expert settings come from :meth:`ExpertSettings.for_episode` (its env seed), so
    the result depends only on ``seed`` and ``n_episodes``, not on ``batch_size``. Failed episodes
    are dropped (their seeds kept in ``rejected_seeds``). Every tried seed must lie in
    ``seed_range`` (ValueError otherwise); at most ``max_attempts`` (default ``2 n + 10``) seeds are
    tried before a RuntimeError.
    """
    n_episodes = validate.check_count(n_episodes, "n_episodes")
    seed = check_seed(seed)
    batch_size = validate.check_count(batch_size, "batch_size")
    max_attempts = 2 * n_episodes + 10 if max_attempts is None else validate.check_count(max_attempts, "max_attempts")
    seed_range.check(seed, 1)
    envs = shared_batch(min(batch_size, n_episodes))
    kept_obs, kept_actions, kept_seeds, kept_settings, rejected = [], [], [], [], []
    next_seed = seed
    while len(kept_seeds) < n_episodes:
        if next_seed - seed >= max_attempts:
            raise RuntimeError(
                f"only {len(kept_seeds)} of {n_episodes} expert episodes succeeded in {max_attempts} attempts"
            )
        n_batch = min(envs.n_envs, n_episodes - len(kept_seeds), seed + max_attempts - next_seed)
        batch_seeds = np.arange(next_seed, next_seed + n_batch)
        seed_range.check(int(batch_seeds[0]), n_batch)
        next_seed += n_batch
        observations, actions, success, settings = run_expert_episodes(batch_seeds, envs)
        for b in range(n_batch):
            if success[b]:
                kept_obs.append(observations[b])
                kept_actions.append(actions[b])
                kept_seeds.append(int(batch_seeds[b]))
                kept_settings.append(settings[b].as_array())
            else:
                rejected.append(int(batch_seeds[b]))
    n_kept = len(kept_seeds)
    return Demonstrations(
        observations=np.concatenate(kept_obs).astype(np.float32),
        actions=np.concatenate(kept_actions).astype(np.float32),
        episode_ids=np.repeat(np.arange(n_kept), EPISODE_STEPS),
        episode_starts=np.arange(n_kept + 1) * EPISODE_STEPS,
        seeds=np.array(kept_seeds, dtype=np.int64),
        expert_settings=np.stack(kept_settings),
        rejected_seeds=np.array(rejected, dtype=np.int64),
        collection_seed=seed,
        versions=_env_versions(),
    )


def _env_versions() -> dict:
    return {name: version for name, version in package_versions().items()
            if name in ("latentpi_lite", "numpy", "mujoco", "gymnasium", "gymnasium-robotics")}


def save_demonstrations(demos: Demonstrations, path: str | os.PathLike) -> Path:
    """Write ``demos`` to a versioned ``.npz`` atomically (no pickles); returns the path."""
    path = Path(path)
    if path.suffix != ".npz":
        raise ValueError(f"demonstration files end in .npz, got {path}")
    buffer = io.BytesIO()
    np.savez_compressed(
        buffer,
        format_version=np.array(demos.format_version),
        observations=demos.observations, actions=demos.actions, episode_ids=demos.episode_ids,
        episode_starts=demos.episode_starts, seeds=demos.seeds, expert_settings=demos.expert_settings,
        settings_names=np.array(demos.settings_names), rejected_seeds=demos.rejected_seeds,
        collection_seed=np.array(demos.collection_seed), env_id=np.array(demos.env_id),
        versions=np.array(json.dumps(demos.versions, sort_keys=True)),
    )
    return atomic_write_bytes(path, buffer.getvalue())


def load_demonstrations(path: str | os.PathLike) -> Demonstrations:
    """Read and validate a file written by :func:`save_demonstrations`.

    Raises ValueError naming the path and the field when the file is not such a file, has another
    format version, lacks a field, or has inconsistent shapes or episode boundaries.
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{path}: no such demonstration file")
    try:
        with np.load(path, allow_pickle=False) as archive:
            arrays = {name: archive[name] for name in archive.files}
    except Exception as error:  # noqa: BLE001 - any unreadable file is the same user error
        raise ValueError(f"{path}: not a readable .npz demonstration file ({error})") from error
    required = ("format_version", *_DEMO_ARRAYS, "settings_names", "rejected_seeds",
                "collection_seed", "env_id", "versions")
    missing = [name for name in required if name not in arrays]
    if missing:
        raise ValueError(f"{path}: missing field(s) {missing}")
    version = int(arrays["format_version"])
    if version != FORMAT_VERSION:
        raise ValueError(f"{path}: format_version {version}, this package reads {FORMAT_VERSION}")

    def fail(field_name: str, problem: str):
        raise ValueError(f"{path}: field {field_name!r} {problem}")

    observations, actions = arrays["observations"], arrays["actions"]
    episode_ids, starts, seeds = arrays["episode_ids"], arrays["episode_starts"], arrays["seeds"]
    settings, names = arrays["expert_settings"], tuple(str(n) for n in arrays["settings_names"])
    if observations.ndim != 2 or observations.shape[1] != OBS_DIM:
        fail("observations", f"has shape {observations.shape}, expected (N, {OBS_DIM})")
    n_steps = observations.shape[0]
    if actions.shape != (n_steps, ACTION_DIM):
        fail("actions", f"has shape {actions.shape}, expected ({n_steps}, {ACTION_DIM})")
    if not (np.all(np.isfinite(observations)) and np.all(np.isfinite(actions))):
        fail("observations/actions", "holds non-finite values")
    if seeds.ndim != 1 or len(seeds) < 1:
        fail("seeds", f"has shape {seeds.shape}, expected (E,) with E >= 1")
    n_episodes = len(seeds)
    expected_starts = np.arange(n_episodes + 1) * EPISODE_STEPS
    if starts.shape != expected_starts.shape or not np.array_equal(starts, expected_starts) \
            or n_steps != EPISODE_STEPS * n_episodes:
        fail("episode_starts", f"{starts.tolist()[:5]}... does not split {n_steps} steps into "
                               f"{n_episodes} episodes of {EPISODE_STEPS}")
    if not np.array_equal(episode_ids, np.repeat(np.arange(n_episodes), EPISODE_STEPS)):
        fail("episode_ids", "does not match episode_starts")
    if names != ExpertSettings.names():
        fail("settings_names", f"is {names}, expected {ExpertSettings.names()}")
    if settings.shape != (n_episodes, len(names)):
        fail("expert_settings", f"has shape {settings.shape}, expected ({n_episodes}, {len(names)})")
    env_id = str(arrays["env_id"])
    if env_id != ENV_ID:
        fail("env_id", f"is {env_id!r}, expected {ENV_ID!r}")
    return Demonstrations(
        observations=observations, actions=actions, episode_ids=episode_ids, episode_starts=starts,
        seeds=seeds, expert_settings=settings, settings_names=names,
        rejected_seeds=arrays["rejected_seeds"], collection_seed=int(arrays["collection_seed"]),
        env_id=env_id, versions=json.loads(str(arrays["versions"])), format_version=version,
    )


def demonstrations_sha256(demos: Demonstrations) -> str:
    """sha256 (hex) of what a model is trained and checked on: the observations, actions, episode
    seeds, expert settings and their names, with dtypes and shapes.

    A hash of the content, not of the ``.npz`` bytes (which hold zip timestamps and package
    versions), so re-collecting the same episodes gives the same hash.
    """
    digest = hashlib.sha256(f"latentpi_lite.demonstrations/{demos.format_version}".encode())
    for name in ("observations", "actions", "seeds", "expert_settings"):
        array = np.ascontiguousarray(getattr(demos, name))
        digest.update(f"|{name}:{array.dtype.str}:{array.shape}|".encode())
        digest.update(array.tobytes())
    digest.update(json.dumps(list(demos.settings_names)).encode())
    return digest.hexdigest()
